"""The validated, SI-unit form of a mission file.

The loader (:mod:`nkauto.mission.loader`) turns YAML into these objects; nothing downstream
reads YAML. Angles are radians, lengths metres, times seconds. Routine trees stay as
located YAML nodes (:class:`nkauto.yaml_source.LMap`) because only the tree builder knows
which leaf types and routines exist (they come from plugins).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nkauto.errors import Mark


@dataclass
class TerrainModel:
    heights: np.ndarray  # (ny, nx) metres; row j is y = origin_y + j*resolution
    resolution_m: float
    origin_m: tuple[float, float]  # world (x, y) of cell (0, 0)
    source: Path | None = None  # the heightmap file it was read from (None: generated or derived)

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1): the world extent of the grid's cell centres."""
        ny, nx = self.heights.shape
        x0, y0 = self.origin_m
        return x0, y0, x0 + (nx - 1) * self.resolution_m, y0 + (ny - 1) * self.resolution_m

    def height_at(self, x: float, y: float) -> float:
        """The terrain height at (x, y), bilinear between cell centres (clamped at the edges)."""
        ny, nx = self.heights.shape
        fx = min(max((x - self.origin_m[0]) / self.resolution_m, 0.0), nx - 1.0)
        fy = min(max((y - self.origin_m[1]) / self.resolution_m, 0.0), ny - 1.0)
        i, j = min(int(fx), nx - 2), min(int(fy), ny - 2)
        a, b = fx - i, fy - j
        h = self.heights
        return float((1 - b) * ((1 - a) * h[j, i] + a * h[j, i + 1])
                     + b * ((1 - a) * h[j + 1, i] + a * h[j + 1, i + 1]))


@dataclass
class SoilPatchModel:
    name: str
    polygon_m: np.ndarray  # (N, 2) world frame
    traction: float  # Coulomb traction coefficient of tracks on this soil
    slip: float  # baseline longitudinal slip fraction 0..1
    sinkage_rate: float  # metres of sinkage per metre of slipped track travel
    max_sinkage_m: float


@dataclass
class RockModel:
    polygon_m: np.ndarray  # (N, 2) world frame, convex
    height_m: float


@dataclass
class LanderModel:
    position_m: tuple[float, float]
    radius_m: float
    tether_anchor_m: tuple[float, float]


@dataclass
class RoverModel:
    start_position_m: tuple[float, float]
    start_heading_rad: float
    length_m: float = 0.25
    width_m: float = 0.16
    track_width_m: float = 0.045
    mass_kg: float = 2.5
    max_speed_m_s: float = 0.005
    clearance_m: float = 0.03  # payload-cab underside above ground
    obstacle_height_m: float = 0.08  # rocks taller than this block the tracks
    tip_limit_rad: float = 0.61  # ~35 deg roll or pitch

    @property
    def max_drive_slope_rad(self) -> float:
        """The steepest slope the rover is sent up or across: its tip limit less a 10 degree
        margin, at most 30 degrees (the planner's red limit, qualification's worst slope)."""
        return min(math.radians(30.0), self.tip_limit_rad - math.radians(10.0))


@dataclass
class HeadPerturbation:
    """How far the simulated Imaging Head is from the nominal one, "after landing": each camera
    turned by ``rotation_rad`` about a random axis and moved by ``translation_m``, the PTU's
    tilt encoder and axis skew off by about ``axis_rad``, all drawn from ``seed`` (see
    ``nkauto.sim.panorama.perturbed_rig_and_ptu``; the defaults are the calibration benchmark's)."""

    seed: int = 0
    rotation_rad: float = math.radians(0.5)
    translation_m: float = 0.003
    axis_rad: float = math.radians(0.4)


@dataclass
class WorldModel:
    terrain: TerrainModel
    default_soil: SoilPatchModel
    soils: list[SoilPatchModel]
    rocks: list[RockModel]
    lander: LanderModel
    imaging_head_height_m: float
    rover: RoverModel
    tether_budget_m: float
    dt_s: float = 0.05
    gravity_m_s2: float = 3.71
    #: the true Imaging Head of the simulation (None: the nominal head); only the simulator reads it
    imaging_head_perturbation: HeadPerturbation | None = field(default_factory=HeadPerturbation)
    #: read noise of the simulated cameras, DN (None: the rig's, 8 DN)
    imaging_head_noise_dn: float | None = None


@dataclass
class ControlModel:
    rate_hz: float = 1.0
    on_track_margin_m: float = 0.05
    off_track_margin_m: float = 0.25
    tolerance_m: float = 0.04
    heading_tolerance_rad: float = 0.05
    time_limit_s: float = 20000.0
    fix_interval_s: float = 0.0  # the longest the rover drives on dead reckoning between fixes


