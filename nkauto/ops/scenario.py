"""One sol of operations end to end, on ONE simulated clock (``nkauto sol-ops``).

1. The lander acquires the stereo panorama and downlinks its files by CFDP class 2.
2. The ground calibrates the Imaging Head, builds the DEM, orders and plans the ring on it,
   qualifies the routines and uplinks the qualified compound task(s) as PUS telecommands;
   an unqualified one is refused and nothing is executed.
3. The lander receives the compound task and executes it autonomously (the dry run ticking,
   its tick hook moving the link's clock); events and housekeeping go down as telemetry, the
   ISC's operator request goes down and the answer comes back up over the same link.
4. End of sol: the run's telemetry file (gzip) goes down by CFDP.

The clock is the link's :class:`~nkauto.link.clock.SimClock`; Mars time 0 is the start of the
sol. Every event is kept with its Mars time and the time the ground learned of it
(:mod:`.timeline`); bytes are counted per direction and kind (:mod:`.ledger`).
"""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

from nkauto.errors import UserError
from nkauto.ground.operator import answer_request
from nkauto.ops.ground import GroundStation, check_terrain_method
from nkauto.ops.ledger import LinkLedger
from nkauto.ops.timeline import TimelineEntry, category_of, plot_timeline

#: safety limit on waiting for the link, in round trips beyond the ideal transfer time
_WAIT_ROUND_TRIPS = 12


@dataclass
class SolResult:
    summary: dict[str, Any]
    timeline: list[TimelineEntry] = field(default_factory=list)
    phases: list[tuple[str, float, float]] = field(default_factory=list)
    run: Any = None  # the dry run's RunResult (None when nothing was executed)
    ok: bool = False


class _SubDir:
    """A folder inside a :class:`ReportDir` being written, with the same ``path(name)``."""

    def __init__(self, base: Path):
        self.base = base
        base.mkdir(parents=True, exist_ok=True)

    def path(self, name: str) -> Path:
        return self.base / name


def _fmt_t(t: float) -> str:
    h, rem = divmod(int(round(t)), 3600)
    m, s = divmod(rem, 60)
    return f"{t:9.0f} s  {h:2d}:{m:02d}:{s:02d}"


