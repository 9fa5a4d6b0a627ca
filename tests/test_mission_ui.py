"""The Mission Interface: the round-trip site editor, the HTTP API and the page in headless Chromium.

The browser test needs Debian's chromium and chromedriver (``apt-get install chromium
chromium-driver``); it skips, saying so, where they are absent. Selenium is given both paths, so
Selenium Manager never runs (nothing is downloaded). Set ``NKAUTO_UI_SCREENSHOT=FILE.png`` to
save the page's screenshot (``docs/img/mission_ui.png`` is made so).
"""
from __future__ import annotations

import json
import os
import shutil
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from nkauto.cli import main as nkauto_main
from nkauto.errors import UserError
from nkauto.mission import load_mission
from nkauto.mission_ui.editor import (
    SiteEdit,
    check_sites,
    read_sites,
    save_sites,
    split_comment,
)

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")

COMMENTED = """\
# edit_me: a mission whose comments must survive the Mission Interface
nkauto: 1
name: edit_me   # the name
include: [nkauto:standard]

world:
  terrain:
    generate: {size_m: [8, 8], resolution_m: 0.1}   # small and fast
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  rover: {start: {position_m: [0.9, 0], heading_deg: 0}}
  imaging_head: {height_m: 1.5}
  tether: {budget_m: 20}

plugins:
  rover: pymunk_world
  localiser: truth_noise
  planner: straight_line

sites:   # where the scientists want to go
  # the first site
  A: {position_m: [2, 1], priority: 1, comment: "basalt"}   # keep me
  B:
    position_m: [3, -1]   # measured on sol 2
    priority: 2

  # between B and C
  C: {position_m: [-2, 2]}

plan:
  - excursion: {sites: [A, B]}   # C is not in the plan
# trailing comment
"""


def _comments(text: str) -> list[str]:
    return [c for c in (split_comment(line)[1] for line in text.splitlines()) if c]


@pytest.fixture
def commented(tmp_path) -> Path:
    p = tmp_path / "edit_me.yaml"
    p.write_text(COMMENTED)
    return p


@pytest.fixture
def demo(tmp_path) -> Path:
    """missions/demo.yaml with what it needs (its library, terrain and head calibration) in a scratch directory."""
    shutil.copytree(ROOT / "missions" / "calibration", tmp_path / "calibration")
    (tmp_path / "terrain").mkdir()
    shutil.copy(ROOT / "missions" / "terrain" / "demo.npy", tmp_path / "terrain")
    for name in ("demo_ground.yaml", "demo_ground_heights.npy"):   # the ground's DEM it plans on
        shutil.copy(ROOT / "missions" / "terrain" / name, tmp_path / "terrain")
    shutil.copy(ROOT / "missions" / "demo.yaml", tmp_path / "demo.yaml")
    return tmp_path / "demo.yaml"


# ------------------------------------------------------------------------------ the editor


def test_split_comment_ignores_hashes_in_quotes_and_words():
    assert split_comment('  A: {comment: "a # b"}   # real\n') == ('  A: {comment: "a # b"}   ', "# real")
    assert split_comment("  A: {comment: 'it''s # no'}") == ("  A: {comment: 'it''s # no'}", "")
    assert split_comment("  A: {comment: C#sharp}") == ("  A: {comment: C#sharp}", "")
    assert split_comment("# whole line") == ("", "# whole line")


