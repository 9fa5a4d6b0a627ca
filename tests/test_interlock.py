"""The on-board safety interlock acts: it stops the rover, fails the commanding leaf, refuses
malformed plans and distrusts a localiser that contradicts the known start pose."""
from __future__ import annotations

import math
import types

import numpy as np
import pytest

from nkauto.api import Fix, Leaf, PathPlan, Status, hookimpl
from nkauto.host.host import create_host
from nkauto.testing import run_mission
from nkauto.tree.interlock import SafetyInterlock, SafetyStopped

MISSION = """
nkauto: 1
name: interlock_test
seed: 1
world:
  terrain:
    generate: {{size_m: [8, 8], resolution_m: 0.1, relief_m: 0.0}}
  lander: {{position_m: [-3, 0], radius_m: 0.5, tether_anchor_m: [-2.5, 0]}}
  imaging_head: {{height_m: 1.5}}
  rover: {{start: {{position_m: [-1.0, 0.0], heading_deg: 0}}}}
  tether: {{budget_m: {budget}}}
control: {{rate_hz: 1, off_track_margin_m: 0.2, time_limit_s: {time_limit}}}
plugins:
  rover: pymunk_world
  localiser: {localiser}
  planner: {planner}
  options: {options}
sites:
  GOAL: {{position_m: [1.0, 0.0]}}
routines:
  - name: follow_segment
    level: piloting
    tree: {{sequence: [face_segment_end, {{track_segment: {{stall_s: 60}}}}]}}
  - name: reach_site
    level: task
    params: {{site: site}}
    tree:
      with_recovery:
        attempts: 1
        child:
          sequence: [localise, {{plan_path: {{site: $site}}}}, {{for_each_segment: follow_segment}},
                     {{check_at_site: {{site: $site}}}}]
  - name: go
    level: compound_task
    tree: {{reach_site: {{site: GOAL}}}}
  - name: run_away
    level: compound_task
    tree: runaway
isc:
  strategies:
    - name: relocalise_and_retry
      events: [off_track, lost, failed, safety_stop]
      max_attempts: 1
      tree: {{sequence: [stop_rover, {{relocalise: {{fixes: 3}}}}]}}
plan:
  - {plan}
"""


class Runaway(Leaf):
    """A buggy plugin leaf: full speed ahead every tick, forever, never looking."""

    level = "action"

    def step(self):
        v = self.ctx.rover.max_speed_m_s
        self.ctx.rover.set_track_speeds(v, v)
        return Status.RUNNING


class Biased:
    """A localiser that is confidently wrong: the truth moved 0.5 m, with a 1 mm sigma."""

    def fix(self, rover, t_s):
        truth = rover.ground_truth()
        return Fix(t_s, truth.x + 0.5, truth.y, truth.yaw, source="biased", mode="biased",
                   covariance=np.diag([1e-6, 1e-6, 1e-6]))


class FarAway:
    """A planner that sends the rover to (1e6, 1e6), or through a NaN."""

    def __init__(self, point):
        self.point = point

    def plan(self, start, goal, mission):
        return PathPlan([start, (*self.point, 0.0), (goal[0], goal[1], 0.0)], planner="far_away")


def _host():
    @hookimpl
    def nkauto_register_leaves(registry):
        registry.add("runaway", Runaway, level="action")

    @hookimpl
    def nkauto_register_localisers(registry):
        registry.add("biased", lambda build: Biased())

    @hookimpl
    def nkauto_register_planners(registry):
        registry.add("to_infinity", lambda build: FarAway((1e6, 1e6)))
        registry.add("through_nan", lambda build: FarAway((math.nan, 0.5)))

    plugin = types.SimpleNamespace(nkauto_register_leaves=nkauto_register_leaves,
                                   nkauto_register_localisers=nkauto_register_localisers,
                                   nkauto_register_planners=nkauto_register_planners)
    return create_host([("hostile", plugin)])


@pytest.fixture(scope="module")
def host():
    return _host()


