"""The replay viewer: what telemetry records for it, the page's data, the command, the server and
the page itself in headless Chromium.

The browser tests need Debian's chromium and chromedriver (``apt-get install chromium
chromium-driver``) and skip, saying so, where they are absent; Selenium is given both paths, so
Selenium Manager never runs. ``NKAUTO_REPLAY_SCREENSHOT=FILE.png`` runs the demo mission, opens
its replay and saves a screenshot (``docs/img/replay.png`` is made so).
"""
from __future__ import annotations

import json
import os
import re
import shutil
import sqlite3
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from test_mission_ui import _chrome, _save_screenshot  # the same headless Chromium, no download

from nkauto.cli import main as nkauto_main
from nkauto.host import create_host
from nkauto.mission import load_mission
from nkauto.report import (
    TelemetryWriter,
    read_blackboard,
    read_events,
    read_feedback,
    read_meta,
    read_ticks,
    read_transitions,
)
from nkauto.report.replay import make_replay_server, replay_data, replay_html, write_replay
from nkauto.report.telemetry import value_summary
from nkauto.run.dry_run import DryRun
from nkauto.run.prepare import prepare
from nkauto.tree.blackboard import RunBlackboard

ROOT = Path(__file__).resolve().parent.parent

# a small generated world (as tests/test_faults.py's), 1 m to drive at 1 Hz: about 250 ticks.
# The selector first runs a blind drive under a 5 s timeout, so a node gets a feedback message
# ("timed out after 5 s") and the selector moves on to the site.
MISSION = """
nkauto: 1
name: replay_test
seed: 1
world:
  terrain:
    generate: {size_m: [8, 8], resolution_m: 0.1, relief_m: 0.0}
  lander: {position_m: [-2, 0], radius_m: 0.5, tether_anchor_m: [-1.5, 0]}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [-1.0, 0.0], heading_deg: 0}}
  tether: {budget_m: 30}
control: {rate_hz: 1, on_track_margin_m: 0.05, off_track_margin_m: 0.2, tolerance_m: 0.04, time_limit_s: 900}
plugins:
  rover: pymunk_world
  localiser: truth_noise
  planner: straight_line
  options: {truth_noise: {sigma_m: 0.002, sigma_deg: 0.2}, straight_line: {max_segment_m: 5}}
sites:
  GOAL: {position_m: [0.0, 0.0]}
routines:
  - name: follow_segment
    level: piloting
    tree: {sequence: [face_segment_end, {track_segment: {stall_s: 60}}]}
  - name: reach_site
    level: task
    params: {site: site}
    tree:
      sequence: [localise, {plan_path: {site: $site}}, {for_each_segment: follow_segment},
                 {check_at_site: {site: $site}}]
  - name: drive_blind
    level: actuation
    tree: {sequence: [{set_tracks: {left_m_s: 0.005, right_m_s: 0.005}}, {wait: {seconds: 200}}, stop_tracks]}
  - name: blind_then_go
    level: compound_task
    params: {site: site}
    tree: {selector: [{timeout: {seconds: 5, child: drive_blind}}, {reach_site: {site: $site}}]}
plan:
  - blind_then_go: {site: GOAL}
"""
TIMEOUT_PATH = "mission replay_test/blind_then_go(site=GOAL)/timeout 5 s"


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory) -> Path:
    """A dry run of MISSION through the command line, with --report."""
    base = tmp_path_factory.mktemp("replay")
    (base / "m.yaml").write_text(MISSION)
    assert nkauto_main(["dry-run", str(base / "m.yaml"), "--report", str(base / "report"), "-q"]) == 0
    return base / "report"


def _statuses_at(transitions, tick: int) -> dict[str, str]:
    """Each node's last status at or before ``tick``, straight from the transitions table."""
    out: dict[str, str] = {}
    for t, _t_s, path, _old, new in transitions:
        if t <= tick:
            out[path] = new
    return out


def _row(ticks, tick: int) -> int:
    (at,) = np.nonzero(ticks["tick"] == tick)
    return int(at[0])


# ------------------------------------------------------------------------------ recording


def test_blackboard_changes_are_new_objects_additions_and_removals():
    board = RunBlackboard()
    store = __import__("py_trees").blackboard.Blackboard.storage
    try:
        fix = object()
        store[board.absolute("nav/fix")] = fix
        store[board.absolute("nav/goal")] = "A"
        assert board.changes() == ([("nav/fix", fix), ("nav/goal", "A")], [])
        assert board.changes() == ([], [])          # nothing new: nothing reported
        again = object()
        store[board.absolute("nav/fix")] = again    # another object under the same key
        del store[board.absolute("nav/goal")]
        assert board.changes() == ([("nav/fix", again)], ["nav/goal"])
    finally:
        board.close()


