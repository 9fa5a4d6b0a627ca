"""The lander's part of a sol (OLCS): the panorama, receiving a compound task and executing it
autonomously while telemetry goes down.

The panorama is rendered in simulation through a disturbed Imaging Head
(``acquire_panorama``, seeded) and saved as a PANORAMA_DIR in the lander's CFDP filestore
(without the simulation's truth file). A compound task arrives as YAML (see
:meth:`GroundStation.compound_task_yaml`); the lander checks it against its own routine library
and sites and rejects what it cannot run (the ground gets a PUS 1,8 report with the reason).
Execution is the ordinary dry run (:class:`nkauto.run.dry_run.DryRun`) of the mission with the uplinked
plan: its tick hook moves the link's clock to the run's time (Mars time = the task's arrival +
the run's time), sends every run event as it happens and a housekeeping report every
``housekeeping_s`` as PUS 3,25 telemetry, and carries the ISC's operator requests over the link
(``ctx.space_link``).
"""
from __future__ import annotations

import dataclasses
import gzip
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def render_heights(world: Any, resolution_m: float) -> Any:
    """The heights the cameras see: the terrain with the rocks raised (``dem_from_world``)."""
    from nkauto.terrain.dem import dem_from_world

    return dem_from_world(world, min(resolution_m, world.terrain.resolution_m))


def acquire_panorama(mission: Any, seed: int, directory: Path) -> tuple[Any, dict[str, Any]]:
    """Render the sol's panorama with a head disturbed by landing and save it (no truth file).
    Returns (panorama, truth) where truth holds the disturbed rig and PTU for the report."""
    from nkauto.camera import panorama as pn
    from nkauto.sim import panorama as sim_pn

    ops = mission.operations.panorama
    w = mission.world
    W, H = ops.image_px
    f_px = sim_pn.PANO_F_PX * W / sim_pn.PANO_IMAGE_SIZE[0]  # same field of view at any image size
    rig_true, ptu_true, rig_nominal = sim_pn.perturbed_rig_and_ptu(seed, f_px=f_px, image_size=(W, H))
    dem = render_heights(w, 0.05)
    lx, ly = w.lander.position_m
    j, i = dem.cell(lx, ly)
    head = (float(lx), float(ly), float(dem.heights[j, i]) + float(w.imaging_head_height_m))
    pano = sim_pn.acquire_panorama(
        dem.heights.astype(np.float32), dem.resolution, dem.origin, rings=ops.rings, segments=ops.segments,
        pan_start_deg=math.degrees(ops.pan_start_rad), pan_step_deg=math.degrees(ops.pan_step_rad),
        tilt_deg=[math.degrees(t) for t in ops.tilt_rad], head_position_m=head, rig_true=rig_true,
        ptu_true=ptu_true, rig_nominal=rig_nominal, image_size=(W, H), f_px=f_px, seed=seed)
    truth = {"rig": rig_true, "ptu": ptu_true}
    pano.truth = None  # the truth stays in the simulation; it is not downlinked
    pn.save_panorama(pano, directory)
    return pano, truth