def _mission(nk_mission_text, *, localiser="truth_noise", planner="straight_line", plan="go: {}",
             time_limit=1500, budget=30):
    options = "{truth_noise: {sigma_m: 0.002, sigma_deg: 0.2}}" if localiser == "truth_noise" else "{}"
    return nk_mission_text(MISSION.format(localiser=localiser, planner=planner, plan=plan, options=options,
                                          time_limit=time_limit, budget=budget))


def test_a_run_away_leaf_is_stopped_at_the_maps_edge_and_the_outcome_says_so(nk_mission_text, host):
    outcome = run_mission(_mission(nk_mission_text, plan="run_away: {}"), host=host, seed=1)
    s = outcome.summary
    stops = s["safety_stops"]
    assert stops and stops[0]["kind"] == "outside_map" and stops[0]["leaf"] == "runaway"
    assert s["outcome"] == "FAILURE" and not s["success"]
    x_end = outcome.driven[-1][0]
    # map edge at x = 4 m, less half a rover length: the rover stopped there (it would have
    # driven on to x = 6.5 m in 1 500 s), and the truth never left the map
    assert 3.7 < x_end < 3.95, x_end
    assert not [v for v in s["safety_violations"] if v["kind"] == "outside_map"]
    assert s["sim_time_s"] < 1400  # the failing leaf ended the run, not the time limit
    assert s["failure"]["event"]["kind"] == "safety_stop" and "outside_map" in s["failure"]["reason"]
    assert s["failure"]["node"].endswith("/runaway") and "safety interlock" in s["failure"]["feedback"]


def test_a_run_away_leaf_stops_at_the_tethers_reach(nk_mission_text, host):
    outcome = run_mission(_mission(nk_mission_text, plan="run_away: {}", budget=3), host=host, seed=1)
    stops = outcome.summary["safety_stops"]
    assert stops and stops[0]["kind"] == "tether_reach"
    x_end = outcome.driven[-1][0]
    # the anchor at x = -2.5 m, 3 m of tether (less the reserve, laid from the anchor to the start)
    assert x_end < 0.55, x_end


def test_a_confidently_biased_localiser_is_distrusted_not_followed(nk_mission_text, host):
    outcome = run_mission(_mission(nk_mission_text, localiser="biased"), host=host, seed=1)
    s = outcome.summary
    assert s["outcome"] == "FAILURE" and s["sites_reached"] == []
    assert s["safety_stops"][0]["kind"] == "localiser_distrusted"
    assert "0.500 m from the known start pose" in s["safety_stops"][0]["detail"]
    assert s["fixes_distrusted"] >= 3   # the relocalise strategy's fixes too
    # followed, the fixes would have driven the rover 0.5 m short of the site; it stood still
    start = np.array([-1.0, 0.0])
    assert np.nanmax(np.hypot(*(outcome.driven - start).T)) < 0.02
    assert "safety_stop" in outcome.isc_kinds()


@pytest.mark.parametrize("planner", ["to_infinity", "through_nan"])
def test_a_malformed_plan_is_refused_before_it_is_flown(nk_mission_text, host, planner):
    outcome = run_mission(_mission(nk_mission_text, planner=planner), host=host, seed=1)
    s = outcome.summary
    if planner == "through_nan":   # the planner role's contract refuses it first (a bad return)
        assert any("not finite" in e["error"] and e["plugin"] == "hostile" for e in s["plugin_errors"])
    else:   # finite, but 1 400 km away: the interlock refuses it
        assert s["safety_stops"] and s["safety_stops"][0]["kind"] == "plan_refused"
        assert "no_path" in outcome.isc_kinds()
    assert s["outcome"] == "FAILURE"
    start = np.array([-1.0, 0.0])
    assert np.nanmax(np.hypot(*(outcome.driven - start).T)) < 0.02   # nothing was flown


def test_the_shipped_tree_drives_through_the_interlock_untouched(nk_mission_text, host):
    """The interlock must not stop a sound run: the same mission reaches its site."""
    outcome = run_mission(_mission(nk_mission_text), host=host, seed=1)
    assert outcome.summary["outcome"] == "SUCCESS" and outcome.summary["safety_stops"] == []


