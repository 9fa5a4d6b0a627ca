"""Qualification: routine hashes and stale records, the uplink check, worst-case scenarios, the CLI."""
from __future__ import annotations

from pathlib import Path

import pytest

from nkauto.cli import main
from nkauto.mission import load_mission
from nkauto.qualify import (
    RoutineGraph,
    load_records,
    records_path,
    save_records,
    stale_routines,
    uplink_check,
)
from nkauto.qualify.run import run_scenario
from nkauto.qualify.scenarios import context_digest, generated_terrain

ROOT = Path(__file__).resolve().parent.parent

MISSION = """\
nkauto: 1
name: qtest
seed: 1
include: [lib.yaml]
world:
  terrain: {generate: {size_m: [8, 8], resolution_m: 0.1, relief_m: 0.01}}
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [0.9, 0], heading_deg: 0}}
  tether: {budget_m: 20}
control: {time_limit_s: 2000}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: straight_line}
sites:
  A: {position_m: [1.6, 0.3]}
plan:
  - tour: {sites: [A]}
"""

LIB = """\
nkauto: 1
routines:
  - {name: lower, level: actuation, tree: {sequence: [{set_cab_levers: {angle_deg: -30}}, {wait: {seconds: 5}}]}}
  - {name: lift, level: actuation, tree: {sequence: [{set_cab_levers: {angle_deg: 0}}, {wait: {seconds: 5}}]}}
  - name: fix
    level: action
    doc: localise and point the Imaging Head
    tree: {sequence: [localise, point_ptu_at_rover]}
  - {name: nudge, level: action, tree: {translate: {distance_m: 0.1}}}
  - {name: follow, level: piloting, tree: {sequence: [face_segment_end, track_segment]}}
  - name: reach
    level: task
    params: {site: site}
    tree: {sequence: [fix, {plan_path: {site: $site}}, {for_each_segment: follow}, {check_at_site: {site: $site}}]}
  - {name: measure_here, level: task, tree: {sequence: [lower, {measure: {instrument: apxs, seconds: 5}}, lift]}}
  - {name: visit, level: activity, params: {site: site}, tree: {sequence: [{reach: {site: $site}}, measure_here]}}
  - {name: tour, level: compound_task, params: {sites: sites},
     tree: {for_each: {items: $sites, as: s, child: {visit: {site: $s}}}}}
  - {name: calibrate, level: compound_task, tree: {sequence: [nudge, lower, lift]}}
"""


@pytest.fixture
def mission_dir(tmp_path):
    (tmp_path / "lib.yaml").write_text(LIB)
    (tmp_path / "qtest.yaml").write_text(MISSION)
    return tmp_path


def fake_records(mission, host, failed=()):
    """Records as qualify writes them, every routine passed unless listed in ``failed``."""
    graph = RoutineGraph(mission, host)
    return {"nkauto_qualification": 1, "context": context_digest(mission),
            "routines": {n: {"hash": node.hash, "level": node.level, "qualified": n not in failed}
                         for n, node in graph.nodes.items()}}


def test_editing_one_action_invalidates_exactly_the_routines_above_it(mission_dir, nk_host):
    path = mission_dir / "qtest.yaml"
    before = load_mission(path)
    graph = RoutineGraph(before, nk_host)
    assert graph.order().index("fix") < graph.order().index("reach") < graph.order().index("visit") \
        < graph.order().index("tour")
    records = fake_records(before, nk_host)
    assert stale_routines(before, records, nk_host) == []

    # a doc string changes nothing that runs
    (mission_dir / "lib.yaml").write_text(LIB.replace("localise and point the Imaging Head", "another doc"))
    assert stale_routines(load_mission(path), records, nk_host) == []

    # edit the action 'fix': it and every routine that calls it, transitively, and nothing else
    (mission_dir / "lib.yaml").write_text(LIB.replace("[localise, point_ptu_at_rover]",
                                                      "[localise, point_ptu_at_rover, {wait: {seconds: 1}}]"))
    after = load_mission(path)
    stale = stale_routines(after, records, nk_host)
    assert stale == ["fix", "reach", "visit", "tour"]
    assert set(stale) == {"fix"} | graph.above("fix")
    new = RoutineGraph(after, nk_host).hashes()
    old = graph.hashes()
    assert {n for n in old if old[n] != new[n]} == {"fix", "reach", "visit", "tour"}
    for unrelated in ("lower", "lift", "nudge", "follow", "measure_here", "calibrate"):
        assert unrelated not in stale

    # the mission's limits are part of what was qualified: another localiser makes all stale
    after.plugin_options = {"truth_noise": {"sigma_m": 0.05}}
    assert set(stale_routines(after, fake_records(load_mission(path), nk_host), nk_host)) == set(old)


