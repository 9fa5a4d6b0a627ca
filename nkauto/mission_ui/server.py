"""The Mission Interface's local web server (stdlib ``http.server``, bound to 127.0.0.1).

Endpoints (JSON unless said otherwise):

- ``GET /``: the page (:mod:`.page`; no external JS or CSS);
- ``GET /api/mission``: sites, lander, tether budget and anchor, Imaging Head, rover start, the
  points of reference, rocks and soil patches, the map's extent and size;
- ``GET /api/terrain.png?rog=1&texture=1``: the map image (:mod:`.terrain`);
- ``POST /api/zones`` ``{"points": [[x, y], ...]}``: the ROG zone of each point;
- ``POST /api/plan`` ``{"sites": [...]}``: the ring planned by the ground planner (:mod:`.planning`);
- ``POST /api/save`` ``{"sites": [...]}``: the sites written back to the mission file
  (:mod:`.editor`); 400 for a malformed request, 409 when the request's ``version`` (from
  ``/api/mission``) is not the file's any more (it changed on disk or in another tab), 422 when
  the edited mission would not validate (nothing is written in any of these cases).

Every request must name this server in its ``Host`` header (``127.0.0.1:PORT``,
``localhost:PORT`` or ``[::1]:PORT``), else 403: a web page that rebinds its own DNS name to
127.0.0.1 can neither read the mission nor write it. POSTs must also carry the server's secret
``X-NKAuto-Token`` (the served page embeds it) and be ``application/json``, and an ``Origin``, when
sent, must be this server's own. A request body is limited in size, nesting and number length,
every read from a client has a timeout (408), and any other failure is a JSON error line (500, or
507 when the disk is full), never a dropped connection.

A whole request (its line, headers and body) must arrive within :data:`REQUEST_DEADLINE_S`, so a
client that sends its headers a byte at a time (slowloris) is answered 408 and cut off, and an
idle kept-alive connection is closed after as long; at most :data:`MAX_CONNECTIONS` connections
are served at once (one thread each), the next ones get 503 at once.
"""
from __future__ import annotations

import errno
import hmac
import json
import math
import re
import secrets
import socket
import sys
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast
from urllib.parse import parse_qs, urlsplit

from nkauto.errors import UserError
from nkauto.mission_ui import editor
from nkauto.mission_ui.page import PAGE_HTML, TOKEN_PLACEHOLDER

if TYPE_CHECKING:
    from nkauto.contract.roles import LegPlanner

MAX_BODY = 1 << 20
MAX_DEPTH = 64  # nesting of a request body's arrays and objects (a save needs 4)
MAX_NUMBER_CHARS = 100  # characters of one number in a request body
READ_TIMEOUT_S = 10.0  # the longest wait for a client's next bytes
REQUEST_DEADLINE_S = 30.0  # the longest a whole request may take to arrive (line, headers, body)
MAX_CONNECTIONS = 32  # connections served at once (a thread each); more are answered 503
REFERENCES_NOTE = ("the mission format has no 'references:' field; the points of reference shown are the "
                   "lander, the tether anchor, the Imaging Head and the rover start")


def _plan_sites(mission: Any) -> set[str]:
    """Names of sites the mission's plan mentions (strings anywhere in its arguments)."""
    names = set(mission.sites)
    found: set[str] = set()

    def walk(v: Any) -> None:
        if isinstance(v, str):
            if v in names:
                found.add(v)
        elif isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, (list, tuple)):
            for x in v:
                walk(x)

    for step in mission.plan:
        walk(step.args)
    return found


