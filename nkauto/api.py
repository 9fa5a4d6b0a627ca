"""nkauto's public API: the one module a plugin imports.

Everything here is stable for plugin authors; anything else in nkauto may change.
See docs/plugins.md for a worked example.
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import pluggy
from py_trees.common import Status

from . import camera  # the Imaging Head camera model (nkauto.camera)
from . import spec
from .control.detour import detour
from .control.trajectory import (PilotingCommand, PilotingParams, piloting_command, rotation_command,
                                 segment_errors, track_speeds, wrap_angle)
from .errors import MissionError, UserError
from .ground.dem_build import SeedTerrainModel, SgbmGridTerrainModel, TerrainResult, terrain_options
from .ground.planner import GroundPlanner, PlannerOptions
from .ground.tcm import DEFAULT_WEIGHTS, WEIGHT_NAMES, add_tether_band
from .isc import CATEGORIES as ISC_CATEGORIES
from .isc import Evidence, Hypothesis, Link, WindowFeatures
from .isc import severity as propagated_severity
from .isc.propagation import cross_track_growth
from .levels import LEVELS
from .mission.model import RockModel, SoilPatchModel, WorldModel
from .tree.builder import SITE, SITES
from .tree.context import Leaf, PluginFault, RunContext
from .tree.nodes import PSL_KEY, SEGMENT_KEY, remaining_error
from .tree.supervision import DEFAULT_MAX_MISSED, PREDICTED_SOURCE, SUSPECT_SUFFIX, rotate_fix
from .types import Fix, IscEvent, PathPlan
from .world import World

hookimpl = pluggy.HookimplMarker("nkauto")

#: blackboard key of the latest localisation fix (a Fix)
FIX_KEY = "/nav/fix"
#: blackboard key of the site the current task is heading for (a site name)
GOAL_KEY = "/nav/goal_site"


@runtime_checkable
class RoverInterface(Protocol):
    """What the tree may ask of the rover and the lander's devices.

    The pymunk world implements it (plugin ``nkauto_sim``); a hardware adapter would
    implement the same methods. Angles in radians, speeds in m/s, the world frame.
    """

    max_speed_m_s: float
    track_separation_m: float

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


class Fault:
    """An injected fault. The runner calls :meth:`start` at ``start_s`` and :meth:`stop`
    after ``duration_s`` (never, when the duration is open). ``params`` are already
    checked against the fault type's parameter specs and converted to SI units."""

    def __init__(self, kind: str, params: dict[str, Any]):
        self.kind = kind
        self.params = params

    def start(self, ctx: RunContext) -> None:
        raise NotImplementedError

    def stop(self, ctx: RunContext) -> None:
        """Undo the fault; the default leaves a lasting effect in place."""

    def describe(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.params.items())


def sim_world(ctx: RunContext) -> Any:
    """The pymunk :class:`nkauto.world.World` behind the rover interface, for faults that
    act on physics; a clear error when the rover is not simulated."""
    world = getattr(getattr(ctx.rover, "wrapped", ctx.rover), "world", None)
    if world is None:
        raise UserError("this fault acts on the simulated world; the mission's rover interface has none")
    return world


__all__ = [
    "camera", "Fault", "Fix", "FIX_KEY", "GOAL_KEY", "IscEvent", "LEVELS", "Leaf", "MissionError", "PSL_KEY",
    "PathPlan", "PilotingCommand", "PilotingParams", "PluginFault", "RoverInterface", "RunContext",
    "SEGMENT_KEY", "SITE", "SITES", "SoilPatchModel", "World", "WorldModel", "Status", "UserError", "hookimpl", "piloting_command",
    "rotation_command", "segment_errors", "sim_world", "spec", "track_speeds", "wrap_angle",
    "GroundPlanner", "PlannerOptions", "DEFAULT_WEIGHTS", "WEIGHT_NAMES", "add_tether_band",
    "ISC_CATEGORIES", "Evidence", "Hypothesis", "Link", "WindowFeatures", "propagated_severity",
    "cross_track_growth", "detour", "DEFAULT_MAX_MISSED", "PREDICTED_SOURCE", "SUSPECT_SUFFIX", "rotate_fix", "remaining_error", "RockModel",
    "SeedTerrainModel", "SgbmGridTerrainModel", "TerrainResult", "terrain_options",
]

