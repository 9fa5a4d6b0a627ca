"""The validated, SI-unit form of a mission file.

The loader (:mod:`nkauto.mission.loader`) turns YAML into these objects; nothing downstream
reads YAML. Angles are radians, lengths metres, times seconds. Routine trees stay as
located YAML nodes (:class:`nkauto.yaml_source.LMap`) because only the tree builder knows
which leaf types and routines exist (they come from plugins).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Mark


@dataclass
class TerrainModel:
    heights: np.ndarray  # (ny, nx) metres; row j is y = origin_y + j*resolution
    resolution_m: float
    origin_m: tuple[float, float]  # world (x, y) of cell (0, 0)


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


@dataclass
class ControlModel:
    rate_hz: float = 1.0
    on_track_margin_m: float = 0.05
    off_track_margin_m: float = 0.25
    tolerance_m: float = 0.04
    heading_tolerance_rad: float = 0.05
    time_limit_s: float = 20000.0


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


@dataclass
class PlanStep:
    routine: str
    args: Any  # located mapping of arguments
    mark: Mark | None = None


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
