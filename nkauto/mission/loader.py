"""Load a mission file into :mod:`nkauto.mission.model` objects.

:func:`load_mission` reads the file safely (:mod:`nkauto.yaml_source`), validates it against
:data:`~nkauto.mission.format.MISSION_SPEC`, follows ``include:`` (relative to the including
file, never outside the mission's directory, no cycles), loads or generates the terrain,
builds soils and rocks (circles become regular polygons, rock polygons must be convex and
are turned counter-clockwise), places the seeded rock field and checks that the lander,
the rover start and the sites lie on the terrain and sites outside the lander.
Every problem raises :class:`~nkauto.errors.MissionError` at the place in the file it comes
from. Routine trees, plan arguments, plugin options and fault parameters stay located YAML.
"""
from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nkauto import library as packaged
from nkauto.errors import Collected, Mark, MissionError, UserError
from nkauto.files import npy_header
from nkauto.mission.format import (
    FAULTS_SPEC,
    FORMAT_VERSION,
    LIBRARY_SPEC,
    MISSION_SPEC,
)
from nkauto.mission.model import (
    ControlModel,
    FaultDef,
    HeadPerturbation,
    LanderModel,
    LinkOpsModel,
    Mission,
    OperationsModel,
    PanoramaOpsModel,
    PlanStep,
    RockModel,
    RoutineDef,
    RoverModel,
    SiteModel,
    SoilPatchModel,
    StrategyDef,
    TerrainModel,
    WatchdogModel,
    WorldModel,
)
from nkauto.yaml_source import LList, LMap, key_mark_of, load_yaml, mark_of

__all__ = ["load_mission", "load_faults"]

#: Largest terrain grid (cells) a mission may load or generate.
MAX_TERRAIN_CELLS = 4_000_000
#: Clearance the rock field keeps around the lander, the rover start and the sites.
ROCK_FIELD_CLEARANCE_M = 0.4
_ROCK_FIELD_MISSES = 2000
_ROCK_CIRCLE_SIDES = 12
_SOIL_CIRCLE_SIDES = 24


@dataclass
class RoutineLibrary:
    """A routine library loaded on its own (:func:`load_library`): what a mission including it gets."""

    path: Path
    routines: dict[str, RoutineDef]
    strategies: list[StrategyDef]
    files: list[Path]
    # what the tree builder's checks read of a mission: a library has no plan and no sites
    plan: tuple = ()
    sites: dict = field(default_factory=dict)
    name: str = ""


def file_kind(path: str | Path) -> str:
    """What the YAML file at ``path`` reads as: "library" (routines, strategies or includes),
    "faults" (a fault file for ``--faults``: a mapping with ``faults``), both without ``name`` and
    ``world``; else "mission" (whose loader then says what is wrong with it)."""
    doc = load_yaml(Path(path), str(path))
    if not isinstance(doc, LMap) or "name" in doc or "world" in doc:
        return "mission"
    if any(key in doc for key in ("routines", "isc", "include")):
        return "library"
    return "faults" if "faults" in doc else "mission"


def is_mission_file(path: str | Path) -> bool:
    """Whether the YAML file at ``path`` is meant as a mission (a mapping with ``name`` or
    ``world``), whatever else is wrong with it; False for anything unreadable."""
    try:
        doc = load_yaml(Path(path), str(path))
    except UserError:
        return False
    return isinstance(doc, LMap) and ("name" in doc or "world" in doc)


def load_library(path: str | Path) -> RoutineLibrary:
    """Load and check a routine library file on its own, with its includes (``nkauto validate
    lib.yaml``); its trees are checked against the plugins by :func:`nkauto.api.load_prepared`'s
    tree checks when validated."""
    display = str(path)
    doc = load_yaml(Path(path), display)
    checked = _check_file(doc, display, LIBRARY_SPEC, "routine library", "nkauto:, include:, routines:")
    resolved = Path(path).resolve()
    library = _Library(resolved.parent)
    library.files.append(resolved)
    library.add_file(checked, resolved, display, [resolved])
    return RoutineLibrary(resolved, library.routines, library.strategies, library.files,
                          name=resolved.stem)