class SolOps:
    """A sol of a mission with an ``operations:`` section; :meth:`run` does it all."""

    def __init__(self, mission: Any, host: Any, *, seed: int | None = None,
                 progress: Callable[[str], None] | None = None):
        if mission.operations is None:
            raise UserError(f"{mission.path}: no 'operations:' section (see docs/operations.md)")
        check_terrain_method(mission, host)
        self.mission, self.host = mission, host
        self.seed = mission.seed if seed is None else int(seed)
        self.ops = mission.operations
        self._say = progress or (lambda msg: None)
        self.timeline: list[TimelineEntry] = []
        self.phases: list[tuple[str, float, float]] = []
        self.clock: Any = None

    def say(self, msg: str) -> None:
        t = self.clock.now_s if self.clock is not None else 0.0
        self._say(f"[{_fmt_t(t)}] {msg}")

    def note(self, category: str, what: str, mars_s: float | None, ground_s: float | None,
             direction: str = "down") -> None:
        self.timeline.append(TimelineEntry(category, what, mars_s, ground_s, direction))

    # ------------------------------------------------------------------------------------------
    def run(self, report: Any = None) -> SolResult:
        """Run the sol; ``report`` is a :class:`~nkauto.outputs.ReportDir` (or None)."""
        from nkauto.link.endpoints import RunBridge, SpaceLink
        from nkauto.link.model import LinkConfig

        wall0 = time.perf_counter()
        lk = self.ops.link
        contacts = None if lk.contacts is None else tuple(lk.contacts)
        up = LinkConfig(delay_s=lk.delay_s, rate_bps=lk.uplink_bit_s, loss=lk.loss, blackouts=tuple(lk.blackouts),
                        contacts=contacts)
        down = LinkConfig(delay_s=lk.delay_s, rate_bps=lk.downlink_bit_s, loss=lk.loss,
                          blackouts=tuple(lk.blackouts), contacts=contacts)
        work = Path(tempfile.mkdtemp(prefix="nkauto-solops-"))
        try:
            with SpaceLink(up, down, seed=self.seed, workdir=work) as link:
                self.link, self.clock = link, link.clock
                self.ledger = LinkLedger(link)
                self.bridge = RunBridge(link, self._operator, self._operator_time)
                self._requests_at_ground: list[tuple[float, dict]] = []
                self._answer_parts: list[dict[str, float]] = []   # per request: computation, operator
                self._received: set[tuple] = set()
                link.ground.on_telemetry(self._on_telemetry)
                self._file_arrived: Callable[[Path, Any], None] | None = None
                link.ground.on_file(lambda path, rec: self._file_arrived and self._file_arrived(path, rec))
                result = self._sol(link, report, wall0)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        return result

    # -- the ground's callbacks ------------------------------------------------------------------
    def _on_telemetry(self, values: dict, t_generated_s: float) -> None:
        now = self.clock.now_s
        kind = values.get("type")
        self._received.add((kind, values.get("t_mars_s"), values.get("kind")))
        if kind == "event":
            self.note(category_of(values.get("kind", "")), f"{values.get('kind')}: {values.get('detail')}",
                      float(values.get("t_mars_s", t_generated_s)), now)
        elif kind == "housekeeping":
            self.note("housekeeping", f"housekeeping: {values.get('sites_reached')} sites",
                      float(values.get("t_mars_s", t_generated_s)), now)
        else:
            self.note("telemetry", str(values.get("what", kind)), t_generated_s, now)

    def _operator_time(self, request: dict, computation_wall_s: float) -> float:
        """Seconds from a request's arrival on the ground to its answer's uplink: the downlink of
        the image that came with it (its bytes at the link's downlink rate), the ground's
        computation on it (wall seconds here x ``ground.computer_factor``) and the operator's
        response (``ground.operator_s``); the parts go into the sol's summary."""
        ops = self.ops
        images = self._downlinked(request)
        downlink = images.downlink_s(ops.link.downlink_bit_s) if images is not None else 0.0
        computation = computation_wall_s * ops.ground_computer_factor
        self._answer_parts.append({"image_downlink_s": round(downlink, 1),
                                   "ground_computation_s": round(computation, 3),
                                   "operator_s": float(ops.ground_operator_s)})
        return downlink + computation + float(ops.ground_operator_s)

    def _run_context(self) -> Any:
        return getattr(getattr(getattr(self, "execution", None), "run", None), "ctx", None)

    def _downlinked(self, request: dict) -> Any:
        """The images that went down with ``request`` (the ISC keeps them by the request's
        ``downlink`` number; they are not in the JSON that crossed the link)."""
        ctx = self._run_context()
        return None if ctx is None else ctx.isc.downlinked(request)

    def _operator(self, request: dict) -> dict:
        """The operator in the loop, on the ground: the ground's computation on what came down
        with the request (:func:`nkauto.ground.operator.answer_request`: for a suspected PTU
        offset, the head's pan slip measured on the downlinked image)."""
        self._requests_at_ground.append((self.clock.now_s, dict(request)))
        return answer_request(request, self._downlinked(request), self._run_context())

    # -- the sol -----------------------------------------------------------------------------
    def _wait(self, until: Callable[[], bool], what: str, budget_s: float) -> bool:
        limit = self.clock.now_s + budget_s + _WAIT_ROUND_TRIPS * self.link.rtt_s
        self.clock.run_until(t_end_s=limit, until=until)
        if not until():
            self.say(f"gave up waiting for {what} after {budget_s + _WAIT_ROUND_TRIPS * self.link.rtt_s:.0f} s")
            return False
        return True

    def _downlink_files(self, files: list[tuple[Path, str]], category: str) -> dict[str, Any]:
        """Send files by CFDP; wait until the ground has all of them. Returns their records."""
        got: dict[str, Any] = {}
        t_sent = self.clock.now_s

        def arrived(path: Path, rec: Any) -> None:
            got[rec.dest_file] = rec
            self.note(category, f"{category}: {Path(rec.dest_file).name}", t_sent, self.clock.now_s)

        self._file_arrived = arrived
        size = 0
        for path, dest in files:
            size += path.stat().st_size
            self.link.lander.send_file(path, dest)
        ideal = size * 8.0 / self.ops.link.downlink_bit_s + self.ops.link.delay_s
        ok = self._wait(lambda: len(got) >= len(files), f"{len(files)} {category}s", 4 * ideal)
        self._file_arrived = None
        return {"ok": ok, "records": got, "bytes": size}

    def _sol(self, link: Any, report: Any, wall0: float) -> SolResult:
        from nkauto.ops.lander import (
            Execution,
            acquire_panorama,
            compress_to,
            mission_for_task,
            parse_compound_task,
        )
        from nkauto.report import TelemetryWriter
        from nkauto.run.outputs import write_run_report
        from nkauto.run.prepare import prepare

        m, ops = self.mission, self.ops
        summary: dict[str, Any] = {"mission": m.name, "seed": self.seed,
                                   "link": {"one_way_delay_s": ops.link.delay_s, "uplink_bit_s": ops.link.uplink_bit_s,
                                            "downlink_bit_s": ops.link.downlink_bit_s, "loss": ops.link.loss,
                                            "blackouts": [list(b) for b in ops.link.blackouts],
                                            "contacts": None if ops.link.contacts is None else
                                            [list(c) for c in ops.link.contacts]}}
        ground_dir = _SubDir(report.path("ground")) if report is not None else None
        # ---- phase 1: the panorama goes down --------------------------------------------------
        pano_dir = link.lander.root / "panorama"
        t = time.perf_counter()
        pano, truth = acquire_panorama(m, self.seed, pano_dir)
        n_pairs = len(pano.views)
        self.clock.run_until(t_end_s=n_pairs * ops.panorama.capture_s)
        t_pano = self.clock.now_s
        files = sorted(p for p in pano_dir.iterdir() if p.is_file())
        self.say(f"phase 1: panorama acquired on Mars: {n_pairs} stereo pairs, {len(files)} files, "
                 f"{sum(p.stat().st_size for p in files) / 1e6:.2f} MB "
                 f"({time.perf_counter() - t:.1f} s wall to render)")
        # one CFDP transaction for the whole panorama: cfdp-py runs one transaction at a time per
        # direction and each closes with a round trip (Finished), so 26 files would cost 26 RTTs
        bundle = bundle_dir(pano_dir, link.lander.root / "outbox" / "panorama.tar")
        with self.ledger.tagged("event reports (PUS 3,25)"):
            link.lander.send_telemetry({"type": "event", "t_mars_s": t_pano, "kind": "panorama",
                                        "detail": f"panorama taken: {n_pairs} pairs, {len(files)} files"})
        down = self._downlink_files([(bundle, "panorama.tar")], "panorama file")
        t_pano_down = self.clock.now_s
        if down["ok"]:
            unbundle(link.ground.root / "downlink" / "panorama.tar", link.ground.root / "downlink" / "panorama")
        self.phases.append(("1 panorama down", 0.0, t_pano_down))
        summary["panorama"] = {"pairs": n_pairs, "files": len(files), "bundle_bytes": down["bytes"],
                               "acquired_s": t_pano, "on_ground_s": t_pano_down, "complete": down["ok"]}
        if not down["ok"]:
            return self._finish(summary, report, wall0, None, ok=False, why="the panorama did not come down")
        self.say(f"phase 1 done: the panorama bundle ({len(files)} files) on the ground, verified by CFDP "
                 f"({down['bytes'] / 1e6:.2f} MB in {t_pano_down - t_pano:.0f} s)")
        # ---- phase 2: the ground -----------------------------------------------------------
        ground = GroundStation(m, self.host, self.seed, progress=self.say)
        products_dir = ground_dir.base if ground_dir is not None else link.ground.root / "products"
        products_dir.mkdir(parents=True, exist_ok=True)
        products = ground.process(link.ground.root / "downlink" / "panorama", products_dir)
        ground_time = ground_time_s(ops, products.timings_s)
        self.clock.run_until(t_end_s=t_pano_down + ground_time["charged_s"])
        t_up = self.clock.now_s
        self.say(f"phase 2: ground time charged {ground_time['charged_s']:.0f} s ({ground_time['how']})")
        self.note("ground", f"ground: {products.dem_note}", None, t_up, "ground")
        summary["ground"] = {"calibration": products.calibration, "dem_path": products.dem_path,
                             "dem": products.dem_note, "dem_coverage": round(products.coverage, 4),
                             "site_order": products.order, "sites_skipped": products.skipped,
                             "tether_planned_m": round(products.tether_planned_m, 2),
                             "legs": [{"from": lp.frm, "to": lp.to, "status": lp.status,
                                       "length_m": round(lp.length_m, 3), "waypoints": len(lp.waypoints)}
                                      for lp in products.legs],
                             "qualification": products.qualification, "unqualified": products.unqualified,
                             "refused": [{"task": n, "why": w} for n, w in products.refused],
                             "notes": ground.notes,
                             "wall_s": {k: round(v, 2) for k, v in products.timings_s.items()},
                             "time_s": ground_time}
        summary["dem_path"] = products.dem_path
        summary["ground"]["head_vs_truth"] = _head_errors(pano, truth, products.head)
        summary["ground"]["dem_vs_truth"] = _dem_errors(products.dem, m.world)
        for name, why in products.refused:
            self.say(f"phase 2: uplink REFUSED: compound task '{name}' {why}")
            self.note("compound task", f"refused: {name} ({why})", None, t_up, "ground")
        if not products.tasks:
            self.phases.append(("2 ground", t_pano_down, t_up))
            return self._finish(summary, report, wall0, None, ok=False, why="no qualified compound task to uplink")
        # ---- uplink ----------------------------------------------------------------------------
        received: list[tuple[float, dict]] = []

        def on_task(task: Any) -> None:
            doc = parse_compound_task(task.yaml_text, m)  # ValueError -> PUS 1,8 with the reason
            received.append((self.clock.now_s, doc))

        link.lander.on_compound_task(on_task)
        name, text = products.tasks[0]
        if len(products.tasks) > 1:
            self.say(f"phase 2: {len(products.tasks)} compound tasks qualified; this sol executes '{name}'")
        rec = link.ground.uplink_compound_task(name, text)
        self.say(f"phase 2 done: compound task '{name}' qualified and uplinked as {rec.packets} PUS 130,1 "
                 f"telecommand(s), {len(text.encode())} bytes of YAML")
        self._wait(lambda: bool(received) or rec.status in ("failed", "timed_out"), "the compound task",
                   len(text) * 8.0 / ops.link.uplink_bit_s + ops.link.delay_s)
        self.phases.append(("2 ground + uplink", t_pano_down, self.clock.now_s))
        if not received:
            summary["uplink"] = {"task": name, "status": rec.status, "reason": rec.reason}
            return self._finish(summary, report, wall0, None, ok=False,
                                why=f"the compound task did not reach the lander ({rec.status} {rec.reason})")
        t0, doc = received[0]
        self.note("compound task", f"compound task {name} uplinked", t0, rec.sent_s, "up")
        self.say(f"phase 3: lander received '{name}' ({', '.join(doc['args'].get('sites', []))}); "
                 "executing autonomously")
        # ---- phase 3: autonomous execution ---------------------------------------------------
        # the ground's DEM of this sol goes up with the task: a re-plan on board is made on it
        onboard = dataclasses.replace(mission_for_task(m, doc), ground_dem=products_dir / "DEM.yaml")
        prepared = prepare(onboard, self.host)
        run_dir = _SubDir(report.path("run")) if report is not None else None
        tel_path = run_dir.path("telemetry.sqlite") if run_dir is not None else \
            link.lander.root / "telemetry.sqlite"
        telemetry = TelemetryWriter(tel_path)
        reached = {"n": 0}

        def progress(run: Any) -> None:
            n = len(run.ctx.sites_reached)
            if n != reached["n"]:
                reached["n"] = n
                self.say(f"phase 3: reached {list(run.ctx.sites_reached)[-1]} "
                         f"({n}/{len(run.sites_planned)}) at run time {run.ctx.t_s:.0f} s")

        self.execution = Execution(prepared, link, self.bridge, self.ledger, t0, self.seed, ops.housekeeping_s,
                                   telemetry=telemetry, on_tick=progress, paths=doc.get("paths"))
        try:
            result = self.execution.execute()
        finally:
            telemetry.meta("mission", m.name)
            telemetry.meta("seed", str(self.seed))
            telemetry.close()
        t_end_run = self.clock.now_s
        self.phases.append(("3 autonomous execution", t0, t_end_run))
        if run_dir is not None:
            write_run_report(result, onboard, run_dir)
        rs = result.summary
        self.say(f"phase 3 done: {rs['outcome']}, {len(rs['sites_reached'])}/{len(rs['sites_planned'])} sites in "
                 f"{rs['sim_time_s']:.0f} s of run time; {self.execution.events_sent} event reports and "
                 f"{self.execution.hk_sent} housekeeping reports sent")
        # ---- phase 4: end of sol: the telemetry file goes down ---------------------------------
        gz = compress_to(tel_path, link.lander.root / "outbox" / "telemetry.sqlite.gz")
        tl = self._downlink_files([(gz, "telemetry.sqlite.gz")], "telemetry file")
        # the sol ends when the lander knows the file is delivered (the ground's CFDP Finished is up)
        self._wait(lambda: not link.lander.cfdp.busy, "the CFDP Finished of the telemetry file", ops.link.delay_s)
        # and both radios have sent what they were handed (so the ledger equals the link's counters)
        self.clock.run_until(t_end_s=self.clock.now_s + 600.0,
                             until=lambda: link.uplink.queued == 0 and link.downlink.queued == 0)
        t_sol = self.clock.now_s
        self.phases.append(("4 telemetry down", t_end_run, t_sol))
        identical = False
        got = link.ground.root / "downlink" / "telemetry.sqlite.gz"
        if tl["ok"] and got.is_file():
            identical = got.read_bytes() == gz.read_bytes()
            if ground_dir is not None:  # there is a report
                shutil.copyfile(got, ground_dir.path("telemetry.sqlite.gz"))
        self.say(f"phase 4 done: run telemetry file down ({tl['bytes'] / 1e6:.2f} MB gzip, "
                 f"{'byte-identical' if identical else 'NOT complete'})")
        summary["uplink"] = {"task": name, "status": rec.status, "sent_s": rec.sent_s, "received_s": t0,
                             "accepted_on_ground_s": rec.completed_s, "tries": rec.tries, "packets": rec.packets}
        summary["telemetry_file"] = {"bytes": tl["bytes"], "complete": tl["ok"], "byte_identical": identical,
                                     "sent_s": t_end_run, "on_ground_s": next(
                                         (r.finished_s for r in tl["records"].values()), None)}
        summary["run"] = {k: rs[k] for k in ("outcome", "sites_planned", "sites_reached", "final_position_error_m",
                                             "sim_time_s", "wall_s", "path_length_m", "tether_used_m",
                                             "safety_violations")}
        summary["run"]["t0_mars_s"] = t0
        pl = self.execution.planner
        summary["legs"] = {"flown_on_ground_path": list(pl.used) if pl else [],
                           "onboard_plans": pl.onboard_plans if pl else len(result.ctx.plans),
                           "ground_vs_onboard": _compare_plans(products.legs, result.ctx.plans, m.sites)}
        self._faults_and_operator(summary, result, t0)
        lost = [v for v in self.execution.sent if (v["type"], v["t_mars_s"], v.get("kind")) not in self._received]
        for v in lost:
            what = f"{v['kind']}: {v['detail']}" if v["type"] == "event" else "housekeeping"
            self.note(category_of(v["kind"]) if v["type"] == "event" else "housekeeping", f"{what} (never arrived)",
                      v["t_mars_s"], None, "lost")
        summary["telemetry_reports"] = {"sent": len(self.execution.sent), "lost": len(lost),
                                        "lost_reports": [{"t_mars_s": v["t_mars_s"], "type": v["type"],
                                                          "kind": v.get("kind")} for v in lost]}
        return self._finish(summary, report, wall0, result, ok=tl["ok"] and rs["success"])

    def _faults_and_operator(self, summary: dict[str, Any], result: Any, t0: float) -> None:
        rs = result.summary
        reached_t = [t for t, kind, _ in result.events if kind == "site_reached"]
        faults = []
        for f in rs["faults_injected"]:
            handled_by = None
            for s in result.ctx.strategies_invoked:
                if s["t_s"] >= f["start_s"] and any(t >= s["t_s"] for t in reached_t):
                    handled_by = s["strategy"]
                    break
            # handled: a strategy answered, and the sites reached since are reached in truth
            later = [a for a in rs.get("arrivals", []) if a["t_s"] >= f["start_s"]]
            within = sum(a["true_error_m"] <= a["tolerance_m"] for a in later)
            faults.append({"kind": f["kind"], "start_run_s": f["start_s"], "start_mars_s": round(t0 + f["start_s"], 3),
                           "handled": handled_by is not None and within == len(later), "handled_by": handled_by,
                           "arrivals_after": len(later), "arrivals_after_within_tolerance": within})
        summary["faults"] = faults
        summary["strategies_invoked"] = [{"strategy": s["strategy"], "event": s["event"],
                                          "hypothesis": s.get("hypothesis"), "t_mars_s": round(t0 + s["t_s"], 3)}
                                         for s in result.ctx.strategies_invoked]
        exchanges = []
        for k, ex in enumerate(self.execution.asker.exchanges):
            at_ground = self._requests_at_ground[k][0] if k < len(self._requests_at_ground) else None
            parts = self._answer_parts[k] if k < len(self._answer_parts) else {}
            trip = None if ex.answered_s is None else ex.answered_s - ex.asked_s
            on_ground = sum(parts.values())
            exchanges.append({"hypothesis": ex.request.get("hypothesis"), "asked_mars_s": round(ex.asked_s, 3),
                              "received_on_ground_s": None if at_ground is None else round(at_ground, 3),
                              "answered_on_mars_s": None if ex.answered_s is None else round(ex.answered_s, 3),
                              "round_trip_s": None if trip is None else round(trip, 3),
                              # the round trip's parts: on the ground, and the link (light time both ways,
                              # frames, passes, retries) for the rest
                              **parts, "link_s": None if trip is None else round(trip - on_ground, 3),
                              "tries": ex.tries, "answer": ex.answer})
            if at_ground is not None:
                self.note("operator", f"operator request ({ex.request.get('hypothesis')})", ex.asked_s, at_ground)
                if ex.answered_s is not None:
                    self.note("operator", f"operator answer {ex.answer.get('action')}", ex.answered_s, at_ground, "up")
        summary["operator_exchanges"] = exchanges

    def _finish(self, summary: dict[str, Any], report: Any, wall0: float, result: Any, *, ok: bool,
                why: str = "") -> SolResult:
        wall = time.perf_counter() - wall0
        sim = self.clock.now_s
        summary["ok"] = bool(ok)
        if why:
            summary["stopped"] = why
            self.say(f"sol ended early: {why}")
        planned = summary.get("run", {}).get("sites_planned") or summary.get("ground", {}).get("site_order") or []
        summary["sites_planned"] = len(planned)
        summary["sites_reached"] = len(summary.get("run", {}).get("sites_reached", []))
        faults = summary.get("faults", [])
        summary["faults_injected"] = len(faults) if result is not None else len(self.mission.faults)
        summary["faults_handled"] = sum(f["handled"] for f in faults)
        summary["bytes"] = self.ledger.as_dict()
        summary["bytes_up"] = self.ledger.total("up")
        summary["bytes_down"] = self.ledger.total("down")
        summary["frames_lost"] = {d: summary["bytes"][d]["frames_lost"] for d in ("up", "down")}
        summary["sim_time_s"] = round(sim, 3)
        summary["wall_s"] = round(wall, 3)
        summary["sim_wall_ratio"] = round(sim / wall, 1) if wall > 0 else None
        summary["timeline"] = [e.as_dict() for e in sorted(self.timeline, key=lambda e: (e.ground_s or 0.0))]
        summary["phases"] = [{"phase": n, "start_s": round(a, 3), "end_s": round(b, 3)} for n, a, b in self.phases]
        if report is not None:
            from nkauto.run.outputs import _json_default

            report.path("summary.json").write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")
            plot_timeline(self.timeline, self.phases, report.path("timeline.png"),
                          f"{self.mission.name}, seed {self.seed}: "
                          f"{summary['sites_reached']}/{summary['sites_planned']} sites, "
                          f"{summary['faults_handled']}/{summary['faults_injected']} faults handled",
                          self.ops.link.delay_s, blackouts=self.ops.link.blackouts,
                          contacts=self.ops.link.contacts)
        return SolResult(summary, list(self.timeline), list(self.phases), result, ok)


