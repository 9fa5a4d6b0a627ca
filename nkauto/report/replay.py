"""The replay viewer: one self-contained page that plays a dry run back, tick by tick.

``nkauto replay REPORT_DIR`` reads the report's ``telemetry.sqlite`` (and ``summary.json``),
embeds what the page needs as compact JSON and writes ``replay.html``: a time slider with play,
pause and step; the tree with each node's status and feedback message at the chosen tick; the
map with the true track up to it and the rover; the blackboard; the events so far. The page's
own JavaScript draws everything (no external file, works offline). ``--serve`` serves the
written page on 127.0.0.1 with a read-only stdlib ``http.server``.

What the page shows at a frame is exact for that tick: the statuses are the last status each node
took at or before it (``transitions``), likewise feedback messages and blackboard values. A long
run is thinned to at most ``max_frames`` slider stops, always keeping ticks where a status changes
(when those alone are more, they are thinned too, and the page says so). Telemetry written
before schema 2 (see :data:`~nkauto.report.telemetry.SCHEMA_VERSION`) has no tree outline, map,
feedback or blackboard: the page shows what there is and says what is missing.
"""
from __future__ import annotations

import bisect
import json
import math
import sqlite3
from collections.abc import Iterable, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np

from nkauto.errors import UserError
from nkauto.files import write_text_atomic
from nkauto.report.telemetry import (
    read_blackboard,
    read_events,
    read_feedback,
    read_meta,
    read_ticks,
    read_transitions,
    telemetry_tables,
)
from nkauto.report.tree_render import STATUS_COLOURS, node_kind, node_list, node_paths

__all__ = [
    "MAX_FRAMES",
    "ReplayError",
    "tree_outline",
    "map_outline",
    "plans_outline",
    "replay_data",
    "replay_html",
    "write_replay",
    "make_replay_server",
]

#: slider stops of a page by default (a longer run is thinned to this many)
MAX_FRAMES = 5000
#: events embedded at most (the first ones; the page says when some are left out)
MAX_EVENTS = 5000
_CODES = {"SUCCESS": "S", "FAILURE": "F", "RUNNING": "R", "INVALID": "I"}
_NEEDED = ("ticks", "transitions", "events", "meta")


class ReplayError(UserError):
    """A report directory the replay cannot be made from (one line, exit status 2)."""


# -- what the dry run records for a replay ---------------------------------------------------
def tree_outline(root: Any) -> list[list[Any]]:
    """``[[path, name, kind, level, nk_kind], ...]`` of every node in pre-order (``meta.tree``)."""
    paths = node_paths(root)
    return [[paths[id(n)], str(n.name), node_kind(n), getattr(n, "nk_level", None) or None,
             getattr(n, "nk_kind", None) or None] for n in node_list(root)]


def _xy(points: Any) -> list[list[float]]:
    return [[round(float(p[0]), 4), round(float(p[1]), 4)] for p in points]


def map_outline(mission: Any) -> dict[str, Any]:
    """The map a replay draws under the track (``meta.map``): terrain extent (cell centres),
    lander, tether anchor, sites, rocks, soil patches and the rover's footprint and start."""
    w = mission.world
    terrain = w.terrain
    ny, nx = np.shape(terrain.heights)[:2]
    res = float(terrain.resolution_m)
    x0, y0 = (float(v) for v in (terrain.origin_m or (0.0, 0.0)))
    rover = w.rover
    out: dict[str, Any] = {
        "extent": [x0, x0 + (nx - 1) * res, y0, y0 + (ny - 1) * res],
        "lander": [*map(float, w.lander.position_m), float(w.lander.radius_m)],
        "anchor": _xy([w.lander.tether_anchor_m])[0] if getattr(w.lander, "tether_anchor_m", None) else None,
        "sites": {str(name): _xy([s.position_m])[0] for name, s in mission.sites.items()},
        "rocks": [_xy(r.polygon_m) for r in getattr(w, "rocks", ())],
        "soils": [[str(getattr(p, "name", "")), _xy(p.polygon_m)] for p in getattr(w, "soils", ())],
        "rover": {"length_m": float(getattr(rover, "length_m", 0.3)), "width_m": float(getattr(rover, "width_m", 0.2)),
                  "start": _xy([rover.start_position_m])[0] if getattr(rover, "start_position_m", None) else None},
    }
    return out


