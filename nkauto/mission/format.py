"""The mission-file format (version 1) as specs: validation and ``nkauto schema`` in one.

:data:`MISSION_SPEC` describes a mission file, :data:`LIBRARY_SPEC` a routine library
(an ``include:`` target) and :data:`FAULTS_SPEC` a separate faults file. Keys carry their
unit in their name (``_m``, ``_s``, ``_deg``, ``_m_s``, ``_kg``, ``_hz``, ``_m_s2``); values
come back in SI, angles in radians. Routine and strategy trees, plan arguments, plugin
options and fault parameters stay located YAML: plugins define what they may contain.
See ``docs/mission-format.md``.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from nkauto.errors import Mark
from nkauto.levels import LEVELS
from nkauto.mission.model import (
    ControlModel,
    HeadPerturbation,
    LinkOpsModel,
    OperationsModel,
    PanoramaOpsModel,
    RoverModel,
    WatchdogModel,
    WorldModel,
)
from nkauto.spec import (
    IDENT,
    Bool,
    Enum,
    File,
    Int,
    ListOf,
    MapOf,
    Num,
    Obj,
    OneOf,
    Raw,
    Spec,
    Str,
    Vec2,
    _got,
    _join,
)
from nkauto.yaml_source import LMap, key_mark_of, mark_of

#: seeds are whole numbers 0 .. 2**63-1 (numpy takes no negative seed; runs store them in 64 bits)
MAX_SEED = 2**63 - 1

__all__ = [
    "FORMAT_VERSION", "LEVELS", "PARAM_TYPES", "MISSION_SPEC", "LIBRARY_SPEC", "FAULTS_SPEC",
    "mission_json_schema", "library_json_schema", "faults_json_schema",
]

FORMAT_VERSION = 1

#: a leaf parameter spec that names one site / a list of sites of the mission
SITE = "site"
SITES = "sites"

#: routine parameter types (mission YAML ``params: {name: type}``) -> how an argument is checked
PARAM_TYPES: dict[str, Any] = {
    "site": SITE,
    "sites": SITES,
    "number": Num(),
    "length": Num(unit="m"),
    "angle": Num(unit="deg"),
    "time": Num(unit="s"),
    "speed": Num(unit="m/s"),
    "int": Int(),
    "bool": Bool(),
    "str": Str(),
}

_IDENT_DOC = "an identifier: lowercase letters, digits and '_', not starting with a digit"
_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_NAME_DOC = "a name of letters, digits and '_', not starting with a digit"


def _d(model: type, name: str) -> Any:
    """The default of ``model.name``: model.py is the one place defaults are written."""
    for f in dataclasses.fields(model):
        if f.name == name:
            return f.default
    raise KeyError(name)  # pragma: no cover


def _rad(model: type, name: str) -> str:
    return f"{_d(model, name)} rad"


class _Call(Spec):
    """A plan step: a mapping with exactly one key, a routine name, to its argument mapping.

    Returns ``(name, args, name_mark)``; ``args`` is the located mapping (empty when null).
    """

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if not isinstance(value, dict) or len(value) != 1:
            got = f"{len(value)} keys" if isinstance(value, dict) else _got(value)
            self.fail("expected one routine call like 'excursion: {sites: [A, B]}' "
                      f"(a mapping with exactly one key); got {got}", mark, path)
        (name, args), = value.items()
        kmark = key_mark_of(value, name) or mark
        Str(IDENT, pattern_doc=f"a routine name ({_IDENT_DOC})").check(name, kmark, path)
        amark = mark_of(value, name) or kmark
        if args is None:
            args = LMap(mark=amark)
        if not isinstance(args, dict):
            self.fail(f"the arguments of '{name}' must be a mapping (param: value); "
                      f"got {_got(args)}", amark, _join(path, name))
        return name, args, kmark

    def json_schema(self) -> dict:
        return self._annotate({
            "type": "object", "minProperties": 1, "maxProperties": 1,
            "propertyNames": {"pattern": f"^(?:{IDENT})$"},
            "additionalProperties": {"type": ["object", "null"]},
        })


# ---------------------------------------------------------------------- world

_CIRCLE = Obj({
    "center_m": Vec2("m", doc="centre [x, y]"),
    "radius_m": Num("m", gt=0, doc="radius"),
}, required=("center_m", "radius_m"), doc="a circle (becomes a regular polygon)")

_POLYGON = ListOf(Vec2("m"), min_len=3, doc="vertices [[x, y], ...] in the world frame")

_SOIL_DEFAULTS = {"traction": 0.7, "slip": 0.03, "sinkage_rate": 0.0, "max_sinkage_m": 0.0}


def _soil_fields(defaults: dict | None) -> dict[str, Spec]:
    def dflt(key: str) -> Any:
        return defaults[key] if defaults else None
    note = "" if defaults else "; default: the default_soil's"
    return {
        "traction": Num(min=0, default=dflt("traction"),
                        doc="Coulomb traction coefficient of the tracks" + note),
        "slip": Num(min=0, max=1, default=dflt("slip"),
                    doc="baseline longitudinal slip fraction, 0..1" + note),
        "sinkage_rate": Num(min=0, default=dflt("sinkage_rate"),
                            doc="metres of sinkage per metre of slipped travel" + note),
        "max_sinkage_m": Num("m", min=0, default=dflt("max_sinkage_m"),
                             doc="deepest sinkage" + note),
    }


_DEFAULT_SOIL = Obj(_soil_fields(_SOIL_DEFAULTS), default={},
                    doc="soil everywhere outside the soil patches")


def _patch(shape_key: str, shape: Spec, extra: Mapping[str, Spec], required: tuple[str, ...],
           doc: str) -> Obj:
    return Obj({shape_key: shape, **extra}, required=(shape_key, *required), doc=doc)


_PERTURBATION = Obj({
    "seed": Int(min=0, max=MAX_SEED, default=None, doc="random seed of the perturbation (default: the mission seed)"),
    "rotation_deg": Num("deg", min=0, max=10, default=_rad(HeadPerturbation, "rotation_rad"),
                        doc="each camera turned by this angle about a random axis"),
    "translation_mm": Num("mm", min=0, max=100, default=_d(HeadPerturbation, "translation_m") * 1e3,
                          doc="each camera moved by about this much"),
    "axis_deg": Num("deg", min=0, max=10, default=_rad(HeadPerturbation, "axis_rad"),
                    doc="PTU tilt-encoder offset and axis skew of about this size"),
}, doc="the true head, perturbed from nominal")


class _Perturbation(Spec):
    """``imaging_head.perturbation``: ``none`` (the nominal head) or a mapping of
    :data:`_PERTURBATION` (absent: perturbed with the defaults and the mission seed)."""

    def __init__(self) -> None:
        super().__init__(default=None, doc="how far the simulated Imaging Head is from nominal: 'none', or "
                                           "seed, rotation_deg, translation_mm, axis_deg (default: perturbed "
                                           "by 0.5 deg, 3 mm, 0.4 deg with the mission seed)")

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if value is None:
            return None
        if value == "none":
            return "none"
        if isinstance(value, Mapping):
            return _PERTURBATION.check(value, mark, path)
        self.fail(f"expected 'none' or a mapping (seed, rotation_deg, translation_mm, axis_deg); "
                  f"got {_got(value)}", mark, path)

    def json_schema(self) -> dict:
        return self._annotate({"anyOf": [{"const": "none"}, _PERTURBATION.json_schema(), {"type": "null"}]})


_SOIL_EXTRA = {"name": Str(default=None, doc="patch name (default soil<N>)"),
               **_soil_fields(None)}
_SOIL = OneOf({
    "polygon_m": _patch("polygon_m", _POLYGON, _SOIL_EXTRA, (), "a polygonal soil patch"),
    "circle": _patch("circle", _CIRCLE, _SOIL_EXTRA, (), "a circular soil patch (24-gon)"),
}, doc="a soil patch: polygon_m or circle, and soil parameters")

_ROCK_EXTRA = {"height_m": Num("m", gt=0, doc="height above the ground")}
_ROCK = OneOf({
    "polygon_m": _patch("polygon_m", _POLYGON, _ROCK_EXTRA, ("height_m",),
                        "a convex polygonal rock (any orientation)"),
    "circle": _patch("circle", _CIRCLE, _ROCK_EXTRA, ("height_m",), "a round rock (12-gon)"),
}, doc="a rock: polygon_m (convex) or circle, and height_m")

_ROCK_FIELD = Obj({
    "count": Int(min=0, max=10000, doc="number of rocks"),
    "seed": Int(min=0, max=MAX_SEED, default=None, doc="random seed (default: derived from the mission seed)"),
    "radius_m": Vec2("m", min=0, default=[0.03, 0.15], doc="rock radius range [min, max]"),
    "height_m": Vec2("m", min=0, default=[0.02, 0.2], doc="rock height range [min, max]"),
    "annulus_m": Vec2("m", min=0, default=[2, 14],
                      doc="distance range [min, max] from the lander centre"),
    "keep_clear": ListOf(ListOf(Num("m"), min_len=3, max_len=3), default=[],
                         doc="extra circles [x, y, r] kept free of rocks"),
}, required=("count",), default=None,
    doc="seeded random rocks, kept clear of the lander, the rover start and sites (+0.4 m)")

_HEIGHTMAP = Obj({
    "heightmap": Str(doc=".npy float grid (ny, nx) of heights in metres, relative to this file"),
    "resolution_m": Num("m", gt=0, doc="grid spacing"),
    "origin_m": Vec2("m", default=None,
                     doc="world [x, y] of cell (0, 0) (default: grid centred on 0, 0)"),
}, required=("heightmap", "resolution_m"), doc="terrain from a height grid")

_GENERATE = Obj({
    "generate": Obj({
        "size_m": Vec2("m", min=0, doc="extent [x, y]"),
        "resolution_m": Num("m", gt=0, default=0.1, doc="grid spacing"),
        "relief_m": Num("m", min=0, default=0.05, doc="largest height of the random relief"),
        "wavelength_m": Num("m", gt=0, default=4, doc="typical wavelength of the relief"),
        "slope_deg": Vec2("deg", min=-60, max=60, default=[0, 0],
                          doc="plane tilt [along x, along y]"),
        "seed": Int(min=0, max=MAX_SEED, default=None, doc="random seed (default: derived from the mission seed)"),
    }, required=("size_m",), doc="smooth seeded random relief plus a tilt, centred on 0, 0"),
}, required=("generate",), doc="generated terrain")

_TERRAIN = OneOf({"heightmap": _HEIGHTMAP, "generate": _GENERATE},
                 doc="the ground: a heightmap file or a generated one")

_LANDER = Obj({
    "position_m": Vec2("m", doc="centre [x, y]"),
    "radius_m": Num("m", gt=0, doc="footprint radius"),
    "tether_anchor_m": Vec2("m", default=None, doc="tether anchor [x, y] (default: centre)"),
}, required=("position_m", "radius_m"), doc="the lander (a circular keep-out)")

_ROVER = Obj({
    "start": Obj({
        "position_m": Vec2("m", doc="start [x, y]"),
        "heading_deg": Num("deg", default=0, doc="start heading, counter-clockwise from +x"),
    }, required=("position_m",), doc="start pose"),
    "length_m": Num("m", gt=0, default=_d(RoverModel, "length_m")),
    "width_m": Num("m", gt=0, default=_d(RoverModel, "width_m")),
    "track_width_m": Num("m", gt=0, default=_d(RoverModel, "track_width_m")),
    "mass_kg": Num("kg", gt=0, default=_d(RoverModel, "mass_kg")),
    "max_speed_m_s": Num("m/s", gt=0, default=_d(RoverModel, "max_speed_m_s")),
    "clearance_m": Num("m", min=0, default=_d(RoverModel, "clearance_m"),
                       doc="payload-cab underside above the ground"),
    "obstacle_height_m": Num("m", min=0, default=_d(RoverModel, "obstacle_height_m"),
                             doc="rocks taller than this block the tracks"),
    "tip_limit_deg": Num("deg", gt=0, max=90, default=_rad(RoverModel, "tip_limit_rad"),
                         doc="largest safe roll or pitch"),
}, required=("start",), doc="the rover")

_WORLD = Obj({
    "terrain": _TERRAIN,
    "default_soil": _DEFAULT_SOIL,
    "soil": ListOf(_SOIL, default=[], doc="soil patches; later patches win where they overlap"),
    "rocks": ListOf(_ROCK, default=[], doc="rocks"),
    "rock_field": _ROCK_FIELD,
    "lander": _LANDER,
    "imaging_head": Obj({
        "height_m": Num("m", gt=0, doc="camera height above the ground"),
        "perturbation": _Perturbation(),
        "noise_dn": Num(min=0, default=None,
                        doc="read noise of the simulated cameras, grey levels (1 sigma; default the rig's 8)"),
    }, required=("height_m",), doc="the lander's imaging head"),
    "rover": _ROVER,
    "tether": Obj({"budget_m": Num("m", gt=0, doc="usable tether length")},
                  required=("budget_m",), doc="the tether"),
    "physics": Obj({
        "dt_s": Num("s", gt=0, max=1, default=_d(WorldModel, "dt_s"), doc="physics step"),
        "gravity_m_s2": Num("m/s^2", gt=0, default=_d(WorldModel, "gravity_m_s2")),
    }, default={}, doc="simulation settings"),
}, required=("terrain", "lander", "imaging_head", "rover", "tether"), doc="the simulated world")

_CONTROL = Obj({
    "rate_hz": Num("Hz", gt=0, default=_d(ControlModel, "rate_hz"), doc="tree tick rate"),
    "on_track_margin_m": Num("m", min=0, default=_d(ControlModel, "on_track_margin_m"),
                             doc="cross-track error counted as on track"),
    "off_track_margin_m": Num("m", gt=0, default=_d(ControlModel, "off_track_margin_m"),
                              doc="cross-track error that raises off_track"),
    "tolerance_m": Num("m", gt=0, default=_d(ControlModel, "tolerance_m"),
                       doc="position tolerance for arriving"),
    "heading_tolerance_deg": Num("deg", gt=0, default=_rad(ControlModel,
                                                           "heading_tolerance_rad"),
                                 doc="heading tolerance"),
    "time_limit_s": Num("s", gt=0, default=_d(ControlModel, "time_limit_s"),
                        doc="mission time limit (simulated)"),
    "fix_interval_s": Num("s", min=0, default=_d(ControlModel, "fix_interval_s"),
                          doc="the longest the rover drives on dead reckoning between two localiser fixes "
                              "(0: a fix every tick); see docs/mission-format.md"),
}, default={}, doc="controller settings")

_WATCHDOG = Obj({
    f.name: Num("s", min=0, default=f.default, doc=f"time budget of one {f.name[:-2]} call (0: none)")
    for f in dataclasses.fields(WatchdogModel)
}, default={}, doc="wall-clock time budgets of plugin calls, per role: a call that overruns is abandoned and "
                   "recorded as a plugin error (docs/plugins.md, 'Time budgets')")

#: the plugin roles a mission chooses an implementation for (nkauto plugins lists the choices)
PLUGIN_ROLES = {"rover": "the rover interface (required)", "localiser": "the localiser (required)",
                "planner": "the path planner (required)", "perception": "the perception the localiser uses"}

_PLUGINS = Obj({
    **{role: Str(IDENT, pattern_doc=f"an implementation name ({_IDENT_DOC})", default=None, doc=doc)
       for role, doc in PLUGIN_ROLES.items()},
    "options": MapOf(Raw("map"), key_pattern=IDENT, key_doc=_IDENT_DOC, default={},
                     doc="implementation name -> its options (checked by the plugin)"),
}, doc="role -> implementation name (rover, localiser, planner, perception), and options")

_SITE = Obj({
    "position_m": Vec2("m", doc="[x, y]"),
    "priority": Int(default=1, doc="higher first"),
    "comment": Str(default="", doc="free text"),
}, required=("position_m",), doc="a place to visit")

_ROUTINE = Obj({
    "name": Str(IDENT, pattern_doc=_IDENT_DOC, doc="routine name"),
    "level": Enum(LEVELS, doc="control level"),
    "doc": Str(default="", doc="what it does"),
    "params": MapOf(Enum(list(PARAM_TYPES)), key_pattern=IDENT, key_doc=_IDENT_DOC, default={},
                    doc="parameter name -> type"),
    "tree": Raw(doc="behaviour-tree node (checked by the tree builder)"),
}, required=("name", "level", "tree"), doc="a parameterised subtree at a control level")

_STRATEGY = Obj({
    "name": Str(IDENT, pattern_doc=_IDENT_DOC, doc="strategy name"),
    "events": ListOf(Str(IDENT, pattern_doc=_IDENT_DOC), default=[],
                     doc="ISC event kinds it handles (empty: any)"),
    "doc": Str(default="", doc="what the strategy does"),
    "max_attempts": Int(min=1, default=1, doc="tries per recovery episode"),
    "category": Enum(["systematic", "unmodelled", "unpredictable", "measurement"], default=None,
                     doc="fault category an active hypothesis must have (default: any, no hypothesis needed)"),
    "hypotheses": ListOf(Str(IDENT, pattern_doc=_IDENT_DOC), default=[],
                         doc="hypothesis kinds it handles (default: any of the category)"),
    "min_severity": Num(min=0, default=0, doc="least severity of the matching hypothesis"),
    "max_remaining_m": Num("m", gt=0, default=None,
                           doc="applies only while the remaining error to the goal is below this"),
    "cost": Num(min=0, default=1, doc="operating cost (docs/isc.md: the pool tries the cheapest fitted first)"),
    "tree": Raw(doc="behaviour-tree node (checked by the tree builder)"),
}, required=("name", "tree"), doc="an in-situ classification (ISC) recovery strategy")

_ISC = Obj({"strategies": ListOf(_STRATEGY, default=[], doc="tried in order")}, default={},
           doc="intelligent system control: recovery strategies")

_FAULT = Obj({
    "kind": Str(IDENT, pattern_doc=_IDENT_DOC, doc="fault type (provided by a plugin)"),
    "start_s": Num("s", min=0, default=None, doc="mission time it starts (default 0)"),
    "start_frac": Num(min=0, max=1, default=None,
                      doc="instead of start_s: the share of the mission's fault-free run (same seed) "
                          "at which it starts, so that one fault file fits missions of any length"),
    "duration_s": Num("s", gt=0, default=None, doc="how long (default: to the end)"),
}, required=("kind",), extra=Raw(doc="kind-specific parameter (checked by the fault type)"),
    doc="an injected fault")

_GROUND = Obj({
    "dem": File(default=None,
                doc="the ground's terrain model: a DEM.yaml as `nkauto terrain` writes it from the panorama "
                    "(unseen cells NaN), relative to this file. Every plan of a dry run is made on it and "
                    "validated by simulation on a world made from it, not on the simulated world "
                    "(default: plans are made on the simulated world's own terrain, and the run says so)"),
}, default={}, doc="what the ground plans on (docs/mission-format.md, 'The ground's terrain model')")

_VERSION = Enum([FORMAT_VERSION], doc="format version")
_INCLUDE = ListOf(Str(doc="path relative to this file"), default=[],
                  doc="routine libraries, relative to this file")
_ROUTINES = ListOf(_ROUTINE, default=[], doc="routines")


# ---------------------------------------------------------------------- operations (nkauto sol-ops)

_BLACKOUT = Obj({
    "start_s": Num("s", min=0, doc="start, from the beginning of the sol"),
    "end_s": Num("s", gt=0, doc="end"),
}, required=("start_s", "end_s"), doc="an unplanned outage of both directions")

_OPERATIONS = Obj({
    "link": Obj({
        "delay_s": Num("s", min=0, max=1200, default=_d(LinkOpsModel, "delay_s"),
                       doc="one-way light time (at most 20 min)"),
        "uplink_bit_s": Num(gt=0, default=_d(LinkOpsModel, "uplink_bit_s"), doc="uplink rate, bit/s"),
        "downlink_bit_s": Num(gt=0, default=_d(LinkOpsModel, "downlink_bit_s"), doc="downlink rate, bit/s"),
        "loss": Num(min=0, max=0.5, default=_d(LinkOpsModel, "loss"),
                    doc="probability that a frame is lost, both directions"),
        "blackouts": ListOf(_BLACKOUT, default=[], doc="outages during which every frame sent is lost"),
        "contacts": ListOf(Obj({
            "start_s": Num("s", min=0, doc="start of the pass, from the beginning of the sol"),
            "end_s": Num("s", gt=0, doc="end of the pass"),
        }, required=("start_s", "end_s"), doc="a planned pass"), min_len=1, default=None,
            doc="planned passes, in time order; outside them both radios hold their queues "
                "(default: always in contact)"),
    }, default={}, doc="the space link between ground and lander"),
    "panorama": Obj({
        "rings": Int(min=1, max=4, default=_d(PanoramaOpsModel, "rings"), doc="tilt rings"),
        "segments": Int(min=2, max=24, default=_d(PanoramaOpsModel, "segments"), doc="pan segments per ring"),
        "image_px": ListOf(Int(min=64, max=1024), min_len=2, max_len=2, default=[512, 512],
                           doc="[width, height] of each image (the field of view stays 23.2 deg)"),
        "tilt_deg": ListOf(Num("deg", min=-89, max=0), min_len=1, default=[-40.0, -26.0],
                           doc="tilt of each ring (at least one per ring)"),
        "pan_start_deg": Num("deg", min=-180, max=180, default=-37.5, doc="pan of the first segment"),
        "pan_step_deg": Num("deg", gt=0, max=30, default=15.0, doc="pan between neighbouring segments"),
        "capture_s": Num("s", min=0, default=_d(PanoramaOpsModel, "capture_s"),
                         doc="time per stereo pair (PTU move, exposure, storage)"),
    }, default={}, doc="the Imaging Head's stereo panorama at the start of the sol"),
    "terrain": Obj({
        "method": Str(IDENT, pattern_doc=f"a terrain model name ({_IDENT_DOC})",
                      default=_d(OperationsModel, "terrain_method"),
                      doc="terrain model (plugin registry 'terrain model') that builds the DEM from the "
                          "panorama, or true_dem for the simulated world's own terrain"),
        "resolution_m": Num("m", gt=0, max=0.5, default=_d(OperationsModel, "terrain_resolution_m"),
                            doc="DEM cell size"),
    }, default={}, doc="the ground's terrain model"),
    "telemetry": Obj({
        "housekeeping_s": Num("s", gt=0, default=_d(OperationsModel, "housekeeping_s"),
                              doc="period of the housekeeping reports (events go down when they happen)"),
    }, default={}, doc="telemetry from the lander"),
    "ground": Obj({
        "processing_s": Num("s", min=0, default=None,
                            doc="a fixed time from the last panorama file to the uplink, for a reproducible "
                                "sol (default: measured: computer_factor x the ground's computation + review_s)"),
        "computer_factor": Num(gt=0, default=_d(OperationsModel, "ground_computer_factor"),
                               doc="the ground computer's seconds per second of the machine running the sol"),
        "operator_s": Num("s", min=0, default=_d(OperationsModel, "ground_operator_s"),
                          doc="the operator's response to an ISC request (ask_operator), after the ground's "
                              "computation on the request's data"),
        "review_s": Num("s", min=0, default=_d(OperationsModel, "ground_review_s"),
                        doc="the operators' review of the ground's products before the uplink"),
    }, default={}, doc="the ground station"),
}, default=None, doc="a sol of operations over the space link (nkauto sol-ops; docs/operations.md)")

MISSION_SPEC = Obj({
    "nkauto": _VERSION,
    "name": Str(r"\S(?:.*\S)?", pattern_doc="a non-empty name", doc="mission name"),
    "description": Str(default="", doc="free text"),
    "seed": Int(min=0, max=MAX_SEED, default=0, doc="random seed of everything generated or noisy"),
    "include": _INCLUDE,
    "world": _WORLD,
    "control": _CONTROL,
    "watchdog": _WATCHDOG,
    "plugins": _PLUGINS,
    "sites": MapOf(_SITE, key_pattern=_NAME, key_doc=_NAME_DOC, doc="site name -> site"),
    "routines": _ROUTINES,
    "isc": _ISC,
    "plan": ListOf(_Call(doc="one compound-task call: routine name -> arguments"), min_len=1,
                   doc="compound-task calls, run in order"),
    "faults": ListOf(_FAULT, default=[], doc="injected faults"),
    "operations": _OPERATIONS,
    "ground": _GROUND,
}, required=("nkauto", "name", "world", "plugins", "sites", "plan"),
    doc="An nkauto mission file (format 1).")

LIBRARY_SPEC = Obj({
    "nkauto": _VERSION,
    "include": _INCLUDE,
    "routines": _ROUTINES,
    "isc": _ISC,
}, required=("nkauto",), doc="An nkauto routine library (format 1).")

FAULTS_SPEC = Obj({
    "nkauto": Enum([FORMAT_VERSION], default=FORMAT_VERSION, doc="format version"),
    "faults": ListOf(_FAULT, doc="injected faults"),
}, required=("faults",), doc="An nkauto faults file (format 1).")

_SCHEMA = "https://json-schema.org/draft/2020-12/schema"


def _root(spec: Obj, title: str) -> dict:
    return {"$schema": _SCHEMA, "title": title, **spec.json_schema()}


def mission_json_schema() -> dict:
    """JSON Schema (2020-12) of a mission file."""
    return _root(MISSION_SPEC, "nkauto mission")


def library_json_schema() -> dict:
    """JSON Schema (2020-12) of a routine library file."""
    return _root(LIBRARY_SPEC, "nkauto routine library")


def faults_json_schema() -> dict:
    """JSON Schema (2020-12) of a separate faults file."""
    return _root(FAULTS_SPEC, "nkauto faults")