def ground_time_s(ops: Any, timings_s: dict[str, float]) -> dict[str, Any]:
    """The simulated time the ground takes from the last panorama file to the uplink: its measured
    computation (calibration, DEM, planning, qualification: wall seconds here) scaled by the ground
    computer's factor, plus the operators' review; or the mission's fixed ``processing_s``."""
    computed = float(sum(timings_s.values()))
    out: dict[str, Any] = {"computation_wall_s": round(computed, 2), "computer_factor": ops.ground_computer_factor,
                           "computation_s": round(computed * ops.ground_computer_factor, 2),
                           "review_s": ops.ground_review_s}
    if ops.ground_processing_s is not None:
        out.update(charged_s=float(ops.ground_processing_s), how=f"fixed processing_s {ops.ground_processing_s:g} s")
    else:
        out.update(charged_s=round(out["computation_s"] + ops.ground_review_s, 2),
                   how=f"measured: {computed:.0f} s computation x {ops.ground_computer_factor:g} + "
                       f"{ops.ground_review_s:g} s review")
    return out


def _head_errors(pano: Any, truth: dict[str, Any], head: tuple[Any, Any] | None) -> dict[str, Any]:
    """How far the cameras' orientations in the world are from the disturbed head's, over every
    image of the panorama: with the nominal head and with the ground's calibration (simulation
    only: the ground never sees the truth)."""
    import numpy as np

    from nkauto.camera.panorama import camera_pose_world
    from nkauto.ground.calibration.relative import angle_deg

    out = {}
    for name, (rig, ptu) in (("nominal", (pano.rig, pano.ptu)), ("calibrated", head or (None, None))):
        if rig is None or ptu is None:
            continue
        errs = [angle_deg(camera_pose_world(rig, ptu, pano.head_position_m, v.pan_rad, v.tilt_rad, w)[0],
                          camera_pose_world(truth["rig"], truth["ptu"], pano.head_position_m, v.pan_rad,
                                            v.tilt_rad, w)[0])
                for v in pano.views for w in ("left", "right")]
        out[f"{name}_median_deg"] = round(float(np.median(errs)), 4)
        out[f"{name}_max_deg"] = round(float(np.max(errs)), 4)
    return out


