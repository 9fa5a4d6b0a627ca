"""Campaigns: deterministic whatever the workers, resumable after a kill, Dask-capable."""
from __future__ import annotations

import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from nkauto.campaign import plan_runs
from nkauto.cli import main

pytestmark = pytest.mark.slow  # whole dry runs: pytest -m 'not slow' leaves them out

ROOT = Path(__file__).resolve().parent.parent
MISSION = str(ROOT / "tests" / "data" / "semantic_base.yaml")
FAULTS = str(ROOT / "tests" / "data" / "campaign_faults.yaml")


def campaign(capsys, out: Path, *extra: str, runs: int = 6) -> list[str]:
    code = main(["campaign", MISSION, "--faults", FAULTS, "--runs", str(runs), "--seed", "5",
                 "--out", str(out), "-q", *extra])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return captured.out.splitlines()[1:]  # all but the line with the wall time


def test_runs_are_planned_deterministically_with_equal_shares():
    a = plan_runs(9, 5, ["x", "y", "z"])
    assert a == plan_runs(9, 5, ["x", "y", "z"])
    assert [s.fault_kind for s in a].count("y") == 3
    assert a != plan_runs(9, 6, ["x", "y", "z"])


def test_runs_go_to_the_workers_longest_expected_first():
    """Unknown fault kinds first (index order), then by the mean wall time of their kind so far:
    a long kind is started before the short ones, not left to the tail."""
    from nkauto.campaign.execute import LongestFirst

    specs = plan_runs(6, seed=3, fault_kinds=["short", "long"])   # kinds alternate: short, long, ...
    order = LongestFirst(specs)
    first, second = order.next(), order.next()
    assert first is not None and second is not None and (first.index, second.index) == (0, 1)
    order.done({"fault_kind": "short", "wall_s": 2.0})
    order.done({"fault_kind": "long", "wall_s": 30.0})
    rest = [order.next() for _ in range(len(order))]
    assert [s.fault_kind for s in rest if s] == ["long", "long", "short", "short"]
    assert order.next() is None
    resumed = LongestFirst(plan_runs(4, seed=3, fault_kinds=["short", "long"]), {"short": [5.0], "long": [1.0]})
    nxt = resumed.next()
    assert nxt is not None and nxt.fault_kind == "short"     # the store's history decides on a resume


def test_workers_are_bounded_by_the_runs_and_the_cpus():
    from nkauto.campaign.execute import worker_count

    assert worker_count(64, runs=1, cpus=16) == 1
    assert worker_count(64, runs=200, cpus=2) == 2
    assert worker_count(64, runs=200, cpus=2, oversubscribe=True) == 64
    assert worker_count(3, runs=0, cpus=None) == 1


