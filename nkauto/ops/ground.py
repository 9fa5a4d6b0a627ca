"""The ground station's work in a sol (seed §2): from the downlinked panorama to qualified
compound tasks ready for uplink.

:class:`GroundStation` calls the ground pipeline through its public functions, in order:
calibrate the Imaging Head from the panorama (``calibrate_head``), build the DEM with a terrain
model of the plugin registry (``seed_ncc_dp`` by default), order the sites around the lander
and plan every leg on that DEM under the tether budget (``order_sites``, ``GroundPlanner``),
qualify the routines (``qualify_mission``, which reuses standing records) and check the compound
tasks against the records (``uplink_check``). Each step that cannot be done falls back as the
operations issue allows (nominal head, true DEM) and says so in :attr:`GroundStation.notes`.
Only compound tasks that qualified are turned into uplinkable YAML.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from nkauto.ground.terrain import complete_dem, terrain_model


@dataclass
class LegPlan:
    frm: str
    to: str
    status: str
    length_m: float = 0.0
    waypoints: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, heading rad


@dataclass
class GroundProducts:
    """What the ground made of the panorama."""

    calibration: str = ""  # how the head was calibrated
    head: tuple[Any, Any] | None = None  # (rig, ptu) the DEM was built with
    dem_path: str = ""  # "panorama" or "true_dem"
    dem_note: str = ""
    dem: Any = None
    coverage: float = 0.0  # share of DEM cells seen
    order: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)  # site -> why
    legs: list[LegPlan] = field(default_factory=list)
    tether_planned_m: float = 0.0
    qualification: dict[str, Any] = field(default_factory=dict)
    unqualified: list[str] = field(default_factory=list)
    tasks: list[tuple[str, str]] = field(default_factory=list)  # (name, YAML text) ready for uplink
    refused: list[tuple[str, str]] = field(default_factory=list)  # (name, why)
    timings_s: dict[str, float] = field(default_factory=dict)


class GroundStation:
    """The OGCS for one sol of a mission (``mission.operations`` set)."""

    def __init__(self, mission: Any, host: Any, seed: int, progress: Callable[[str], None] | None = None,
                 options: dict[str, dict[str, Any]] | None = None):
        self.mission = mission
        self.host = host
        self.options = options or {}  # the checked plugin options (Prepared.options)
        self.seed = seed
        self.ops = mission.operations
        self.progress = progress or (lambda msg: None)
        self.notes: list[str] = []

    # -- calibration and terrain ---------------------------------------------------------------
    def calibrate(self, pano: Any, out_dir: Path | None) -> tuple[Any, Any, str]:
        """(rig, ptu, how): the head calibrated from the terrain images, or the nominal head."""
        from nkauto.camera.panorama import save_calibration
        from nkauto.ground.calibration.head import calibrate_head

        try:
            cal = calibrate_head(pano, seed=self.seed)
        except Exception as exc:  # noqa: BLE001 - any failure of the calibration falls back
            how = f"nominal head (calibration failed: {type(exc).__name__}: {exc})"
            self.notes.append(how)
            return pano.rig, pano.ptu, how
        rel = cal.relative
        how = (f"calibrated from the panorama: {rel.n_inliers}/{rel.n_matches} stereo inliers, epipolar rms "
               f"{rel.rms_px:.3f} px, tilt offset {math.degrees(cal.ptu.tilt_offset_rad):.3f} deg, "
               f"axis skew {math.degrees(cal.ptu.axis_skew_rad):.3f} deg")
        if out_dir is not None:
            save_calibration(cal.rig, cal.ptu, out_dir / "calibration.yaml")
        return cal.rig, cal.ptu, how

    def build_dem(self, pano: Any, rig: Any, ptu: Any) -> tuple[Any, str, str]:
        """(dem, path, note): the DEM from the panorama with the chosen terrain model, or the
        simulated world's true DEM when that is asked for or the terrain model fails."""
        from nkauto.terrain.dem import dem_from_world

        res = self.ops.terrain_resolution_m
        method = self.ops.terrain_method
        if method != "true_dem":
            try:
                model = terrain_model(self.host, method)
                result = model.build(pano, rig, ptu, res, texture=False)
                dem = result.dem
                seen = float(np.isfinite(dem.heights).mean())
                if seen <= 0.0:
                    raise ValueError("no cell of the DEM was seen")
                x0, x1, y0, y1 = dem.extent
                return dem, f"panorama ({method})", (
                    f"DEM: from the panorama ({method}), "
                    f"{dem.shape[1]} x {dem.shape[0]} cells of "
                    f"{res * 100:g} cm over x {x0:.1f}..{x1:.1f} m, y {y0:.1f}..{y1:.1f} m, "
                    f"coverage {100 * seen:.1f} %")
            except Exception as exc:  # noqa: BLE001 - the issue allows the true DEM as the fallback
                why = f"terrain modelling unavailable: {type(exc).__name__}: {exc}"
                self.notes.append(why)
                dem = dem_from_world(self.mission.world, res)
                return dem, "true_dem", f"DEM: true DEM ({why})"
        dem = dem_from_world(self.mission.world, res)
        return dem, "true_dem", "DEM: true DEM (operations.terrain.method: true_dem)"

    # -- planning ------------------------------------------------------------------------------
    def plan_ring(self, dem: Any, sites: list[str]) -> tuple[list[str], dict[str, str], list[LegPlan]]:
        """Order ``sites`` around the lander and plan each leg on ``dem`` (validated by
        simulation on a world made from the DEM) under the tether budget, with the mission's
        planner (:func:`nkauto.ground.planning.terrain_planner`)."""
        from nkauto.ground.planning import terrain_planner
        from nkauto.terrain.dem import world_model_from_dem
        from nkauto.types import TourSite

        w = self.mission.world
        world = world_model_from_dem(dem, w.rover)
        legs_planner = terrain_planner(self.host, self.mission, self.options).on_terrain(
            dem, world, escape_start_m=0.15)
        sx, sy = legs_planner.departure_point(*w.rover.start_position_m)
        if (sx, sy) != tuple(w.rover.start_position_m):
            self.notes.append(f"the rover's start {tuple(w.rover.start_position_m)} is not free on the DEM (unseen "
                              f"ground beside it): the first leg is planned from ({sx:.2f}, {sy:.2f})")
        used = float(math.hypot(sx - w.lander.tether_anchor_m[0], sy - w.lander.tether_anchor_m[1]))
        ms = self.mission.sites
        cand = [TourSite(n, ms[n].position_m[0], ms[n].position_m[1], ms[n].priority) for n in sites]
        tour = legs_planner.plan_tour(cand, (sx, sy, w.rover.start_heading_rad), tuple(w.lander.position_m),
                                      w.tether_budget_m, tether_used_m=used)
        legs = [LegPlan(lg.frm, lg.to, lg.plan.status, float(lg.plan.info.get("length_m", lg.plan.length_m)),
                        [(float(x), float(y), float(h)) for x, y, h in lg.plan.waypoints]) for lg in tour.legs]
        return tour.order, dict(tour.reasons), legs

    # -- qualification and the uplink ------------------------------------------------------------
    def qualify(self) -> tuple[dict[str, Any], list[str]]:
        """Qualify the mission's routines (standing records are reused), save the records, and
        return (summary, compound tasks of the plan that are NOT qualified)."""
        from nkauto.qualify import qualify_mission, save_records, uplink_check

        t0 = time.perf_counter()
        shown: set[str] = set()

        def progress(msg: str) -> None:  # one line per routine run, not one per scenario
            name = msg.strip().split(":", 1)[0]
            if name and name not in shown:
                shown.add(name)
                self.progress(f"    qualifying {name} (6 worst-case scenarios)")

        rows, doc = qualify_mission(self.mission, self.host, progress=progress)
        save_records(self.mission.path, doc)
        bad = uplink_check(self.mission, doc, self.host)
        summary = {"routines": len(rows), "qualified": sum(bool(r.qualified) for r in rows),
                   "reused": sum(r.how == "reused" for r in rows),
                   "not_qualified": [r.routine for r in rows if not r.qualified],
                   "wall_s": round(time.perf_counter() - t0, 2)}
        return summary, bad

    def compound_task_yaml(self, step: Any, order: list[str], legs: list[LegPlan], record: dict | None) -> str:
        """The compound task as it goes up: the routine call with the ground's site order, the
        sites' positions, the planned path of every leg (reference) and the qualification."""
        args = _plain(step.args)
        if "sites" in args:
            args["sites"] = [s for s in order if s in set(args["sites"])]
        ms = self.mission.sites
        sites = args.get("sites") or ([args["site"]] if "site" in args else [])
        doc = {"routine": step.routine, "args": args,
               "sites": {n: [round(float(v), 4) for v in ms[n].position_m] for n in sites if n in ms},
               "paths": {lp.to: [[round(x, 3), round(y, 3), round(math.degrees(h), 1)] for x, y, h in lp.waypoints]
                         for lp in legs if lp.to in sites},
               "qualification": {"hash": (record or {}).get("hash"), "timestamp": (record or {}).get("timestamp")}}
        return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)

    def process(self, pano_dir: Path, out_dir: Path | None) -> GroundProducts:
        """The whole ground pass over a downlinked panorama."""
        from nkauto.camera.panorama import load_panorama
        from nkauto.qualify import load_records

        p = GroundProducts()
        t = time.perf_counter()
        pano = load_panorama(pano_dir)
        rig, ptu, p.calibration = self.calibrate(pano, out_dir)
        p.head = (rig, ptu)
        p.timings_s["calibration"] = time.perf_counter() - t
        self.progress(f"    head: {p.calibration}")
        t = time.perf_counter()
        dem, p.dem_path, p.dem_note = self.build_dem(pano, rig, ptu)
        p.dem = complete_dem(dem, self.mission.world)
        p.coverage = float(np.isfinite(p.dem.heights).mean())
        p.timings_s["dem"] = time.perf_counter() - t
        self.progress(f"    {p.dem_note}")
        if out_dir is not None:
            from nkauto.terrain.dem import save_dem

            save_dem(p.dem, out_dir / "DEM.yaml")
        t = time.perf_counter()
        wanted: list[str] = []
        for step in self.mission.plan:
            for s in _step_sites(step):
                if s not in wanted:
                    wanted.append(s)
        p.order, p.skipped, p.legs = self.plan_ring(p.dem, wanted)
        p.tether_planned_m = float(sum(lp.length_m for lp in p.legs))
        p.timings_s["planning"] = time.perf_counter() - t
        self.progress(f"    ring planned on the DEM: {len(p.order)}/{len(wanted)} sites "
                      f"({', '.join(p.order)}), {p.tether_planned_m:.1f} m of tether"
                      + (f"; skipped {', '.join(f'{k} ({v})' for k, v in p.skipped.items())}" if p.skipped else ""))
        t = time.perf_counter()
        p.qualification, p.unqualified = self.qualify()
        p.timings_s["qualification"] = time.perf_counter() - t
        q = p.qualification
        self.progress(f"    qualification: {q['qualified']}/{q['routines']} routines qualified "
                      f"({q['wall_s']:.1f} s wall)")
        records = load_records(self.mission.path).get("routines", {})
        for step in self.mission.plan:
            if step.routine in p.unqualified:
                p.refused.append((step.routine, "not qualified: its qualification does not stand "
                                  "(run `nkauto qualify`)"))
                continue
            if not p.order and _step_sites(step):
                p.refused.append((step.routine, "no site of it is reachable on the DEM"))
                continue
            p.tasks.append((step.routine, self.compound_task_yaml(step, p.order, p.legs, records.get(step.routine))))
        return p


def _plain(value: Any) -> Any:
    from nkauto.yaml_source import plain

    return plain(value)


def _step_sites(step: Any) -> list[str]:
    args = _plain(step.args) or {}
    if "sites" in args:
        return list(args["sites"])
    if "site" in args:
        return [args["site"]]
    return []


def check_terrain_method(mission: Any, host: Any) -> None:
    """A located error when ``operations.terrain.method`` names no terrain model."""
    from nkauto.errors import MissionError

    ops = mission.operations
    if ops.terrain_method == "true_dem":
        return
    names = host.registry("terrain model").names()
    if ops.terrain_method not in names:
        raise MissionError(f"operations.terrain.method: unknown terrain model '{ops.terrain_method}' "
                           f"(known: {', '.join(['true_dem', *names])})", ops.method_mark)


__all__ = ["GroundStation", "GroundProducts", "LegPlan", "check_terrain_method"]
