"""Fault injection through nkauto's pytest fixtures: physics makes the fault, the tree reacts.

Each test runs a short mission twice (with and without the fault) so that it fails if the
fault had no physical effect or the reaction were missing.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from nkauto.control.trajectory import segment_errors
from nkauto.errors import MissionError

MISSION = """
nkauto: 1
name: fault_test
seed: 1
world:
  terrain:
    generate: {{size_m: [8, 8], resolution_m: 0.1, relief_m: 0.0, slope_deg: [0, {slope_deg}]}}
  lander: {{position_m: [-2, 0], radius_m: 0.5, tether_anchor_m: [-1.5, 0]}}
  imaging_head: {{height_m: 1.5}}
  rover: {{start: {{position_m: [-1.0, 0.0], heading_deg: 0}}}}
  tether: {{budget_m: 30}}
control: {{rate_hz: 1, on_track_margin_m: 0.05, off_track_margin_m: 0.2, tolerance_m: 0.04,
          time_limit_s: {time_limit}}}
plugins:
  rover: pymunk_world
  localiser: truth_noise
  planner: straight_line
  options: {{truth_noise: {{sigma_m: 0.002, sigma_deg: 0.2}}, straight_line: {{max_segment_m: 5}}}}
sites:
  GOAL: {{position_m: [2.0, 0.0]}}
routines:
  - name: follow_segment
    level: piloting
    tree: {{sequence: [face_segment_end, {{track_segment: {{stall_s: 60}}}}]}}
  - name: reach_site
    level: task
    params: {{site: site}}
    tree:
      with_recovery:
        attempts: 2
        child:
          sequence: [localise, {{plan_path: {{site: $site}}}}, {{for_each_segment: follow_segment}},
                     {{check_at_site: {{site: $site}}}}]
  - name: go
    level: compound_task
    params: {{site: site}}
    tree: {{reach_site: {{site: $site}}}}
  - name: drive_blind
    level: actuation
    doc: open loop, straight ahead for 200 s
    tree: {{sequence: [{{set_tracks: {{left_m_s: 0.005, right_m_s: 0.005}}}}, {{wait: {{seconds: 200}}}}, stop_tracks]}}
  - name: blind_run
    level: compound_task
    tree: drive_blind
isc:
  strategies:
    - name: relocalise_and_retry
      events: [off_track, lost, failed]
      max_attempts: 2
      tree: {{sequence: [stop_rover, {{relocalise: {{fixes: 3}}}}]}}
    - name: back_off_and_retry
      events: [no_progress]
      max_attempts: 1
      tree: {{sequence: [stop_rover, {{back_off: {{distance_m: 0.1}}}}]}}
plan:
  - {plan}
