"""The Mission Interface's preview of the excursion: the ring of sites planned by the ground's
planner (:func:`nkauto.ground.planning.terrain_planner`) on the ground's terrain model: the
mission's ``ground.dem`` (built from the panorama, unseen cells grey), else its terrain.

The planner orders the sites around the lander under the tether budget (priority 1 = must visit;
optional sites that would leave too little tether for the remaining must-visit ones are skipped,
with the reason) and plans each leg. For a quick answer while the scientist edits, the legs are
**not** validated segment by segment in simulation (``validate=False``); the plan that goes up is
validated by the planner plugin (``nkauto dry-run``) or ``nkauto plan``.
"""
from __future__ import annotations

import math
import time
from collections.abc import Iterable
from typing import Any

from nkauto.contract.roles import LegPlanner
from nkauto.ground.planning import ground_model, terrain_planner
from nkauto.host.host import PluginHost
from nkauto.mission.model import Mission
from nkauto.types import TourSite

PREVIEW_NOTE = ("paths planned by the ground planner without per-segment simulation "
                "(validated when the mission is dry-run or planned with nkauto plan)")


def make_planner(mission: Mission, host: PluginHost) -> LegPlanner:
    """The ground planner on the ground's terrain model (``ground.dem``, else the mission's
    terrain), for previews (no simulation validation; the rover may leave a start just inside a
    red band, as the planner plugin allows)."""
    dem, _ = ground_model(mission)
    return terrain_planner(host, mission).on_terrain(dem, mission.world, validate=False, escape_start_m=0.3)


def zones(planner: LegPlanner, points: Iterable[tuple[float, float]]) -> list[str]:
    """Zone name (green, orange, red, unseen) of each point."""
    return [planner.zone(float(x), float(y)) for x, y in points]


def plan_ring(planner: LegPlanner, mission: Mission, sites: list[Any],
              pors: list[tuple[float, float]] | None = None) -> dict[str, Any]:
    """Order and plan the visits of ``sites`` (objects with name, position_m, priority, comment)
    from the rover start; a JSON-ready dict with the legs' polylines and the tether used / left."""
    t0 = time.perf_counter()
    world = mission.world
    start = (float(world.rover.start_position_m[0]), float(world.rover.start_position_m[1]),
             float(world.rover.start_heading_rad))
    ring = [TourSite(s.name, float(s.position_m[0]), float(s.position_m[1]), int(s.priority), s.comment)
            for s in sites]
    budget = float(world.tether_budget_m)
    lx, ly = world.lander.position_m
    # the rover beside the lander may stand where the ground's DEM has not seen: the tour leaves
    # from the nearest point the DEM accepts and is flown from the rover's own start
    dx, dy = planner.departure_point(start[0], start[1])
    tour = planner.plan_tour(ring, (dx, dy, start[2]), (lx, ly), budget,
                             tether_used_m=math.hypot(dx - start[0], dy - start[1]), pors=pors)
    legs = []
    step = 0.0   # the first leg's extra length flown from the start instead of the departure point
    for k, lg in enumerate(tour.legs):
        plan = lg.plan
        poly = [[round(w[0], 3), round(w[1], 3)] for w in plan.waypoints] if plan.status == "ok" else []
        if k == 0 and len(poly) >= 2:
            w1 = plan.waypoints[1]
            step = math.hypot(w1[0] - start[0], w1[1] - start[1]) - math.hypot(w1[0] - dx, w1[1] - dy)
            poly[0] = [round(start[0], 3), round(start[1], 3)]
        legs.append({"from": lg.frm, "to": lg.to, "tether_m": round(lg.tether_m + (step if k == 0 else 0.0), 3),
                     "used_m": round(lg.used_m + step, 3), "left_m": round(lg.left_m, 3),
                     "segments": plan.n_segments, "polyline": poly})
    used = (tour.used_m + step) if tour.legs else 0.0
    return {
        "ok": tour.ok, "order": tour.order, "legs": legs, "skipped": tour.skipped,
        "unreachable": tour.unreachable, "reasons": tour.reasons,
        "budget_m": round(budget, 3), "used_m": round(used, 3), "left_m": round(budget - used, 3),
        "zones": dict(zip([s.name for s in ring], zones(planner, [(s.x, s.y) for s in ring]))),
        "plan_ms": round((time.perf_counter() - t0) * 1e3, 1), "validated": False, "note": PREVIEW_NOTE,
        "table": tour.table,
    }
