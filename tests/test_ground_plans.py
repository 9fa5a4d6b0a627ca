"""A dry run whose mission names the ground's DEM (``ground.dem``) plans on that DEM, not on the
simulated world: what the ground believes is there steers the rover, and what it has not seen
cannot be planned through."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "missions" / "demo.yaml"


def _ground_dem_with(tmp_path: Path, change) -> Path:
    """The demo's shipped ground DEM with ``change(dem, xx, yy)`` applied, saved under tmp_path."""
    from nkauto.terrain.dem import load_dem, save_dem

    dem = load_dem(ROOT / "missions" / "terrain" / "demo_ground.yaml")
    ny, nx = dem.heights.shape
    xx = dem.origin[0] + np.arange(nx)[None, :] * dem.resolution
    yy = dem.origin[1] + np.arange(ny)[:, None] * dem.resolution
    change(dem, np.broadcast_to(xx, (ny, nx)), np.broadcast_to(yy, (ny, nx)))
    return save_dem(dem, tmp_path / "ground.yaml")


def _first_leg(outcome):
    return [(float(x), float(y)) for x, y in outcome.driven if math.isfinite(x)]


def test_the_rover_drives_round_a_wall_only_the_ground_dem_has(tmp_path, nk_mission, nk_run):
    from nkauto.testing import on_test_double

    # a 0.5 m wall across the straight line from the start (0.8, 0) to site A (2.0, 0.9), 1 m long:
    # the simulated world has nothing there, the ground's DEM has
    def wall(dem, xx, yy):
        near = (np.abs((xx - 1.4) - (yy - 0.45) * -1.33) < 0.08) & (np.hypot(xx - 1.4, yy - 0.45) < 0.5)
        dem.heights[near] = np.nanmax(dem.heights) + 0.5

    path = _ground_dem_with(tmp_path, wall)
    mission = on_test_double(nk_mission(DEMO))
    on_ground = nk_run(dataclasses.replace(mission, ground_dem=path), seed=7, time_limit_s=900)
    on_world = nk_run(dataclasses.replace(mission, ground_dem=None), seed=7, time_limit_s=900)
    assert on_ground.summary["plans_on"].startswith("the ground's DEM ground.yaml")
    assert "no ground.dem" in on_world.summary["plans_on"]

    def closest_to_wall(outcome):
        return min(math.hypot(x - 1.4, y - 0.45) for x, y in _first_leg(outcome))

    assert closest_to_wall(on_world) < 0.1          # the world is open: the direct line
    assert closest_to_wall(on_ground) > 0.3         # the ground's plan goes round the wall it believes in
    on_ground.assert_reached("A")


def test_ground_that_was_not_seen_is_not_planned_through(tmp_path, nk_mission, nk_host):
    from nkauto.ground.planning import GroundModelPlanner, terrain_planner

    def unseen_round_a(dem, xx, yy):
        dem.heights[np.hypot(xx - 2.0, yy - 0.9) < 0.6] = np.nan

    mission = dataclasses.replace(nk_mission(DEMO), ground_dem=_ground_dem_with(tmp_path, unseen_round_a))
    planner = GroundModelPlanner.on_ground_dem(terrain_planner(nk_host, mission), mission)
    start = (*mission.world.rover.start_position_m, mission.world.rover.start_heading_rad)
    assert planner.plan(start, (2.0, 0.9), mission).status != "ok"
    ok = planner.plan(start, (2.9, -0.6), mission)      # site B, seen
    assert ok.status == "ok" and ok.waypoints[0][:2] == start[:2]
    assert "ground_model" in ok.info


def test_a_recovery_that_left_the_rover_in_a_pocket_is_replanned_from_seen_ground(nk_mission, nk_host):
    """Found on the real chain (ring_survey, seed 1): a back-off left the rover 0.45 m from S14 in a
    pocket between rock shadows of the ground's DEM, where no plan can start; the ground plans from
    a seen point nearby instead, and the rover drives there first."""
    from nkauto.ground.planning import RECOVERY_DEPARTURE_M, GroundModelPlanner, terrain_planner

    mission = nk_mission(ROOT / "missions" / "ring_survey.yaml")
    planner = GroundModelPlanner.on_ground_dem(terrain_planner(nk_host, mission), mission)
    planner.tether_used_m = 81.0
    pocket = (-8.456, -10.420, 0.935)
    assert planner.legs.plan_leg(pocket, mission.sites["S15"].position_m, tether_used_m=81.0).status != "ok"
    plan = planner.plan(pocket, mission.sites["S15"].position_m, mission)
    assert plan.status == "ok" and plan.waypoints[0] == pocket
    hop = math.hypot(plan.waypoints[1][0] - pocket[0], plan.waypoints[1][1] - pocket[1])
    assert 0.2 <= hop <= RECOVERY_DEPARTURE_M
    assert planner.legs.zone(*plan.waypoints[1][:2]) in ("green", "orange")


def test_a_replan_on_the_way_does_not_count_the_leg_twice(tmp_path, nk_mission, nk_host):
    from nkauto.ground.planning import GroundModelPlanner, terrain_planner

    mission = nk_mission(DEMO)
    planner = GroundModelPlanner.on_ground_dem(terrain_planner(nk_host, mission), mission)
    w = mission.world
    start = (*w.rover.start_position_m, w.rover.start_heading_rad)
    at_start = math.hypot(start[0] - w.lander.tether_anchor_m[0], start[1] - w.lander.tether_anchor_m[1])
    first = planner.plan(start, (2.0, 0.9), mission)                 # to A
    path = [(x, y) for x, y, _ in first.waypoints]
    mid = ((path[-2][0] + path[-1][0]) / 2, (path[-2][1] + path[-1][1]) / 2)
    length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:]))
    planner.plan((*mid, 0.0), (2.0, 0.9), mission)                    # a re-plan half-way on the last segment
    planner.plan((2.0, 0.9, 0.0), (2.9, -0.6), mission)               # A reached: on to B
    half = math.hypot(path[-1][0] - mid[0], path[-1][1] - mid[1])
    assert planner.tether_used_m == pytest.approx(at_start + length, abs=0.02)   # leg A once, not 1.5 times
    assert half > 0.05
