"""One sol end to end over the simulated space link (``nkauto sol-ops``), on a small variant of
missions/sol_ops.yaml: two sites, a 2 x 4 panorama of 256 x 256 px, a 5-minute light time.

The sol runs once per module (the panorama, its calibration and DEM, the qualification, the run);
the tests read its summary and timeline. A second, edited mission in the same folder reuses the
qualification records and adds a compound task that cannot qualify: it must be refused.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from nkauto.cli import main
from nkauto.host.host import create_host
from nkauto.mission import load_mission
from nkauto.run.outputs import ReportDir
from nkauto.run.prepare import prepare

pytestmark = pytest.mark.slow  # whole dry runs: pytest -m 'not slow' leaves them out

ROOT = Path(__file__).resolve().parents[1]
DELAY_S = 300.0
GAP = (6500.0, 7100.0)  # no contact: the execution goes on, the radios hold


def small_variant(text: str) -> str:
    """sol_ops.yaml made small: 2 sites, 4 segments of 256 px, 5 min light time, PTU slip on the
    second leg."""
    # on the truth_noise test double: the sol's plumbing in seconds (the real chain: docs/operations.md)
    text = text.replace("localiser: stereo_pose", "localiser: truth_noise").replace(
        "stereo_pose: {calibration: calibration/sol_ops.yaml}", "truth_noise: {sigma_m: 0.004, sigma_deg: 0.3}")
    text = text.replace("image_px: [512, 512]", "image_px: [256, 256]")
    text = text.replace("segments: 6", "segments: 4").replace("pan_start_deg: -37.5", "pan_start_deg: -22.5")
    text = re.sub(r"delay_s: 1200\b", f"delay_s: {DELAY_S:g}", text)
    text = text.replace("S1, S2, S3, S4, S5, S6", "S1, S6")
    # a fixed ground time: the passes and the gap below are placed against it
    text = text.replace("    review_s: 1800 ", "    processing_s: 3600\n    review_s: 1800 ")
    text = text.replace("start_s: 1500, offset_deg: 2.0", "start_s: 500, offset_deg: 2.0")
    text = text.replace("{start_s: 11000, end_s: 11600}", "{start_s: 900, end_s: 1000}")
    text = text.replace("{start_s: 0, end_s: 15000}", f"{{start_s: 0, end_s: {GAP[0]:g}}}")
    text = text.replace("{start_s: 16800, end_s: 40000}", f"{{start_s: {GAP[1]:g}, end_s: 40000}}")
    assert "processing_s: 3600" in text and "localiser: truth_noise" in text
    assert "S1, S6" in text and "256, 256" in text and f"delay_s: {DELAY_S:g}" in text and "end_s: 6500" in text
    return text


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("solops")
    (d / "terrain").mkdir()
    (d / "terrain" / "ring.npy").write_bytes((ROOT / "missions" / "terrain" / "ring.npy").read_bytes())
    (d / "sol.yaml").write_text(small_variant((ROOT / "missions" / "sol_ops.yaml").read_text()))
    return d


def _sol(path: Path, report: Path | None, seed: int = 0):
    from nkauto.ops import SolOps

    host = create_host()
    mission = prepare(load_mission(path), host).mission
    out = ReportDir(report) if report else None
    result = SolOps(mission, host, seed=seed).run(out)
    if out is not None:
        out.commit()
    return result


@pytest.fixture(scope="module")
def sol(folder):
    return _sol(folder / "sol.yaml", folder / "report")


def test_the_sol_reaches_its_sites_and_handles_the_fault(sol, folder):
    s = sol.summary
    assert sol.ok, s.get("stopped")
    assert s["sites_reached"] == s["sites_planned"] == 2
    assert s["ground"]["site_order"] == ["S1", "S6"] and not s["ground"]["refused"]
    assert s["ground"]["qualification"]["qualified"] == s["ground"]["qualification"]["routines"]
    # the rover flew the ground's uplinked path to each site (re-planning on board only after a recovery)
    assert s["legs"]["flown_on_ground_path"] == ["S1", "S6"]
    assert all(leg["flown_by"] == "uplinked ground path" for leg in s["legs"]["ground_vs_onboard"])
    # the injected PTU offset was handled by the operator strategy, over the link
    assert s["faults_injected"] == s["faults_handled"] == 1
    assert s["faults"][0]["handled_by"] == "ask_operator"
    # the report holds the summary, the timeline, the ground products and the run's files
    for name in ("summary.json", "timeline.png", "ground/DEM.yaml", "ground/telemetry.sqlite.gz",
                 "run/summary.json", "run/telemetry.sqlite", "run/trajectory.png"):
        assert (folder / "report" / name).is_file(), name
    assert json.loads((folder / "report" / "summary.json").read_text())["sites_reached"] == 2
    assert s["telemetry_file"]["byte_identical"]


def test_the_dem_comes_from_the_panorama_and_says_so(sol):
    s = sol.summary
    assert s["dem_path"].startswith("panorama"), s["ground"]["dem"]
    assert "coverage" in s["ground"]["dem"] and 0.3 < s["ground"]["dem_coverage"] < 1.0
    assert s["ground"]["calibration"].startswith("calibrated from the panorama")
    # the calibration brings the cameras' orientation closer to the disturbed head's, and the
    # DEM lies on the simulated terrain to centimetres (both checked against the simulation's truth)
    hv = s["ground"]["head_vs_truth"]
    assert hv["calibrated_median_deg"] < 0.5 * hv["nominal_median_deg"], hv
    dv = s["ground"]["dem_vs_truth"]
    assert dv["cells"] > 500 and dv["median_abs_m"] < 0.02, dv


def test_the_operator_answer_comes_back_after_a_round_trip(sol):
    (ex,) = sol.summary["operator_exchanges"]
    assert ex["hypothesis"] == "ptu_offset" and ex["answer"]["action"] == "correct_pan_slip"
    assert ex["received_on_ground_s"] >= ex["asked_mars_s"] + DELAY_S
    assert ex["answered_on_mars_s"] >= ex["asked_mars_s"] + 2 * DELAY_S
    assert ex["answered_on_mars_s"] >= ex["received_on_ground_s"] + DELAY_S
    # the answer leaves the ground after the operator's response time (the default 300 s) and the
    # ground's computation; the round trip is those parts and the link's
    assert ex["operator_s"] == 300.0 and ex["ground_computation_s"] >= 0.0
    assert ex["answered_on_mars_s"] >= ex["received_on_ground_s"] + 300.0 + DELAY_S
    assert ex["link_s"] == pytest.approx(ex["round_trip_s"] - 300.0 - ex["ground_computation_s"]
                                         - ex["image_downlink_s"], abs=1e-3)
    assert ex["link_s"] >= 2 * DELAY_S


def test_the_ground_learns_of_every_event_no_sooner_than_a_light_time_later(sol):
    down = [e for e in sol.timeline if e.direction == "down"]
    kinds = {e.category for e in down}
    assert {"site reached", "fault", "operator", "housekeeping", "panorama file", "telemetry file"} <= kinds
    for e in down:
        assert e.ground_s >= e.mars_s + DELAY_S - 1e-6, e
    for e in (e for e in sol.timeline if e.direction == "up"):
        assert e.mars_s >= e.ground_s + DELAY_S - 1e-6, e
    # what happened between two passes came down only after the next pass began
    held = [e for e in down if GAP[0] <= e.mars_s < GAP[1]]
    assert held and all(e.ground_s >= GAP[1] + DELAY_S for e in held)
    # the run's events reach the ground within the run's span + a light time (nothing invented)
    run = sol.summary["run"]
    # (a report the lossy link dropped is in the timeline as lost, not down)
    sites = [e for e in sol.timeline if e.category == "site reached" and e.direction in ("down", "lost")]
    assert len(sites) == 2 and all(run["t0_mars_s"] <= e.mars_s <= run["t0_mars_s"] + run["sim_time_s"]
                                   for e in sites)
    assert any(e.direction == "down" for e in sites)


def test_bytes_up_and_down_agree_with_the_link(sol):
    s = sol.summary
    b = s["bytes"]
    assert s["bytes_up"] > 0 and s["bytes_down"] > 0
    for d in ("up", "down"):
        assert b[d]["bytes"] == sum(b[d]["bytes_by_kind"].values()) == b[d]["link_stats"]["bytes_sent"]
        assert b[d]["frames"] == b[d]["link_stats"]["frames_sent"]
        assert b[d]["bytes_delivered"] <= b[d]["bytes"]
    # the panorama bundle went down whole at least once; the compound task went up
    assert b["down"]["bytes_by_kind"]["file data (CFDP)"] > s["panorama"]["bundle_bytes"]
    assert b["up"]["bytes_by_kind"]["compound task (PUS 130,1)"] > 0
    assert b["up"]["bytes_by_kind"]["operator answer (PUS 131,2)"] > 0


def test_an_unqualified_compound_task_is_refused_and_nothing_runs(sol, folder):
    # the same mission (its qualification records stand and are reused) with a compound task
    # that gives up before its 0.5 m drive can end: it fails even the nominal scenario, so it may
    # not go up
    text = (folder / "sol.yaml").read_text()
    text = text.replace("plan:\n", "routines:\n  - {name: hasty_push, level: compound_task, tree: {timeout: "
                        "{seconds: 20, child: {translate: {distance_m: 0.5}}}}}\n\nplan:\n", 1)
    text = re.sub(r"  - excursion: \{sites: \[S1, S6\]\}.*\n", "  - hasty_push: null\n", text)
    text = text.replace("method: seed_ncc_dp", "method: true_dem")  # the terrain is not what is tested here
    (folder / "sol.yaml").write_text(text)
    result = _sol(folder / "sol.yaml", None)
    s = result.summary
    assert not result.ok and result.run is None
    assert [r["task"] for r in s["ground"]["refused"]] == ["hasty_push"]
    assert "hasty_push" in s["ground"]["unqualified"]
    assert s["ground"]["qualification"]["reused"] >= 1  # the standing records were reused
    assert s["bytes"]["up"]["bytes_by_kind"].get("compound task (PUS 130,1)", 0) == 0
    assert s["sites_reached"] == 0 and "uplink" not in s


def _cli(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("edit, words", [
    (("delay_s: 300", "delay_s: 3000"), ["operations.link.delay_s", "at most 1200"]),
    (("capture_s: 30", "capture_secs: 30"), ["unknown key 'capture_secs'"]),
    (("method: seed_ncc_dp", "method: nonsense"), ["operations.terrain.method", "nonsense"]),
    (("tilt_deg: [-46, -32]", "tilt_deg: [-46]"), ["2 rings need 2 tilts"]),
    (("{start_s: 7100, end_s: 40000}", "{start_s: 100, end_s: 40000}"), ["operations.link.contacts", "time order"]),
])
def test_a_bad_operations_section_is_one_located_line_and_exit_2(edit, words, folder, capsys):
    bad = folder / "bad.yaml"
    text = small_variant((ROOT / "missions" / "sol_ops.yaml").read_text())
    assert edit[0] in text
    bad.write_text(text.replace(edit[0], edit[1]))
    code, out, err = _cli(["sol-ops", str(bad), "--quiet"], capsys)
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and re.match(rf"{re.escape(str(bad))}:\d+:\d+: ", lines[0]), err
    for w in words:
        assert w in lines[0], lines[0]


def test_ground_time_is_the_measured_computation_scaled_plus_the_review():
    from nkauto.mission.model import OperationsModel
    from nkauto.ops.scenario import ground_time_s

    timings = {"calibration": 40.0, "dem": 20.0, "planning": 5.0, "qualification": 15.0}
    measured = ground_time_s(OperationsModel(ground_computer_factor=2.0, ground_review_s=600.0), timings)
    assert measured["computation_wall_s"] == 80.0 and measured["charged_s"] == 2.0 * 80.0 + 600.0
    fixed = ground_time_s(OperationsModel(ground_processing_s=3600.0), timings)
    assert fixed["charged_s"] == 3600.0 and fixed["computation_s"] == 80.0   # measured, but not charged


def test_the_sol_charges_the_ground_time_it_took(sol):
    gt = sol.summary["ground"]["time_s"]
    assert gt["charged_s"] == 3600.0 and gt["computation_wall_s"] == pytest.approx(
        sum(sol.summary["ground"]["wall_s"].values()), abs=0.05)
    # the uplink left no sooner than the ground time after the panorama came down
    assert sol.summary["panorama"]["on_ground_s"] + gt["charged_s"] <= sol.summary["run"]["t0_mars_s"]
