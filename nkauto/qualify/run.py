"""Qualification, bottom up: each routine of a mission, actuation first and compound tasks last,
run alone in every worst-case scenario (:mod:`.scenarios`) in the pymunk world.

A routine qualifies when it passes every scenario and every routine it calls qualified. A record
whose hash, context, terrain and suite all match is reused instead of running again (``force``
re-runs everything).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from nkauto import __version__
from nkauto.errors import UserError
from nkauto.qualify.graph import RoutineGraph
from nkauto.qualify.motion import expected_motion
from nkauto.qualify.records import FORMAT, load_records, standing
from nkauto.qualify.scenarios import (
    DESCRIPTIONS,
    SCENARIOS,
    SUITE_VERSION,
    Watch,
    bench_mission,
    context_digest,
    farthest_range_m,
    generated_terrain,
    judge,
    load_test_terrain,
    loosest_soil,
    steepest_slope_rad,
    terrain_digest,
)
from nkauto.run.dry_run import DryRun
from nkauto.run.prepare import prepare


@dataclass
class Row:
    routine: str
    level: str
    scenarios: dict[str, dict[str, Any]] = field(default_factory=dict)
    qualified: bool = False
    how: str = "new"  # new | reused | blocked
    note: str = ""
    wall_s: float = 0.0


def run_scenario(mission: Any, host: Any, routine: Any, scenario: str, terrain: Any, seed: int) -> dict[str, Any]:
    """One bench run of ``routine`` in ``scenario``; its key figures and verdict."""
    bench = bench_mission(mission, routine, scenario, terrain)
    prepared = prepare(bench.mission, host)
    watch = Watch(bench, expected_motion(routine, bench.mission, host.registry("leaf type"))
                  if routine.level in ("actuation", "action") else None)
    result = DryRun(prepared, seed=seed, on_tick=watch).run()
    return judge(bench.mission, routine, scenario, result, watch)


_WORKER: dict[str, Any] = {}


def _worker_run(mission_path: str, terrain_path: str | None, seed: int, name: str, scenario: str) -> dict[str, Any]:
    """One scenario in a worker process: the mission is loaded (and checked) once per process."""
    key = (mission_path, terrain_path, seed)
    if _WORKER.get("key") != key:
        from nkauto.host.host import create_host
        from nkauto.mission import load_mission

        host = create_host()
        mission = prepare(load_mission(Path(mission_path)), host).mission
        terrain = load_test_terrain(terrain_path, mission) if terrain_path else generated_terrain(mission, seed)
        _WORKER.update(key=key, host=host, mission=mission, terrain=terrain)
    m = _WORKER["mission"]
    return run_scenario(m, _WORKER["host"], m.routines[name], scenario, _WORKER["terrain"], seed)


def qualify_mission(mission: Any, host: Any, *, terrain_path: str | None = None, seed: int | None = None,
                    force: bool = False, jobs: int = 1,
                    progress: Callable[[str], None] | None = None) -> tuple[list[Row], dict[str, Any]]:
    """Qualify every routine of ``mission`` (checked already); returns the report rows and the
    new record document (the caller writes it). With ``jobs`` > 1 the scenarios of a routine run
    in that many worker processes (each loads the mission from its file)."""
    seed = mission.seed if seed is None else seed
    terrain = load_test_terrain(terrain_path, mission) if terrain_path else generated_terrain(mission, seed)
    tdigest = terrain_digest(terrain)
    context = context_digest(mission)
    graph = RoutineGraph(mission, host)
    old = {} if force else load_records(mission.path)
    old_recs = old.get("routines", {}) if old.get("context") == context else {}
    rows: list[Row] = []
    records: dict[str, Any] = {}
    pool = None
    if jobs > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"))
    try:
        _qualify_rows(mission, host, graph, old_recs, rows, records, terrain, terrain_path, tdigest, seed, pool,
                      progress)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)

    soil = loosest_soil(mission)
    far, _ = farthest_range_m(mission)
    doc = {"nkauto_qualification": FORMAT, "mission": mission.name, "mission_file": Path(mission.path).name,
           "nkauto_version": __version__, "suite": SUITE_VERSION, "context": context,
           "worst_case": {"slope_deg": round(math.degrees(steepest_slope_rad(mission)), 1),
                          "soil": {"name": soil.name, "traction": soil.traction, "slip": soil.slip,
                                   "sinkage_rate": soil.sinkage_rate, "max_sinkage_m": soil.max_sinkage_m},
                          "far_range_m": round(far, 2), "scenarios": dict(DESCRIPTIONS)},
           "terrain": {"source": str(terrain_path) if terrain_path else "generated", "digest": tdigest,
                       "shape": list(terrain.heights.shape), "resolution_m": terrain.resolution_m},
           "routines": records}
    return rows, doc


def _qualify_rows(mission: Any, host: Any, graph: RoutineGraph, old_recs: dict[str, Any], rows: list[Row],
                  records: dict[str, Any], terrain: Any, terrain_path: str | None, tdigest: str, seed: int,
                  pool: Any, progress: Callable[[str], None] | None) -> None:
    """Bottom up over the routines: reuse a standing record, or run the scenarios."""
    for name in graph.order():
        node, routine = graph.nodes[name], mission.routines[name]
        row = Row(name, node.level)
        rec = old_recs.get(name)
        blocked = [c for c in node.calls if not records.get(c, {}).get("qualified")]
        if rec and rec.get("hash") == node.hash and rec.get("terrain") == tdigest and \
                rec.get("suite") == SUITE_VERSION and rec.get("seed") == seed and not blocked:
            row.scenarios, row.qualified, row.how = rec.get("scenarios", {}), bool(rec.get("qualified")), "reused"
            records[name] = rec
            rows.append(row)
            continue
        t0 = time.perf_counter()
        if blocked:
            row.how, row.note = "blocked", f"uses unqualified {', '.join(blocked)}"
        elif pool is not None:
            if progress:
                progress(f"  {name}: {', '.join(SCENARIOS)} ...")
            futures = {sc: pool.submit(_worker_run, str(mission.path), terrain_path, seed, name, sc)
                       for sc in SCENARIOS}
            row.scenarios = {sc: f.result() for sc, f in futures.items()}
            row.qualified = all(f["passed"] for f in row.scenarios.values())
        else:
            for scenario in SCENARIOS:
                if progress:
                    progress(f"  {name}: {scenario} ...")
                row.scenarios[scenario] = run_scenario(mission, host, routine, scenario, terrain, seed)
            row.qualified = all(f["passed"] for f in row.scenarios.values())
        row.wall_s = time.perf_counter() - t0
        records[name] = {
            "hash": node.hash, "level": node.level, "qualified": row.qualified,
            "calls": list(node.calls), "leaves": list(node.leaves),
            "passed": [s for s, f in row.scenarios.items() if f["passed"]],
            "failed": [s for s, f in row.scenarios.items() if not f["passed"]],
            "scenarios": row.scenarios, "note": row.note or None,
            "timestamp": datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z"),
            "nkauto_version": __version__, "suite": SUITE_VERSION, "terrain": tdigest, "seed": seed,
            "wall_s": round(row.wall_s, 2)}
        rows.append(row)


CELL = {"ok": "ok", "safe": "safe", "FAIL": "FAIL"}


def report_table(rows: list[Row]) -> str:
    """The qualification report: one line per routine, one column per scenario."""
    head = ["routine", "level", *SCENARIOS, "result", "record", "wall s"]
    lines = []
    for r in rows:
        cells = [CELL.get(r.scenarios.get(s, {}).get("verdict", ""), "-") for s in SCENARIOS]
        result = "QUALIFIED" if r.qualified else "not qualified"
        wall = f"{r.wall_s:.1f}" if r.how != "reused" else "-"
        lines.append([r.routine, r.level, *cells, result, r.how, wall])
    widths = [max(len(str(x)) for x in col) for col in zip(head, *lines)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*["-" * w for w in widths])]
    out += [fmt.format(*line) for line in lines]
    for r in rows:
        for s, f in r.scenarios.items():
            if f.get("problems") and r.how != "reused":
                out.append(f"  {r.routine} / {s}: {'; '.join(f['problems'])}")
        if r.note:
            out.append(f"  {r.routine}: {r.note}")
    return "\n".join(out)


def stale_summary(mission: Any, host: Any) -> str:
    """The one line ``nkauto validate`` prints about the mission's qualification."""
    try:
        records = load_records(mission.path)
    except UserError as err:
        return f"qualification: unreadable records ({err}); run nkauto qualify --force"
    if not records:
        return "qualification: no records; run nkauto qualify"
    graph = RoutineGraph(mission, host)
    why = standing(graph, records, context_digest(mission))
    if not why:
        return f"qualification: all {len(graph.nodes)} routines qualified"
    names = [n for n in graph.order() if n in why]
    shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
    return f"qualification: {len(names)} routine(s) stale ({shown}); run nkauto qualify"
