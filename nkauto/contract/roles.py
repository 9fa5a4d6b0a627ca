"""One Protocol per plugin role: what the core calls on the part a plugin's factory returns.

The host checks every part against its role's Protocol when it is made (``isinstance`` on the
runtime-checkable Protocols, which looks at the names; the signatures are mypy's to check), so a
part that lacks a method is refused with a message naming the plugin, before the run.

Units are SI and angles radians; poses are in the world frame (lander-fixed, metres) unless a
name says otherwise (SCS: the Imaging Head's sensor frame, OCS: the rover's marker frame).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import (
    TYPE_CHECKING,
    Any,
    Protocol,
    runtime_checkable,
)

from ..types import CapturedSequence, CaptureRequest, Fix, HeadModel, PathPlan, PointingReference, TourPlan, TourSite

if TYPE_CHECKING:
    import argparse

    from ..camera.panorama import Panorama
    from ..camera.ptu import PTU
    from ..camera.rig import StereoRig
    from ..camera.seqdir import SeqData
    from ..isc.hypotheses import Evidence
    from ..isc.predictor import WindowFeatures
    from ..mission.model import Mission, WorldModel
    from ..terrain.dem import DEM
    from ..terrain.result import TerrainResult
    from ..tree.context import RunContext
    from .build import Build

#: x, y (m) and heading (rad) in the world frame
Pose2D = tuple[float, float, float]
#: x, y (m) in the world frame
XY = tuple[float, float]


@runtime_checkable
class RoverInterface(Protocol):
    """What the tree may ask of the rover and the lander's devices (role ``rover``).

    The pymunk world implements it (plugin ``nkauto_sim``); a hardware adapter would implement
    the same. ``ground_truth`` is the simulator's true pose (None on hardware): only test doubles
    and the safety monitor may read it.
    """

    max_speed_m_s: float
    track_separation_m: float
    ptu: tuple[float, float]  # the PTU's pan and tilt now (rad)
    command: tuple[float, float]  # the last track speeds commanded (m/s)
    cab_levers_rad: float

    @property
    def time_s(self) -> float: ...
    def set_track_speeds(self, left_m_s: float, right_m_s: float) -> None: ...
    def stop(self) -> None: ...
    def set_ptu(self, pan_rad: float, tilt_rad: float) -> None: ...
    def set_led(self, led: int, on: bool) -> None: ...
    def capture_image(self, camera: str) -> Any: ...
    def set_cab_levers(self, angle_rad: float) -> None: ...
    def advance(self, duration_s: float) -> None: ...
    def inclinometer(self) -> tuple[float, float]: ...
    def ground_truth(self) -> Any: ...
    def status(self) -> dict[str, Any]: ...


@runtime_checkable
class ImagingHead(Protocol):
    """A rover interface whose Imaging Head takes images on request: the seam through which a
    localiser gets its pixels (the simulated head renders them, a hardware head exposes them).
    The call takes the time the capture takes: the mission clock advances by
    ``request.duration_s`` while the rover keeps its track command."""

    def capture_sequence(self, request: CaptureRequest) -> CapturedSequence: ...


@runtime_checkable
class SimulatesImageFaults(Protocol):
    """A rover interface whose cameras can be given image faults (the simulated Imaging Head):
    ``image_faults`` maps a fault kind to its parameters and start time, for the image chain (and
    the ``truth_noise`` test double) to honour."""

    image_faults: dict[str, dict[str, Any]]


@runtime_checkable
class KeepsPointingReference(Protocol):
    """A rover interface whose lander keeps a reference stereo pair of the terrain, taken while
    the head was calibrated (:class:`~nkauto.types.PointingReference`): the operator's check of
    a suspected PTU offset re-takes its left image and the ground compares the two."""

    def pointing_reference(self) -> PointingReference: ...


@runtime_checkable
class KnowsHeadModel(Protocol):
    """A localiser that makes its fixes through a model of the Imaging Head (the ground's
    calibration): ``head_model()`` returns it, for the ground's check of the pointing."""

    def head_model(self) -> HeadModel: ...


@runtime_checkable
class Localiser(Protocol):
    """Role ``localiser``: the rover's pose from the Imaging Head, now. A localiser may also keep
    a ``notes`` list of strings (what it says of itself: the head model it uses, a calibration
    step); the run records each new note as a "localisation" event and lists them all in the
    summary."""

    def fix(self, rover: RoverInterface, t_s: float) -> Fix: ...


@runtime_checkable
class LocalisationModel(Protocol):
    """What a localiser expects of its fixes by position, for the ground's cost map: a localiser
    part that has one returns it from ``localisation_model()``. Ranges are horizontal distances
    from the Imaging Head in metres."""

    def expected_error_m(self, range_m: Any) -> Any:
        """The fixes' 95 % position error at each range (array in, array out); ``inf`` where no fix
        is expected (beyond the localiser's reach)."""
        ...

    def mode_at(self, range_m: float) -> str:
        """The mode the localiser would use at ``range_m`` (e.g. am, am_stacked, passive, none)."""
        ...


@runtime_checkable
class SequenceLocaliser(Protocol):
    """A localiser that can also work on a recorded flashing sequence (``nkauto localise``)."""

    def localise_sequence(self, seq: SeqData, perception: Perception, *, inclinometer: bool = True) -> Any:
        """A result with ``ok`` and ``as_json()`` (the pose in the Imaging Head frame, SCS)."""
        ...


