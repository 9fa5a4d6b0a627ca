"""Executes a campaign's runs: a local process pool by default, or a Dask cluster.

Results are stored as they arrive, whatever the order; everything reported is computed
from the stored rows sorted by run index, so it does not depend on the number of workers.
"""
from __future__ import annotations

import itertools
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from nkauto.campaign.runs import RunSpec, run_one
from nkauto.campaign.store import CampaignStore
from nkauto.errors import UserError


def _local(mission: str, faults: str | None, specs: list[RunSpec], workers: int,
           on_result: Callable[[dict[str, Any]], None]) -> None:
    if workers == 1:
        for spec in specs:
            on_result(run_one(mission, faults, spec))
        return
    from nkauto.host.host import create_host

    create_host()  # import the plugins once here: forked workers inherit them instead of each importing
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_one, mission, faults, spec) for spec in specs]
        for future in as_completed(futures):
            on_result(future.result())


def _dask(address: str, mission: str, faults: str | None, specs: list[RunSpec],
          on_result: Callable[[dict[str, Any]], None]) -> None:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise UserError("--scheduler needs Dask: pip install 'nkauto[cluster]'") from None
    try:
        client = Client(address, timeout="10s")
    except OSError as exc:
        raise UserError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        # keep one run per worker thread in flight: the scheduler would otherwise pre-assign
        # queued runs to workers, and a worker left with two long runs at the end idles the others
        slots = max(1, sum(client.nthreads().values()))
        pending = iter(specs)
        running = dask_completed([client.submit(run_one, mission, faults, spec, pure=False)
                                  for spec in itertools.islice(pending, slots)])
        for future in running:
            on_result(future.result())
            spec = next(pending, None)
            if spec is not None:
                running.add(client.submit(run_one, mission, faults, spec, pure=False))
    finally:
        client.close()


def run_campaign(store: CampaignStore, mission: str, faults: str | None, specs: list[RunSpec], *,
                 workers: int = 1, scheduler: str | None = None, progress: bool = True) -> float:
    """Run the specs not yet in ``store``; returns the wall time spent (s)."""
    done = store.done()
    todo = [s for s in specs if s.index not in done]
    total, finished = len(specs), len(done)
    t0 = time.perf_counter()

    def on_result(result: dict[str, Any]) -> None:
        nonlocal finished
        store.add(result)
        finished += 1
        if progress:
            print(f"  run {finished}/{total}: #{result['index']} {result['fault_kind']}: {result['outcome']}",
                  file=sys.stderr, flush=True)

    if scheduler:
        _dask(scheduler, mission, faults, todo, on_result)
    else:
        _local(mission, faults, todo, workers, on_result)
    return time.perf_counter() - t0