def plans_outline(plans: Iterable[Any]) -> list[list[list[float]]]:
    """Each plan's waypoints as ``[[x, y], ...]`` (``meta.plans``, written when the run ends)."""
    return [_xy([p[:2] for p in getattr(plan, "waypoints", ())]) for plan in plans]


# -- reading a report ------------------------------------------------------------------------
def _load(report_dir: str | Path) -> dict[str, Any]:
    d = Path(report_dir)
    if not d.exists():
        raise ReplayError(f"{d}: no such directory")
    if not d.is_dir():
        raise ReplayError(f"{d}: not a directory (give the folder that 'nkauto dry-run MISSION --report DIR' wrote)")
    db = d / "telemetry.sqlite"
    if not db.is_file():
        raise ReplayError(f"{d}: not a report directory (no telemetry.sqlite; "
                          "'nkauto dry-run MISSION --report DIR' writes one)")
    try:
        tables = telemetry_tables(db)
        missing = [t for t in _NEEDED if t not in tables]
        if missing:
            raise ReplayError(f"{db}: not nkauto telemetry (no {', '.join(missing)} table)")
        data: dict[str, Any] = {"ticks": read_ticks(db), "transitions": read_transitions(db), "events": read_events(db),
                                "meta": read_meta(db), "feedback": read_feedback(db),
                                "board": read_blackboard(db), "tables": tables}
    except sqlite3.DatabaseError as exc:
        raise ReplayError(f"{db}: not readable as telemetry (sqlite3: {exc})") from None
    if len(data["ticks"]["tick"]) == 0:
        raise ReplayError(f"{db}: no ticks recorded, nothing to replay")
    data["summary"], data["summary_note"] = _summary(d / "summary.json")
    return data


def _summary(path: Path) -> tuple[dict[str, Any], str | None]:
    if not path.is_file():
        return {}, "no summary.json: the outcome is not shown"
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        return {}, f"summary.json unreadable ({type(exc).__name__}): the outcome is not shown"
    return (value, None) if isinstance(value, dict) else ({}, "summary.json is not an object")


def _meta_json(meta: dict[str, str], key: str) -> Any:
    try:
        return json.loads(meta[key]) if key in meta else None
    except ValueError:
        return None


def _outline_from_paths(paths: Iterable[str]) -> list[list[Any]]:
    """A pre-order outline from node paths alone (old telemetry): parents first, in the order
    their paths first appear."""
    children: dict[str, list[str]] = {}
    roots: list[str] = []
    known: set[str] = set()

    def add(path: str) -> None:
        if path in known:
            return
        known.add(path)
        parent = path.rsplit("/", 1)[0] if "/" in path else None
        if parent is None:
            roots.append(path)
        else:
            add(parent)
            children.setdefault(parent, []).append(path)

    for p in paths:
        add(p)
    out: list[list[Any]] = []
    stack = list(reversed(roots))
    while stack:
        p = stack.pop()
        name = p.rsplit("/", 1)[-1].replace("%2F", "/").replace("%23", "#").replace("%25", "%")
        out.append([p, name, "composite" if p in children else "leaf", None, None])
        stack.extend(reversed(children.get(p, [])))
    return out


def _frames(ticks: np.ndarray, change_ticks: Sequence[int], max_frames: int) -> np.ndarray:
    """Indices of the ticks kept as slider stops: all of them, or at most ``max_frames`` that
    include the first, the last and (as far as they fit) every tick where a status changes."""
    n = len(ticks)
    if n <= max_frames:
        return np.arange(n)
    wanted = np.asarray(sorted(set(change_ticks)), dtype=np.int64)
    at = np.searchsorted(ticks, wanted)
    inside = at < n
    at, wanted = at[inside], wanted[inside]
    at = at[ticks[at] == wanted]
    key = np.unique(np.concatenate([at, [0, n - 1]]))
    if len(key) >= max_frames:
        return np.unique(key[np.linspace(0, len(key) - 1, max_frames).round().astype(np.int64)])
    rest = np.setdiff1d(np.arange(n), key)   # the others, evenly, up to exactly max_frames
    fill = rest[np.linspace(0, len(rest) - 1, max_frames - len(key)).round().astype(np.int64)]
    return np.unique(np.concatenate([key, fill]))