def test_round_trip_edit_keeps_comments_layout_and_validates(commented):
    before = commented.read_text()
    sites = {s.name: s for s in read_sites(commented)}
    assert list(sites) == ["A", "B", "C"] and sites["B"].position_m == (3.0, -1.0) and sites["B"].priority == 2
    sites["B"].position_m = (3.25, -1.5)  # move
    sites["A"].comment = "basalt, vesicular"  # edit
    del sites["C"]  # remove (not in the plan)
    new = list(sites.values()) + [SiteEdit("D", (-1.2345, -2.5), 3, "rock: dark # not a comment")]  # add
    res = save_sites(commented, new)
    assert res.written and res.added == ["D"] and sorted(res.changed) == ["A", "B"] and res.removed == ["C"]
    after = commented.read_text()

    # every comment is still there (the removed site C had none of its own)
    for c in _comments(before):
        assert c in after, c
    assert "# not a comment" not in _comments(after)  # inside the quoted comment, not a YAML comment
    # everything outside the sites mapping is byte-identical
    head, tail = before.split("sites:", 1)[0], before[before.index("\nplan:"):]
    assert after.startswith(head) and after.endswith(tail)
    assert "  A: {position_m: [2.0, 1.0], priority: 1, comment: basalt, vesicular}   # keep me\n" not in after
    assert "# keep me" in after.splitlines()[after.splitlines().index(
        next(l for l in after.splitlines() if l.startswith("  A:")))]  # the key line keeps its comment
    # the file validates and holds the edit
    m = load_mission(commented)
    assert {n: (s.position_m, s.priority, s.comment) for n, s in m.sites.items()} == {
        "A": ((2.0, 1.0), 1, "basalt, vesicular"), "B": ((3.25, -1.5), 2, ""),
        "D": ((-1.234, -2.5), 3, "rock: dark # not a comment")}
    assert nkauto_main(["validate", str(commented)]) == 0

    # an unchanged site keeps its lines byte for byte on the next edit
    a_line = next(l for l in after.splitlines(keepends=True) if l.startswith("  A:"))
    again = read_sites(commented)
    again[-1].priority = 1
    save_sites(commented, again)
    assert a_line in commented.read_text()


def test_no_change_writes_nothing(commented):
    before = commented.read_bytes()
    os.utime(commented, (1_000_000, 1_000_000))
    res = save_sites(commented, read_sites(commented))
    assert not res.written and res.added == res.changed == res.removed == []
    assert commented.read_bytes() == before and commented.stat().st_mtime == 1_000_000


@pytest.mark.parametrize("edit, message", [
    (lambda s: [x for x in s if x.name != "A"], "unknown site 'A'"),  # the plan still names it
    (lambda s: s + [SiteEdit("far", (40.0, 0.0))], "outside the terrain"),
    (lambda s: s + [SiteEdit("onlander", (0.1, 0.1))], "inside the lander"),
])
def test_invalid_edit_writes_nothing(commented, edit, message):
    before = commented.read_bytes()
    with pytest.raises(UserError) as err:
        save_sites(commented, edit(read_sites(commented)))
    assert message in str(err.value) and "nothing written" in str(err.value)
    assert str(commented) in str(err.value)  # the error names the mission file, not a temp file
    assert commented.read_bytes() == before
    assert sorted(p.name for p in commented.parent.iterdir()) == ["edit_me.yaml"]  # no temp file left


def test_flow_style_sites_mapping_is_rewritten_in_block_style(commented):
    text = COMMENTED.split("sites:")[0] + (
        "sites: {A: {position_m: [2, 1]},   # inline\n"
        "        B: {position_m: [3, -1], priority: 2}}\n"
        "plan:\n  - excursion: {sites: [A, B]}\n")
    commented.write_text(text)
    save_sites(commented, read_sites(commented) + [SiteEdit("E", (1.5, 2.5), 2, "new")])
    after = commented.read_text()
    assert "# inline" in after and after.startswith(COMMENTED.split("sites:")[0])
    assert list(load_mission(commented).sites) == ["A", "B", "E"]


def test_quantities_and_precision_of_untouched_sites_survive(commented):
    text = COMMENTED.replace("C: {position_m: [-2, 2]}", "C: {position_m: [-200 cm, 2.00049]}")
    commented.write_text(text)
    sites = read_sites(commented)
    assert sites[2].position_m == (-2.0, 2.00049)
    sites[0].priority = 3  # edit A only
    save_sites(commented, sites)
    assert "  C: {position_m: [-200 cm, 2.00049]}\n" in commented.read_text()


def test_removing_every_site_leaves_an_empty_mapping(commented):
    from nkauto.mission_ui.editor import render

    out, report = render(COMMENTED, [])
    assert "sites: {} # where the scientists want to go\n" in out and report["removed"] == ["A", "B", "C"]
    from ruamel.yaml import YAML

    assert YAML(typ="safe").load(out)["sites"] == {}
    for c in _comments(COMMENTED):  # the mapping is rewritten: its comments stay as comment lines
        assert c in out, c