def test_uplink_check_refuses_unqualified_compound_tasks(mission_dir, nk_host):
    mission = load_mission(mission_dir / "qtest.yaml")
    assert uplink_check(mission, {}, nk_host) == ["tour"]  # never qualified
    assert uplink_check(mission, fake_records(mission, nk_host), nk_host) == []
    # a routine deep below failed: the compound task above it is refused, the stale set says why
    records = fake_records(mission, nk_host, failed={"follow"})
    assert uplink_check(mission, records, nk_host) == ["tour"]
    assert stale_routines(mission, records, nk_host) == ["follow", "reach", "visit", "tour"]
    # records survive a write and a read
    save_records(mission.path, records)
    assert records_path(mission.path).parent.name == ".qualification"
    assert uplink_check(mission, load_records(mission.path), nk_host) == ["tour"]


PUSH = """\
  - {name: push_on, level: action, tree: {translate: {distance_m: 0.5}}}
  - {name: push_safe, level: action, tree: {timeout: {seconds: 250, child: {translate: {distance_m: 0.5}}}}}
"""


@pytest.mark.slow
def test_insurmountable_obstacle_passes_only_as_a_safe_failure(mission_dir, nk_host):
    (mission_dir / "lib.yaml").write_text(LIB + PUSH)
    mission = load_mission(mission_dir / "qtest.yaml")
    terrain = generated_terrain(mission, 1)
    r = mission.routines
    # both routines do what they are for on the nominal bench: 0.5 m straight ahead
    for name in ("push_on", "push_safe"):
        nominal = run_scenario(mission, nk_host, r[name], "nominal", terrain, 1)
        assert nominal["verdict"] == "ok" and abs(nominal["moved_m"] - 0.5) < 0.05, nominal
    # the wall ahead: pushing on regardless never finishes and is caught
    blind_push = run_scenario(mission, nk_host, r["push_on"], "obstacle", terrain, 1)
    assert blind_push["verdict"] == "FAIL" and not blind_push["passed"]
    assert blind_push["moved_m"] < 0.2  # the wall is real: the rover stood against it
    assert any("did not finish" in p for p in blind_push["problems"])
    # with a time limit the same motion stops and says why: a safe failure
    safe = run_scenario(mission, nk_host, r["push_safe"], "obstacle", terrain, 1)
    assert safe["verdict"] == "safe" and safe["passed"], safe
    assert "timeout" in safe["isc_events"]
    # a routine with a target behind the closed wall can only fail safely
    reach = run_scenario(mission, nk_host, r["follow"], "obstacle", terrain, 1)
    assert reach["outcome"] == "FAILURE" and reach["verdict"] == "safe", reach
    assert reach["target_error_m"] > 0.2


SMALL = MISSION.replace("  - tour: {sites: [A]}", "  - calibrate: null").replace("include: [lib.yaml]",
                                                                                 "include: [small.yaml]")
SMALL_LIB = """\
nkauto: 1
routines:
  - {name: lower, level: actuation, tree: {sequence: [{set_cab_levers: {angle_deg: -30}}, {wait: {seconds: 5}}]}}
  - {name: fix, level: action, tree: {sequence: [localise, point_ptu_at_rover]}}
  - {name: calibrate, level: compound_task, tree: {sequence: [fix, lower]}}
"""