class Session:
    """One mission file being edited: the loaded mission, the ground planner (built on first
    use, it holds the travel cost map) and the rendered map images."""

    def __init__(self, path: str | Path, plan_enabled: bool = True):
        from nkauto.mission import load_mission

        self.path = Path(path)
        if not self.path.is_file():
            raise UserError(f"{path}: no such mission file")
        self.mission = load_mission(self.path)
        self.version = self._file_version()
        editor.read_sites(self.path)  # the sites must be editable (not an alias, no merge key)
        self.plan_enabled = plan_enabled
        self._lock = threading.Lock()
        self._planner: LegPlanner | None = None
        self._texture = None
        self._png: dict[tuple[bool, bool], bytes] = {}

    def _file_version(self) -> str:
        return editor.file_version(self.path.read_bytes())

    def refresh(self) -> None:
        """Reload the mission if its file changed (a save, or an edit elsewhere)."""
        from nkauto.mission import load_mission

        version = self._file_version()
        if version == self.version:
            return
        old_rocks = [r.polygon_m.tolist() for r in self.mission.world.rocks]
        self.mission = load_mission(self.path)
        self.version = version
        if [r.polygon_m.tolist() for r in self.mission.world.rocks] != old_rocks:
            # a rock_field keeps clear of the sites: new sites can move its rocks
            self._planner, self._png = None, {}

    # -- the terrain ----------------------------------------------------------------------------
    @property
    def planner(self):
        with self._lock:
            if self._planner is None:
                from nkauto.host import create_host
                from nkauto.mission_ui.planning import make_planner

                self._planner = make_planner(self.mission, create_host())
            return self._planner

    def _texture_grid(self):
        if self._texture is None:
            from nkauto.sim.render import SceneRenderer

            t = self.mission.world.terrain
            self._texture = SceneRenderer(t.heights, t.resolution_m, t.origin_m, (), seed=self.mission.seed).texture
        return self._texture

    def _grid(self) -> tuple[tuple[int, int], float, tuple[float, float]]:
        """(shape, resolution, origin) of the map: the ground's DEM when the mission names one
        (the page shows what the ground has), else the mission's terrain."""
        if self.mission.ground_dem is not None:
            dem = self.planner.dem
            return dem.heights.shape, float(dem.resolution), (float(dem.origin[0]), float(dem.origin[1]))
        t = self.mission.world.terrain
        return t.heights.shape, float(t.resolution_m), (float(t.origin_m[0]), float(t.origin_m[1]))

    def map_size(self) -> tuple[int, int]:
        from nkauto.mission_ui.terrain import image_size

        shape, res, _ = self._grid()
        return image_size(shape, res)

    def extent(self) -> list[float]:
        (ny, nx), res, (ox, oy) = self._grid()
        return [ox, ox + (nx - 1) * res, oy, oy + (ny - 1) * res]

    def terrain_png(self, rog: bool = True, texture: bool = True) -> bytes:
        from nkauto.mission_ui.terrain import png_bytes, render_map

        k = (rog, texture)
        if k not in self._png:
            planner = self.planner
            # the simulated ground's appearance belongs to the simulated terrain, not to the ground's DEM
            tex = self._texture_grid() if texture and self.mission.ground_dem is None else None
            # the DEM is resampled to at most 5 cm; the texture and extent are the terrain's
            self._png[k] = png_bytes(render_map(planner.dem, planner.zone_map() if rog else None, self.map_size(), tex))
        return self._png[k]

    # -- JSON views -----------------------------------------------------------------------------
    def mission_json(self) -> dict[str, Any]:
        with self._lock:
            self.refresh()
        m = self.mission
        w = m.world
        lx, ly = w.lander.position_m
        rs = w.rover
        refs = [
            {"name": "lander", "kind": "lander", "position_m": [lx, ly], "radius_m": w.lander.radius_m},
            {"name": "tether anchor", "kind": "anchor", "position_m": list(w.lander.tether_anchor_m)},
            {"name": "Imaging Head", "kind": "imaging_head", "position_m": [lx, ly],
             "height_m": w.imaging_head_height_m},
            {"name": "rover start", "kind": "rover_start", "position_m": list(rs.start_position_m),
             "heading_deg": math.degrees(rs.start_heading_rad)},
        ]
        in_plan = _plan_sites(m)
        sites = [{"name": s.name, "was": s.name, "position_m": list(s.position_m), "priority": s.priority,
                  "comment": s.comment, "in_plan": s.name in in_plan} for s in editor.read_sites(self.path)]
        width, height = self.map_size()
        return {
            "name": m.name, "description": m.description, "file": self.path.name, "version": self.version,
            "extent": self.extent(), "image_px": [width, height],
            "lander": {"position_m": [lx, ly], "radius_m": w.lander.radius_m},
            "tether": {"anchor_m": list(w.lander.tether_anchor_m), "budget_m": w.tether_budget_m},
            "imaging_head": {"position_m": [lx, ly], "height_m": w.imaging_head_height_m},
            "rover_start": {"position_m": list(rs.start_position_m), "heading_deg": math.degrees(rs.start_heading_rad)},
            "references": refs, "references_note": REFERENCES_NOTE,
            "rocks": [[[round(float(x), 3), round(float(y), 3)] for x, y in r.polygon_m] for r in w.rocks],
            "soils": [{"name": s.name, "polygon_m": [[round(float(x), 3), round(float(y), 3)] for x, y in s.polygon_m]}
                      for s in w.soils],
            "sites": sites, "plan_enabled": self.plan_enabled,
        }

    def zones(self, payload: Any) -> dict[str, Any]:
        from nkauto.mission_ui.planning import zones

        pts = payload.get("points") if isinstance(payload, dict) else None
        if not isinstance(pts, list) or not all(
                isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                            and math.isfinite(v) for v in p) for p in pts):
            raise UserError("zones: expected {\"points\": [[x, y], ...]} with finite numbers")
        return {"zones": zones(self.planner, pts)}

    def plan(self, payload: Any) -> dict[str, Any]:
        from nkauto.mission_ui.planning import plan_ring

        if not self.plan_enabled:
            raise UserError("planning is off (started with --no-plan)")
        sites = editor.check_sites(payload.get("sites") if isinstance(payload, dict) else None)
        return plan_ring(self.planner, self.mission, sites)

    def save(self, payload: Any) -> dict[str, Any]:
        """Write the sites; raises UserError (bad request), _Conflict (another version),
        _Invalid (the edit does not validate) or _HTTPError (the file cannot be written)."""
        sites = editor.check_sites(payload.get("sites") if isinstance(payload, dict) else None)
        version = payload.get("version")
        if version is not None and not isinstance(version, str):
            raise UserError("version: expected the text /api/mission gave")
        with self._lock:
            try:
                # the version is checked under the file's lock: a second server cannot slip in between
                res = editor.save_sites(self.path, sites, version=version)
            except editor.StaleVersion as exc:
                raise _Conflict(str(exc)) from None
            except editor.LockTimeout as exc:
                raise _HTTPError(503, str(exc)) from None
            except editor.WriteFailed as exc:
                full = exc.errno in (errno.ENOSPC, errno.EDQUOT)
                raise _HTTPError(507 if full else 500, str(exc)) from None
            except UserError as exc:
                raise _Invalid(str(exc)) from None
            self.refresh()
        return {"ok": True, "written": res.written, "message": res.summary(), "added": res.added,
                "changed": res.changed, "removed": res.removed, "mission": self.mission_json()}