def test_value_summary_is_short_and_never_formats_a_big_array():
    assert value_summary(np.float64(0.123456789)) == "0.1235"
    assert value_summary({"grid": np.zeros((2000, 2000))}) == "{'grid': array(shape=(2000, 2000), dtype=float64)}"
    text = value_summary(list(range(1000)))
    assert text.startswith("[0, 1, 2, 3, 4, 5, \u2026 1000 items") and len(text) <= 160
    assert len(value_summary("x" * 10_000)) == 160


def test_telemetry_holds_the_live_feedback_and_blackboard_at_every_tick(tmp_path):
    """A run whose every tick is compared with what telemetry says of that tick: the blackboard's
    values, every node's feedback message and (where a node holds a status) its status."""
    (tmp_path / "m.yaml").write_text(MISSION)
    mission = load_mission(tmp_path / "m.yaml")
    live: dict[int, tuple[dict[str, str], dict[str, str], dict[str, str]]] = {}

    def on_tick(run: DryRun) -> None:
        board = {k: value_summary(v) for k, v in run.ctx.blackboard.keys().items()}
        feedback = {run.paths[id(n)]: n.feedback_message for n in run.nodes}
        status = {run.paths[id(n)]: n.status.value for n in run.nodes}
        live[run.tick_count] = (board, feedback, status)

    db = tmp_path / "telemetry.sqlite"
    with TelemetryWriter(db, batch_size=7) as telemetry:
        DryRun(prepare(mission, create_host(), []), telemetry=telemetry, on_tick=on_tick).run()
    ticks, transitions = read_ticks(db), read_transitions(db)
    feedback, board = read_feedback(db), read_blackboard(db)
    assert sorted(live) == ticks["tick"].tolist()
    assert read_meta(db)["telemetry_schema"] == "2"
    assert ("timed out after 5 s" in {m for *_, m in feedback}) and len(board) < 4 * len(live)
    for tick, (live_board, live_feedback, live_status) in live.items():
        recorded_board: dict[str, str | None] = {}
        for t, _t_s, key, value in board:
            if t <= tick:
                recorded_board[key] = value
        assert {k: v for k, v in recorded_board.items() if v is not None} == live_board, tick
        recorded_feedback = {p: "" for p in live_feedback}
        for t, _t_s, path, message in feedback:
            if t <= tick:
                recorded_feedback[path] = message
        assert recorded_feedback == live_feedback, tick
        recorded = _statuses_at(transitions, tick)   # resets (a parent's stop() -> INVALID) included
        assert {p: recorded.get(p, "INVALID") for p in live_status} == live_status, tick
    assert any(new == "INVALID" for *_, new in transitions)


# ------------------------------------------------------------------------------ the page's data


def test_thinned_frames_keep_every_status_change_and_show_the_same_state(report_dir):
    db = report_dir / "telemetry.sqlite"
    ticks, transitions = read_ticks(db), read_transitions(db)
    full = replay_data(report_dir)
    thin = replay_data(report_dir, max_frames=60)
    assert len(full["frames"]["tick"]) == len(ticks["tick"]) and not any("thinned" in n for n in full["notes"])
    frames = thin["frames"]["tick"]
    change_ticks = {t for t, *_ in transitions}
    assert len(frames) <= 60 and change_ticks <= set(frames) and len(change_ticks) < 60
    assert frames[0] == ticks["tick"][0] and frames[-1] == ticks["tick"][-1]
    assert any(n.startswith(f"thinned: {len(frames)} of {len(ticks['tick'])} ticks shown") for n in thin["notes"])
    assert len(thin["trans"]) <= len(full["trans"])
    paths = [n[0] for n in thin["nodes"]]
    for i, tick in enumerate(frames):   # what the page shows at each kept frame is exact
        shown = {}
        for t, node, code in thin["trans"]:
            if t <= tick:
                shown[paths[node]] = code
        expect = {p: s[0] for p, s in _statuses_at(transitions, tick).items()}
        assert shown == expect, tick
        row = _row(ticks, tick)
        assert thin["frames"]["x"][i] == pytest.approx(ticks["x"][row], abs=5e-5)


