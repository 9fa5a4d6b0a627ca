"""``nkauto bench arrivals``: how far from its site the rover really is when a run says it arrived.

Dry runs of the given missions on a few seeds; for every site arrival (``summary["arrivals"]``)
the true final error (ground truth), the estimated one (the fix's) and the fix's sigma. The goal
(issue "reached means reached"): the true error within the mission's ``control.tolerance_m`` in
at least 95 % of arrivals. Runs are in parallel processes (``--workers``); every figure is a
pure function of the missions and seeds.
"""
from __future__ import annotations

import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

SHIPPED = ("missions/demo.yaml", "missions/far_sites.yaml", "missions/ring_survey.yaml")


def _one(mission_path: str, seed: int) -> dict[str, Any]:
    from nkauto.run.dry_run import DryRun
    from nkauto.run.prepare import load_prepared

    s = DryRun(load_prepared(mission_path), seed=seed).run().summary
    return {"mission": s["mission"], "seed": seed, "outcome": s["outcome"], "arrivals": s["arrivals"],
            "sites": f"{len(s['sites_reached'])}/{len(s['sites_planned'])}", "localiser": s["plugins"].get("localiser"),
            "test_doubles": [d["plugin"] for d in s["test_doubles"]]}


def _stats(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values) * 1e3:.1f} / {float(np.percentile(values, 95)) * 1e3:.1f}"


def cmd_bench_arrivals(args: Any) -> int:
    from nkauto.errors import UserError

    missions = [m for m in (args.missions.split(",") if args.missions else SHIPPED) if m]
    for m in missions:
        if not Path(m).is_file():
            raise UserError(f"{m}: no such mission file")
    seeds = list(range(args.seed, args.seed + args.seeds))
    jobs = [(m, s) for m in missions for s in seeds]
    print(f"bench arrivals: {len(missions)} mission(s) x seeds {seeds[0]}..{seeds[-1]}, {args.workers} worker(s)",
          file=sys.stderr)
    results: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for k, r in enumerate(pool.map(_one, *zip(*jobs))):
            results.append(r)
            print(f"  [{k + 1}/{len(jobs)}] {r['mission']} seed {r['seed']}: {r['outcome']} {r['sites']}",
                  file=sys.stderr)
    rows: list[tuple[str, ...]] = [("mission", "localiser", "runs", "arrivals", "true med / p95 mm",
                                    "est med / p95 mm", "sigma med mm", "within tol", "tol mm")]
    every: list[tuple[float, float]] = []
    for m in dict.fromkeys(r["mission"] for r in results):
        mine = [r for r in results if r["mission"] == m]
        arr = [a for r in mine for a in r["arrivals"] if a["true_error_m"] is not None]
        true = [a["true_error_m"] for a in arr]
        est = [a["estimated_error_m"] for a in arr]
        sig = [a["sigma_m"] for a in arr if a["sigma_m"] is not None]
        inside = sum(a["true_error_m"] <= a["tolerance_m"] for a in arr)
        every.extend((a["true_error_m"], a["tolerance_m"]) for a in arr)
        double = f" (TEST DOUBLE: {', '.join(sorted(set(mine[0]['test_doubles'])))})" if mine[0]["test_doubles"] else ""
        rows.append((m, f"{mine[0]['localiser']}{double}", str(len(mine)), str(len(arr)), _stats(true), _stats(est),
                     f"{statistics.median(sig) * 1e3:.1f}" if sig else "-",
                     f"{inside}/{len(arr)} ({100 * inside / max(1, len(arr)):.0f}%)",
                     "/".join(sorted({f"{a['tolerance_m'] * 1e3:g}" for a in arr})) or "-"))
    from nkauto.bench.sim import _table

    print(_table(rows))
    inside = sum(e <= t for e, t in every)
    share = 100 * inside / max(1, len(every))
    print(f"all arrivals: {inside}/{len(every)} within tolerance ({share:.1f}%, goal >= 95%)")
    return 0


def add_arguments(b: Any) -> None:
    b.add_argument("--missions", default="", help=f"comma-separated mission files (default: {', '.join(SHIPPED)})")
    b.add_argument("--seeds", type=int, default=5, help="seeds per mission, from --seed on")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--workers", type=int, default=2)