class _Rover:
    """Just what the interlock reads of a rover."""

    track_separation_m, max_speed_m_s = 0.16, 0.005

    def __init__(self):
        self.time_s, self.command, self.tilt, self.tether_m = 0.0, (0.0, 0.0), (0.0, 0.0), 0.0

    def stop(self):
        self.command = (0.0, 0.0)

    def inclinometer(self):
        return self.tilt

    def status(self):
        return {"tether_m": self.tether_m}


def _interlock(nk_mission_text, pose, zone=None):
    mission = _mission(nk_mission_text, budget=5)
    rover = _Rover()
    stops: list = []
    return SafetyInterlock(mission, rover, lambda: (0.0, pose), stops.append, zone=zone), rover, stops


def test_at_the_tether_budget_moves_away_are_refused_and_moves_back_allowed(nk_mission_text):
    interlock, rover, stops = _interlock(nk_mission_text, (1.0, 0.0, 0.0))   # 3.5 m from the anchor
    rover.tether_m = 4.99
    with pytest.raises(SafetyStopped):
        interlock.on_command(0.005, 0.005)          # facing away from the anchor
    assert stops[-1]["kind"] == "tether_reach"
    interlock.on_command(-0.005, -0.005)            # backing towards it
    interlock.on_command(-0.005, 0.005)             # turning on the spot
    assert len(stops) == 1


def test_attitude_near_the_tip_limit_stops_the_rover_once_until_it_recovers(nk_mission_text):
    interlock, rover, stops = _interlock(nk_mission_text, (0.0, 0.0, 0.0))
    rover.command = (0.005, 0.005)
    limit = 0.61
    rover.tilt = (0.95 * limit, 0.0)
    interlock.watch()
    assert stops[-1]["kind"] == "attitude" and rover.command == (0.0, 0.0)
    rover.command = (-0.005, -0.005)   # the ISC backs off, still tilted: allowed
    interlock.watch()
    assert len(stops) == 1
    rover.tilt = (0.5 * limit, 0.0)
    interlock.watch()
    rover.tilt, rover.command = (0.95 * limit, 0.0), (0.005, 0.005)
    interlock.watch()                   # re-armed
    assert len(stops) == 2


def test_a_command_into_a_red_zone_is_refused(nk_mission_text):
    zone = lambda x, y: "red" if x > 0.002 else "green"  # noqa: E731
    interlock, rover, stops = _interlock(nk_mission_text, (0.0, 0.0, 0.0), zone=zone)
    with pytest.raises(SafetyStopped):
        interlock.on_command(0.005, 0.005)
    assert stops[-1]["kind"] == "red_zone"
    interlock.on_command(-0.005, -0.005)   # away from it: allowed
    assert len(stops) == 1
    backwards = lambda x, y: "red" if x < -0.002 else "green"  # noqa: E731
    interlock, rover, stops = _interlock(nk_mission_text, (0.0, 0.0, 0.0), zone=backwards)
    interlock.on_command(-0.005, -0.005)   # backing up retraces ground just driven: allowed
    assert stops == []


def test_a_tracked_segment_is_not_stopped_by_red_cells_beside_or_on_it(nk_mission_text):
    """A tracked segment was planned and validated to keep out of red (it may leave a red start
    cell, and a far fix's scatter puts the lookahead in red cells that border it): the red rule
    is for moves no plan governs; straying from the segment is the off_track rule's."""
    zone = lambda x, y: "red" if 0.002 < x < 0.1 and abs(y) < 0.25 else "green"  # noqa: E731
    mission = _mission(nk_mission_text, budget=5)
    rover, stops = _Rover(), []
    segment = [((0.0, 0.0), (1.0, 0.0))]
    interlock = SafetyInterlock(mission, rover, lambda: (0.0, (0.0, 0.0, 0.0)), stops.append, zone=zone,
                                segment=lambda: segment[0])
    interlock.on_command(0.005, 0.005)          # along the segment, through the red cells
    segment[0] = None                           # the same move by a strategy: refused
    with pytest.raises(SafetyStopped):
        interlock.on_command(0.005, 0.005)
    assert [s["kind"] for s in stops] == ["red_zone"]