class _Invalid(Exception):
    """A well-formed edit that the mission rejects (HTTP 422)."""


class _Conflict(Exception):
    """The file is not the version the edit was made on (HTTP 409)."""


class _HTTPError(Exception):
    """A request answered with ``code`` and a one-line message."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def _json_limits(text: str) -> Any:
    """``text`` parsed as JSON within :data:`MAX_DEPTH` and :data:`MAX_NUMBER_CHARS` (Python's
    parser would recurse without bound, and turn a 5 000-digit integer into a ValueError that is
    no JSONDecodeError); NaN and Infinity are refused (they are not JSON). 400 otherwise."""
    depth = 0
    for m in _BRACKET.finditer(_STRING.sub('""', text)):
        depth += 1 if m.group() in "[{" else -1
        if depth > MAX_DEPTH:
            raise _HTTPError(400, f"request body is nested deeper than {MAX_DEPTH} levels")

    def number(kind: Callable[[str], Any]) -> Callable[[str], Any]:
        def parse(t: str) -> Any:
            if len(t) > MAX_NUMBER_CHARS:
                raise _HTTPError(400, f"request body has a number longer than {MAX_NUMBER_CHARS} characters")
            return kind(t)
        return parse

    def constant(name: str) -> Any:
        raise _HTTPError(400, f"request body is not JSON: {name} is no JSON number")

    try:
        return json.loads(text or "null", parse_int=number(int), parse_float=number(float),
                          parse_constant=constant)
    except json.JSONDecodeError as exc:
        raise _HTTPError(400, f"request body is not JSON: {exc}") from None


_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_BRACKET = re.compile(r"[\[\]{}]")


def _refusal(code: int, reason: str, message: str) -> bytes:
    """A whole HTTP response with a JSON error, for a connection no handler answers."""
    body = json.dumps({"ok": False, "error": message}).encode("utf-8")
    return (f"HTTP/1.1 {code} {reason}\r\nContent-Type: application/json; charset=utf-8\r\n"
            f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n").encode("ascii") + body


class MissionServer(ThreadingHTTPServer):
    """The HTTP server of one :class:`Session`, with the Host values it answers to and the
    secret token every POST must carry (``X-NKAuto-Token``; the served page embeds it).

    Each open connection has a deadline by which its current request must have arrived whole; a
    reaper thread answers 408 to one past it and shuts it, which ends its handler's blocked read.
    While a request is being answered (fully read) it has none."""

    daemon_threads = True
    session: Session
    token: str
    allowed_hosts: frozenset[str]
    max_connections = MAX_CONNECTIONS
    request_deadline_s = REQUEST_DEADLINE_S

    def server_activate(self) -> None:
        super().server_activate()
        self._deadlines: dict[socket.socket, float] = {}  # open connection -> its request's deadline
        self._guard = threading.Lock()
        self._closed = threading.Event()
        threading.Thread(target=self._reap, name="mission-ui reaper", daemon=True).start()

    def process_request(self, request: Any, client_address: Any) -> None:
        with self._guard:
            full = len(self._deadlines) >= self.max_connections
            if not full:
                self._deadlines[request] = time.monotonic() + self.request_deadline_s
        if full:
            try:
                request.sendall(_refusal(503, "Service Unavailable",
                                         f"busy: {self.max_connections} connections are open; try again"))
            except OSError:
                pass
            self.shutdown_request(request)
            return
        super().process_request(request, client_address)

    def close_request(self, request: Any) -> None:
        with self._guard:
            self._deadlines.pop(request, None)
        super().close_request(request)

    def request_arrived(self, request: Any) -> None:
        """The request on ``request`` is read whole: no deadline while it is answered."""
        with self._guard:
            if request in self._deadlines:
                self._deadlines[request] = math.inf

    def request_answered(self, request: Any) -> None:
        """The next request on a kept-alive connection must arrive within the deadline."""
        with self._guard:
            if request in self._deadlines:
                self._deadlines[request] = time.monotonic() + self.request_deadline_s

    def _reap(self) -> None:
        tick = min(0.25, self.request_deadline_s / 4)
        while not self._closed.wait(tick):
            now = time.monotonic()
            with self._guard:
                late = [c for c, t in self._deadlines.items() if t <= now]
                for c in late:
                    self._deadlines[c] = math.inf   # answered once
            for c in late:
                try:
                    c.sendall(_refusal(408, "Request Timeout",
                                       f"request not received whole within {self.request_deadline_s:g} s"))
                except OSError:
                    pass
                try:
                    c.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def server_close(self) -> None:
        self._closed.set()
        super().server_close()

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A failure outside the handler's own answer (a client that hung up while it was being
        answered): no traceback on the terminal; one line for anything but a lost connection."""
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            return
        print(f"mission-ui: request from {client_address[0]}: {type(exc).__name__}: {exc}", file=sys.stderr)