def test_old_telemetry_without_the_new_tables_still_replays_and_says_what_is_missing(tmp_path):
    """A schema-1 file (no feedback/blackboard tables, no outline, transitions numbered one tick
    early) with a node whose name is markup."""
    report = tmp_path / "old"
    report.mkdir()
    db = report / "telemetry.sqlite"
    evil = "mission/<%2Fscript><script>alert(1)<%2Fscript>"   # a node path: '/' in a name is %2F
    with TelemetryWriter(db) as tw:
        for k in range(1, 6):
            tw.write({"tick": k, "t_s": float(k - 1), "x": 0.1 * k, "y": -0.2, "yaw": 0.0, "tree_status": "RUNNING"})
        tw.transition(0, 0.0, "mission", "INVALID", "RUNNING")    # happened in the tick of row 1
        tw.transition(2, 2.0, evil, "INVALID", "SUCCESS")         # ... of row 3
        tw.event(3.5, "fault", "wheel slip")
    conn = sqlite3.connect(db)
    conn.executescript("DROP TABLE feedback; DROP TABLE blackboard; DELETE FROM meta;")
    conn.commit()
    conn.close()
    data = replay_data(report)
    assert data["schema"] == 1 and data["feedback"] is None and data["board"] is None and data["map"] is None
    notes = " ".join(data["notes"])
    for missing in ("no feedback table", "no blackboard table", "no map outline", "no tree outline", "no summary.json"):
        assert missing in notes
    paths = [n[0] for n in data["nodes"]]
    assert paths == ["mission", evil]
    assert [[t, paths[n], s] for t, n, s in data["trans"]] == [[1, "mission", "R"], [3, evil, "S"]]
    assert data["events"] == [[4, 3.5, "fault", "wheel slip"]]   # t = 3.5 s: in the tick that began at 3 s
    page = replay_html(data)
    assert "<script>alert" not in page and page.count("</script>") == 2
    blob = page.split('id="replay-data">', 1)[1].split("</script>", 1)[0]
    assert json.loads(blob)["nodes"][1][0] == evil


# ------------------------------------------------------------------------------ the command