@dataclass
class WatchdogModel:
    """Wall-clock time budgets of plugin calls, per role (s; 0: none): a call that overruns is
    abandoned and recorded as a plugin error (docs/plugins.md, "Time budgets"). The defaults were
    measured on the real chain: a fix takes up to ~0.6 s (a stacked one ~1.1 s), a capture ~1 s, a
    ground plan on the ring mission ~3.3 s; each leaves a margin of about ten."""

    localiser_s: float = 10.0  # one fix (a stacked one included)
    rover_s: float = 10.0  # one call of the rover interface (a capture included)
    perception_s: float = 10.0
    planner_s: float = 60.0  # one leg's plan
    leaf_s: float = 120.0  # one initialise, step or terminate of a leaf or strategy step (calls in it included)
    hypothesis_s: float = 1.0  # one hypothesis test of one window
    fault_s: float = 10.0  # one call of a fault type (wrap, start, stop, describe, effect)

    def budgets(self) -> dict[str, float]:
        """Role -> budget (s), as :class:`nkauto.host.watchdog.Watchdog` takes them."""
        return {f.name[:-2]: float(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass
class SiteModel:
    name: str
    position_m: tuple[float, float]
    priority: int = 1
    comment: str = ""
    mark: Mark | None = None


@dataclass
class RoutineDef:
    """One routine of the library: a parameterised subtree at a control level."""

    name: str
    level: str
    params: dict[str, str]  # param name -> type name (see nkauto.tree.params)
    tree: Any  # located YAML node
    doc: str = ""
    mark: Mark | None = None
    source: Path | None = None


@dataclass
class StrategyDef:
    """One ISC strategy: a guard and a subtree; the pool tries them in order."""

    name: str
    events: list[str]  # ISC event kinds this strategy applies to (empty = any)
    max_attempts: int
    tree: Any  # located YAML node
    mark: Mark | None = None
    category: str | None = None  # fault category an active hypothesis must have (None: any)
    hypotheses: list[str] = field(default_factory=list)  # hypothesis kinds it handles (empty: any)
    min_severity: float = 0.0  # the matching hypothesis must be at least this severe
    max_remaining_m: float | None = None  # applies only while the remaining error is below this
    cost: float = 1.0  # operating cost; the pool tries fitted strategies cheapest first
    hypothesis_marks: list[Any] = field(default_factory=list)  # where each hypothesis name is written


@dataclass
class FaultDef:
    kind: str
    start_s: float
    duration_s: float | None
    params: Any  # located mapping; validated against the fault type's spec by the builder
    mark: Mark | None = None
    #: the start as a share of the fault-free run's duration (``start_s`` is then set from it
    #: before the run: :func:`nkauto.run.fault_schedule.resolve_fault_starts`)
    start_frac: float | None = None


@dataclass
class PlanStep:
    routine: str
    args: Any  # located mapping of arguments
    mark: Mark | None = None


@dataclass
class LinkOpsModel:
    """The space link of an operations scenario (one-way delay, rates, loss, outages)."""

    delay_s: float = 600.0  # one-way light time, at most 20 min
    uplink_bit_s: float = 2000.0
    downlink_bit_s: float = 32000.0
    loss: float = 0.0  # frame loss probability, both directions
    blackouts: list[tuple[float, float]] = field(default_factory=list)  # (start_s, end_s), both directions
    contacts: list[tuple[float, float]] | None = None  # planned passes (start_s, end_s); None: always in contact


@dataclass
class PanoramaOpsModel:
    """The Imaging Head's stereo panorama taken at the start of the sol."""

    rings: int = 2
    segments: int = 6
    image_px: tuple[int, int] = (512, 512)
    tilt_rad: list[float] = field(default_factory=lambda: [math.radians(-40.0), math.radians(-26.0)])  # per ring
    pan_start_rad: float = math.radians(-37.5)
    pan_step_rad: float = math.radians(15.0)
    capture_s: float = 30.0  # PTU move + exposure + storage per stereo pair


@dataclass
class OperationsModel:
    """A sol of operations (``nkauto sol-ops``): link, panorama, terrain, telemetry, ground."""

    link: LinkOpsModel = field(default_factory=LinkOpsModel)
    panorama: PanoramaOpsModel = field(default_factory=PanoramaOpsModel)
    terrain_method: str = "seed_ncc_dp"  # a "terrain model" of the plugin host, or "true_dem"
    terrain_resolution_m: float = 0.05
    housekeeping_s: float = 600.0  # period of the housekeeping reports
    #: a fixed ground time from the last panorama file to the uplink (a reproducible sol); None:
    #: the ground's measured computation x ``ground_computer_factor`` + ``ground_review_s``
    ground_processing_s: float | None = None
    ground_computer_factor: float = 1.0  # the ground computer's seconds per second of this machine's
    ground_review_s: float = 1800.0  # the operators' review of the plan before the uplink
    #: the operator's response to an ISC request, after the ground's computation on its data
    ground_operator_s: float = 300.0
    method_mark: Mark | None = None  # where terrain.method is written (the registry checks it later)


@dataclass
class Mission:
    path: Path
    name: str
    description: str
    seed: int
    world: WorldModel
    control: ControlModel
    plugins: dict[str, str]  # role -> plugin-provided implementation name
    plugin_options: dict[str, Any]  # implementation name -> located options mapping
    sites: dict[str, SiteModel]
    routines: dict[str, RoutineDef]
    strategies: list[StrategyDef]
    plan: list[PlanStep]
    faults: list[FaultDef] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)  # the mission file and every include
    plugin_marks: dict[str, Mark] = field(default_factory=dict)  # role -> where its choice is written
    plugins_mark: Mark | None = None
    operations: OperationsModel | None = None  # only scenarios of nkauto sol-ops have one
    #: the ground's terrain model (``ground.dem``, resolved): dry runs plan on it, not on ``world``
    ground_dem: Path | None = None
    watchdog: WatchdogModel = field(default_factory=WatchdogModel)  # time budgets of plugin calls