@runtime_checkable
class Perception(Protocol):
    """Role ``perception``: features from the images (active markers or passive features).
    ``kind`` is ``"markers"`` (centroids for the pose estimator) or ``"pose"`` (it estimates the
    pose itself)."""

    name: str
    kind: str


@runtime_checkable
class Planner(Protocol):
    """Role ``planner``: one leg, a path segment list from ``start`` to ``goal_xy``."""

    def plan(self, start: Pose2D, goal_xy: XY, mission: Mission) -> PathPlan: ...


@runtime_checkable
class LegPlanner(Protocol):
    """A planner bound to one terrain model (what :meth:`TerrainPlanner.on_terrain` returns)."""

    dem: DEM

    def zone(self, x: float, y: float) -> str:
        """The traversability zone of the point: ``green``, ``orange``, ``red`` or ``unseen``."""
        ...

    def zone_counts(self) -> dict[str, int]: ...

    def zone_map(self) -> Any:
        """The zone of every cell of the terrain model (a uint8 array of :data:`nkauto.api.ZONES`
        codes, shaped like ``dem.heights``)."""
        ...

    def departure_point(self, x: float, y: float, radius_m: float = 0.5) -> XY:
        """(x, y) when it is a valid start, else the nearest valid start within ``radius_m``."""
        ...

    def plan_leg(self, start: Pose2D, goal_xy: XY, *, tether_used_m: float = 0.0) -> PathPlan: ...

    def plan_tour(self, sites: Sequence[TourSite], start: Pose2D, lander_xy: XY, budget_m: float, *,
                  tether_used_m: float = 0.0, pors: Sequence[XY] | None = None) -> TourPlan:
        """Order ``sites`` round the lander under the tether budget and plan every leg."""
        ...

    def export_zones(self, png_path: str, yaml_path: str | None = None) -> None:
        """The zone map as a picture (and YAML + .npy beside it)."""
        ...


@runtime_checkable
class TerrainPlanner(Protocol):
    """A planner that also plans on a terrain model the ground has (a DEM with unseen cells),
    used by the ground front ends (operations, the Mission Interface, ``nkauto terrain --rog``)."""

    def on_terrain(self, dem: DEM, world: WorldModel | None, *, validate: bool = True,
                   escape_start_m: float | None = None) -> LegPlanner:
        """``world`` gives the rover, lander and tether (None: nominal rover limits)."""
        ...


@runtime_checkable
class TerrainModel(Protocol):
    """Role ``terrain model``: a stereo panorama to a regular-grid DEM (NaN = unseen)."""

    name: str

    def build(self, panorama: Panorama, rig: StereoRig, ptu: PTU, resolution_m: float,
              progress: Callable[[str], None] | None = None, extent: tuple[float, float, float, float] | None = None,
              texture: bool = True) -> TerrainResult: ...


@runtime_checkable
class Hypothesis(Protocol):
    """Role ``hypothesis``: an ISC fault hypothesis test (docs/isc.md).

    ``category`` is systematic, unmodelled, unpredictable or measurement; ``alarm`` a severity at
    which the driving leaves stop (None: never); ``evaluate`` returns evidence, or None when this
    window cannot tell.
    """

    category: str
    alarm: float | None

    def evaluate(self, window: WindowFeatures, ctx: RunContext) -> Evidence | None: ...


@runtime_checkable
class FaultType(Protocol):
    """Role ``fault type``: what :class:`nkauto.api.Fault` provides (subclass it)."""

    kind: str
    params: dict[str, Any]
    active: bool

    def wrap(self, role: str, part: Any, mission: Mission) -> Any: ...
    def start(self, ctx: RunContext) -> None: ...
    def stop(self, ctx: RunContext) -> None: ...
    def describe(self) -> str: ...


@runtime_checkable
class LeafBehaviour(Protocol):
    """Roles ``leaf type`` and ``strategy``: a py_trees behaviour (subclass :class:`nkauto.api.Leaf`)."""

    name: str

    def tick_once(self) -> None: ...


#: a factory of any role: the part from its :class:`~nkauto.contract.build.Build`
Factory = Callable[["Build"], Any]


class Registrar(Protocol):
    """What a ``nkauto_register_*`` hook is given: it adds named factories."""

    def add(self, name: str, factory: Factory, *, level: str | None = None,
            params: Mapping[str, Any] | None = None, doc: str = "") -> None: ...


class Commands(Protocol):
    """What ``nkauto_add_commands`` is given: it adds subcommands (and ``nkauto bench`` ones).

    ``run(args) -> exit status``; a :class:`nkauto.api.UserError` it raises becomes one line on
    stderr and exit status 2, like every other command's.
    """

    def add(self, name: str, help: str, run: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser: ...
    def add_bench(self, name: str, help: str, run: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser: ...


#: role name (as the host and the docs call it) -> the Protocol its parts must satisfy
ROLE_PROTOCOLS: dict[str, Any] = {
    "rover interface": RoverInterface,
    "localiser": Localiser,
    "perception": Perception,
    "planner": Planner,
    "terrain model": TerrainModel,
    "hypothesis": Hypothesis,
    "fault type": FaultType,
    "leaf type": LeafBehaviour,
    "strategy": LeafBehaviour,
}
