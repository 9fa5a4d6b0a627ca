"""``nkauto bench campaign``: campaign throughput with 1 and 2 local workers and a Dask LocalCluster.

All settings run the *same* runs (the first ``--runs`` of the campaign planned from ``--seed``),
so the ratios compare like with like, and each must end with the same summary lines. Two
references measured in the same invocation put the ratios in context on a shared machine:

- the machine's own parallel scaling: a fixed pure-Python workload in 1 process, then in 2 at
  once (what 2 workers could gain at best here, whatever nkauto does);
- the scheduling bound: with runs of unequal length, 2 workers cannot finish before the longer
  of (total work / 2) and the longest run.
"""
from __future__ import annotations

import logging
import multiprocessing
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from nkauto.errors import UserError


def _spin(n: int) -> int:
    """A fixed CPU-bound workload (no I/O, no shared state)."""
    acc = 0
    for i in range(n):
        acc = (acc * 31 + i) % 1_000_003
    return acc


def machine_scaling(n: int = 6_000_000) -> tuple[float, float]:
    """(seconds for one workload in 1 process, speed-up of 2 processes running one each)."""
    t0 = time.perf_counter()
    _spin(n)
    one = time.perf_counter() - t0
    ctx = multiprocessing.get_context("fork")
    t0 = time.perf_counter()
    procs = [ctx.Process(target=_spin, args=(n,)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    two = time.perf_counter() - t0
    return one, 2 * one / two


def _campaign(store_dir: Path, mission: str, faults: str | None, specs: list, mission_names: list[str], *,
              workers: int = 1, scheduler: str | None = None) -> tuple[float, list[dict[str, Any]], list[str]]:
    from nkauto.campaign.execute import run_campaign
    from nkauto.campaign.store import CampaignStore, file_digest
    from nkauto.campaign.summary import summarise

    identity = {"mission": file_digest(mission), "faults": file_digest(faults), "runs": len(specs)}
    store = CampaignStore(store_dir / "campaign.sqlite", identity, False)
    try:
        wall = run_campaign(store, mission, faults, specs, workers=workers, scheduler=scheduler, progress=False)
        results = store.results()
    finally:
        store.close()
    return wall, results, summarise(results, mission_names).lines()


def run(args: Any) -> int:
    from nkauto.campaign.runs import plan_runs
    from nkauto.run.prepare import load_prepared

    args.faults = args.faults or None
    if args.runs < 2:
        raise UserError(f"--runs must be at least 2, not {args.runs}")
    prepared = load_prepared(args.mission, args.faults)
    mission = prepared.mission
    kinds = [f[0].kind for f in prepared.faults[len(mission.faults):]]
    specs = plan_runs(args.runs, args.seed, kinds)
    names = [s.name for s in mission.strategies]
    mission_path = str(Path(args.mission).resolve())
    faults_path = str(Path(args.faults).resolve()) if args.faults else None

    print(f"bench campaign: {mission.name}, {args.runs} runs (seed {args.seed}), "
          f"{'faults ' + args.faults if args.faults else 'no faults'}", flush=True)
    spin_s, scaling = machine_scaling()
    print(f"  machine: pure-Python workload {spin_s:.2f} s in 1 process; 2 processes at once: "
          f"{scaling:.2f}x (the ceiling for 2 workers on this machine now)", flush=True)

    rows: list[tuple[str, float, float]] = []
    summaries: dict[str, list[str]] = {}
    work = 0.0
    longest = 0.0
    tmp = Path(tempfile.mkdtemp(prefix="nkauto-bench-campaign-"))
    try:
        settings: list[tuple[str, dict[str, Any]]] = [("1 worker", {"workers": 1}), ("2 workers", {"workers": 2})]
        cluster = None
        if not args.no_dask:
            try:
                from distributed import LocalCluster
            except ImportError:
                print("  (Dask not installed: pip install 'nkauto[cluster]' for the LocalCluster row)")
            else:
                # distributed sets its own loggers to INFO (a dozen lines of scheduler chatter) and logs
                # the workers' connections closing at shutdown as errors with tracebacks: only its
                # critical messages are shown, unless --verbose
                if not logging.getLogger().isEnabledFor(logging.INFO):
                    logging.getLogger("distributed").setLevel(logging.CRITICAL)
                cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None, silence_logs=logging.ERROR)
                settings.append(("Dask LocalCluster, 2 workers", {"scheduler": cluster.scheduler_address}))
        try:
            for k, (label, kw) in enumerate(settings):
                print(f"  running: {label} ...", file=sys.stderr, flush=True)
                wall, results, lines = _campaign(tmp / str(k), mission_path, faults_path, specs, names, **kw)
                summaries[label] = lines
                if k == 0:
                    work = sum(r["wall_s"] for r in results)
                    longest = max(r["wall_s"] for r in results)
                rows.append((label, wall, 60.0 * len(results) / wall))
        finally:
            if cluster is not None:
                cluster.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    base = rows[0][2]
    bound = work / max(work / 2.0, longest)
    print(f"\n  {'setting':32s} {'wall s':>8s} {'runs/min':>9s} {'vs 1 worker':>12s}")
    for label, wall, rate in rows:
        print(f"  {label:32s} {wall:8.1f} {rate:9.2f} {rate / base:11.2f}x")
    print(f"\n  scheduling bound for 2 workers (runs of {work / len(specs):.1f} s mean, {longest:.1f} s longest): "
          f"{bound:.2f}x;  machine ceiling: {scaling:.2f}x")
    same = all(lines == summaries[rows[0][0]] for lines in summaries.values())
    print(f"  same summary whatever the workers: {'yes' if same else 'NO'}")
    for line in summaries[rows[0][0]][-3:]:
        print(f"    {line}")
    if len(rows) > 1:
        print(f"throughput ratio 2 workers / 1 worker: {rows[1][2] / base:.2f}")
    return 0 if same else 1
