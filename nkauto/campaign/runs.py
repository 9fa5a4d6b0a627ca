"""One campaign run: a seed and at most one fault from the campaign's fault file.

Run ``i`` injects fault entry ``i mod K`` of the K entries (so every kind gets the same
share), its start time jittered by the run's seed; with no fault file every run is a
clean run that differs only by seed. A run is described by plain data, so it can be
shipped to another process or a Dask worker and gives the same result wherever it runs.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: relative jitter of a fault's start time between runs
START_JITTER = 0.25


@dataclass(frozen=True)
class RunSpec:
    index: int
    seed: int
    fault_index: int | None  # entry of the fault file, None = no fault
    fault_kind: str  # "none" for a clean run
    start_scale: float  # multiplies the entry's start_s
    #: the fault-free run's duration (s) that ``start_frac`` entries are placed against; None:
    #: each run times its own (a second run)
    reference_s: float | None = None


def plan_runs(n_runs: int, seed: int, fault_kinds: list[str]) -> list[RunSpec]:
    """The campaign's runs, a pure function of (n_runs, seed, fault kinds)."""
    seeds = np.random.SeedSequence(seed).generate_state(n_runs, dtype=np.uint32)
    specs = []
    for i in range(n_runs):
        rng = np.random.default_rng(int(seeds[i]))
        k = i % len(fault_kinds) if fault_kinds else None
        specs.append(RunSpec(i, int(seeds[i]), k, fault_kinds[k] if k is not None else "none",
                             float(1.0 + rng.uniform(-START_JITTER, START_JITTER))))
    return specs


def _time_to_recover(summary: dict[str, Any], events: list[tuple[float, str, str]]) -> float | None:
    """Seconds from the first ISC event after the fault to the next site reached (None when
    nothing needed recovering, or nothing was reached after it)."""
    starts = [f["start_s"] for f in summary["faults_injected"]]
    if not starts:
        return None
    isc = [t for t, kind, _ in events if kind == "isc_event" and t >= starts[0]]
    if not isc:
        return None
    reached = [t for t, kind, _ in events if kind == "site_reached" and t >= isc[0]]
    return round(reached[0] - isc[0], 2) if reached else None


def coverage_key(path: str) -> str:
    """A node's path with every name's arguments and sibling index taken off: what coverage is
    counted by. ``visit_site(site=A)`` and ``visit_site(site=B)`` are one node of the tree's
    shape; a strategy's pool branch (``.../ISC strategy pool/wiggle_free``) and its guard are
    other nodes than the strategy's own steps, so a strategy whose guard ran but never fitted
    does not look exercised."""
    return "/".join(part.split("#")[0].split("(")[0] for part in path.split("/"))


def prepare_run(mission_path: str, faults_path: str | None, spec: RunSpec) -> Any:
    """The mission prepared with run ``spec``'s one fault, placed and jittered as the campaign
    places it (:func:`run_one`, and ``nkauto campaign --rerun``)."""
    from nkauto.host.host import create_host
    from nkauto.mission import load_faults, load_mission
    from nkauto.run.prepare import prepare

    mission = load_mission(Path(mission_path))
    faults = []
    if faults_path is not None and spec.fault_index is not None:
        fault = copy.copy(load_faults(Path(faults_path))[spec.fault_index])
        if fault.start_frac is not None and spec.reference_s is not None:
            fault.start_s = fault.start_frac * spec.reference_s
        fault.start_s = fault.start_s * spec.start_scale
        faults.append(fault)
    return prepare(mission, create_host(), faults)


def run_one(mission_path: str, faults_path: str | None, spec: RunSpec) -> dict[str, Any]:
    """Execute one run (in whatever process) and return its result as plain data."""
    from nkauto.run.dry_run import DryRun

    t0 = time.perf_counter()
    result = DryRun(prepare_run(mission_path, faults_path, spec), seed=spec.seed).run()
    s = result.summary
    mine = [f for f in s["faults"] if f["kind"] == spec.fault_kind][-1:] if spec.fault_index is not None else []
    coverage: dict[str, set[str]] = {}
    for path, statuses in result.coverage.items():
        coverage.setdefault(coverage_key(path), set()).update(statuses)
    return {
        "index": spec.index, "seed": spec.seed, "fault_kind": spec.fault_kind,
        "outcome": s["outcome"], "success": bool(s["success"]),
        # the campaign's fault: did it fire, and when (a fault that never fired was not handled)
        "fault_fired": spec.fault_index is None or any(f["fired"] for f in mine),
        "fault_start_s": mine[0]["start_s"] if mine else None,
        "fault_planned_s": mine[0]["planned_start_s"] if mine else None,
        "sites_reached": len(s["sites_reached"]), "sites_planned": len(s["sites_planned"]),
        "sim_time_s": s["sim_time_s"], "wall_s": round(time.perf_counter() - t0, 3),
        "recover_s": _time_to_recover(s, result.events),
        "strategies": [x["strategy"] for x in s["strategies_invoked"]],
        "violations": [v["kind"] for v in s["safety_violations"]],
        "plugin_errors": sum(e.get("count", 1) for e in s["plugin_errors"]),
        "coverage": {k: sorted(v) for k, v in sorted(coverage.items())},
    }