def _last_per_bucket(items: list[tuple[Any, ...]], frame_ticks: list[int]) -> list[tuple[Any, ...]]:
    """Of ``(tick, what, ...)`` items, the last per ``what`` between two kept frames: the only
    one a frame can show (so thinning the slider never changes what a frame shows)."""
    seen: set[tuple[Any, int]] = set()
    kept = []
    for item in reversed(items):
        key = (item[1], bisect.bisect_left(frame_ticks, item[0]))
        if key not in seen:
            seen.add(key)
            kept.append(item)
    kept.reverse()
    return kept


def _num(values: np.ndarray, digits: int) -> list[float | None]:
    return [None if not math.isfinite(v) else round(float(v), digits) for v in values.tolist()]


def replay_data(report_dir: str | Path, *, max_frames: int = MAX_FRAMES) -> dict[str, Any]:
    """What the page embeds, from a report directory (:class:`ReplayError` when it is not one)."""
    if max_frames < 2:
        raise ReplayError("--max-frames must be at least 2")
    raw = _load(report_dir)
    meta, ticks, tables = raw["meta"], raw["ticks"], raw["tables"]
    notes: list[str] = []
    schema = int(meta.get("telemetry_schema", "1")) if meta.get("telemetry_schema", "1").isdigit() else 1
    shift = 1 if schema < 2 else 0   # schema 1 numbered a transition one tick early
    transitions = [(int(tick) + shift, path, new) for tick, _t, path, _old, new in raw["transitions"]]
    feedback = [(int(tick), path, msg) for tick, _t, path, msg in raw["feedback"]]
    outline = _meta_json(meta, "tree")
    if not isinstance(outline, list):
        outline = _outline_from_paths(p for _, p, _ in transitions)
        notes.append("no tree outline in this telemetry (written before schema 2): the tree is made from the "
                     "node paths that changed status, without control levels")
    index = {row[0]: i for i, row in enumerate(outline)}
    for path in [p for _, p, _ in transitions] + [p for _, p, _ in feedback]:
        if path not in index:   # a node the outline does not have: still shown
            index[path] = len(outline)
            outline.append([path, path.rsplit("/", 1)[-1], "leaf", None, None])
    for table, what in (("feedback", "feedback messages"), ("blackboard", "blackboard values")):
        if table not in tables:
            notes.append(f"no {table} table in this telemetry (written before schema 2): {what} are not shown")
    map_ = _meta_json(meta, "map")
    if not isinstance(map_, dict):
        map_ = None
        notes.append("no map outline in this telemetry (written before schema 2): terrain, lander and sites are "
                     "not drawn, only the track")
    plans = _meta_json(meta, "plans")

    tick_arr = ticks["tick"]
    keep = _frames(tick_arr, [t for t, _, _ in transitions], max_frames)
    frame_ticks = [int(t) for t in tick_arr[keep].tolist()]
    n = len(tick_arr)
    if len(keep) < n:
        changes = {t for t, _, _ in transitions}
        every = "every tick where a node's status changes is kept" if changes <= set(frame_ticks) else (
            f"the {len(changes)} ticks where a status changes are more than that, so they are thinned too")
        notes.append(f"thinned: {len(keep)} of {n} ticks shown ({every}); what each shown tick displays is exact")

    board = [(int(tick), key, value) for tick, _t, key, value in raw["board"]]
    keys = sorted({k for _, k, _ in board})
    key_index = {k: i for i, k in enumerate(keys)}
    t_rows = ticks["t_s"].tolist()
    events = []
    for t_s, kind, detail in raw["events"][:MAX_EVENTS]:
        row = max(0, bisect.bisect_right(t_rows, float(t_s)) - 1)   # the tick it happened in
        events.append([int(tick_arr[row]), round(float(t_s), 3), str(kind), str(detail)])
    if len(raw["events"]) > MAX_EVENTS:
        notes.append(f"only the first {MAX_EVENTS} of {len(raw['events'])} events are shown")
    if raw["summary_note"]:
        notes.append(raw["summary_note"])
    summary = raw["summary"]
    active = [index.get(p, -1) if p else -1 for p in ticks["active_node"][keep].tolist()]
    return {
        "mission": meta.get("mission") or summary.get("mission") or "?",
        "seed": meta.get("seed") or summary.get("seed"),
        "outcome": summary.get("outcome"),
        "schema": schema,
        "ticks_total": n,
        "notes": notes,
        "nodes": outline,
        "frames": {
            "tick": frame_ticks,
            "t": _num(ticks["t_s"][keep], 3),
            "x": _num(ticks["x"][keep], 4), "y": _num(ticks["y"][keep], 4), "yaw": _num(ticks["yaw"][keep], 4),
            "ex": _num(ticks["est_x"][keep], 4), "ey": _num(ticks["est_y"][keep], 4),
            "st": [_CODES.get(s or "", "I") for s in ticks["tree_status"][keep].tolist()],
            "act": active,
        },
        "trans": [[t, index[p], _CODES.get(s, "I")] for t, p, s in _last_per_bucket(transitions, frame_ticks)],
        "feedback": None if "feedback" not in tables else
        [[t, index[p], m] for t, p, m in _last_per_bucket(feedback, frame_ticks)],
        "keys": keys,
        "board": None if "blackboard" not in tables else
        [[t, key_index[k], v] for t, k, v in _last_per_bucket(board, frame_ticks)],
        "events": events,
        "map": map_,
        "plans": plans if isinstance(plans, list) else [],
        "colours": {_CODES[s]: list(c) for s, c in STATUS_COLOURS.items()},
    }


