"""nkauto built-in plugin: the ``hierarchical_astar`` ground path planner.

Builds the DEM and travel cost map from the mission's world model once per mission (planning is
called per site), then for each site: a corridor by 4-connected A* on a coarse TCM, refinement
inside it at full resolution with rotate-then-translate operators, a path segment list whose
every segment is validated by simulation in the pymunk world. The laid tether (the previous
legs' paths) is added to the entanglement cost, and the tether already paid out is counted
against the budget. Per-segment rover actions go into ``PathPlan.info["segments"]``.
"""
from __future__ import annotations

import numpy as np

from nkauto.api import (DEFAULT_WEIGHTS, WEIGHT_NAMES, GroundPlanner, PathPlan, PlannerOptions, add_tether_band,
                        hookimpl, spec)

NAME = "hierarchical_astar"


class HierarchicalAStarPlanner:
    """Plans each leg of a mission on a TCM built (once) from ``mission.world``."""

    def __init__(self, options):
        self.options = options
        self._cache: dict[int, tuple[object, GroundPlanner]] = {}
        self._laid: list[tuple[float, float]] = []
        self._tether_used = 0.0

    def ground_planner(self, mission) -> GroundPlanner:
        world = mission.world
        hit = self._cache.get(id(world))
        if hit is not None and hit[0] is world:
            return hit[1]
        o = self.options
        popts = PlannerOptions(coarse_m=o["coarse_m"], corridor_margin=o["corridor_margin"], step_m=o["step_m"],
                               max_segment_m=o["max_segment_m"], validate=o["validate"],
                               escape_start_m=o["escape_start_m"])
        weights = {k: float(v) for k, v in dict(o["weights"]).items()}
        gp = GroundPlanner.from_world(world, o["resolution_m"], popts, weights,
                                      safety_margin_m=o["safety_margin_m"])
        self._cache = {id(world): (world, gp)}
        self._laid = [tuple(map(float, world.lander.tether_anchor_m)), tuple(map(float, world.rover.start_position_m))]
        self._tether_used = float(np.hypot(*np.subtract(self._laid[1], self._laid[0])))
        return gp

    def plan(self, start, goal_xy, mission) -> PathPlan:
        gp = self.ground_planner(mission)
        cost = None
        if self.options["tether_aware"] and len(self._laid) > 2:
            cost = add_tether_band(gp.tcm, np.asarray(self._laid[:-1]))
        res = gp.plan(start, (goal_xy[0], goal_xy[1]), tether_used_m=self._tether_used, extra_cost=cost)
        if not res.ok:
            return PathPlan([], status=res.status, planner=NAME, info={"plan_ms": res.plan_ms})
        self._laid.extend((w[0], w[1]) for w in res.waypoints[1:])
        self._tether_used += res.tether_m
        info = {
            "segments": res.segments,
            "actions": [s["action"] for s in res.segments],
            "tether_m": res.tether_m,
            "tether_used_m": self._tether_used,
            "length_m": res.length_m,
            "plan_ms": res.plan_ms,
            "psl_ms": res.psl_ms,
            "validate_ms": res.validate_ms,
            "validated_segments": res.validated,
            "replans": res.replans,
        }
        return PathPlan([tuple(map(float, w)) for w in res.waypoints], cost=float(res.cost), planner=NAME, info=info)


def _weights_spec():
    return spec.Obj({k: spec.Num(min=0, default=DEFAULT_WEIGHTS[k], doc=f"weight of the {k} criterion")
                     for k in WEIGHT_NAMES}, default={}, doc="criteria weights (minimised as a weighted sum)")


@hookimpl
def nkauto_register_planners(registry):
    def make(mission, options, rng):
        return HierarchicalAStarPlanner(options)

    registry.add(NAME, make,
                 doc="hierarchical A*: corridor on a coarse TCM, refinement at full resolution, PSL validated "
                     "by simulation",
                 params={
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
                 })