def test_one_run_with_64_workers_starts_no_pool(capsys, tmp_path, monkeypatch):
    """``--runs 1 --workers 64`` runs the one run in-process: no pool of 64 processes."""
    import nkauto.campaign.execute as execute

    def no_pool(*_a, **_k):
        raise AssertionError("a process pool was started for a single run")

    monkeypatch.setattr(execute, "ProcessPoolExecutor", no_pool)
    code = main(["campaign", MISSION, "--faults", FAULTS, "--runs", "1", "--seed", "5", "--workers", "64",
                 "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "1 worker(s), not 64: as many as there are runs left" in err


def test_same_summary_with_one_or_two_workers(capsys, tmp_path):
    one = campaign(capsys, tmp_path / "one")
    two = campaign(capsys, tmp_path / "two", "--workers", "2")
    assert one == two
    assert one[-3:][0] == "runs: 6"
    assert one[-2].startswith("success: ") and one[-1].startswith("safety violations: ")
    kinds = {line.split()[0] for line in one if line.split() and line.split()[0] in
             ("degraded_track", "localisation_dropout", "loose_soil")}
    assert kinds == {"degraded_track", "localisation_dropout", "loose_soil"}
    assert (tmp_path / "one" / "campaign.html").read_text().count("loose_soil") >= 1
    assert (tmp_path / "one" / "success.png").stat().st_size > 5000


def _children(pid: int) -> list[int]:
    """The process ids whose parent is ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def test_a_killed_campaign_resumes_to_the_same_result(capsys, tmp_path):
    """SIGKILLed midway with two workers: the workers end with it, and a resume gives the same
    summary as an uninterrupted campaign."""
    reference = campaign(capsys, tmp_path / "reference")
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "nkauto", "campaign", MISSION, "--faults", FAULTS,
                             "--runs", "6", "--seed", "5", "--out", str(out), "-q", "--workers", "2",
                             "--oversubscribe"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = out / "campaign.sqlite"
    deadline = time.time() + 60
    done = 0
    while time.time() < deadline and proc.poll() is None:
        if db.exists():
            try:
                with sqlite3.connect(db) as conn:
                    done = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            except sqlite3.OperationalError:
                done = 0
            if done >= 2:
                break
        time.sleep(0.05)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 2 <= done < 6, "the campaign should have been killed midway"
    assert workers, "the campaign should have had its two workers"
    deadline = time.time() + 15
    while time.time() < deadline and any(Path(f"/proc/{pid}").exists() for pid in workers):
        time.sleep(0.1)
    assert not [pid for pid in workers if Path(f"/proc/{pid}").exists()], "workers outlived the killed campaign"
    resumed = campaign(capsys, out, "--resume")
    assert resumed == reference


def test_campaign_arguments_are_checked(capsys, tmp_path):
    assert main(["campaign", MISSION, "--runs", "0"]) == 2
    assert main(["campaign", MISSION, "--runs", "1", "--resume", "--out", str(tmp_path / "none")]) == 2
    campaign(capsys, tmp_path / "c", runs=1)
    assert main(["campaign", MISSION, "--faults", FAULTS, "--runs", "1", "--seed", "5",
                 "--out", str(tmp_path / "c"), "-q"]) == 2  # exists, no --resume
    assert main(["campaign", MISSION, "--runs", "2", "--seed", "5", "--resume",
                 "--out", str(tmp_path / "c"), "-q"]) == 2  # another campaign's file
    err = capsys.readouterr().err
    assert "use --resume" in err and "holds another campaign" in err


def test_the_same_campaign_on_a_dask_local_cluster(capsys, tmp_path):
    distributed = pytest.importorskip("distributed")
    reference = campaign(capsys, tmp_path / "local", runs=3)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        on_dask = campaign(capsys, tmp_path / "dask", "--scheduler", cluster.scheduler_address, runs=3)
    assert on_dask == reference


def test_success_per_fault_kind_counts_only_faults_that_fired(capsys, tmp_path):
    faults = tmp_path / "late.yaml"
    faults.write_text("nkauto: 1\nfaults:\n"
                      "  - {kind: degraded_track, start_s: 900000, track: left, factor: 0.6}\n"
                      "  - {kind: localisation_dropout, start_frac: 0.5, duration_s: 5}\n")
    code = main(["campaign", MISSION, "--faults", str(faults), "--runs", "4", "--seed", "5",
                 "--out", str(tmp_path / "late"), "-q"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "start_frac faults placed against the fault-free run" in captured.err
    rows = {line.split()[0]: line.split() for line in captured.out.splitlines() if line.split()}
    # kind, runs, fired, success/fired, not fired
    assert rows["degraded_track"][1:3] == ["2", "0"] and rows["degraded_track"][3] == "0/0"
    assert rows["degraded_track"][4] == "2"
    assert rows["localisation_dropout"][1:3] == ["2", "2"] and rows["localisation_dropout"][4] == "0"
    assert any(line.startswith("faults that never fired") and "degraded_track in run(s) 0, 2" in line
               for line in captured.out.splitlines())


def test_a_corrupt_or_foreign_store_is_refused_not_adopted(capsys, tmp_path):
    """``--resume`` on a file that is no SQLite database, or an SQLite file nkauto did not write:
    one line, exit 2, and the foreign file is left as it was."""
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "campaign.sqlite").write_text("garbage")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    with sqlite3.connect(foreign / "campaign.sqlite") as conn:
        conn.execute("CREATE TABLE notes (x TEXT)")
    for out, fragment in ((bad, "is not a campaign store (file is not a database)"),
                          (foreign, "is not a campaign store nkauto wrote (tables: notes)")):
        code = main(["campaign", MISSION, "--faults", FAULTS, "--runs", "2", "--out", str(out), "--resume"])
        err = capsys.readouterr().err
        assert code == 2 and fragment in err and err.count("\n") == 1, err
    with sqlite3.connect(foreign / "campaign.sqlite") as conn:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert tables == {"notes"}


def test_resume_is_refused_when_an_included_file_changed(capsys, tmp_path):
    """The resume identity covers the files the mission includes, not only the mission file: an
    edited library refuses the resume with the file named (exit 2, the store as it was); put
    back, the same resume runs the run left."""
    folder = tmp_path / "m"
    (folder / "lib").mkdir(parents=True)
    lib = folder / "lib" / "extra.yaml"
    lib.write_text("nkauto: 1\nroutines: []\n")
    mission = folder / "mission.yaml"
    mission.write_text(Path(MISSION).read_text() + "include: [lib/extra.yaml]\n")
    out = tmp_path / "c"
    db = out / "campaign.sqlite"
    args = ["campaign", str(mission), "--faults", FAULTS, "--runs", "1", "--seed", "5", "--out", str(out), "-q"]
    assert main(args) == 0, capsys.readouterr().err
    with sqlite3.connect(db) as conn:   # as if killed before its run finished
        conn.execute("DELETE FROM runs")
    capsys.readouterr()
    stored = db.read_bytes()
    original = lib.read_text()
    lib.write_text(original + "# edited after the campaign started\n")
    assert main(args + ["--resume"]) == 2
    err = capsys.readouterr().err
    assert err == (f"{db} holds another campaign: lib/extra.yaml changed since the campaign started; "
                   "use another --out\n")
    assert db.read_bytes() == stored
    lib.write_text(original)
    assert main(args + ["--resume"]) == 0, capsys.readouterr().err
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1


def test_resume_identity_names_every_input_and_what_changed():
    """A mission's identity lists the shipped library it includes, its heightmap, the ground's
    DEM with its layer, the calibration a plugin option names and the fault file, and the
    installed plugins; a change to any is named in words."""
    import copy

    from nkauto.campaign.inputs import differences, identity
    from nkauto.run.prepare import load_prepared

    prepared = load_prepared(str(ROOT / "missions" / "demo.yaml"))
    ident = identity(prepared.mission, prepared.host, FAULTS, 5, 6)
    assert list(ident["inputs"]) == ["demo.yaml", "nkauto:standard", "terrain/demo.npy", "terrain/demo_ground.yaml",
                                     "terrain/demo_ground_heights.npy", "calibration/demo.yaml", FAULTS]
    assert "nkauto" in ident["software"] and "plugin planning" in ident["software"]
    assert differences(ident, copy.deepcopy(ident)) == []
    now = copy.deepcopy(ident)
    now["inputs"]["nkauto:standard"] = "0" * 16
    del now["inputs"]["calibration/demo.yaml"]
    now["software"]["plugin planning"] = "nkauto-planning 9.9"
    now["runs"] = 7
    assert differences(ident, now) == [
        "nkauto:standard changed since the campaign started", "calibration/demo.yaml is no longer read",
        f"plugin planning was {ident['software']['plugin planning']}, is nkauto-planning 9.9 now",
        "--runs was 6, is 7 now"]


def test_a_plugin_option_naming_a_file_outside_the_missions_folder_is_in_the_identity(tmp_path):
    """A calibration named by an absolute path outside the mission's folder is read by the runs,
    so its change must refuse a resume too; a FIFO or a folder named by an option is not read."""
    import os

    from nkauto.campaign.inputs import differences, identity
    from nkauto.run.prepare import load_prepared

    outside = tmp_path / "elsewhere" / "head.yaml"
    outside.parent.mkdir()
    shutil.copy(ROOT / "missions" / "calibration" / "demo.yaml", outside)
    fifo = tmp_path / "elsewhere" / "pipe"
    os.mkfifo(fifo)
    prepared = load_prepared(str(ROOT / "missions" / "demo.yaml"))
    prepared.mission.plugin_options["stereo_pose"]["calibration"] = str(outside)
    prepared.mission.plugin_options.setdefault("extra", {})["paths"] = [str(fifo), str(outside.parent)]
    before = identity(prepared.mission, prepared.host, None, 5, 6)
    assert before["inputs"][str(outside.resolve())] != "missing"
    assert str(fifo) not in before["inputs"] and str(outside.parent) not in before["inputs"]
    outside.write_text(outside.read_text() + "\n# edited\n")
    after = identity(prepared.mission, prepared.host, None, 5, 6)
    assert differences(before, after) == [f"{outside.resolve()} changed since the campaign started"]


def test_a_store_from_before_the_resume_identity_is_refused_for_resume(capsys, tmp_path):
    """A store that kept only the mission file's digest cannot say whether its includes changed:
    one line, exit 2, the file left as it was."""
    from nkauto.campaign.store import SCHEMA

    db = tmp_path / "old" / "campaign.sqlite"
    db.parent.mkdir()
    with sqlite3.connect(db) as conn:
        conn.executescript(SCHEMA)
        conn.executemany("INSERT INTO meta VALUES (?, ?)", [("mission", '"0123"'), ("faults", '"none"'),
                                                           ("seed", "5"), ("runs", "1")])
    before = db.read_bytes()
    assert main(["campaign", MISSION, "--runs", "1", "--seed", "5", "--out", str(db.parent), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "kept no digest of the included and side files" in err and err.count("\n") == 1, err
    assert db.read_bytes() == before


def test_a_run_of_a_campaign_reruns_alone_exactly_with_its_report(capsys, tmp_path):
    """campaign.html lists a rerun command per run; it repeats that run (seed, fault, start) as
    a dry run with a report, the same outcome and simulated time as in the campaign."""
    import json as json_

    code = main(["campaign", MISSION, "--faults", FAULTS, "--runs", "2", "--seed", "5",
                 "--out", str(tmp_path / "c")])
    captured = capsys.readouterr()
    assert code == 0 and "2 runs, 2 to run, on 1 local worker(s)" in captured.err
    assert "elapsed, about" in captured.err and "left)" in captured.err   # progress with an ETA
    html = (tmp_path / "c" / "campaign.html").read_text()
    assert "--rerun 1 --report out/rerun-1" in html
    with sqlite3.connect(tmp_path / "c" / "campaign.sqlite") as db:
        kind, outcome, sim_s = db.execute("SELECT fault_kind, outcome, sim_time_s FROM runs WHERE idx = 1").fetchone()
    report = tmp_path / "rerun"
    code = main(["campaign", MISSION, "--faults", FAULTS, "--runs", "2", "--seed", "5", "--rerun", "1",
                 "--report", str(report), "-q"])
    summary = json_.loads((report / "summary.json").read_text())
    assert (summary["outcome"], summary["sim_time_s"]) == (outcome, sim_s)
    assert [f["kind"] for f in summary["faults_injected"]] == [kind]
    assert code == (0 if outcome == "SUCCESS" else 1) and (report / "report.html").is_file()
    assert main(["campaign", MISSION, "--faults", FAULTS, "--runs", "2", "--rerun", "2"]) == 2
    assert "the campaign's runs are #0 to #1" in capsys.readouterr().err


def test_the_printed_summary_gives_coverage_in_one_line_and_names_only_nodes_that_never_ran():
    """A campaign's printed summary is not a dump of every node: one coverage line, then at most
    ten nodes that never ran; the per-node table stays in campaign.html."""
    from nkauto.campaign.summary import COVERAGE_LISTED, summarise

    nodes = {f"mission/n{k:02d}": (["SUCCESS"] if k < 5 else []) for k in range(5 + COVERAGE_LISTED + 3)}
    row = {"index": 0, "seed": 1, "fault_kind": "none", "success": True, "recover_s": None, "strategies": [],
           "violations": [], "coverage": nodes, "fault_fired": True}
    lines = summarise([row], []).lines()
    cover = [line for line in lines if "coverage" in line]
    assert cover == [f"tree coverage: 5 of {len(nodes)} nodes ran in some run (per node, with its statuses: "
                     f"campaign.html); never ran: {COVERAGE_LISTED + 3}"]
    assert sum(line.startswith("  never ran: ") for line in lines) == COVERAGE_LISTED
    assert "  ... and 3 more (campaign.html)" in lines and lines[-2] == "success: 1/1"
