"""Executes a campaign's runs: a local process pool by default, or a Dask cluster.

Runs go to the workers longest expected first (:class:`LongestFirst`). Results are stored as
they arrive, whatever the order; everything reported is computed from the stored rows sorted
by run index, so it depends neither on the number of workers nor on the order.
"""
from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from nkauto.campaign.runs import RunSpec, run_one
from nkauto.campaign.store import CampaignStore
from nkauto.errors import UserError


class LongestFirst:
    """The order runs are handed to workers: longest expected first, so that no worker is left
    idle while another finishes a long run at the tail. A run's expected wall time is the mean
    of the finished runs of its fault kind (clean runs are a kind, "none"); kinds not seen yet
    come first (their first run teaches the estimate), in index order. The order does not
    change any result: reports are computed from the stored rows sorted by run index."""

    def __init__(self, specs: list[RunSpec], history: dict[str, list[float]] | None = None):
        self._todo = list(specs)
        self._walls: dict[str, list[float]] = {k: list(v) for k, v in (history or {}).items()}

    def __len__(self) -> int:
        return len(self._todo)

    def expected_s(self, spec: RunSpec) -> float:
        walls = self._walls.get(spec.fault_kind)
        return sum(walls) / len(walls) if walls else float("inf")

    def done(self, result: dict[str, Any]) -> None:
        self._walls.setdefault(str(result["fault_kind"]), []).append(float(result["wall_s"]))

    def next(self) -> RunSpec | None:
        if not self._todo:
            return None
        k = min(range(len(self._todo)), key=lambda i: (-self.expected_s(self._todo[i]), self._todo[i].index))
        return self._todo.pop(k)


def _die_with_parent(parent_pid: int, period_s: float = 1.0) -> None:
    """A pool worker's initialiser: a daemon thread ends the worker once its parent is gone (a
    SIGKILLed campaign gives its workers no chance to stop them; they would run on, orphaned)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(period_s)
        os._exit(1)

    threading.Thread(target=watch, name="nkauto-parent-watch", daemon=True).start()


def _local(mission: str, faults: str | None, order: LongestFirst, workers: int,
           on_result: Callable[[dict[str, Any]], None]) -> None:
    if workers == 1:
        while (spec := order.next()) is not None:
            on_result(run_one(mission, faults, spec))
        return
    from nkauto.host.host import create_host

    create_host()  # import the plugins once here: forked workers inherit them instead of each importing
    with ProcessPoolExecutor(max_workers=workers, initializer=_die_with_parent, initargs=(os.getpid(),)) as pool:
        # one run per worker in flight, the next chosen when one finishes (longest expected first)
        running = set()
        for _ in range(workers):
            spec = order.next()
            if spec is not None:
                running.add(pool.submit(run_one, mission, faults, spec))
        while running:
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                on_result(future.result())
                spec = order.next()
                if spec is not None:
                    running.add(pool.submit(run_one, mission, faults, spec))


def _dask(address: str, mission: str, faults: str | None, order: LongestFirst,
          on_result: Callable[[dict[str, Any]], None]) -> None:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise UserError("--scheduler needs Dask: pip install 'nkauto[cluster]'") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, ValueError, TypeError) as exc:   # unreachable, or an address Dask cannot parse
        raise UserError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        # keep one run per worker thread in flight: the scheduler would otherwise pre-assign
        # queued runs to workers, and a worker left with two long runs at the end idles the others
        slots = max(1, sum(client.nthreads().values()))
        first = [spec for spec in (order.next() for _ in range(slots)) if spec is not None]
        running = dask_completed([client.submit(run_one, mission, faults, spec, pure=False) for spec in first])
        for future in running:
            on_result(future.result())
            spec = order.next()
            if spec is not None:
                running.add(client.submit(run_one, mission, faults, spec, pure=False))
    finally:
        client.close()


def _clock(seconds: float) -> str:
    """``1 h 02 min``, ``3 min 05 s``, ``42 s``: a duration for a person."""
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    return f"{s // 60} min {s % 60:02d} s" if s >= 60 else f"{s} s"


def worker_count(requested: int, runs: int, cpus: int | None, oversubscribe: bool = False) -> int:
    """How many local worker processes a campaign starts: never more than the runs left, nor
    (unless ``oversubscribe``) than the machine's CPUs; at least one."""
    count = min(requested, max(1, runs))
    if not oversubscribe and cpus:
        count = min(count, cpus)
    return max(1, count)


def run_campaign(store: CampaignStore, mission: str, faults: str | None, specs: list[RunSpec], *,
                 workers: int = 1, scheduler: str | None = None, progress: bool = True) -> float:
    """Run the specs not yet in ``store``; returns the wall time spent (s)."""
    done = store.done()
    todo = [s for s in specs if s.index not in done]
    total, finished = len(specs), len(done)
    t0 = time.perf_counter()

    order = LongestFirst(todo, store.walls_by_kind())

    def on_result(result: dict[str, Any]) -> None:
        nonlocal finished
        order.done(result)   # the next run is chosen knowing this one's wall time
        store.add(result)
        finished += 1
        if progress:
            elapsed = time.perf_counter() - t0
            eta = elapsed / (finished - len(done)) * (total - finished)
            print(f"  run {finished}/{total}: #{result['index']} {result['fault_kind']}: {result['outcome']}"
                  f"  ({_clock(elapsed)} elapsed, about {_clock(eta)} left)", file=sys.stderr, flush=True)

    if scheduler:
        _dask(scheduler, mission, faults, order, on_result)
    else:
        _local(mission, faults, order, workers, on_result)
    return time.perf_counter() - t0