def test_check_sites_rejects_malformed_input():
    ok = check_sites([{"name": "S01", "position_m": [1, 2.00049], "priority": 2, "comment": "x"}])
    assert ok[0].position_m == (1.0, 2.00049) and ok[0].priority == 2  # rounded to mm only when written
    for bad, msg in [
        ({"sites": []}, "expected a list"),
        ([{"name": "1A", "position_m": [1, 2]}], "site name '1A'"),
        ([{"name": "A", "position_m": [1, 2]}, {"name": "A", "position_m": [2, 2]}], "used twice"),
        ([{"name": "A", "position_m": [1, float("nan")]}], "finite"),
        ([{"name": "A", "position_m": [1]}], "position_m"),
        ([{"name": "A", "position_m": [1, 2], "priority": True}], "priority must be an integer"),
        ([{"name": "A", "position_m": [1, 2], "comment": "two\nlines"}], "one line"),
        ([{"name": "A", "position_m": [1, 2], "colour": "red"}], "unknown field"),
    ]:
        with pytest.raises(UserError, match=msg):
            check_sites(bad)


# ------------------------------------------------------------------------------ the server


class Served(NamedTuple):
    url: str
    demo: Path
    token: str


def _serve(session, **kw):
    """``session``'s server on a free port, running in a thread (stop it with :func:`_stop`)."""
    from nkauto.mission_ui.server import make_server

    httpd = make_server(session, 0, **kw)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    return httpd


def _stop(httpd) -> None:
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture
def served(demo):
    from nkauto.mission_ui.server import Session

    httpd = _serve(Session(demo))
    yield httpd
    _stop(httpd)


@pytest.fixture
def server(served) -> Served:
    from nkauto.mission_ui.server import url_of

    return Served(url_of(served), served.session.path, served.token)