def _allowed_hosts(host: str, port: int) -> frozenset[str]:
    """The Host header values a request may carry: the loopback names with the server's port,
    and the address it was bound to when that is another one (never a wildcard address)."""
    names = {"127.0.0.1", "localhost", "[::1]"}
    if host not in ("", "0.0.0.0", "::"):
        names.add(f"[{host}]" if ":" in host else host.lower())
    out = {f"{n}:{port}" for n in names}
    if port == 80:  # a browser leaves the default port out
        out |= names
    return frozenset(out)


class _Handler(BaseHTTPRequestHandler):
    server_version = "nkauto-mission-ui"
    server: MissionServer
    timeout = READ_TIMEOUT_S  # a read that stalls ends the request (408) instead of holding a thread
    _answered = False

    def log_message(self, fmt: str, *args: Any) -> None:  # quiet: the CLI prints the URL only
        pass

    def handle_one_request(self) -> None:
        super().handle_one_request()
        self.server.request_answered(self.connection)

    def _send(self, code: int, body: bytes, ctype: str) -> None:
        self._answered = True
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        if code >= 400:
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        self.wfile.write(body)

    def _json(self, code: int, obj: Any) -> None:
        self._send(code, json.dumps(obj).encode("utf-8"), "application/json; charset=utf-8")

    def _error(self, code: int, message: str) -> None:
        self._json(code, {"ok": False, "error": message})

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """http.server's own errors (a malformed request line, an unsupported method, headers
        too long) as JSON too."""
        self._error(code, message or self.responses.get(code, ("error",))[0])

    def _guarded(self, handle: Callable[[], None]) -> None:
        """Run ``handle`` with every failure answered: the Host check first, then the known
        errors with their codes, and anything else as one JSON 500 line (never a dropped
        connection, never a traceback)."""
        try:
            host = self.headers.get("Host", "").strip().lower()
            if host not in self.server.allowed_hosts:
                raise _HTTPError(403, f"Host {host or '(none)'!r} is refused: open "
                                      f"http://127.0.0.1:{self.server.server_address[1]}/")
            handle()
        except _HTTPError as exc:
            self._error(exc.code, str(exc))
        except _Invalid as exc:
            self._error(422, str(exc))
        except _Conflict as exc:
            self._error(409, str(exc))
        except UserError as exc:
            self._error(400, str(exc))
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True  # the client left: nobody to answer
        except Exception as exc:  # noqa: BLE001 (the last resort: an answer, not a dropped connection)
            if self._answered:
                self.close_connection = True
                return
            what = str(exc).splitlines()[0] if str(exc) else ""
            code = 507 if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT) else 500
            self._error(code, f"internal error: {type(exc).__name__}{': ' + what if what else ''}")

    def do_GET(self) -> None:  # noqa: N802 (http.server's naming)
        self._guarded(self._get)

    def do_POST(self) -> None:  # noqa: N802
        self._guarded(self._post)

    def _get(self) -> None:
        self.server.request_arrived(self.connection)
        session = self.server.session
        url = urlsplit(self.path)
        q = parse_qs(url.query)
        if url.path in ("/", "/index.html"):
            page = PAGE_HTML.replace(TOKEN_PLACEHOLDER, self.server.token)
            self._send(200, page.encode("utf-8"), "text/html; charset=utf-8")
        elif url.path == "/api/mission":
            self._json(200, session.mission_json())
        elif url.path == "/api/terrain.png":
            flag = lambda k: q.get(k, ["1"])[0] not in ("0", "false", "no")  # noqa: E731
            self._send(200, session.terrain_png(flag("rog"), flag("texture")), "image/png")
        else:
            self._error(404, f"no such page: {url.path}")

    def _post(self) -> None:
        session = self.server.session
        url = urlsplit(self.path)
        routes = {"/api/plan": session.plan, "/api/save": session.save, "/api/zones": session.zones}
        if url.path not in routes:
            raise _HTTPError(404, f"no such endpoint: {url.path}")
        origin = self.headers.get("Origin")
        if origin is not None and origin.lower() not in {f"http://{h}" for h in self.server.allowed_hosts}:
            raise _HTTPError(403, f"requests from {origin} are refused")
        if not hmac.compare_digest(self.headers.get("X-NKAuto-Token", "").encode(), self.server.token.encode()):
            raise _HTTPError(403, "missing or wrong X-NKAuto-Token (the page served at / sends it)")
        if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
            raise _HTTPError(415, "send the request body as application/json")
        if self.headers.get("Transfer-Encoding"):
            raise _HTTPError(411, "send the request body with a Content-Length")
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            n = -1
        if n > MAX_BODY:
            raise _HTTPError(413, f"request body must be at most {MAX_BODY} bytes")
        if n < 0:
            raise _HTTPError(400, "Content-Length must be a number of bytes")
        try:
            data = self.rfile.read(n)
        except TimeoutError:
            raise _HTTPError(408, f"request body not received within {self.timeout:g} s") from None
        if len(data) < n:
            raise _HTTPError(400, f"request body ended after {len(data)} of {n} bytes")
        self.server.request_arrived(self.connection)
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _HTTPError(400, f"request body is not JSON: {exc}") from None
        self._json(200, routes[url.path](_json_limits(text)))


def make_server(session: Session, port: int = 0, host: str = "127.0.0.1",
                timeout_s: float = READ_TIMEOUT_S, request_deadline_s: float = REQUEST_DEADLINE_S,
                max_connections: int = MAX_CONNECTIONS) -> MissionServer:
    """A server for ``session`` on ``host:port`` (0 = a free port); call ``serve_forever()``.
    ``timeout_s`` bounds each read from a client, ``request_deadline_s`` a whole request's
    arrival, ``max_connections`` the connections (threads) served at once; its secret token is
    ``httpd.token``."""
    handler = type("Handler", (_Handler,), {"timeout": timeout_s})
    server = type("Server", (MissionServer,), {"request_deadline_s": request_deadline_s,
                                               "max_connections": max_connections})
    httpd = server((host, port), handler)
    httpd.session = session
    httpd.token = secrets.token_urlsafe(32)
    httpd.allowed_hosts = _allowed_hosts(host, int(httpd.server_address[1]))
    return httpd


def url_of(httpd: ThreadingHTTPServer) -> str:
    host, port = httpd.server_address[:2]
    return f"http://{cast(str, host)}:{port}/"  # an AF_INET address