def parse_compound_task(text: str, mission: Any) -> dict[str, Any]:
    """The uplinked compound task, checked against the lander's library; ``ValueError`` with the
    reason when the lander cannot execute it."""
    from nkauto.errors import MissionError
    from nkauto.yaml_source import load_yaml_text, plain

    try:
        doc = plain(load_yaml_text(text, "uplinked compound task"))
    except MissionError as exc:
        raise ValueError(f"compound task is not valid YAML: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("routine"), str):
        raise ValueError("compound task without a routine name")
    routine = mission.routines.get(doc["routine"])
    if routine is None:
        raise ValueError(f"unknown routine '{doc['routine']}' in the on-board library")
    if routine.level != "compound_task":
        raise ValueError(f"'{doc['routine']}' is a {routine.level} routine, not a compound task")
    args = doc.get("args") or {}
    if not isinstance(args, dict):
        raise ValueError("compound task arguments must be a mapping")
    sites = args.get("sites") if "sites" in args else ([args["site"]] if "site" in args else [])
    for s in sites or []:
        site = mission.sites.get(s)
        if site is None:
            raise ValueError(f"unknown site '{s}'")
        up = (doc.get("sites") or {}).get(s)
        if up is not None and math.hypot(up[0] - site.position_m[0], up[1] - site.position_m[1]) > 0.01:
            raise ValueError(f"site '{s}' is at {tuple(site.position_m)} on board, not {tuple(up)}")
    return doc


def mission_for_task(mission: Any, doc: dict[str, Any]) -> Any:
    """The on-board mission with the uplinked plan (one compound-task call)."""
    from nkauto.mission.model import PlanStep
    from nkauto.yaml_source import load_yaml_text

    args = load_yaml_text(_dump({"args": doc.get("args") or {}}), "<uplinked compound task>")["args"]
    return dataclasses.replace(mission, plan=[PlanStep(doc["routine"], args, None)])


def _dump(obj: Any) -> str:
    import yaml

    return yaml.safe_dump(obj, default_flow_style=True)


class SpaceLinkAsk:
    """``ctx.space_link`` for the ISC's ``ask_operator``: sends the request over the link and
    returns the exchange whose ``answer`` the step polls. Requests are made plain JSON first."""

    def __init__(self, bridge: Any, on_ask: Callable[[Any], None] | None = None):
        self.bridge = bridge
        self.on_ask = on_ask
        self.exchanges: list[Any] = []

    def ask(self, request: dict) -> Any:
        from nkauto.run.fault_schedule import jsonable

        ex = self.bridge.ask(_json_plain(jsonable(dict(request))))
        self.exchanges.append(ex)
        if self.on_ask is not None:
            self.on_ask(ex)
        return ex


def _json_plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_plain(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class UplinkedPaths:
    """The lander's planner while it executes an uplinked compound task (seed §1: the ground's
    way-points are uploaded for autonomous execution): the ground's path to a site is flown when
    the rover sets out for it from where the ground planned it from (within ``start_tol_m``), once;
    any other request (a re-plan after a recovery, a leg the ground did not plan) goes to the
    on-board planner plugin."""

    def __init__(self, onboard: Any, paths: dict[str, list], sites: dict[str, Any], start_tol_m: float = 0.3):
        self.onboard = onboard
        self.paths = {k: [(float(x), float(y), math.radians(float(h))) for x, y, h in v]
                      for k, v in (paths or {}).items() if len(v) >= 2}
        self.sites = sites
        self.start_tol_m = start_tol_m
        self.used: list[str] = []
        self.onboard_plans = 0

    def plan(self, start: Any, goal_xy: Any, mission: Any) -> Any:
        from nkauto.types import PathPlan

        name = next((n for n in self.paths if math.hypot(self.sites[n].position_m[0] - goal_xy[0],
                                                         self.sites[n].position_m[1] - goal_xy[1]) < 0.01), None)
        path = self.paths.get(name) if name is not None else None
        if name is not None and path is not None and name not in self.used and \
                math.hypot(path[0][0] - start[0], path[0][1] - start[1]) <= self.start_tol_m:
            self.used.append(name)
            wps = [(float(start[0]), float(start[1]), float(start[2]))] + path[1:]
            return PathPlan(wps, planner="uplinked ground path", info={"uplinked": True, "site": name})
        self.onboard_plans += 1
        return self.onboard.plan(start, goal_xy, mission)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.onboard, name)


class Execution:
    """One compound task executed autonomously on the lander, starting at Mars time ``t0_s``."""

    def __init__(self, prepared: Any, link: Any, bridge: Any, ledger: Any, t0_s: float, seed: int,
                 housekeeping_s: float, telemetry: Any = None, on_tick: Callable[[Any], None] | None = None,
                 paths: dict[str, list] | None = None):
        from nkauto.run.dry_run import DryRun

        self.link, self.bridge, self.ledger = link, bridge, ledger
        self.t0_s = float(t0_s)
        self.housekeeping_s = float(housekeeping_s)
        self.sent_events = 0
        self.next_hk_s = self.t0_s
        self.hk_sent = 0
        self.events_sent = 0
        self.sent: list[dict[str, Any]] = []  # every report sent (telemetry is best effort: some are lost)
        self.asker = SpaceLinkAsk(bridge)
        self._on_tick = on_tick
        self._hooked = False
        self.planner: UplinkedPaths | None = None

        def with_paths(role: str, obj: Any) -> Any:  # the planner is made inside run()
            if role == "planner" and paths:
                self.planner = UplinkedPaths(obj, paths, prepared.mission.sites)
                return self.planner
            return obj

        self.run = DryRun(prepared, seed=seed, telemetry=telemetry, on_tick=self._tick, wrap_component=with_paths)

    def mars_time(self, t_run_s: float) -> float:
        return self.t0_s + float(t_run_s)

    def _tick(self, run: Any) -> None:
        if not self._hooked:  # the context exists from the first tick on
            self._hooked = True
            run.ctx.space_link = self.asker
            run.ctx.tick_hooks.insert(0, self._hook)
            self._hook(run.ctx)
        if self._on_tick is not None:
            self._on_tick(run)

    def _hook(self, ctx: Any) -> None:
        now = self.mars_time(ctx.t_s)
        self.bridge.advance_to(now)  # the link's clock follows the run's
        self.flush_events()
        if now >= self.next_hk_s:
            self.housekeeping(ctx)
            self.next_hk_s = now + self.housekeeping_s

    def flush_events(self) -> None:
        """Every run event not yet sent goes down as one PUS 3,25 report, stamped with its Mars time."""
        events = self.run.events
        while self.sent_events < len(events):
            t, kind, detail = events[self.sent_events]
            self.sent_events += 1
            values = {"type": "event", "t_mars_s": round(self.mars_time(t), 3), "t_run_s": round(float(t), 3),
                      "kind": kind, "detail": str(detail)[:300]}
            with self.ledger.tagged("event reports (PUS 3,25)"):
                self.link.lander.send_telemetry(values)
            self.sent.append(values)
            self.events_sent += 1

    def housekeeping(self, ctx: Any) -> None:
        from nkauto.contract.keys import FIX_KEY

        fix = ctx.blackboard.get(FIX_KEY)
        st = ctx.rover.wrapped.status() if hasattr(ctx.rover, "wrapped") else {}
        values = {"type": "housekeeping", "t_mars_s": round(self.mars_time(ctx.t_s), 3), "t_run_s": round(ctx.t_s, 3),
                  "sites_reached": len(ctx.sites_reached),
                  "fix": [round(fix.x, 3), round(fix.y, 3)] if getattr(fix, "ok", False) else None,
                  "tether_m": round(float(st.get("tether_m", 0.0)), 2),
                  "isc_events": len(ctx.isc_events), "strategies": len(ctx.strategies_invoked)}
        with self.ledger.tagged("housekeeping (PUS 3,25)"):
            self.link.lander.send_telemetry(values)
        self.sent.append(values)
        self.hk_sent += 1

    def execute(self) -> Any:
        result = self.run.run()
        # after the last tick: bring the link to the end of the run and send what is left
        self.bridge.advance_to(self.mars_time(result.summary["sim_time_s"]))
        self.flush_events()
        self.housekeeping(result.ctx)
        return result


def compress_to(src: Path, dst: Path) -> Path:
    """gzip ``src`` into ``dst`` (what goes down of the run's telemetry file)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    with open(src, "rb") as fi, open(dst, "wb") as raw, \
            gzip.GzipFile(filename=src.name, mode="wb", compresslevel=6, fileobj=raw, mtime=0) as fo:
        shutil.copyfileobj(fi, fo)
    return dst


__all__ = ["acquire_panorama", "parse_compound_task", "mission_for_task", "Execution", "SpaceLinkAsk",
           "compress_to"]
