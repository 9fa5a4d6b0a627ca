"""The Mission Interface's preview of the excursion: the ring of sites planned by the ground planner.

The sites are ordered around the lander under the tether budget by
:func:`nkauto.ground.ordering.order_sites` (priority 1 = must visit; optional sites that would
leave too little tether for the remaining must-visit ones are skipped, with the reason), and each
leg is planned by :class:`nkauto.ground.planner.GroundPlanner` (hierarchical A* on the travel
cost map, cut into a path segment list). For a quick answer while the scientist edits, the legs
are **not** validated segment by segment in simulation (``validate=False``); the plan that goes
up is validated by the planner plugin (``nkauto dry-run``) or ``nkauto plan``.
"""
from __future__ import annotations

import math
import time
from typing import Any, Iterable

from ..ground.ordering import Site, order_sites
from ..ground.planner import GroundPlanner, PlannerOptions
from ..ground.tcm import ROG_NAMES
from ..mission.model import WorldModel

PREVIEW_NOTE = ("paths planned by the ground planner without per-segment simulation "
                "(validated when the mission is dry-run or planned with nkauto plan)")


def make_planner(world: WorldModel) -> GroundPlanner:
    """The ground planner on the mission's terrain, for previews (no simulation validation;
    the rover may leave a start just inside a red band, as the planner plugin allows)."""
    return GroundPlanner.from_world(world, options=PlannerOptions(validate=False, escape_start_m=0.3))


def zones(planner: GroundPlanner, points: Iterable[tuple[float, float]]) -> list[str]:
    """ROG zone name (green, orange, red, unseen) of each point."""
    return [ROG_NAMES[planner.tcm.zone_at(float(x), float(y))] for x, y in points]


def plan_ring(planner: GroundPlanner, world: WorldModel, sites: list[Any],
              pors: list[tuple[float, float]] | None = None) -> dict[str, Any]:
    """Order and plan the visits of ``sites`` (objects with name, position_m, priority, comment)
    from the rover start; a JSON-ready dict with the legs' polylines and the tether used / left."""
    t0 = time.perf_counter()
    start = world.rover.start_position_m
    heading = {"h": float(world.rover.start_heading_rad)}
    plans: dict[tuple, Any] = {}

    def key(a, b) -> tuple:
        return (round(a[0], 4), round(a[1], 4), round(b[0], 4), round(b[1], 4))

    def leg(a, b) -> float:
        k = key(a, b)
        if k not in plans:
            plans[k] = planner.plan((a[0], a[1], heading["h"]), (b[0], b[1]), validate=False)
        r = plans[k]
        if r.ok and r.waypoints:
            heading["h"] = r.waypoints[-1][2]
        return r.tether_m if r.ok else math.inf

    ring = [Site(s.name, float(s.position_m[0]), float(s.position_m[1]), int(s.priority), s.comment) for s in sites]
    budget = float(world.tether_budget_m)
    order = order_sites(ring, tuple(start), tuple(world.lander.position_m), budget, leg_tether=leg, pors=pors)
    by_name = {s.name: s for s in ring}
    for name, why in list(order.reasons.items()):
        if why == "no path to it":
            s = by_name[name]
            fails = [r.status for k, r in plans.items() if k[2:] == (round(s.x, 4), round(s.y, 4)) and not r.ok]
            if fails:
                order.reasons[name] = f"no path to it: {fails[-1]}"
    legs = []
    pos = tuple(start)
    for lg in order.legs:
        s = by_name[lg.to]
        r = plans.get(key(pos, (s.x, s.y)))
        poly = [[round(w[0], 3), round(w[1], 3)] for w in r.waypoints] if r is not None and r.ok else []
        legs.append({"from": lg.frm, "to": lg.to, "tether_m": round(lg.tether_m, 3), "used_m": round(lg.used_m, 3),
                     "left_m": round(lg.left_m, 3), "segments": len(r.segments) if r is not None else 0,
                     "polyline": poly})
        pos = (s.x, s.y)
    return {
        "ok": order.ok, "order": order.order, "legs": legs, "skipped": order.skipped,
        "unreachable": order.unreachable, "reasons": order.reasons,
        "budget_m": round(budget, 3), "used_m": round(order.used_m, 3), "left_m": round(budget - order.used_m, 3),
        "zones": dict(zip(by_name, zones(planner, [(s.x, s.y) for s in ring]))),
        "plan_ms": round((time.perf_counter() - t0) * 1e3, 1), "validated": False, "note": PREVIEW_NOTE,
        "table": order.table(),
    }