def _dem_errors(dem: Any, world: Any) -> dict[str, Any]:
    """Height error of the ground's DEM against the simulated terrain with its rocks, over the
    cells the DEM has (simulation only)."""
    import numpy as np

    from nkauto.ops.lander import render_heights

    truth = render_heights(world, 0.05)
    fin = np.isfinite(dem.heights)
    jj, ii = np.nonzero(fin)
    xs, ys = dem.origin[0] + ii * dem.resolution, dem.origin[1] + jj * dem.resolution
    tj = np.clip(np.round((ys - truth.origin[1]) / truth.resolution).astype(int), 0, truth.shape[0] - 1)
    ti = np.clip(np.round((xs - truth.origin[0]) / truth.resolution).astype(int), 0, truth.shape[1] - 1)
    err = np.abs(dem.heights[fin] - truth.heights[tj, ti])
    if err.size == 0:
        return {}
    return {"cells": int(err.size), "median_abs_m": round(float(np.median(err)), 4),
            "p90_abs_m": round(float(np.percentile(err, 90)), 4)}


def _compare_plans(legs: list[Any], plans: list[Any], sites: dict[str, Any]) -> list[dict[str, Any]]:
    """Per site: the ground's leg on the panorama DEM next to the first plan the rover flew there
    (the uplinked ground path itself, or the on-board planner's when it re-planned)."""
    import numpy as np

    out = []
    for lp in legs:
        sx, sy = sites[lp.to].position_m
        onboard = next((p for p in plans if p.waypoints and math.hypot(p.waypoints[-1][0] - sx,
                                                                        p.waypoints[-1][1] - sy) < 0.05), None)
        length = None
        if onboard is not None:
            w = np.asarray([q[:2] for q in onboard.waypoints], float)
            length = float(np.hypot(*np.diff(w, axis=0).T).sum())
        out.append({"site": lp.to, "ground_m": round(lp.length_m, 3),
                    "flown_m": None if length is None else round(length, 3),
                    "flown_by": None if onboard is None else onboard.planner})
    return out


