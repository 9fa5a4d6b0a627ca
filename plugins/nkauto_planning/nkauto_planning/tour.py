"""The planner on a terrain model the ground has (:class:`nkauto.api.LegPlanner`): zones, starts,
legs and whole tours round the lander under the tether budget.

One :class:`DemLegPlanner` wraps one :class:`~nkauto_planning.planner.GroundPlanner` (one DEM, its
travel cost map and lattice). A tour orders the sites with :func:`~nkauto_planning.ordering.order_sites`
while it plans every candidate leg (each leg once, cached), each leg starting with the heading the
previous leg ended on.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from nkauto.api import XY, ZONES, PathPlan, Pose2D, TourLeg, TourPlan, TourSite
from nkauto_planning.ordering import order_sites
from nkauto_planning.planner import GroundPlanner, PlanResult
from nkauto_planning.tcm import ROG_NAMES, export_rog

NAME = "hierarchical_astar"


def to_path_plan(res: PlanResult, **info: Any) -> PathPlan:
    """A :class:`~nkauto_planning.planner.PlanResult` as the contract's PathPlan (per-segment
    actions and timings in ``info``)."""
    if not res.ok:
        return PathPlan([], status=res.status, planner=NAME, info={"plan_ms": res.plan_ms, **info})
    meta = {
        "segments": res.segments,
        "actions": [s["action"] for s in res.segments],
        "tether_m": res.tether_m,
        "length_m": res.length_m,
        "plan_ms": res.plan_ms,
        "psl_ms": res.psl_ms,
        "validate_ms": res.validate_ms,
        "validated_segments": res.validated,
        "replans": res.replans,
        **info,
    }
    return PathPlan([(float(x), float(y), float(h)) for x, y, h in res.waypoints], cost=float(res.cost), planner=NAME,
                    info=meta)


def _key(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float, float]:
    return (round(a[0], 6), round(a[1], 6), round(b[0], 6), round(b[1], 6))


class DemLegPlanner:
    """:class:`nkauto.api.LegPlanner` on one DEM."""

    def __init__(self, gp: GroundPlanner):
        self.gp = gp
        self.dem = gp.dem

    def zone(self, x: float, y: float) -> str:
        return ROG_NAMES[self.gp.tcm.zone_at(float(x), float(y))]

    def zone_counts(self) -> dict[str, int]:
        return self.gp.tcm.counts()

    def zone_map(self) -> np.ndarray:
        codes = {name: k for k, name in enumerate(ZONES)}
        lut = np.array([codes[ROG_NAMES[k]] for k in sorted(ROG_NAMES)], np.uint8)
        return lut[self.gp.tcm.rog]

    def departure_point(self, x: float, y: float, radius_m: float = 0.5) -> XY:
        """(x, y) itself when the planner accepts it as a start, else the nearest cell within
        ``radius_m`` that it accepts (the rover starts next to the lander, where the panorama's
        near edge and the red band round unseen ground may cover it)."""
        gp = self.gp
        if gp.check_point(x, y, "start") is None:
            return float(x), float(y)
        j0, i0 = gp.cell(x, y)
        r = int(math.ceil(radius_m / gp.res))
        best = None
        for j in range(j0 - r, j0 + r + 1):
            for i in range(i0 - r, i0 + r + 1):
                px, py = gp.xy(j, i)
                d = math.hypot(px - x, py - y)
                if d <= radius_m and (best is None or d < best[0]) and gp.check_point(px, py, "start") is None:
                    best = (d, px, py)
        return (float(x), float(y)) if best is None else (float(best[1]), float(best[2]))

    def plan_leg(self, start: Pose2D, goal_xy: XY, *, tether_used_m: float = 0.0) -> PathPlan:
        res = self.gp.plan((start[0], start[1], start[2]), (goal_xy[0], goal_xy[1]), tether_used_m=tether_used_m)
        return to_path_plan(res)

    def plan_tour(self, sites: Sequence[TourSite], start: Pose2D, lander_xy: XY, budget_m: float, *,
                  tether_used_m: float = 0.0, pors: Sequence[XY] | None = None) -> TourPlan:
        heading = {(round(start[0], 6), round(start[1], 6)): float(start[2])}
        plans: dict[tuple[float, float, float, float], PathPlan] = {}

        def leg(a: tuple[float, float], b: tuple[float, float]) -> float:
            key = _key(a, b)
            if key not in plans:
                h = heading.get((round(a[0], 6), round(a[1], 6)), math.atan2(b[1] - a[1], b[0] - a[0]))
                plans[key] = self.plan_leg((a[0], a[1], h), b, tether_used_m=tether_used_m)
                if plans[key].status == "ok" and plans[key].waypoints:
                    heading.setdefault((round(b[0], 6), round(b[1], 6)), plans[key].waypoints[-1][2])
            plan = plans[key]
            return float(plan.info.get("tether_m", plan.length_m)) if plan.status == "ok" else math.inf

        cand = [TourSite(s.name, float(s.x), float(s.y), int(s.priority), s.comment) for s in sites]
        by_name = {s.name: s for s in cand}
        order = order_sites(cand, (float(start[0]), float(start[1])), (float(lander_xy[0]), float(lander_xy[1])),
                            budget_m - tether_used_m, leg_tether=leg,
                            pors=[(p[0], p[1]) for p in pors] if pors else None)
        for name, why in list(order.reasons.items()):
            if why == "no path to it":
                s = by_name[name]
                fails = [p.status for k, p in plans.items() if k[2:] == (round(s.x, 6), round(s.y, 6))
                         and p.status != "ok"]
                if fails:
                    order.reasons[name] = f"no path to it: {fails[-1]}"
        legs = []
        pos = (float(start[0]), float(start[1]))
        for lg in order.legs:
            s = by_name[lg.to]
            legs.append(TourLeg(lg.frm, lg.to, plans[_key(pos, (s.x, s.y))], lg.tether_m, lg.used_m, lg.left_m))
            pos = (s.x, s.y)
        return TourPlan(list(order.order), legs, budget_m - tether_used_m, list(order.skipped),
                        list(order.unreachable), dict(order.reasons), order.ok, order.table())

    def export_zones(self, png_path: str, yaml_path: str | None = None) -> None:
        export_rog(self.gp.tcm, png_path, yaml_path)