def load_mission(path: str | Path) -> Mission:
    """Load, validate and convert the mission file at ``path``."""
    display = str(path)
    mission_path = Path(path)
    doc = load_yaml(mission_path, display)
    m = _check_file(doc, display, MISSION_SPEC, "mission", "nkauto:, name:, world:, plan:")
    resolved = mission_path.resolve()
    library = _Library(resolved.parent)
    library.files.append(resolved)
    library.add_file(m, resolved, display, [resolved])

    # every relative path (heightmap, ground DEM, includes, plugin files) against the real file's
    # folder: a mission reached through a symlink reads what the real one reads
    world = _world(m["world"], m, resolved.parent, m["seed"])
    control = _control(m["control"])

    plugins_spec = m["plugins"]
    plugins = {k: v for k, v in plugins_spec.items() if k != "options" and v is not None}
    options = dict(plugins_spec["options"])

    return Mission(
        path=resolved,
        name=m["name"],
        description=m["description"],
        seed=m["seed"],
        world=world,
        control=control,
        plugins=plugins,
        plugin_options=options,
        sites=_sites(m["sites"], world),
        routines=library.routines,
        strategies=library.strategies,
        plan=[PlanStep(routine=name, args=args, mark=kmark) for name, args, kmark in m["plan"]],
        faults=_faults(m["faults"]),
        files=library.files,
        plugin_marks={k: plugins_spec.value_marks.get(k) for k in plugins},
        plugins_mark=plugins_spec.mark,
        operations=_operations(m["operations"]),
        watchdog=WatchdogModel(**{k: float(v) for k, v in m["watchdog"].items()}),
        ground_dem=_ground_dem(m["ground"], resolved.parent),
    )


def _ground_dem(g: LMap, base: Path) -> Path | None:
    """``ground.dem`` resolved against the mission's folder; a missing file is located here."""
    entry = g["dem"]
    if entry is None:
        return None
    path = base / entry
    if not path.is_file():
        raise MissionError(f"ground.dem '{entry}': no such file (relative to the mission file)", mark_of(g, "dem"))
    return path.resolve()


def load_faults(path: str | Path) -> list[FaultDef]:
    """Load a separate faults file: a top-level ``faults:`` list (and optional ``nkauto: 1``)."""
    display = str(path)
    doc = load_yaml(Path(path), display)
    if isinstance(doc, LMap) and "nkauto" not in doc:
        return _faults(FAULTS_SPEC.check(doc, doc.mark)["faults"])
    f = _check_file(doc, display, FAULTS_SPEC, "faults", "faults:")
    return _faults(f["faults"])


# ---------------------------------------------------------------------- files & includes