def _request(url: str, body=None, ctype="application/json", headers=None, token=None):
    """(status, body) of a GET, or of a POST when ``body`` is given (with ``token`` as X-NKAuto-Token)."""
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, headers={**({"Content-Type": ctype} if data else {}),
                                                          **({"X-NKAuto-Token": token} if token else {}),
                                                          **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def test_api_mission_terrain_plan(server):
    import cv2

    url, demo, token = server
    code, body = _request(url + "api/mission")
    m = json.loads(body)
    assert code == 200 and [s["name"] for s in m["sites"]] == ["A", "B", "C"]
    assert m["tether"] == {"anchor_m": [0.5, 0.0], "budget_m": 30.0}
    assert {r["kind"] for r in m["references"]} == {"lander", "anchor", "imaging_head", "rover_start"}
    # the map is the ground's DEM (ground.dem), not the simulated terrain (-6..5.95 m)
    assert m["extent"] == pytest.approx([-1.0, 5.0, -3.5, 3.5]) and len(m["rocks"]) == 3

    code, png = _request(url + "api/terrain.png?texture=0")
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert code == 200 and img.shape[:2] == (m["image_px"][1], m["image_px"][0])
    # the rock at (2.2, -0.2) is red on the ROG overlay, open ground at (4, 2.5) is not
    def px(x, y):
        (x0, x1, y0, y1), (w, h) = m["extent"], m["image_px"]
        return img[int((y1 - y) / (y1 - y0) * h), int((x - x0) / (x1 - x0) * w)].astype(int)  # BGR
    rock, ground = px(2.2, -0.2), px(4.0, 2.5)
    assert rock[2] - rock[1] > 80 and not ground[2] - ground[1] > 80

    sites = [{"name": "A", "position_m": [2.0, 0.9], "priority": 1}, {"name": "Z", "position_m": [3.5, 2.5]},
             {"name": "R", "position_m": [2.2, -0.2], "priority": 2},   # R sits on a rock: no path
             {"name": "U", "position_m": [-2.0, 2.0], "priority": 2}]   # U: behind the lander, never seen
    code, body = _request(url + "api/plan", {"sites": sites}, token=token)
    p = json.loads(body)
    assert code == 200 and p["order"] == ["A", "Z"] and set(p["skipped"]) == {"R", "U"}
    assert "red" in p["reasons"]["R"] and p["zones"]["U"] == "unseen" and "outside the DEM" in p["reasons"]["U"]
    # the rover's start (0.8, 0) is not seen by the panorama: the tour is still flown from it
    assert p["legs"][0]["polyline"][0] == [0.8, 0.0] and p["legs"][-1]["polyline"][-1] == [3.5, 2.5]
    length = sum(np.hypot(*np.diff(np.array(leg["polyline"]), axis=0).T).sum() for leg in p["legs"])
    assert p["used_m"] == pytest.approx(length, abs=0.01) and p["left_m"] == pytest.approx(30.0 - length, abs=0.01)
    assert p["validated"] is False and p["zones"]["R"] == "red"


def test_api_rejects_malformed_save_with_400_and_writes_nothing(server):
    url, demo, token = server
    before = demo.read_bytes()
    code, body = _request(url + "api/save", {"sites": [{"name": "A", "position_m": "here"}]}, token=token)
    assert code == 400 and "site 'A': position_m must be [x, y]" in json.loads(body)["error"]
    code, body = _request(url + "api/save", b"{not json", token=token)
    assert code == 400 and "not JSON" in json.loads(body)["error"]
    code, body = _request(url + "api/save", {"sites": []}, ctype="text/plain", token=token)
    assert code == 415
    code, body = _request(url + "api/save", {"sites": []}, headers={"Origin": "http://evil.example"}, token=token)
    assert code == 403
    # well-formed, but the plan still names B: 422 with the loader's message
    code, body = _request(url + "api/save", {"sites": [{"name": "A", "position_m": [2.0, 0.9]},
                                                       {"name": "C", "position_m": [1.6, -1.7]}]}, token=token)
    assert code == 422 and "unknown site 'B'" in json.loads(body)["error"]
    assert demo.read_bytes() == before
    # an edit made on another version of the file (changed on disk since the page loaded it)
    version = json.loads(_request(url + "api/mission")[1])["version"]
    demo.write_bytes(before + b"# edited elsewhere\n")
    sites = [{"name": n, "position_m": p} for n, p in (("A", [2.0, 0.9]), ("B", [2.9, -0.6]), ("C", [1.6, -1.7]),
                                                       ("D", [-1.0, -1.0]))]
    code, body = _request(url + "api/save", {"sites": sites, "version": version}, token=token)
    assert code == 409 and "changed since this page loaded it" in json.loads(body)["error"]
    assert demo.read_bytes() == before + b"# edited elsewhere\n"


def _with_site(demo: Path, name: str, xy: list[float]) -> list[dict]:
    """The file's sites as a save request lists them, and one more."""
    return [{"name": s.name, "position_m": list(s.position_m)} for s in read_sites(demo)] + [
        {"name": name, "position_m": xy}]


def test_dns_rebinding_host_is_refused_on_get_and_post(server):
    """A page on attacker.example whose name now resolves to 127.0.0.1 sends its own Host (and
    Origin): nothing is read, nothing written, even with the right token."""
    url, demo, token = server
    port = url.rstrip("/").rsplit(":", 1)[1]
    before = demo.read_bytes()
    evil = f"attacker.example:{port}"
    for path in ("api/mission", "", "api/terrain.png"):
        code, body = _request(url + path, headers={"Host": evil})
        assert code == 403 and "is refused" in json.loads(body)["error"], path
        assert token.encode() not in body and b"sites" not in body
    sites = _with_site(demo, "EVIL", [4.0, 2.5])
    code, body = _request(url + "api/save", {"sites": sites}, token=token,
                          headers={"Host": evil, "Origin": f"http://{evil}"})
    assert code == 403 and "is refused" in json.loads(body)["error"]
    code, body = _request(url + "api/save", {"sites": sites}, token=token,   # the right Host, a foreign Origin
                          headers={"Host": f"localhost:{port}", "Origin": f"http://{evil}"})
    assert code == 403 and "requests from http://attacker.example" in json.loads(body)["error"]
    assert demo.read_bytes() == before
    for host in (f"localhost:{port}", f"[::1]:{port}", f"127.0.0.1:{port}"):  # the server's own names
        assert _request(url + "api/mission", headers={"Host": host})[0] == 200, host


def test_post_without_the_token_is_refused(server):
    url, demo, token = server
    before = demo.read_bytes()
    code, page = _request(url)
    assert code == 200 and f'content="{token}"'.encode() in page   # the page carries it ...
    assert b"X-NKAuto-Token" in page                                # ... and sends it
    sites = _with_site(demo, "S01", [4.0, 2.5])
    for path, body in (("api/save", {"sites": sites}), ("api/plan", {"sites": sites}),
                       ("api/zones", {"points": [[1, 1]]})):
        for bad in (None, "wrong", token[:-1]):
            code, answer = _request(url + path, body, token=bad)
            assert code == 403 and "X-NKAuto-Token" in json.loads(answer)["error"], (path, bad)
    assert demo.read_bytes() == before
    code, answer = _request(url + "api/save", {"sites": sites}, token=token)   # with it: saved
    assert code == 200 and json.loads(answer)["added"] == ["S01"]


def test_two_servers_saving_one_version_lose_no_update(demo, monkeypatch):
    """Two servers on one file, each saving an edit made on the same version: one writes, the
    other gets 409, and the file holds the winner's sites. The first save's validation waits
    for the second request to end (2 s at most): without a lock across servers, the second
    passes its version check meanwhile and both write."""
    import nkauto.run.prepare as prepare_mod
    from nkauto.mission_ui.editor import file_version
    from nkauto.mission_ui.server import Session, url_of

    real = prepare_mod.prepare
    entered: list[str] = []
    one_done = threading.Event()

    def prepare_waiting(*a, **k):
        entered.append(threading.current_thread().name)
        if len(entered) == 1:
            one_done.wait(2.0)
        return real(*a, **k)

    monkeypatch.setattr(prepare_mod, "prepare", prepare_waiting)
    servers = [_serve(Session(demo)), _serve(Session(demo))]
    try:
        version = file_version(demo.read_bytes())
        old = [{"name": s.name, "position_m": list(s.position_m), "priority": s.priority, "comment": s.comment,
                "was": s.name} for s in read_sites(demo)]
        edits = {"S01": [4.0, 2.5], "S02": [3.0, -3.0]}
        results: dict[str, tuple[int, dict]] = {}

        def save(httpd, name):
            body = {"sites": old + [{"name": name, "position_m": edits[name]}], "version": version}
            code, answer = _request(url_of(httpd) + "api/save", body, token=httpd.token)
            results[name] = (code, json.loads(answer))
            one_done.set()

        threads = [threading.Thread(target=save, args=(h, n)) for h, n in zip(servers, edits)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
    finally:
        for h in servers:
            _stop(h)
    codes = sorted(code for code, _ in results.values())
    assert codes == [200, 409], results
    winner = next(n for n, (code, _) in results.items() if code == 200)
    loser = next(n for n in edits if n != winner)
    assert "changed since this page loaded it" in results[loser][1]["error"]
    assert list(load_mission(demo).sites) == ["A", "B", "C", winner]
    assert sorted(p.name for p in demo.parent.iterdir() if p.name.startswith(".")) == []  # no lock or temp file


def _raw(port: int, data: bytes, wait_s: float = 10.0) -> tuple[int, dict]:
    """Send ``data`` on a fresh connection and read the answer: (status, JSON body). The socket's
    own timeout fails the test if the server answers nothing."""
    import socket

    with socket.create_connection(("127.0.0.1", port), timeout=wait_s) as sock:
        sock.sendall(data)
        got = b""
        while chunk := sock.recv(65536):
            got += chunk
    head, _, body = got.partition(b"\r\n\r\n")
    return int(head.split()[1]), json.loads(body)


def _post_bytes(port: int, token: str, body: bytes, length: int | None = None) -> bytes:
    return (f"POST /api/save HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
            f"X-NKAuto-Token: {token}\r\nContent-Length: {len(body) if length is None else length}\r\n\r\n"
            ).encode() + body


def test_hostile_bodies_get_an_error_not_a_hang(demo):
    """100 000-deep nesting, a 5 000-digit integer, a body shorter than its Content-Length, a
    malformed request line: each gets a JSON error (the short body within the read timeout,
    0.5 s here) instead of a crash of the thread or a connection held forever."""
    from nkauto.mission_ui.server import Session

    httpd = _serve(Session(demo), timeout_s=0.5)
    port, token = httpd.server_address[1], httpd.token
    before = demo.read_bytes()
    try:
        code, answer = _raw(port, _post_bytes(port, token, b"[" * 100_000 + b"]" * 100_000))
        assert code == 400 and "nested deeper than 64" in answer["error"]
        code, answer = _raw(port, _post_bytes(port, token, b'{"sites": [], "version": ' + b"7" * 5000 + b"}"))
        assert code == 400 and "number longer than 100" in answer["error"]
        code, answer = _raw(port, _post_bytes(port, token, b'{"sites": NaN}'))
        assert code == 400 and "not JSON" in answer["error"]
        code, answer = _raw(port, _post_bytes(port, token, b'{"sites": []', length=100))
        assert code == 408 and "not received within 0.5 s" in answer["error"]
        code, answer = _raw(port, b"BREW /pot HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        assert code == 501 and answer["ok"] is False
        code, answer = _raw(port, _post_bytes(port, token, b"{}", length=2 << 20))
        assert code == 413
        assert _request(f"http://127.0.0.1:{port}/api/mission")[0] == 200   # still serving
    finally:
        _stop(httpd)
    assert demo.read_bytes() == before


def _read_answer(sock) -> tuple[int, dict]:
    got = b""
    while chunk := sock.recv(65536):
        got += chunk
    head, _, body = got.partition(b"\r\n\r\n")
    return int(head.split()[1]), json.loads(body)


def test_headers_sent_a_byte_at_a_time_are_cut_off_at_the_request_deadline(demo):
    """Slowloris: every byte comes well within the read timeout (0.5 s), so only the whole
    request's deadline (1 s here) can end it: 408 and the connection closed after about 1 s,
    not after the 6 s the trickle would take; the server still serves others."""
    import socket

    from nkauto.mission_ui.server import Session

    httpd = _serve(Session(demo), timeout_s=0.5, request_deadline_s=1.0)
    port = httpd.server_address[1]
    request = f"GET /api/mission HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Slow: {'a' * 40}\r\n\r\n".encode()
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
            t0 = time.monotonic()
            sent = 0
            try:
                for byte in request:
                    sock.sendall(bytes([byte]))
                    sent += 1
                    time.sleep(0.1)
            except OSError:   # the server shut the connection
                pass
            code, answer = _read_answer(sock)
            took = time.monotonic() - t0
        assert code == 408 and "within 1 s" in answer["error"], answer
        assert 0.9 < took < 3.0 and sent < len(request), (took, sent)
        assert _request(f"http://127.0.0.1:{port}/api/mission")[0] == 200
    finally:
        _stop(httpd)


def test_connections_beyond_the_bound_get_503_and_idle_ones_are_reaped(demo):
    """Four idle connections fill a server bounded at four: the fifth is answered 503 at once
    (no thread for it); after the request deadline the idle ones are closed and the server
    answers again."""
    import socket

    from nkauto.mission_ui.server import Session

    httpd = _serve(Session(demo), timeout_s=5.0, request_deadline_s=1.0, max_connections=4)
    port = httpd.server_address[1]
    before = set(threading.enumerate())
    idle = [socket.create_connection(("127.0.0.1", port), timeout=10) for _ in range(4)]
    try:
        time.sleep(0.2)
        t0 = time.monotonic()
        code, answer = _raw(port, b"")
        assert code == 503 and "4 connections" in answer["error"] and time.monotonic() - t0 < 0.5
        handlers = [t for t in set(threading.enumerate()) - before if "process_request" in t.name]
        assert len(handlers) == 4, handlers   # one thread per connection served, none for the refused
        codes = [_read_answer(sock)[0] for sock in idle]
        assert codes == [408] * 4
        assert _request(f"http://127.0.0.1:{port}/api/mission")[0] == 200
    finally:
        for sock in idle:
            sock.close()
        _stop(httpd)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_save_into_a_read_only_folder_is_a_json_error(server):
    url, demo, token = server
    sites = _with_site(demo, "S01", [4.0, 2.5])
    before = demo.read_bytes()
    demo.parent.chmod(0o555)
    try:
        code, answer = _request(url + "api/save", {"sites": sites}, token=token)
    finally:
        demo.parent.chmod(0o755)
    error = json.loads(answer)["error"]
    assert code == 500 and "cannot write there (Permission denied); nothing written" in error, error
    assert demo.read_bytes() == before


def test_full_disk_and_unexpected_failures_are_json_errors(served, monkeypatch):
    """A full disk is a 507 saying so; a failure nobody foresaw is a one-line JSON 500 (the
    connection is answered, not dropped)."""
    import errno

    import nkauto.mission_ui.editor as editor
    from nkauto.mission_ui.server import url_of

    url, demo = url_of(served), served.session.path

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(editor, "atomic_file", full)
    sites = _with_site(demo, "S01", [4.0, 2.5])
    code, answer = _request(url + "api/save", {"sites": sites}, token=served.token)
    assert code == 507 and json.loads(answer)["error"].endswith(
        "cannot write there (No space left on device); nothing written")

    def bug():
        raise RuntimeError("a bug\nwith two lines")

    monkeypatch.setattr(served.session, "mission_json", bug)
    code, answer = _request(url + "api/mission")
    assert code == 500 and json.loads(answer) == {"ok": False, "error": "internal error: RuntimeError: a bug"}


def test_a_failure_outside_a_handler_is_one_line_not_a_traceback(served, capsys):
    for exc, printed in ((ConnectionResetError(104, "Connection reset by peer"), ""),
                         (RuntimeError("lost"), "mission-ui: request from 127.0.0.1: RuntimeError: lost\n")):
        try:
            raise exc
        except Exception:
            served.handle_error(None, ("127.0.0.1", 5555))
        assert capsys.readouterr().err == printed


def test_no_plan_turns_planning_off(demo):
    from nkauto.mission_ui.server import Session

    session = Session(demo, plan_enabled=False)
    assert session.mission_json()["plan_enabled"] is False
    with pytest.raises(UserError, match="planning is off"):
        session.plan({"sites": []})


def test_cli_bad_mission_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("nkauto: 1\nname: x\nworld: {}\n")
    assert nkauto_main(["mission-ui", str(bad), "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    # one located line per missing key (world's and the plan), no traceback
    assert err and all(line.startswith(f"{bad}:") for line in err.splitlines()), err
    assert nkauto_main(["mission-ui", str(tmp_path / "missing.yaml")]) == 2


# ------------------------------------------------------------------------------ the browser


def _chrome():
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        pytest.skip("Debian chromium / chromedriver not installed (apt-get install chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium not installed (pip install -e '.[test]')")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1500,1000", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=opts)


def _save_screenshot(driver, path: str) -> None:
    """The page as headless Chromium draws it, stored with 256 colours (a quarter of the bytes)."""
    import io

    from PIL import Image

    img = Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB")
    img.quantize(256, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)


def test_browser_round_trip_add_two_sites_and_save(server):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    url, demo, token = server
    before = demo.read_text()
    driver = _chrome()
    try:
        wait = WebDriverWait(driver, 20)
        driver.get(url)
        wait.until(lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
        m = json.loads(_request(url + "api/mission")[1])
        (x0, x1, y0, y1) = m["extent"]
        svg = driver.find_element(By.ID, "map")
        w, h = svg.rect["width"], svg.rect["height"]

        def click_at(x, y):  # offsets from the element's centre, in CSS pixels
            ActionChains(driver).move_to_element_with_offset(
                svg, round((x - x0) / (x1 - x0) * w - w / 2), round((y1 - y) / (y1 - y0) * h - h / 2)).click().perform()

        driver.find_element(By.ID, "add-site").click()
        targets = {"S01": (4.0, 2.5), "S02": (3.0, -3.0)}   # on the ground DEM's seen ground
        for x, y in targets.values():
            click_at(x, y)
        wait.until(lambda d: len(d.find_elements(By.CSS_SELECTOR, "#site-list tbody tr")) == 5)
        row = driver.find_element(By.ID, "site-row-S02")
        prio = row.find_element(By.CLASS_NAME, "site-priority")
        prio.clear()
        prio.send_keys("2")
        row.find_element(By.CLASS_NAME, "site-comment").send_keys("layered rock, 'north' face")
        driver.find_element(By.ID, "add-site").click()  # add mode off
        # drag B (2.9, -0.6) to (3.3, -0.9)
        b_dot = driver.find_element(By.CSS_SELECTOR, "#site-B circle")
        ActionChains(driver).move_to_element(b_dot).click_and_hold().move_by_offset(
            round(0.4 / (x1 - x0) * w), round(0.3 / (y1 - y0) * h)).release().perform()
        wait.until(lambda d: d.find_element(By.CSS_SELECTOR, "#site-row-B .site-x").text != "2.900")

        driver.find_element(By.ID, "plan").click()
        wait.until(lambda d: "of 30.00 m" in d.find_element(By.ID, "tether").text)
        assert len(driver.find_elements(By.CSS_SELECTOR, "#layer-paths .leg")) == 5
        if os.environ.get("NKAUTO_UI_SCREENSHOT"):
            _save_screenshot(driver, os.environ["NKAUTO_UI_SCREENSHOT"])

        driver.find_element(By.ID, "save").click()
        wait.until(lambda d: d.find_element(By.ID, "status").text.startswith("saved")
                   or d.find_element(By.ID, "status").get_attribute("data-state") == "error")
        status = driver.find_element(By.ID, "status")
        assert status.get_attribute("data-state") == "ok", status.text
        assert "2 added" in status.text

        # remove C, which the plan names: the save is refused on the page and nothing is written
        saved = demo.read_bytes()
        driver.find_element(By.CSS_SELECTOR, "#site-row-C .site-remove").click()
        driver.find_element(By.ID, "save").click()
        wait.until(lambda d: d.find_element(By.ID, "status").get_attribute("data-state") == "error")
        assert "unknown site 'C'" in driver.find_element(By.ID, "status").text
        assert demo.read_bytes() == saved
    finally:
        driver.quit()

    assert nkauto_main(["validate", str(demo)]) == 0
    sites = load_mission(demo).sites
    assert list(sites) == ["A", "B", "C", "S01", "S02"]
    px = (x1 - x0) / w  # one CSS pixel in metres
    for name, (x, y) in targets.items():
        assert np.hypot(sites[name].position_m[0] - x, sites[name].position_m[1] - y) <= 2.0 * px, name
    assert sites["S02"].priority == 2 and sites["S02"].comment == "layered rock, 'north' face"
    assert sites["S01"].priority == 1 and sites["S01"].comment == ""
    assert np.hypot(sites["B"].position_m[0] - 3.3, sites["B"].position_m[1] + 0.9) <= 2.5 * px
    assert (sites["B"].priority, sites["B"].comment) == (2, "dark pebble")
    after = demo.read_text()
    for c in _comments(before):
        assert c in after, c
    # only B's line changed and the two new lines came after C: the rest is the original, byte for byte
    old_lines, new_lines = before.splitlines(keepends=True), after.splitlines(keepends=True)
    k_b = next(k for k, line in enumerate(old_lines) if line.startswith("  B: "))
    k_c = next(k for k, line in enumerate(old_lines) if line.startswith("  C: "))
    assert new_lines[:k_b] == old_lines[:k_b] and new_lines[k_b + 1:k_c + 1] == old_lines[k_b + 1:k_c + 1]
    assert new_lines[k_b] != old_lines[k_b] and new_lines[k_c + 3:] == old_lines[k_c + 1:]
    assert [line.split(":")[0].strip() for line in new_lines[k_c + 1:k_c + 3]] == ["S01", "S02"]
