"""The ``nkauto`` command line: exit codes, one-line located errors, the files it writes."""
from __future__ import annotations

import json
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from nkauto.cli import main

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
BROKEN = sorted((ROOT / "tests" / "broken").glob("*.yaml"))
SEMANTIC = ROOT / "tests" / "broken_semantic"

#: broken_semantic file -> (line, column, message fragment): errors only the tree builder and
#: the plugin registries can find (the loader's own broken files are in tests/broken)
SEMANTIC_EXPECTED = {
    "semantic_bad_fault_param": (55, 48, "fault 'degraded_track' parameter 'track': 'middle' is not one of"),
    "semantic_for_each_items": (47, 25, "'for_each' items must be a list or a $parameter; got -1"),
    "semantic_leaf_level": (22, 11, "level violation: 'track_segment' is a piloting leaf"),
    "semantic_missing_arg": (40, 23, "routine 'reach_site' needs parameter 'site'"),
    "semantic_plan_not_compound": (55, 5, "the plan lists compound tasks only"),
    "semantic_routine_level": (40, 11, "level violation: routine 'visit_site' is an activity routine"),
    "semantic_strategy_outside_isc": (42, 11, "may be used only in isc.strategies"),
    "semantic_undeclared_ref": (32, 33, "'$sit' is not a parameter of routine 'reach_site' (did you mean 'site'?)"),
    "semantic_unknown_fault": (55, 5, "unknown fault type 'loose_sol'"),
    "semantic_unknown_hypothesis": (53, 20, "isc strategy 'relocalise_and_retry': unknown fault hypothesis 'sinkge'"),
    "semantic_unknown_leaf": (31, 15, "unknown leaf type or routine 'localize' in routine 'reach_site' "
                                      "(did you mean 'localise'?)"),
    "semantic_unknown_leaf_param": (41, 23, "'rotate_to' (in routine 'visit_site') has no parameter 'heading'"),
    "semantic_unknown_plugin": (12, 65, "unknown planner 'straight_lin' (known: "),
    "semantic_unknown_routine_in_plan": (55, 5, "unknown routine 'excursoin' in the plan (did you mean 'excursion'?)"),
    "semantic_unknown_site": (55, 28, "unknown site 'Bb' (sites: A, B) (did you mean 'B'?)"),
    "semantic_wrong_param_unit": (42, 27, "'wait' (in routine 'visit_site') parameter 'seconds': expected a time"),
}


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_every_semantic_broken_file_has_an_expectation():
    assert sorted(p.stem for p in SEMANTIC.glob("*.yaml")) == sorted(SEMANTIC_EXPECTED)


@pytest.mark.parametrize("name", sorted(SEMANTIC_EXPECTED))
def test_validate_semantic_error_is_located(capsys, monkeypatch, name):
    monkeypatch.chdir(ROOT)
    rel = f"tests/broken_semantic/{name}.yaml"
    code, out, err = run(capsys, "validate", rel)
    line, col, fragment = SEMANTIC_EXPECTED[name]
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1, err
    assert err.startswith(f"{rel}:{line}:{col}: "), err
    assert fragment in err


@pytest.mark.parametrize("path", BROKEN, ids=lambda p: p.stem)
def test_validate_loader_errors_are_one_located_line(capsys, monkeypatch, path):
    monkeypatch.chdir(ROOT)
    rel = path.relative_to(ROOT).as_posix()
    code, out, err = run(capsys, "validate", rel)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert re.match(r"^tests/broken/[\w/]+\.yaml:\d+:\d+: \S", err), err


def test_a_routine_library_validates_on_its_own(capsys, tmp_path, monkeypatch):
    """``nkauto validate`` on a library (no name, no world) checks its routines and strategies
    against the plugins, as a mission including it would; a bad tree is one located line."""
    code, out, err = run(capsys, "validate", "nkauto:standard")
    assert code == 0 and "routine library, 8 routines, 13 ISC strategies" in out, err
    (tmp_path / "lib.yaml").write_text("nkauto: 1\nroutines:\n  - name: hop\n    level: actuation\n"
                                       "    tree: {sequence: [{wait: {seconds: 1}}, {no_such_leaf: {}}]}\n")
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "validate", "lib.yaml")
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith("lib.yaml:5:46:") and "unknown leaf type or routine 'no_such_leaf' in routine 'hop'" in err