@pytest.mark.parametrize("case", ["missing", "file", "no telemetry", "corrupt", "not telemetry"])
def test_a_bad_report_dir_is_one_line_and_exit_2(tmp_path, capsys, case):
    target = tmp_path / "r"
    if case == "file":
        target.write_text("x")
    elif case != "missing":
        target.mkdir()
        if case == "corrupt":
            (target / "telemetry.sqlite").write_bytes(b"this is not a database, it is text" * 100)
        elif case == "not telemetry":
            sqlite3.connect(target / "telemetry.sqlite").execute("CREATE TABLE t (a)").connection.close()
    capsys.readouterr()
    assert nkauto_main(["replay", str(target)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and str(target) in err and "Traceback" not in err
    expect = {"missing": "no such directory", "file": "not a directory", "no telemetry": "no telemetry.sqlite",
              "corrupt": "not readable as telemetry", "not telemetry": "no ticks, transitions, events, meta table"}
    assert expect[case] in err
    assert not (tmp_path / "r" / "replay.html").exists() if target.is_dir() else True


def test_replay_command_writes_the_page_where_asked(report_dir, tmp_path, capsys):
    out = tmp_path / "page" / "r.html"
    out.parent.mkdir()
    assert nkauto_main(["replay", str(report_dir), "-o", str(out), "--max-frames", "40"]) == 0
    said = capsys.readouterr().out
    ticks = len(read_ticks(report_dir / "telemetry.sqlite")["tick"])
    assert f"wrote {out} (40 frames of {ticks} ticks" in said and "note: thinned" in said
    page = out.read_text()
    assert "http://" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "").replace(
        '"http://www.w3.org/2000/svg"', "")   # nothing fetched from anywhere
    assert "<link" not in page and "src=" not in page
    assert not (report_dir / "replay.html").exists()


def test_server_answers_get_only_on_loopback_and_writes_nothing(report_dir, tmp_path):
    page, _ = write_replay(report_dir, tmp_path / "replay.html")
    httpd = make_replay_server(page, 0)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    host, port = httpd.server_address[:2]
    url = f"http://127.0.0.1:{port}/"
    try:
        assert host == "127.0.0.1"
        with urllib.request.urlopen(url) as r:
            assert r.status == 200 and r.read() == page.read_bytes()
        with urllib.request.urlopen(url + "replay.html") as r:
            assert r.read() == page.read_bytes()
        for req, code in [(urllib.request.Request(url + "telemetry.sqlite"), 404),
                          (urllib.request.Request(url + "../summary.json"), 404),
                          (urllib.request.Request(url, data=b"x", method="POST"), 501),
                          (urllib.request.Request(url, method="PUT"), 501),
                          (urllib.request.Request(url, headers={"Host": "evil.example:80"}), 403)]:
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(req)
            assert err.value.code == code
    finally:
        httpd.shutdown()
        httpd.server_close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay.html"]


# ------------------------------------------------------------------------------ in headless Chromium


def _open(driver, page: Path) -> None:
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(page.as_uri())
    WebDriverWait(driver, 20).until(lambda d: d.execute_script("return document.body.dataset.ready") == "1")


def _slide_to(driver, frame: int) -> None:
    driver.execute_script("const s = document.getElementById('slider'); s.value = arguments[0];"
                          "s.dispatchEvent(new Event('input'));", frame)


def _shown(driver) -> dict:
    return driver.execute_script("""
        const r = document.getElementById('rover'), o = document.getElementById('readout');
        const nodes = {};
        for (const n of document.querySelectorAll('.node'))
            nodes[n.dataset.path] = [n.dataset.status, n.dataset.feedback || ''];
        return {tick: Number(o.dataset.tick), x: Number(r.dataset.x), y: Number(r.dataset.y),
                transform: r.getAttribute('transform'), nodes: nodes,
                board: Object.fromEntries([...document.querySelectorAll('#board tr[data-key]')].map(
                    t => [t.dataset.key, t.querySelector('td.v').textContent])),
                events: document.querySelectorAll('#events li:not(.empty)').length};""")


def test_page_in_chromium_shows_telemetry_at_three_ticks(report_dir, tmp_path):
    db = report_dir / "telemetry.sqlite"
    ticks, transitions, feedback = read_ticks(db), read_transitions(db), read_feedback(db)
    events, board = read_events(db), read_blackboard(db)
    seen_board: set[str] = set()
    page, data = write_replay(report_dir, tmp_path / "replay.html")
    frames = data["frames"]["tick"]
    timeout_tick = next(t for t, _, p, m in feedback if p == TIMEOUT_PATH and m)
    # before the blind drive timed out, the tick it did, and the last one
    chosen = [3, timeout_tick, frames[-1]]
    driver = _chrome()
    try:
        _open(driver, page)
        assert driver.get_log("browser") == []
        for tick in chosen:
            _slide_to(driver, frames.index(tick))
            shown = _shown(driver)
            row = _row(ticks, tick)
            assert shown["tick"] == tick
            assert shown["x"] == pytest.approx(ticks["x"][row], abs=5e-5)
            assert shown["y"] == pytest.approx(ticks["y"][row], abs=5e-5)
            drawn = re.match(r"translate\((\S+) (\S+)\)", shown["transform"])   # SVG y points down
            assert drawn and (float(drawn[1]), -float(drawn[2])) == pytest.approx((ticks["x"][row], ticks["y"][row]),
                                                                                  abs=5e-5)
            expect = _statuses_at(transitions, tick)
            for path, (status, _) in shown["nodes"].items():
                assert status == expect.get(path, "INVALID"), (tick, path)
            assert len(expect) >= 5
            message = shown["nodes"][TIMEOUT_PATH][1]
            assert message == ("timed out after 5 s" if tick >= timeout_tick else ""), tick
            t_row = ticks["t_s"]
            assert shown["events"] == sum(1 for t_s, *_ in events if np.searchsorted(t_row, t_s, "right") - 1 <= row)
            board_now: dict[str, str | None] = {}
            for t, _t_s, key, value in board:
                if t <= tick:
                    board_now[key] = value
            assert shown["board"] == {k: v for k, v in board_now.items() if v is not None}, tick
            seen_board |= set(shown["board"])
        assert "nav/fix" in seen_board
        # the last tick: the site was reached and the root succeeded
        assert shown["nodes"]["mission replay_test"][0] == "SUCCESS"
        assert driver.find_element("css selector", ".site[data-site='GOAL']").get_attribute("data-reached") == "1"
        # step back and play: the buttons move the frame
        driver.find_element("id", "back").click()
        assert _shown(driver)["tick"] == frames[-2]
        _slide_to(driver, 0)
        driver.find_element("id", "play").click()
        from selenium.webdriver.support.ui import WebDriverWait

        WebDriverWait(driver, 10).until(lambda d: _shown(d)["tick"] >= frames[10])
        driver.find_element("id", "play").click()   # pause
        paused = _shown(driver)["tick"]
        driver.execute_script("return new Promise(r => setTimeout(r, 300))")
        assert _shown(driver)["tick"] == paused
    finally:
        driver.quit()


@pytest.mark.skipif(not os.environ.get("NKAUTO_REPLAY_SCREENSHOT"), reason="set NKAUTO_REPLAY_SCREENSHOT=FILE.png")
def test_screenshot_of_the_demo_replay(tmp_path):
    """The demo mission's replay, as docs/img/replay.png shows it (seed 7, near the middle of the run)."""
    shutil.copytree(ROOT / "missions", tmp_path / "missions")
    report = tmp_path / "demo"
    nkauto_main(["dry-run", str(tmp_path / "missions" / "demo.yaml"), "--seed", "7", "--report", str(report), "-q"])
    page, data = write_replay(report)
    driver = _chrome()
    try:
        _open(driver, page)
        _slide_to(driver, int(len(data["frames"]["tick"]) * 0.62))
        _save_screenshot(driver, os.environ["NKAUTO_REPLAY_SCREENSHOT"])
    finally:
        driver.quit()