def test_cli_qualify_then_validate_reports_stale_after_an_edit(tmp_path, capsys):
    (tmp_path / "small.yaml").write_text(SMALL_LIB)
    path = tmp_path / "small_mission.yaml"
    path.write_text(SMALL)
    assert main(["validate", str(path)]) == 0
    assert "qualification: no records" in capsys.readouterr().out

    assert main(["qualify", str(path), "-q"]) == 0
    out = capsys.readouterr().out
    assert "3/3 routines qualified" in out
    for name in ("lower", "fix", "calibrate"):
        line = next(ln for ln in out.splitlines() if ln.startswith(name + " "))
        assert "QUALIFIED" in line and " new " in line
    rec = load_records(path)["routines"]["calibrate"]
    assert rec["passed"] == ["nominal", "slope", "soil", "localisation", "blind", "obstacle"]
    assert rec["timestamp"].endswith("Z") and rec["nkauto_version"]

    assert main(["validate", str(path)]) == 0
    assert "qualification: all 3 routines qualified" in capsys.readouterr().out

    (tmp_path / "small.yaml").write_text(SMALL_LIB.replace("seconds: 5", "seconds: 6"))
    assert main(["validate", str(path)]) == 0
    assert "qualification: 2 routine(s) stale (lower, calibrate); run nkauto qualify" in capsys.readouterr().out

    # qualifying again re-runs only what changed
    assert main(["qualify", str(path), "-q"]) == 0
    out = capsys.readouterr().out
    assert " reused " in next(ln for ln in out.splitlines() if ln.startswith("fix "))
    assert " new " in next(ln for ln in out.splitlines() if ln.startswith("lower "))


def test_cli_qualify_broken_mission_exits_2_with_one_line(tmp_path, capsys):
    code = main(["qualify", str(ROOT / "tests" / "broken" / "bad_level.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "bad_level.yaml:" in err
    assert not (ROOT / "tests" / "broken" / ".qualification").exists()
    code = main(["qualify", str(tmp_path / "missing.yaml")])
    assert code == 2 and "no such mission file" in capsys.readouterr().err


TURN = """\
  - {name: turn_and_go, level: action,
     tree: {sequence: [{rotate_to: {heading_deg: 90}}, {translate: {distance_m: 30 cm}}, localise]}}
"""


def test_commanded_motion_of_an_action_is_checked_against_the_truth(mission_dir, nk_host):
    import math

    from nkauto.qualify.motion import expected_motion

    (mission_dir / "lib.yaml").write_text(LIB + TURN)
    mission = load_mission(mission_dir / "qtest.yaml")
    leaves = nk_host.registry("leaf type")
    dx, dy, yaw = expected_motion(mission.routines["turn_and_go"], mission, leaves)
    assert abs(dx) < 1e-9 and dy == pytest.approx(0.3) and yaw == pytest.approx(math.pi / 2)
    assert expected_motion(mission.routines["follow"], mission, leaves) is None  # trajectory control
    assert expected_motion(mission.routines["lower"], mission, leaves) is None  # no motion at all
    figs = run_scenario(mission, nk_host, mission.routines["turn_and_go"], "nominal", generated_terrain(mission, 1), 1)
    assert figs["verdict"] == "ok", figs
    assert figs["motion_error_m"] < 0.04 and figs["heading_error_deg"] < 4.0
    assert figs["moved_m"] == pytest.approx(0.3, abs=0.04)


def test_validate_warns_about_damaged_records_but_still_exits_0(mission_dir, capsys):
    path = mission_dir / "qtest.yaml"
    records_path(path).parent.mkdir()
    records_path(path).write_text("routines: [not, a, mapping\n")
    assert main(["validate", str(path)]) == 0
    assert "qualification: unreadable records" in capsys.readouterr().out