def bundle_dir(directory: Path, tar_path: Path) -> Path:
    """The files of ``directory`` as one uncompressed tar (the PNGs are compressed already)."""
    import tarfile

    tar_path.parent.mkdir(parents=True, exist_ok=True)
    with tarfile.open(tar_path, "w", format=tarfile.PAX_FORMAT) as tar:
        for p in sorted(directory.iterdir()):
            if p.is_file():
                info = tar.gettarinfo(str(p), arcname=p.name)
                info.mtime, info.uid, info.gid, info.uname, info.gname = 0, 0, 0, "", ""
                with open(p, "rb") as fh:
                    tar.addfile(info, fh)
    return tar_path


def unbundle(tar_path: Path, directory: Path) -> list[Path]:
    """Extract a downlinked bundle (plain files only, no paths outside ``directory``)."""
    import tarfile

    directory.mkdir(parents=True, exist_ok=True)
    out = []
    with tarfile.open(tar_path, "r") as tar:
        for member in tar.getmembers():
            name = Path(member.name).name
            if not member.isfile() or name != member.name or name.startswith("."):
                raise UserError(f"{tar_path}: unexpected member {member.name!r} in the panorama bundle")
            src = cast(IO[bytes], tar.extractfile(member))  # a regular file (checked above)
            (directory / name).write_bytes(src.read())
            out.append(directory / name)
    return out


