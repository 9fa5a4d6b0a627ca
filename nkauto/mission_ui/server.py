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

POSTs must be ``application/json`` and, when the browser sends an ``Origin``, come from this
server's own origin: another web page open in the same browser cannot make the server write the
mission file.
"""
from __future__ import annotations

import hashlib
import json
import math
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast
from urllib.parse import parse_qs, urlsplit

from nkauto.errors import UserError
from nkauto.mission_ui import editor
from nkauto.mission_ui.page import PAGE_HTML

if TYPE_CHECKING:
    from nkauto.contract.roles import LegPlanner

MAX_BODY = 1 << 20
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
        return hashlib.sha256(self.path.read_bytes()).hexdigest()[:16]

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
        """Write the sites; raises UserError (bad request) or _Invalid (the edit does not validate)."""
        sites = editor.check_sites(payload.get("sites") if isinstance(payload, dict) else None)
        version = payload.get("version")
        if version is not None and not isinstance(version, str):
            raise UserError("version: expected the text /api/mission gave")
        with self._lock:
            if version is not None and version != self._file_version():
                raise _Conflict(f"{self.path.name} changed since this page loaded it (edited elsewhere?); "
                                f"reload the page: nothing written")
            try:
                res = editor.save_sites(self.path, sites)
            except UserError as exc:
                raise _Invalid(str(exc)) from None
            self.refresh()
        return {"ok": True, "written": res.written, "message": res.summary(), "added": res.added,
                "changed": res.changed, "removed": res.removed, "mission": self.mission_json()}


class _Invalid(Exception):
    """A well-formed edit that the mission rejects (HTTP 422)."""


class _Conflict(Exception):
    """The file is not the version the edit was made on (HTTP 409)."""


class _Handler(BaseHTTPRequestHandler):
    server_version = "nkauto-mission-ui"
    session: Session  # set on the subclass made by make_server

    def log_message(self, fmt: str, *args: Any) -> None:  # quiet: the CLI prints the URL only
        pass

    def _send(self, code: int, body: bytes, ctype: str) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, code: int, obj: Any) -> None:
        self._send(code, json.dumps(obj).encode("utf-8"), "application/json; charset=utf-8")

    def _error(self, code: int, message: str) -> None:
        self._json(code, {"ok": False, "error": message})

    def do_GET(self) -> None:  # noqa: N802 (http.server's naming)
        url = urlsplit(self.path)
        q = parse_qs(url.query)
        try:
            if url.path in ("/", "/index.html"):
                self._send(200, PAGE_HTML.encode("utf-8"), "text/html; charset=utf-8")
            elif url.path == "/api/mission":
                self._json(200, self.session.mission_json())
            elif url.path == "/api/terrain.png":
                flag = lambda k: q.get(k, ["1"])[0] not in ("0", "false", "no")  # noqa: E731
                self._send(200, self.session.terrain_png(flag("rog"), flag("texture")), "image/png")
            else:
                self._error(404, f"no such page: {url.path}")
        except UserError as exc:
            self._error(400, str(exc))

    def do_POST(self) -> None:  # noqa: N802
        url = urlsplit(self.path)
        routes = {"/api/plan": self.session.plan, "/api/save": self.session.save, "/api/zones": self.session.zones}
        if url.path not in routes:
            self._error(404, f"no such endpoint: {url.path}")
            return
        host = self.headers.get("Host", "")
        origin = self.headers.get("Origin")
        if origin is not None and origin != f"http://{host}":
            self._error(403, f"requests from {origin} are refused")
            return
        if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
            self._error(415, "send the request body as application/json")
            return
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            n = -1
        if not 0 <= n <= MAX_BODY:
            self._error(400, f"request body must be 0..{MAX_BODY} bytes")
            return
        try:
            payload = json.loads(self.rfile.read(n).decode("utf-8") or "null")
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            self._error(400, f"request body is not JSON: {exc}")
            return
        try:
            self._json(200, routes[url.path](payload))
        except _Invalid as exc:
            self._error(422, str(exc))
        except _Conflict as exc:
            self._error(409, str(exc))
        except UserError as exc:
            self._error(400, str(exc))


def make_server(session: Session, port: int = 0, host: str = "127.0.0.1") -> ThreadingHTTPServer:
    """A server for ``session`` on ``host:port`` (0 = a free port); call ``serve_forever()``."""
    handler = type("Handler", (_Handler,), {"session": session})
    httpd = ThreadingHTTPServer((host, port), handler)
    httpd.daemon_threads = True
    return httpd


def url_of(httpd: ThreadingHTTPServer) -> str:
    host, port = httpd.server_address[:2]
    return f"http://{cast(str, host)}:{port}/"  # an AF_INET address