@pytest.mark.slow
def test_validate_in_a_fresh_process_prints_no_traceback():
    for rel in ("tests/broken/billion_laughs.yaml", "tests/broken_semantic/semantic_leaf_level.yaml",
                "missions/nope.yaml"):
        proc = subprocess.run([sys.executable, "-m", "nkauto", "validate", rel], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


@pytest.mark.parametrize("mission", ["demo.yaml", "ring_survey.yaml"])
def test_shipped_missions_validate(capsys, mission):
    code, out, err = run(capsys, "validate", str(MISSIONS / mission))
    assert code == 0, err
    assert ": ok" in out


def test_bad_arguments_exit_2_with_one_line(capsys, tmp_path):
    code, _, err = run(capsys, "render", str(MISSIONS / "demo.yaml"), "-o", str(tmp_path / "tree.jpg"))
    assert code == 2 and ".txt, .dot, .svg or .png" in err
    assert not (tmp_path / "tree.jpg").exists()
    with pytest.raises(SystemExit) as exc:
        main(["dry-run"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
    code, _, err = run(capsys, "dry-run", str(tmp_path / "missing.yaml"))
    assert code == 2 and "no such mission file" in err


@pytest.mark.parametrize("suffix, needle", [(".txt", "reach_site(site=A)"), (".dot", "digraph"),
                                            (".svg", "<svg")])
def test_render_writes_the_tree(capsys, tmp_path, suffix, needle):
    out_file = tmp_path / f"tree{suffix}"
    code, out, err = run(capsys, "render", str(MISSIONS / "demo.yaml"), "-o", str(out_file))
    assert code == 0, err
    text = out_file.read_text()
    assert needle in text
    assert "visit_site" in text and "ISC strategy pool" in text


def test_render_to_stdout_folded_one_routine_and_png(capsys, tmp_path):
    demo = str(MISSIONS / "demo.yaml")
    code, out, err = run(capsys, "render", demo, "--depth", "1")  # no -o: text on stdout
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("→ mission ") and all(line.startswith("    →") for line in lines[1:])
    assert "below" in out and "wrote" not in out
    code, out, err = run(capsys, "render", demo, "--routine", "reach_site", "--format", "svg", "-o", "-")
    assert code == 0, err
    assert out.startswith("<svg") and "reach_site(site=" in out and "visit_site" not in out
    assert out.count("ISC strategy pool ↗") == 1 and out.count(">? ISC strategy pool</text>") == 1
    code, _, err = run(capsys, "render", demo, "--routine", "no_such")
    assert code == 2 and "no routine 'no_such'" in err and "reach_site" in err
    code, out, err = run(capsys, "render", demo, "-o", str(tmp_path / "tree.png"))
    assert code == 0, err
    assert (tmp_path / "tree.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _, err = run(capsys, "render", demo, "-o", str(tmp_path / "t.dot"), "--depth", "2")
    assert code == 2 and "--depth" in err


def test_plugins_lists_builtin_plugins_and_their_hooks(capsys):
    code, out, _ = run(capsys, "plugins", "--json")
    assert code == 0
    rows = {r["name"]: r for r in json.loads(out)["plugins"]}
    assert {"builtin", "sim", "standins"} <= set(rows)
    assert "nkauto_register_rover_interfaces" in rows["sim"]["hooks"]
    assert rows["standins"]["provides"]["planner"] == ["straight_line"]
    assert "track_segment" in rows["builtin"]["provides"]["leaf type"]


def test_schema_is_json_schema_of_the_mission_format(capsys):
    code, out, _ = run(capsys, "schema")
    schema = json.loads(out)
    assert code == 0
    assert schema["$schema"].startswith("https://json-schema.org/")
    assert {"world", "plan", "routines", "plugins"} <= set(schema["properties"])


@pytest.mark.slow
def test_dry_run_demo_writes_a_complete_report(capsys, tmp_path):
    report = tmp_path / "demo"
    code, out, err = run(capsys, "dry-run", str(MISSIONS / "demo.yaml"), "--seed", "7", "--report", str(report))
    assert code == 0, out + err
    summary = json.loads((report / "summary.json").read_text())
    assert summary["outcome"] == "SUCCESS"
    assert summary["sites_reached"] == summary["sites_planned"] == ["A", "B", "C"]
    assert all(e < 0.08 for e in summary["final_position_error_m"].values())
    for key in ("sim_time_s", "wall_s", "ticks", "path_length_m", "tether_used_m", "faults_injected",
                "strategies_invoked", "safety_violations"):
        assert key in summary
    with sqlite3.connect(report / "telemetry.sqlite") as db:
        ticks = db.execute("SELECT COUNT(*), MAX(t_s) FROM ticks").fetchone()
        transitions = db.execute("SELECT COUNT(*) FROM transitions").fetchone()[0]
    assert ticks[0] == summary["ticks"]
    assert ticks[1] == pytest.approx(summary["sim_time_s"], abs=1.0)
    assert transitions > 50
    html = (report / "report.html").read_text()
    assert "data:image/png;base64," in html and html.count("<svg") >= 2
    assert (report / "tree.dot").read_text().startswith("digraph")
    assert (report / "trajectory.png").stat().st_size > 10_000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary files left behind"


@pytest.mark.slow
def test_dry_run_that_fails_midway_leaves_no_report(capsys, tmp_path, monkeypatch):
    import nkauto.run.outputs

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(nkauto.run.outputs, "write_run_report", broken)
    with pytest.raises(RuntimeError):
        main(["dry-run", str(MISSIONS / "demo.yaml"), "-q", "--report", str(tmp_path / "r")])
    assert list(tmp_path.iterdir()) == []


def test_dry_run_warns_about_a_fault_that_never_fired_and_marks_the_test_double(capsys, tmp_path):
    faults = tmp_path / "late.yaml"
    faults.write_text("nkauto: 1\nfaults:\n  - {kind: degraded_track, start_s: 900000, track: left}\n")
    mission = Path(__file__).resolve().parent / "data" / "semantic_base.yaml"
    code, out, err = run(capsys, "dry-run", str(mission), "--seed", "5", "-q", "--faults", str(faults))
    assert code == 0, out + err
    assert "warning: fault degraded_track (start 900000 s) never fired" in err
    assert "TEST DOUBLE: localiser truth_noise" in out and "TEST DOUBLE: planner straight_line" in out
    assert "faults:" not in out   # nothing fired, nothing listed as injected


def test_a_fault_file_validates_on_its_own_and_shipped_files_keep_to_their_kind(capsys, tmp_path, monkeypatch):
    code, out, err = run(capsys, "validate", "nkauto:catalogue")
    assert code == 0 and "fault file (use it with --faults), 15 fault(s) of 15 kind(s)" in out, err
    (tmp_path / "f.yaml").write_text("faults:\n  - {kind: loose_soil, radius_m: 3 kg}\n")
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "validate", "f.yaml")
    assert code == 2 and err.startswith("f.yaml:2:") and "'kg' is a mass" in err, err
    with pytest.raises(SystemExit) as info:   # argparse's one-line usage error
        main(["validate", str(ROOT / "missions" / "demo.yaml"), "--faults", "nkauto:standard"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "'nkauto:standard' is a routine library (for include:), not a fault file" in err


def test_negative_coordinates_are_values_not_options():
    """``plan --start -2,0,0`` (and a negative float anywhere) is the option's value; an
    option-like word after an option still is a usage error."""
    from nkauto.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["plan", "--dem", "d.yaml", "--start", "-2,0,0", "--goal", "-3.5,1e-2,-90"])
    assert (args.start, args.goal) == ("-2,0,0", "-3.5,1e-2,-90")
    args = parser.parse_args(["panorama", "out", "--pan-start", "-37.5"])
    assert args.pan_start == -37.5
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["plan", "--dem", "d.yaml", "--start", "--goal", "1,1"])
    assert info.value.code == 2


def test_every_seed_option_refuses_a_negative_or_huge_seed(capsys):
    """Every command's ``--seed`` (the built-in ones and the plugins') is checked by argparse: one
    line and exit 2, not numpy's traceback at the first random draw."""
    import argparse

    from nkauto.cli import build_parser

    parser = build_parser()
    seeded = []

    def walk(p: argparse.ArgumentParser, path: list[str]) -> None:
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, path + [name])
            elif "--seed" in action.option_strings:
                seeded.append((path, action))

    walk(parser, [])
    assert len(seeded) >= 15 and {"dry-run", "campaign", "qualify", "sol-ops"} <= {p[0] for p, _ in seeded}
    for path, action in seeded:
        assert action.type is not int, f"nkauto {' '.join(path)} --seed is an unchecked int"
        for bad in ("-1", "9" * 30, "x"):
            with pytest.raises(argparse.ArgumentTypeError):
                action.type(bad)
        assert action.type("0") == 0 and action.type("42") == 42


@pytest.mark.parametrize("argv", [
    ["dry-run", "{MISSION}", "--report", "{BLOCKED}/report"],
    ["render", "{MISSION}", "-o", "{BLOCKED}/tree.svg"],
    ["campaign", "{MISSION}", "--runs", "1", "--out", "{BLOCKED}/campaign"],
], ids=["dry-run", "render", "campaign"])
def test_an_output_that_cannot_be_written_is_one_line(capsys, tmp_path, argv):
    """An output path under a plain file (nothing can be created there): the path and the
    reason, exit 2, no traceback (issue 16: unwritable output paths gave tracebacks)."""
    blocked = tmp_path / "a_file"
    blocked.write_text("in the way")
    mission = str(ROOT / "tests" / "data" / "semantic_base.yaml")
    code, out, err = run(capsys, *[a.replace("{MISSION}", mission).replace("{BLOCKED}", str(blocked)) for a in argv])
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert str(blocked) in err


def test_dry_run_step_waits_for_the_user_and_q_stops_with_the_report_kept(capsys, tmp_path, monkeypatch):
    """--step: Enter one tick, N ticks, q stops; the stopped run's report says INTERRUPTED."""
    import io

    mission = str(Path(__file__).resolve().parent / "data" / "semantic_base.yaml")
    monkeypatch.setattr(sys, "stdin", io.StringIO("3\nx\n-1\n\nq\n"))   # x and -1 are asked again
    code = main(["dry-run", mission, "--step", "-q", "--report", str(tmp_path / "r")])
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["outcome"] == "INTERRUPTED" and summary["ticks"] == 5   # 1, then 3, then 1 more
    assert code == 130
    err = capsys.readouterr().err
    assert err.count("[Enter: next tick") == 3 and "'x'?" in err and "'-1'?" in err


def test_dry_run_pace_holds_the_simulated_clock_to_the_wall_clock(capsys, monkeypatch):
    """--pace X sleeps so that the run goes no faster than X simulated seconds per second."""
    import types

    import nkauto.cli.mission as mission_cli

    clock = [0.0]   # a wall clock that only sleeping moves: the run itself takes no time
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        clock[0] += s

    monkeypatch.setattr(mission_cli, "time", types.SimpleNamespace(perf_counter=lambda: clock[0], sleep=sleep))
    mission = str(Path(__file__).resolve().parent / "data" / "semantic_base.yaml")
    main(["dry-run", mission, "--pace", "50", "-q"])
    sim_s = float(re.search(r"sim (\d+) s", capsys.readouterr().out).group(1))
    assert slept and abs(sum(slept) - sim_s / 50) < 0.05 * sim_s / 50 + 0.1   # 50 simulated s a wall s
    assert main(["dry-run", mission, "--pace", "0"]) == 2


def test_validate_warns_of_a_stereo_pose_without_the_calibration_its_disturbed_head_needs(tmp_path, capsys):
    """A mission on stereo_pose with no calibration but a disturbed simulated head validates (it
    is a valid file) with a warning that says how to make one; the shipped demo, calibrated, has
    none; a failed run's why-line carries the localiser's warning."""
    import shutil

    from nkauto.run.explain import explain_failure

    root = Path(__file__).resolve().parent.parent / "missions"
    shutil.copytree(root, tmp_path / "m", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    mine = tmp_path / "m" / "demo.yaml"
    mine.write_text(mine.read_text().replace("stereo_pose: {calibration: calibration/demo.yaml}", "stereo_pose: {}"))
    assert main(["validate", str(mine)]) == 0
    err = capsys.readouterr().err
    assert "warning: stereo_pose has no calibration" in err and "nkauto calibrate" in err, err
    assert main(["validate", str(root / "demo.yaml")]) == 0
    assert "no calibration" not in capsys.readouterr().err
    summary = {"outcome": "FAILURE", "safety_violations": [], "isc_events": [], "strategies_invoked": [],
               "sites_planned": ["A"], "sites_reached": [],
               "localisation": {"notes": ["warning: stereo_pose has no calibration, so ..."]}}
    reason = explain_failure(summary, [], None, None)["reason"]
    assert "the localiser warned: stereo_pose has no calibration" in reason