# -- the page ----------------------------------------------------------------------------------
def replay_html(data: dict[str, Any]) -> str:
    """The self-contained page for :func:`replay_data`'s dict."""
    from nkauto.report.replay_page import PAGE

    blob = json.dumps(data, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    # inside <script type="application/json">: no '<' at all, so no '</script>' or '<!--' can end it
    blob = blob.replace("<", "\\u003c").replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")
    title = f"nkauto replay: {data['mission']}"
    import html

    return PAGE.replace("@@TITLE@@", html.escape(title)).replace("@@DATA@@", blob)


def write_replay(report_dir: str | Path, output: str | Path | None = None, *,
                 max_frames: int = MAX_FRAMES) -> tuple[Path, dict[str, Any]]:
    """Write the page (default ``REPORT_DIR/replay.html``, atomically); the path and the data."""
    data = replay_data(report_dir, max_frames=max_frames)
    out = Path(output) if output is not None else Path(report_dir) / "replay.html"
    return write_text_atomic(out, replay_html(data)), data


# -- serving it --------------------------------------------------------------------------------
def make_replay_server(page: str | Path, port: int = 0) -> ThreadingHTTPServer:
    """A server on 127.0.0.1:``port`` (0: any free port) that answers GET and HEAD of ``/`` (and
    ``/<page name>``) with the page as it was when the server started, 404 for anything else;
    a request naming another host (DNS rebinding) is refused. It writes nothing."""
    body = Path(page).read_bytes()
    name = "/" + Path(page).name
    server = ThreadingHTTPServer(("127.0.0.1", port), BaseHTTPRequestHandler)
    bound = server.server_address[1]
    own = {f"127.0.0.1:{bound}", f"localhost:{bound}"}

    class Handler(BaseHTTPRequestHandler):
        def _answer(self, send_body: bool) -> None:
            if (self.headers.get("Host") or "").lower() not in own:
                self._plain(403, b"forbidden: this server answers only to 127.0.0.1\n", send_body)
            elif self.path.split("?", 1)[0] in ("/", name):
                self.send_response(200)
                self.send_header("Content-Type", "text/html; charset=utf-8")
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                if send_body:
                    self.wfile.write(body)
            else:
                self._plain(404, b"not found\n", send_body)

        def _plain(self, code: int, text: bytes, send_body: bool) -> None:
            self.send_response(code)
            self.send_header("Content-Type", "text/plain; charset=utf-8")
            self.send_header("Content-Length", str(len(text)))
            self.end_headers()
            if send_body:
                self.wfile.write(text)

        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            self._answer(True)

        def do_HEAD(self) -> None:  # noqa: N802 - http.server's name
            self._answer(False)

        def log_message(self, format: str, *args: Any) -> None:  # quiet
            pass

    server.RequestHandlerClass = Handler
    return server