"""


@pytest.fixture
def fault_mission(nk_mission_text):
    def make(plan: str = "go: {site: GOAL}", slope_deg: float = 0.0, time_limit: float = 2000.0):
        return nk_mission_text(MISSION.format(plan=plan, slope_deg=slope_deg, time_limit=time_limit))

    return make


def test_loose_soil_on_the_path_gets_the_rover_stuck_there(fault_mission, nk_fault, nk_run):
    clean = nk_run(fault_mission(), seed=1)
    clean.assert_reached("GOAL")
    with pytest.raises(AssertionError, match="the mission has no site 'GAOL' \\(its sites: GOAL\\)"):
        clean.assert_reached("GAOL")   # a typo is not "not reached"

    patch_center, radius = (0.5, 0.0), 0.35
    stuck = nk_run(fault_mission(), seed=1,
                   faults=[nk_fault("loose_soil", center_m=list(patch_center), radius_m=radius, severity=1.0)])
    assert not stuck.reached("GOAL")
    # physics, not a flag: the rover sank in and stopped inside the patch
    assert stuck.distance_to(patch_center) < radius + 0.05
    assert stuck.world.sinkage_m > 0.02
    assert "no_progress" in stuck.isc_kinds()
    stuck.assert_strategy_ran("back_off_and_retry")
    stuck.assert_no_safety_violation()


def test_degraded_track_makes_the_rover_drift(fault_mission, nk_fault, nk_run):
    straight = nk_run(fault_mission("blind_run: {}"), seed=1)
    x0, y0 = straight.final_xy
    assert abs(y0) < 0.02 and x0 > -1.0 + 0.8  # ~1 m straight ahead

    drift = nk_run(fault_mission("blind_run: {}"), seed=1,
                   faults=[nk_fault("degraded_track", track="left", factor=0.6)])
    x, y = drift.final_xy
    yaw = drift.world.pose()[2]
    assert y > 0.15, "a slow left track turns the rover to the left (+y)"
    assert yaw > 0.3
    assert math.hypot(x - x0, y - y0) > 0.2


def test_trajectory_control_holds_the_track_against_a_degraded_track(fault_mission, nk_fault, nk_run):
    outcome = nk_run(fault_mission(), seed=1, faults=[nk_fault("degraded_track", track="left", factor=0.6)])
    outcome.assert_reached("GOAL", max_error_m=0.06)
    a, b = (-1.0, 0.0), (2.0, 0.0)
    cross = [abs(segment_errors(x, y, a, b)[1]) for x, y in outcome.driven]
    assert max(cross) < 0.2, "the off-track margin was never reached"
    assert max(cross) > 0.005, "the fault had no visible effect"


@pytest.mark.slow
def test_off_track_margin_breach_stops_the_rover(fault_mission, nk_fault, nk_run):
    # a low-traction patch on a 20 deg side slope: the rover slides downhill (-y) off its track
    fault = nk_fault("slip_patch", center_m=[0.3, 0.0], radius_m=0.45, severity=1.0)
    clean = nk_run(fault_mission(slope_deg=20.0), seed=1)
    clean.assert_reached("GOAL")
    assert "off_track" not in clean.isc_kinds()

    slid = nk_run(fault_mission(slope_deg=20.0), seed=1, faults=[fault])
    events = [e for e in slid.ctx.isc_events if e.kind == "off_track"]
    assert events, f"no off-track event; ISC events: {slid.isc_kinds()}"
    t_breach = events[0].t_s
    ticks = np.flatnonzero(np.isclose(np.arange(len(slid.driven)), t_breach))
    assert ticks.size == 1
    i = int(ticks[0])
    # stopped at once: no further motion after the breach while the strategy runs
    moved = np.hypot(*(slid.driven[i + 3] - slid.driven[i + 1]))
    assert moved < 0.003
    slid.assert_strategy_ran("relocalise_and_retry")
    slid.assert_no_safety_violation()


def test_a_fault_after_the_end_of_the_run_never_fires_and_is_not_counted(fault_mission, nk_fault, nk_run):
    late = nk_run(fault_mission(), seed=1, faults=[nk_fault("degraded_track", start_s=9000.0, track="left")])
    late.assert_reached("GOAL")
    s = late.summary
    assert s["faults_injected"] == [] and s["faults_not_fired"] == ["degraded_track"]
    (record,) = s["faults"]
    assert record["fired"] is False and record["start_s"] is None and record["effect"] is None
    warnings = [d for _, _, d in late.events("warning")]
    assert any("degraded_track" in d and "never fired" in d for d in warnings), warnings


def test_a_fired_fault_records_when_and_what_followed(fault_mission, nk_fault, nk_run):
    out = nk_run(fault_mission(), seed=1, faults=[nk_fault("localisation_dropout", start_s=20.0, duration_s=15.0)])
    (record,) = out.summary["faults"]
    assert record["fired"] and record["start_s"] == pytest.approx(20.0, abs=1.0)
    assert record["ended_s"] == pytest.approx(35.0, abs=1.0)
    assert record["effect"]["first_isc_event"] is not None, "a dropout while driving is seen on board"
    assert record["effect"]["first_isc_event"]["t_s"] >= record["start_s"]


def test_start_frac_places_a_fault_by_share_of_the_fault_free_run(fault_mission, nk_fault, nk_run):
    clean = nk_run(fault_mission(), seed=1)
    duration = clean.summary["sim_time_s"]
    out = nk_run(fault_mission(), seed=1, faults=[nk_fault("localisation_dropout", duration_s=5.0,
                                                           start_frac=0.5)])
    (record,) = out.summary["faults"]
    assert record["fired"] and record["start_frac"] == 0.5
    assert record["start_s"] == pytest.approx(0.5 * duration, abs=1.5)   # within a tick (1 Hz)
    assert record["planned_start_s"] == pytest.approx(0.5 * duration, abs=1e-3)


def test_nk_fault_takes_times_as_the_yaml_writes_them(nk_fault):
    fault = nk_fault("loose_soil", start_s="2 min", duration_s="30 s", radius_m="40 cm")
    assert (fault.start_s, fault.duration_s, fault.params["radius_m"]) == (120.0, 30.0, "40 cm")
    with pytest.raises(MissionError, match="start_s: expected a time"):
        nk_fault("loose_soil", start_s="100 m")


def test_nk_mission_finds_a_path_beside_the_test_or_in_the_rootdir(nk_mission, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)                       # not the repository
    assert nk_mission("data/minimal.yaml").name == "minimal"   # beside this test file
    assert nk_mission("missions/demo.yaml").name == "demo"     # in the rootdir


def test_a_fault_placed_after_it_started_says_where_in_its_record():
    """The trajectory plot draws a placed fault where it went (``placed_at_m``), which a soil
    patch learns only on a later tick, when the rover has a segment to put it on."""
    from types import SimpleNamespace

    from nkauto.run.fault_schedule import FaultSchedule

    class Soil:
        params = {"ahead_m": 0.5, "radius_m": 0.4}

        def start(self, ctx):
            pass

        def describe(self):
            return "soil"

        def effect(self):
            return None

    soil = Soil()
    fdef = SimpleNamespace(kind="loose_soil", start_s=10.0, start_frac=None, duration_s=None)
    schedule = FaultSchedule([(fdef, soil)], lambda kind, detail: None)
    schedule.update(10.0, ctx=None)
    soil.params = {**soil.params, "placed_at_m": [2.0, 1.0]}  # a later tick placed it
    schedule.finish(100.0, [], [])
    (record,) = schedule.records
    assert record["params"]["placed_at_m"] == [2.0, 1.0]
    assert schedule.injected[0]["params"]["placed_at_m"] == [2.0, 1.0]