def summary_lines(s: dict[str, Any]) -> list[str]:
    """The final printed summary."""
    out = [f"{s['mission']} (seed {s['seed']}): {'OK' if s['ok'] else 'NOT OK'}"
           + (f" - {s['stopped']}" if s.get("stopped") else "")]
    if "dem_path" in s:
        hv = s["ground"].get("head_vs_truth", {})
        if hv:
            out.append(f"  head: camera orientation error vs the disturbed head, median over the panorama: nominal "
                       f"{hv.get('nominal_median_deg', float('nan')):.3f} deg -> calibrated "
                       f"{hv.get('calibrated_median_deg', float('nan')):.3f} deg")
        out.append(f"  {s['ground']['dem']}")
        for note in s["ground"].get("notes", []):
            out.append(f"  note: {note}")
        gt = s["ground"].get("time_s")
        if gt:
            out.append(f"  ground time: {gt['charged_s']:.0f} s ({gt['how']}; computation "
                       f"{gt['computation_wall_s']:.1f} s wall here)")
        dv = s["ground"].get("dem_vs_truth", {})
        if dv:
            out.append(f"  DEM height error vs the simulated terrain: median {dv['median_abs_m'] * 1000:.1f} mm, "
                       f"90 % {dv['p90_abs_m'] * 1000:.1f} mm over {dv['cells']} cells")
    for f in s.get("faults", []):
        out.append(f"  fault {f['kind']} at Mars {f['start_mars_s']:.0f} s: "
                   + (f"handled by {f['handled_by']}" if f["handled"] else
                      f"NOT handled (first strategy after it: {f['handled_by']}; "
                      f"{f.get('arrivals_after_within_tolerance', 0)}/{f.get('arrivals_after', 0)} later arrivals "
                      "within tolerance in truth)"))
    for ex in s.get("operator_exchanges", []):
        if ex["answered_on_mars_s"] is None or ex["received_on_ground_s"] is None:
            out.append(f"  operator: asked {ex['asked_mars_s']:.0f} s, no answer on Mars before the end")
            continue
        out.append(f"  operator: asked {ex['asked_mars_s']:.0f} s, on ground {ex['received_on_ground_s']:.0f} s, "
                   f"answer on Mars {ex['answered_on_mars_s']:.0f} s (round trip {ex['round_trip_s']:.0f} s: "
                   f"link {ex['link_s']:.0f} s, image downlink {ex.get('image_downlink_s', 0.0):.0f} s, "
                   f"ground computation {ex.get('ground_computation_s', 0.0):.1f} s, "
                   f"operator {ex.get('operator_s', 0.0):.0f} s)")
        check = (ex.get("answer") or {}).get("pointing_check")
        if check:
            out.append(f"    pointing check: slip {check['angle_deg']:+.3f} deg from {check['inliers']} terrain points "
                       f"(rms {check['rms_px']} px)" if check["ok"] else f"    pointing check failed: {check['why']}")
    if "legs" in s:
        lg = s["legs"]
        out.append(f"  legs flown on the uplinked ground path: {len(lg['flown_on_ground_path'])}/"
                   f"{len(lg['ground_vs_onboard'])}, on-board (re-)plans: {lg['onboard_plans']}")
    if "telemetry_reports" in s:
        tr = s["telemetry_reports"]
        out.append(f"  telemetry reports: {tr['sent']} sent, {tr['lost']} lost (best effort: loss, blackouts)")
    for d, word in (("up", "uplink"), ("down", "downlink")):
        b = s["bytes"][d]
        parts = ", ".join(f"{k} {v:,}" for k, v in b["bytes_by_kind"].items())
        out.append(f"  {word}: {b['frames']:,} frames ({b['frames_lost']} lost): {parts}")
    out += [f"sites reached: {s['sites_reached']}/{s['sites_planned']}",
            f"faults handled: {s['faults_handled']}/{s['faults_injected']}",
            f"bytes up: {s['bytes_up']:,}",
            f"bytes down: {s['bytes_down']:,}",
            f"sim time: {s['sim_time_s']:.0f} s ({s['sim_time_s'] / 3600:.2f} h), wall {s['wall_s']:.1f} s",
            f"sim/wall: {s['sim_wall_ratio']} x"]
    return out
