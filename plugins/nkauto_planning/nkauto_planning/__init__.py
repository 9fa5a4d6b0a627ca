"""nkauto built-in plugin: the ``hierarchical_astar`` ground path planner (seed §5).

Everything of the planner lives here: the travel cost map and red/orange/green zones
(:mod:`.tcm`), the coarse corridor and the refinement inside it (:mod:`.astar`, :mod:`.refine`),
the path segment list (:mod:`.psl`) validated by simulation, site ordering round the lander under
the tether budget (:mod:`.ordering`), plots (:mod:`.plot`), the ``nkauto plan`` command
(:mod:`.cli`) and ``nkauto bench planner`` (:mod:`.bench`).

In a dry run the planner builds the DEM and cost map from the mission's world model once per
mission (planning is called per site). For each site: a corridor by 4-connected A* on a coarse
TCM, refinement inside it at full resolution with rotate-then-translate operators, a path segment
list whose every segment is validated by simulation. The laid tether (the previous legs' paths)
is added to the entanglement cost, and the tether already paid out is counted against the budget.
It is also a :class:`nkauto.api.TerrainPlanner`: the ground front ends plan tours with it on the
DEM the ground built (:mod:`.tour`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from nkauto.api import (
    DEM,
    XY,
    Build,
    Commands,
    Mission,
    PathPlan,
    Pose2D,
    Registrar,
    WorldModel,
    hookimpl,
    spec,
)
from nkauto_planning.planner import GroundPlanner, PlannerOptions
from nkauto_planning.tcm import (
    DEFAULT_WEIGHTS,
    WEIGHT_NAMES,
    TCMConfig,
    add_tether_band,
)
from nkauto_planning.tour import NAME, DemLegPlanner, to_path_plan

NKAUTO_API = "1.0"


class HierarchicalAStarPlanner:
    """Plans each leg of a mission on a TCM built (once) from ``mission.world``; plans on a
    ground DEM through :meth:`on_terrain`."""

    def __init__(self, options: dict[str, Any]):
        self.options = options
        self._cache: dict[int, tuple[object, GroundPlanner]] = {}
        self._laid: list[tuple[float, float]] = []
        self._tether_used = 0.0

    def _planner_options(self, **overrides: Any) -> PlannerOptions:
        o = self.options
        popts = PlannerOptions(coarse_m=o["coarse_m"], corridor_margin=o["corridor_margin"], step_m=o["step_m"],
                               max_segment_m=o["max_segment_m"], validate=o["validate"],
                               escape_start_m=o["escape_start_m"])
        for k, v in overrides.items():
            setattr(popts, k, v)
        return popts

    def _weights(self) -> dict[str, float]:
        return {k: float(v) for k, v in dict(self.options["weights"]).items()}

    def ground_planner(self, mission: Mission) -> GroundPlanner:
        world = mission.world
        hit = self._cache.get(id(world))
        if hit is not None and hit[0] is world:
            return hit[1]
        o = self.options
        gp = GroundPlanner.from_world(world, o["resolution_m"], self._planner_options(), self._weights(),
                                      safety_margin_m=o["safety_margin_m"])
        self._cache = {id(world): (world, gp)}
        (ax, ay), (sx, sy) = world.lander.tether_anchor_m, world.rover.start_position_m
        self._laid = [(float(ax), float(ay)), (float(sx), float(sy))]
        self._tether_used = float(np.hypot(*np.subtract(self._laid[1], self._laid[0])))
        return gp

    def plan(self, start: Pose2D, goal_xy: XY, mission: Mission) -> PathPlan:
        gp = self.ground_planner(mission)
        cost = None
        if self.options["tether_aware"] and len(self._laid) > 2:
            cost = add_tether_band(gp.tcm, np.asarray(self._laid[:-1]))
        res = gp.plan(start, (goal_xy[0], goal_xy[1]), tether_used_m=self._tether_used, extra_cost=cost)
        if not res.ok:
            return to_path_plan(res)
        self._laid.extend((w[0], w[1]) for w in res.waypoints[1:])
        self._tether_used += res.tether_m
        return to_path_plan(res, tether_used_m=self._tether_used)

    def on_terrain(self, dem: DEM, world: WorldModel | None, *, validate: bool = True,
                   escape_start_m: float | None = None) -> DemLegPlanner:
        """A leg planner on ``dem`` (the ground's terrain model) for this rover (``world``; None:
        nominal limits), validating segments by simulation on a world made from the DEM."""
        o = self.options
        cfg = TCMConfig.from_rover(world.rover, safety_margin_m=o["safety_margin_m"]) if world is not None \
            else TCMConfig(safety_margin_m=o["safety_margin_m"])
        cfg.weights.update(self._weights())
        popts = self._planner_options(validate=validate and world is not None)
        if escape_start_m is not None:
            popts.escape_start_m = escape_start_m
        return DemLegPlanner(GroundPlanner(dem, cfg, popts, world))


def make_planner(build: Build) -> HierarchicalAStarPlanner:
    return HierarchicalAStarPlanner(dict(build.options))


def _weights_spec() -> spec.Obj:
    return spec.Obj({k: spec.Num(min=0, default=DEFAULT_WEIGHTS[k], doc=f"weight of the {k} criterion")
                     for k in WEIGHT_NAMES}, default={}, doc="criteria weights (minimised as a weighted sum)")


PARAMS = {
    "weights": _weights_spec(),
    "resolution_m": spec.Num(unit="m", gt=0, default=0.05, doc="planning grid (TCM) resolution"),
    "coarse_m": spec.Num(unit="m", gt=0, default=0.25, doc="corridor (stage 1) cell size"),
    "corridor_margin": spec.Int(min=0, default=3, doc="restrain grid margin, coarse cells"),
    "step_m": spec.Num(unit="m", gt=0, default=None, doc="operator translation (default 5 cells)"),
    "max_segment_m": spec.Num(unit="m", gt=0, default=2.0, doc="longest PSL segment"),
    "safety_margin_m": spec.Num(unit="m", min=0, default=0.02, doc="clearance kept from obstacles"),
    "validate": spec.Bool(default=True, doc="simulate every PSL segment in the pymunk world"),
    "escape_start_m": spec.Num(unit="m", min=0, default=0.15,
                               doc="a start this close inside a red zone may still leave it"),
    "tether_aware": spec.Bool(default=True, doc="add the laid tether to the entanglement cost"),
}


@hookimpl
def nkauto_register_planners(registry: Registrar) -> None:
    registry.add(NAME, make_planner,
                 doc="hierarchical A*: corridor on a coarse TCM, refinement at full resolution, PSL validated "
                     "by simulation", params=PARAMS)


@hookimpl
def nkauto_add_commands(commands: Commands) -> None:
    from nkauto_planning import cli

    cli.add_commands(commands)