def _regular_file(path: Path, entry: str, what: str, mark: Mark | None) -> Path:
    """``path`` (named ``entry`` in the file) when it is an existing regular file; else a located
    error that says why: not found, not a regular file (a folder, a FIFO that would block the
    read, a device), or a name the system cannot open (a NUL byte, too long, a symlink loop)."""
    if "\0" in entry:
        raise MissionError(f"{what} {entry[:60]!r}: a file name cannot contain a NUL byte", mark)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise MissionError(f"{what} '{entry}' not found (paths are relative to the file that names "
                           f"them)", mark) from None
    except (OSError, RuntimeError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise MissionError(f"{what} '{entry[:80]}' cannot be opened: {reason}", mark) from None
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file (a FIFO, socket or device)"
        raise MissionError(f"{what} '{entry}' is {kind}", mark)
    return path


def _check_file(doc: Any, display: str, spec: Any, what: str, keys: str) -> LMap:
    if not isinstance(doc, LMap):
        raise MissionError(f"a {what} file must be a mapping of keys ({keys} ...); "
                           f"this one is a {'list' if isinstance(doc, list) else 'single value'}",
                           getattr(doc, "mark", None) or Mark(display, 1, 1))
    if "nkauto" not in doc:
        raise MissionError(f"missing 'nkauto: {FORMAT_VERSION}' (the format version) "
                           f"at the top of the {what} file", doc.mark)
    version = doc["nkauto"]
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise MissionError(f"unsupported format version {version!r}: this nkauto reads "
                           f"version {FORMAT_VERSION}", mark_of(doc, "nkauto"))
    return spec.check(doc, doc.mark)


class _Library:
    """Routines and strategies gathered from a file and its includes, depth first."""

    def __init__(self, root: Path):
        self.root = root
        self.routines: dict[str, RoutineDef] = {}
        self.strategies: list[StrategyDef] = []
        self.strategy_marks: dict[str, Mark | None] = {}
        self.files: list[Path] = []
        self.done: set[Path] = set()

    def rel(self, path: Path) -> str:
        try:
            return path.relative_to(self.root).as_posix()
        except ValueError:
            return str(path)

    def add_file(self, checked: LMap, path: Path, display: str, stack: list[Path]) -> None:
        includes = checked["include"]
        # a shipped library includes only shipped files; a mission's files stay in its folder
        root = packaged.DIRECTORY if path.is_relative_to(packaged.DIRECTORY) else self.root
        for i, entry in enumerate(includes):
            emark = mark_of(includes, i)
            if packaged.is_packaged(entry):
                found = packaged.packaged_path(entry)
                if found is None:
                    raise MissionError(f"include '{entry}': nkauto ships no such file (it ships "
                                       f"{', '.join(packaged.names('library'))})", emark)
                if packaged.kind_of(entry) != "library":
                    raise MissionError(f"include '{entry}': that is a {packaged.describe(packaged.kind_of(entry))}, "
                                       f"not a routine library", emark)
                target, target_display = found, str(found)
            else:
                try:
                    target = (path.parent / entry).resolve()
                except (OSError, RuntimeError, ValueError):   # a NUL byte, a symlink loop: say which
                    _regular_file(path.parent / entry, entry, "include file", emark)
                    raise
                target_display = os.path.normpath(os.path.join(os.path.dirname(display), entry))
                if not target.is_relative_to(root):
                    raise MissionError(f"include escapes the mission directory: '{entry}' is "
                                       f"outside {root} (copy the file into it, or include a library "
                                       f"nkauto ships by name: {', '.join(packaged.names('library'))})", emark)
            if target in stack:
                chain = stack[stack.index(target):] + [target]
                raise MissionError("include cycle: " + " -> ".join(self.rel(p) for p in chain),
                                   emark)
            if target in self.done:
                continue
            _regular_file(target, entry, "include file", emark)
            doc = load_yaml(target, target_display)
            lib = _check_file(doc, target_display, LIBRARY_SPEC, "routine library",
                              "nkauto:, include:, routines:")
            self.done.add(target)
            self.files.append(target)
            self.add_file(lib, target, target_display, stack + [target])
        self.done.add(path)
        for _item_mark, r in _items(checked["routines"]):
            name = r["name"]
            name_mark = mark_of(r, "name")
            if name in self.routines:
                first = self.routines[name]
                raise MissionError(f"routine '{name}' is defined twice: here and at "
                                   f"{first.mark}", name_mark)
            self.routines[name] = RoutineDef(
                name=name, level=r["level"], params=r["params"], tree=r["tree"], doc=r["doc"],
                mark=name_mark, source=path)
        for item_mark, s in _items(checked["isc"]["strategies"]):
            name = s["name"]
            if name in self.strategy_marks:
                raise MissionError(f"ISC strategy '{name}' is defined twice: here and at "
                                   f"{self.strategy_marks[name]}", mark_of(s, "name"))
            self.strategy_marks[name] = mark_of(s, "name")
            hyps = s["hypotheses"]
            self.strategies.append(StrategyDef(
                name=name, events=list(s["events"]), max_attempts=s["max_attempts"],
                tree=s["tree"], mark=item_mark, category=s["category"], hypotheses=list(hyps),
                min_severity=s["min_severity"], max_remaining_m=s["max_remaining_m"], cost=s["cost"],
                hypothesis_marks=[mark_of(hyps, i) or item_mark for i in range(len(hyps))]))


def _items(lst: Any) -> list[tuple[Mark | None, Any]]:
    return [(mark_of(lst, i), item) for i, item in enumerate(lst)]


# ---------------------------------------------------------------------- world


def _world(w: LMap, mission: LMap, base: Path, seed: int) -> WorldModel:
    terrain = _terrain(w["terrain"], base, seed)
    bounds = terrain.bounds_m

    lander_spec = w["lander"]
    lander = LanderModel(
        position_m=lander_spec["position_m"], radius_m=lander_spec["radius_m"],
        tether_anchor_m=lander_spec["tether_anchor_m"] or lander_spec["position_m"])
    _inside(bounds, lander.position_m, mark_of(lander_spec, "position_m"), "the lander centre")
    _inside(bounds, lander.tether_anchor_m, mark_of(lander_spec, "tether_anchor_m"),
            "the tether anchor")

    r = w["rover"]
    start = r["start"]
    rover = RoverModel(
        start_position_m=start["position_m"], start_heading_rad=start["heading_deg"],
        length_m=r["length_m"], width_m=r["width_m"], track_width_m=r["track_width_m"],
        mass_kg=r["mass_kg"], max_speed_m_s=r["max_speed_m_s"], clearance_m=r["clearance_m"],
        obstacle_height_m=r["obstacle_height_m"], tip_limit_rad=r["tip_limit_deg"])
    start_mark = mark_of(start, "position_m")
    _inside(bounds, rover.start_position_m, start_mark, "the rover start")
    if _dist(rover.start_position_m, lander.position_m) < lander.radius_m:
        raise MissionError(f"the rover start {_pt(rover.start_position_m)} is inside the lander "
                           f"({_lander_words(lander)})", start_mark)
    if rover.track_width_m * 2 > rover.width_m:
        raise MissionError("world.rover: two tracks of track_width_m do not fit in width_m",
                           mark_of(r, "track_width_m"))

    ds = w["default_soil"]
    default_soil = SoilPatchModel(
        name="default", polygon_m=_bounds_polygon(bounds), traction=ds["traction"],
        slip=ds["slip"], sinkage_rate=ds["sinkage_rate"], max_sinkage_m=ds["max_sinkage_m"])
    soils = [_soil(i, s, mark, default_soil) for i, (mark, s) in enumerate(_items(w["soil"]))]
    rocks = [_rock(s, mark) for mark, s in _items(w["rocks"])]

    if w["rock_field"] is not None:
        sites = [(s["position_m"], 0.0) for s in mission["sites"].values()]
        rocks += _rock_field(w["rock_field"], mark_of(w, "rock_field"), seed, bounds, lander,
                             rover, sites, rocks)

    physics = w["physics"]
    head = w["imaging_head"]
    return WorldModel(
        terrain=terrain, default_soil=default_soil, soils=soils, rocks=rocks, lander=lander,
        imaging_head_height_m=head["height_m"], rover=rover,
        tether_budget_m=w["tether"]["budget_m"], dt_s=physics["dt_s"],
        gravity_m_s2=physics["gravity_m_s2"],
        imaging_head_perturbation=_perturbation(head["perturbation"], seed),
        imaging_head_noise_dn=head["noise_dn"])


def _perturbation(p: Any, seed: int) -> HeadPerturbation | None:
    """The true head's perturbation: ``none``, the given one, or the defaults with the mission seed."""
    if p == "none":
        return None
    if p is None:
        return HeadPerturbation(seed=seed)
    return HeadPerturbation(seed=seed if p["seed"] is None else p["seed"], rotation_rad=p["rotation_deg"],
                            translation_m=p["translation_mm"], axis_rad=p["axis_deg"])


def _terrain(t: LMap, base: Path, seed: int) -> TerrainModel:
    if "generate" in t:
        return _generate_terrain(t["generate"], mark_of(t, "generate"), seed)
    entry = t["heightmap"]
    mark = mark_of(t, "heightmap")
    file = _regular_file(base / entry, entry, "heightmap file", mark)
    if file.suffix == ".npy":  # the size before the data: a header may claim anything
        try:
            shape, _ = npy_header(file)
        except UserError as exc:
            why = str(exc).split(": ", 1)[-1].replace("not a .npy array", "not a .npy array file")
            raise MissionError(f"cannot read heightmap '{entry}': {why}", mark) from None
        cells = math.prod(shape)   # of any shape: a 1-D or 3-D header may claim terabytes too
        if cells > MAX_TERRAIN_CELLS:
            raise MissionError(f"heightmap '{entry}' has {cells} cells; at most "
                               f"{MAX_TERRAIN_CELLS} are allowed", mark)
    try:
        heights = np.load(file, allow_pickle=False)
    except PermissionError:
        raise MissionError(f"heightmap file '{entry}': permission denied", mark) from None
    except (ValueError, OSError, EOFError) as exc:
        raise MissionError(f"cannot read heightmap '{entry}': not a .npy array file ({exc})",
                           mark) from None
    if not isinstance(heights, np.ndarray):
        if hasattr(heights, "close"):
            heights.close()
        raise MissionError(f"heightmap '{entry}' must be a .npy array, not an .npz archive",
                           mark)
    if heights.dtype.kind not in "fiu":
        raise MissionError(f"heightmap '{entry}' must hold numbers (heights in metres), not "
                           f"{heights.dtype}", mark)
    if heights.ndim != 2:
        raise MissionError(f"heightmap '{entry}' must be a 2-D grid (ny, nx); its shape is "
                           f"{heights.shape}", mark)
    if min(heights.shape) < 2:
        raise MissionError(f"heightmap '{entry}' must be at least 2 x 2 cells; its shape is "
                           f"{heights.shape}", mark)
    if heights.size > MAX_TERRAIN_CELLS:
        raise MissionError(f"heightmap '{entry}' has {heights.size} cells; at most "
                           f"{MAX_TERRAIN_CELLS} are allowed", mark)
    with np.errstate(all="ignore"):   # a value that does not convert is reported just below, not warned of
        heights = heights.astype(np.float64)
    bad = ~np.isfinite(heights)
    if bad.any():
        j, i = (int(v) for v in np.argwhere(bad)[0])
        raise MissionError(f"heightmap '{entry}' has {int(bad.sum())} non-finite values "
                           f"(NaN or inf), the first at row {j}, column {i}", mark)
    res = t["resolution_m"]
    ny, nx = heights.shape
    origin = t["origin_m"] or (-(nx - 1) * res / 2, -(ny - 1) * res / 2)
    return TerrainModel(heights=heights, resolution_m=res, origin_m=tuple(origin), source=file.resolve())


def _generate_terrain(g: LMap, mark: Mark | None, seed: int) -> TerrainModel:
    sx, sy = g["size_m"]
    res = g["resolution_m"]
    cells_x, cells_y = sx / res, sy / res
    if not (math.isfinite(cells_x) and math.isfinite(cells_y)) or cells_x * cells_y > MAX_TERRAIN_CELLS:
        raise MissionError(f"world.terrain.generate: {sx:g} x {sy:g} m at {res:g} m is too many cells (at most "
                           f"{MAX_TERRAIN_CELLS}); use a coarser resolution_m or a smaller size_m",
                           mark_of(g, "resolution_m") or mark)
    nx, ny = int(round(cells_x)) + 1, int(round(cells_y)) + 1
    if nx < 2 or ny < 2:
        raise MissionError("world.terrain.generate: size_m must span at least one "
                           "resolution_m in x and y", mark_of(g, "size_m") or mark)
    if nx * ny > MAX_TERRAIN_CELLS:
        raise MissionError(f"world.terrain.generate: {nx} x {ny} cells is too many (at most "
                           f"{MAX_TERRAIN_CELLS}); use a coarser resolution_m or a smaller "
                           f"size_m", mark_of(g, "size_m") or mark)
    xs = (np.arange(nx) - (nx - 1) / 2) * res
    ys = (np.arange(ny) - (ny - 1) / 2) * res
    X, Y = np.meshgrid(xs, ys)  # (ny, nx)
    heights = np.zeros((ny, nx))
    relief, wavelength = g["relief_m"], g["wavelength_m"]
    if relief > 0:
        rng = np.random.default_rng(g["seed"] if g["seed"] is not None else [seed, 1])
        for _ in range(12):
            k = 2 * math.pi / (wavelength * rng.uniform(0.6, 1.6))
            theta = rng.uniform(0, 2 * math.pi)
            heights += rng.uniform(0.3, 1.0) * np.sin(
                k * (X * math.cos(theta) + Y * math.sin(theta)) + rng.uniform(0, 2 * math.pi))
        peak = float(np.abs(heights).max())
        if peak > 0:
            heights *= relief / peak
    slope_x, slope_y = g["slope_deg"]
    heights += X * math.tan(slope_x) + Y * math.tan(slope_y)
    return TerrainModel(heights=heights, resolution_m=res,
                        origin_m=(float(xs[0]), float(ys[0])))


def _bounds_polygon(b: tuple[float, float, float, float]) -> np.ndarray:
    x0, y0, x1, y1 = b
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def _pt(p: Any) -> str:
    return f"({p[0]:g}, {p[1]:g})"


def _dist(a: Any, b: Any) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _lander_words(lander: LanderModel) -> str:
    return f"radius {lander.radius_m:g} m around {_pt(lander.position_m)}"


def _inside(b: tuple[float, float, float, float], p: Any, mark: Mark | None, what: str) -> None:
    x0, y0, x1, y1 = b
    if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
        raise MissionError(f"{what} {_pt(p)} is outside the terrain (x {x0:g}..{x1:g}, "
                           f"y {y0:g}..{y1:g} m)", mark)


def _circle_polygon(circle: LMap, sides: int) -> np.ndarray:
    cx, cy = circle["center_m"]
    r = circle["radius_m"]
    a = np.arange(sides) * (2 * math.pi / sides)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def _twice_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _polygon(spec: LMap, sides: int, what: str) -> tuple[np.ndarray, LList | None]:
    """The polygon of a soil patch or rock, counter-clockwise; and its located vertex list."""
    if "circle" in spec:
        return _circle_polygon(spec["circle"], sides), None
    vertices = spec["polygon_m"]
    p = np.array([list(v) for v in vertices], dtype=float)
    n = len(p)
    for i in range(n):
        if np.allclose(p[i], p[(i + 1) % n], rtol=0, atol=1e-9):
            raise MissionError(f"{what} polygon repeats a vertex {_pt(p[i])}",
                               mark_of(vertices, (i + 1) % n))
    if what == "soil patch":
        crossing = _self_crossing(p)
        if crossing is not None:
            raise MissionError("soil patch polygon crosses itself (its edges intersect)",
                               mark_of(vertices, crossing))
    scale = float(np.ptp(p, axis=0).max()) or 1.0
    area2 = _twice_area(p)
    if abs(area2) <= 1e-9 * scale * scale:
        raise MissionError(f"{what} polygon has no area (its vertices are on a line)",
                           mark_of(spec, "polygon_m"))
    return p, vertices


def _soil(i: int, s: LMap, mark: Mark | None, default: SoilPatchModel) -> SoilPatchModel:
    p, _ = _polygon(s, _SOIL_CIRCLE_SIDES, "soil patch")
    if _twice_area(p) < 0:
        p = p[::-1].copy()

    def param(key: str) -> float:
        return s[key] if s[key] is not None else getattr(default, key)
    return SoilPatchModel(name=s["name"] or f"soil{i}", polygon_m=p, traction=param("traction"),
                          slip=param("slip"), sinkage_rate=param("sinkage_rate"),
                          max_sinkage_m=param("max_sinkage_m"))


def _segments_cross(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    return o1 * o2 < 0 and o3 * o4 < 0


def _self_crossing(p: np.ndarray) -> int | None:
    n = len(p)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n]):
                return j
    return None


