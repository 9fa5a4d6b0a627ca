"""``nkauto bench arrivals``: how far from its site the rover really is when a run says it arrived.

Dry runs of the given missions on a few seeds; for every site arrival (``summary["arrivals"]``)
the true final error (ground truth), the estimated one (the fix's) and the fix's sigma. The goal
(issue "reached means reached"): the true error within the mission's ``control.tolerance_m`` in
at least 95 % of arrivals. Each (mission, localiser) row also gives the runs' success, the sites
reached and the real-time factor; ``--test-double`` runs every mission a second time on the
``truth_noise`` test double, so the real chain and the double are compared in one run. Runs are
in parallel processes (``--workers``); every figure but the real-time factor is a pure function
of the missions and seeds.
"""
from __future__ import annotations

import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

SHIPPED = ("missions/demo.yaml", "missions/far_sites.yaml", "missions/ring_survey.yaml")


def load_mission(mission_path: str, on_double: bool = False) -> Any:
    """The prepared mission, as written or on the ``truth_noise`` test double."""
    from nkauto.run.prepare import load_prepared, prepare

    prepared = load_prepared(mission_path)
    if on_double:
        from nkauto.testing import on_test_double

        prepared = prepare(on_test_double(prepared.mission), prepared.host)
    return prepared


def _one(mission_path: str, seed: int, on_double: bool = False) -> dict[str, Any]:
    from nkauto.run.dry_run import DryRun

    s = DryRun(load_mission(mission_path, on_double), seed=seed).run().summary
    return {"mission": s["mission"], "seed": seed, "outcome": s["outcome"], "arrivals": s["arrivals"],
            "reached": len(s["sites_reached"]), "planned": len(s["sites_planned"]),
            "sites": f"{len(s['sites_reached'])}/{len(s['sites_planned'])}", "localiser": s["plugins"].get("localiser"),
            "test_doubles": [d["plugin"] for d in s["test_doubles"]], "realtime": s["realtime_factor"],
            "sim_s": s["sim_time_s"], "wall_s": s["wall_s"], "plans_on": s["plans_on"],
            "not_reached": [n for n in s["sites_planned"] if n not in s["sites_reached"]],
            "safety": len(s["safety_violations"])}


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
    variants = [False, True] if args.test_double else [False]
    jobs = [(m, s, d) for m in missions for d in variants for s in seeds]
    print(f"bench arrivals: {len(missions)} mission(s) x seeds {seeds[0]}..{seeds[-1]}"
          f"{' x (as written, on the truth_noise test double)' if args.test_double else ''}, "
          f"{args.workers} worker(s)", file=sys.stderr)
    results: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for k, r in enumerate(pool.map(_one, *zip(*jobs))):
            results.append(r)
            missed = f" (not reached: {', '.join(r['not_reached'])})" if r["not_reached"] else ""
            print(f"  [{k + 1}/{len(jobs)}] {r['mission']} {r['localiser']} seed {r['seed']}: {r['outcome']} "
                  f"{r['sites']}{missed}, {r['sim_s']:.0f} s in {r['wall_s']:.0f} s wall ({r['realtime']}x), "
                  f"safety violations {r['safety']}", file=sys.stderr)
    print(f"plans made on: {'; '.join(sorted({r['mission'] + ': ' + r['plans_on'] for r in results}))}")
    rows: list[tuple[str, ...]] = [("mission", "localiser", "runs", "success", "sites", "x real time",
                                    "arrivals", "true med / p95 mm", "est med / p95 mm", "sigma med mm",
                                    "within tol", "tol mm")]
    every: list[tuple[float, float]] = []
    for key in dict.fromkeys((r["mission"], r["localiser"]) for r in results):
        m = key[0]
        mine = [r for r in results if (r["mission"], r["localiser"]) == key]
        arr = [a for r in mine for a in r["arrivals"] if a["true_error_m"] is not None]
        true = [a["true_error_m"] for a in arr]
        est = [a["estimated_error_m"] for a in arr]
        sig = [a["sigma_m"] for a in arr if a["sigma_m"] is not None]
        inside = sum(a["true_error_m"] <= a["tolerance_m"] for a in arr)
        if not (args.test_double and mine[0]["test_doubles"]):
            every.extend((a["true_error_m"], a["tolerance_m"]) for a in arr)
        double = f" (TEST DOUBLE: {', '.join(sorted(set(mine[0]['test_doubles'])))})" if mine[0]["test_doubles"] else ""
        rt = [float(r["realtime"]) for r in mine if r["realtime"]]
        rows.append((m, f"{mine[0]['localiser']}{double}", str(len(mine)),
                     f"{sum(r['outcome'] == 'SUCCESS' for r in mine)}/{len(mine)}",
                     f"{sum(r['reached'] for r in mine)}/{sum(r['planned'] for r in mine)}",
                     f"{statistics.median(rt):.0f} ({min(rt):.0f}-{max(rt):.0f})" if rt else "-",
                     str(len(arr)), _stats(true), _stats(est),
                     f"{statistics.median(sig) * 1e3:.1f}" if sig else "-",
                     f"{inside}/{len(arr)} ({100 * inside / max(1, len(arr)):.0f}%)",
                     "/".join(sorted({f"{a['tolerance_m'] * 1e3:g}" for a in arr})) or "-"))
    from nkauto.bench.sim import _table

    print(_table(rows))
    inside = sum(e <= t for e, t in every)
    share = 100 * inside / max(1, len(every))
    counted = " (the missions as written; the test double's are in their rows)" if args.test_double else ""
    print(f"all arrivals: {inside}/{len(every)} within tolerance ({share:.1f}%, goal >= 95%){counted}")
    return 0


def add_arguments(b: Any) -> None:
    b.add_argument("--missions", default="", help=f"comma-separated mission files (default: {', '.join(SHIPPED)})")
    b.add_argument("--seeds", type=int, default=5, help="seeds per mission, from --seed on")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--workers", type=int, default=2)
    b.add_argument("--test-double", action="store_true", help="also run every mission on the truth_noise test "
                   "double (nkauto.testing.on_test_double), for comparison in the same run")