def _rock(s: LMap, mark: Mark | None) -> RockModel:
    p, vertices = _polygon(s, _ROCK_CIRCLE_SIDES, "rock")
    if vertices is not None:
        n = len(p)
        flipped = _twice_area(p) < 0
        q = p[::-1] if flipped else p
        scale = float(np.ptp(q, axis=0).max()) or 1.0
        turning = 0.0
        for k in range(n):
            a, b, c = q[k - 1], q[k], q[(k + 1) % n]
            e1, e2 = b - a, c - b
            cross = e1[0] * e2[1] - e1[1] * e2[0]
            if cross < -1e-9 * scale * scale:
                index = n - 1 - k if flipped else k
                raise MissionError(f"rock polygon is not convex (it turns inward at vertex "
                                   f"{index + 1}, {_pt(p[index])}); split it into convex rocks",
                                   mark_of(vertices, index))
            turning += math.atan2(cross, float(np.dot(e1, e2)))
        if abs(turning - 2 * math.pi) > 1e-6:
            raise MissionError("rock polygon is not convex (its edges cross)",
                               mark_of(s, "polygon_m"))
        p = q.copy()
    return RockModel(polygon_m=p, height_m=s["height_m"])


def _hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain)."""
    pts = sorted(map(tuple, points))

    def half(seq):
        out: list[tuple[float, float]] = []
        for pt in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (pt[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (pt[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(pt)
        return out
    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _range(spec: LMap, key: str) -> tuple[float, float]:
    lo, hi = spec[key]
    if lo > hi:
        raise MissionError(f"world.rock_field.{key}: expected [min, max] with min <= max",
                           mark_of(spec, key))
    return lo, hi


def _rock_field(f: LMap, mark: Mark | None, seed: int, bounds: tuple[float, float, float, float],
                lander: LanderModel, rover: RoverModel, sites: list[tuple[Any, float]],
                rocks: list[RockModel]) -> list[RockModel]:
    count = f["count"]
    rmin, rmax = _range(f, "radius_m")
    hmin, hmax = _range(f, "height_m")
    amin, amax = _range(f, "annulus_m")
    if rmax <= 0 or hmax <= 0:
        raise MissionError("world.rock_field: radius_m and height_m must allow sizes above 0",
                           mark)
    clear = ROCK_FIELD_CLEARANCE_M
    keep: list[tuple[float, float, float]] = [
        (*lander.position_m, lander.radius_m + clear),
        (*rover.start_position_m, math.hypot(rover.length_m, rover.width_m) / 2 + clear),
    ]
    keep += [(p[0], p[1], r + clear) for p, r in sites]
    keep += [tuple(c) for c in f["keep_clear"]]
    for rock in rocks:
        centre = rock.polygon_m.mean(axis=0)
        keep.append((centre[0], centre[1],
                     float(np.hypot(*(rock.polygon_m - centre).T).max())))
    rng = np.random.default_rng(f["seed"] if f["seed"] is not None else [seed, 2])
    x0, y0, x1, y1 = bounds
    circles = np.zeros((len(keep) + count, 3))
    circles[:len(keep)] = keep
    n = len(keep)
    placed: list[RockModel] = []
    misses = 0  # consecutive rejected candidates: give up after _ROCK_FIELD_MISSES
    while len(placed) < count and misses < _ROCK_FIELD_MISSES:
        r = rng.uniform(max(rmin, 1e-3), max(rmax, 1e-3))
        d = math.sqrt(rng.uniform(amin * amin, amax * amax))
        theta = rng.uniform(0, 2 * math.pi)
        cx = lander.position_m[0] + d * math.cos(theta)
        cy = lander.position_m[1] + d * math.sin(theta)
        if not (x0 + r <= cx <= x1 - r and y0 + r <= cy <= y1 - r) or bool(np.any(
                np.hypot(circles[:n, 0] - cx, circles[:n, 1] - cy) < circles[:n, 2] + r)):
            misses += 1
            continue
        misses = 0
        sides = int(rng.integers(6, 10))
        angles = (np.arange(sides) + rng.uniform(-0.3, 0.3, sides)) * (2 * math.pi / sides) \
            + rng.uniform(0, 2 * math.pi)
        radii = r * rng.uniform(0.75, 1.0, sides)
        polygon = _hull(np.column_stack([cx + radii * np.cos(angles),
                                         cy + radii * np.sin(angles)]))
        placed.append(RockModel(polygon_m=polygon, height_m=float(rng.uniform(hmin, hmax))))
        circles[n] = (cx, cy, r)
        n += 1
    if len(placed) < count:
        raise MissionError(f"world.rock_field: could place only {len(placed)} of {count} rocks; "
                           f"lower count, widen annulus_m or shrink keep_clear", mark)
    return placed


# ---------------------------------------------------------------------- the rest


def _control(c: LMap) -> ControlModel:
    if c["off_track_margin_m"] <= c["on_track_margin_m"]:
        raise MissionError("control: off_track_margin_m must be larger than on_track_margin_m",
                           mark_of(c, "off_track_margin_m"))
    return ControlModel(
        rate_hz=c["rate_hz"], on_track_margin_m=c["on_track_margin_m"],
        off_track_margin_m=c["off_track_margin_m"], tolerance_m=c["tolerance_m"],
        heading_tolerance_rad=c["heading_tolerance_deg"], time_limit_s=c["time_limit_s"],
        fix_interval_s=c["fix_interval_s"])


def _sites(sites: LMap, world: WorldModel) -> dict[str, SiteModel]:
    bounds = world.terrain.bounds_m
    lander = world.lander
    out: dict[str, SiteModel] = {}
    errors = Collected()   # each site on its own: all misplaced sites in one validate run

    def one(name: str, s: LMap) -> None:
        pos = s["position_m"]
        pmark = mark_of(s, "position_m")
        _inside(bounds, pos, pmark, f"site '{name}' at")
        if _dist(pos, lander.position_m) < lander.radius_m:
            raise MissionError(f"site '{name}' at {_pt(pos)} is inside the lander "
                               f"({_lander_words(lander)})", pmark)
        out[name] = SiteModel(name=name, position_m=pos, priority=s["priority"],
                              comment=s["comment"], mark=key_mark_of(sites, name))

    for name, s in sites.items():
        errors.run(one, name, s)
    errors.raise_any()
    return out


def _operations(o: LMap | None) -> OperationsModel | None:
    """The ``operations:`` section (nkauto sol-ops), with its cross-field checks."""
    if o is None:
        return None
    link, pano = o["link"], o["panorama"]
    blackouts = []
    for mark, b in _items(link["blackouts"]):
        if b["end_s"] <= b["start_s"]:
            raise MissionError(f"operations.link.blackouts: end_s ({b['end_s']:g} s) must be after start_s "
                               f"({b['start_s']:g} s)", mark)
        blackouts.append((b["start_s"], b["end_s"]))
    contacts: list[tuple[float, float]] | None = None
    if link["contacts"] is not None:
        contacts = []
        for mark, c in _items(link["contacts"]):
            if c["end_s"] <= c["start_s"] or (contacts and c["start_s"] < contacts[-1][1]):
                raise MissionError("operations.link.contacts: passes must end after they start and follow each "
                                   f"other in time order ({c['start_s']:g}-{c['end_s']:g} s)", mark)
            contacts.append((c["start_s"], c["end_s"]))
    tilts = list(pano["tilt_deg"])
    if len(tilts) < pano["rings"]:
        raise MissionError(f"operations.panorama.tilt_deg: {pano['rings']} rings need {pano['rings']} tilts; "
                           f"got {len(tilts)}", pano.value_marks.get("tilt_deg") or pano.mark)
    return OperationsModel(
        link=LinkOpsModel(delay_s=link["delay_s"], uplink_bit_s=link["uplink_bit_s"],
                          downlink_bit_s=link["downlink_bit_s"], loss=link["loss"], blackouts=blackouts,
                          contacts=contacts),
        panorama=PanoramaOpsModel(rings=pano["rings"], segments=pano["segments"],
                                  image_px=(int(pano["image_px"][0]), int(pano["image_px"][1])),
                                  tilt_rad=tilts[:pano["rings"]], pan_start_rad=pano["pan_start_deg"],
                                  pan_step_rad=pano["pan_step_deg"], capture_s=pano["capture_s"]),
        terrain_method=o["terrain"]["method"], terrain_resolution_m=o["terrain"]["resolution_m"],
        housekeeping_s=o["telemetry"]["housekeeping_s"], ground_processing_s=o["ground"]["processing_s"],
        ground_computer_factor=o["ground"]["computer_factor"], ground_review_s=o["ground"]["review_s"],
        ground_operator_s=o["ground"]["operator_s"],
        method_mark=o["terrain"].value_marks.get("method") or o["terrain"].mark)


#: what every fault entry may give besides its kind's own parameters
FAULT_TIMING_KEYS = ("start_s", "start_frac", "duration_s")


def _faults(faults: LList) -> list[FaultDef]:
    out = []
    for mark, f in _items(faults):
        params = LMap(mark=f.mark)
        for key, value in f.items():
            if key != "kind" and key not in FAULT_TIMING_KEYS:
                params.set(key, value, f.key_marks.get(key), f.value_marks.get(key))
        if f["start_frac"] is not None and f["start_s"] is not None:
            raise MissionError(f"fault {f['kind']}: give start_s or start_frac, not both",
                               f.key_marks.get("start_frac") or mark)
        start = math.nan if f["start_frac"] is not None else f["start_s"] or 0.0   # NaN: placed before the run
        out.append(FaultDef(kind=f["kind"], start_s=start, duration_s=f["duration_s"],
                            params=params, mark=mark, start_frac=f["start_frac"]))
    return out
