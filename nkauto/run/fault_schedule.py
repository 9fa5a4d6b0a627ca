"""Starts and stops a run's injected faults on the simulated clock."""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any


class FaultSchedule:
    """Faults as (FaultDef, Fault) pairs; :meth:`update` applies what is due at ``t_s``.

    Every fault has a record (:attr:`records`, in the summary as ``faults``): whether it fired,
    when, when it ended, and its effect (:meth:`finish`); one that never fired is a warning, not
    a fault handled.

    ``contain(kind, method, *args) -> (ok, value)`` calls a fault type's method for the run (its
    budget, a failure recorded against its plugin); a fault whose ``start`` fails is recorded as
    fired with an ``error`` and is never active."""

    def __init__(self, faults: list[tuple[Any, Any]], record: Callable[[str, str], None],
                 contain: Callable[..., tuple[bool, Any]] | None = None):
        if needs_reference_run([fdef for fdef, _ in faults]):
            raise ValueError("faults placed by start_frac but not resolved (resolve_fault_starts)")
        self.pending = sorted(faults, key=lambda f: f[0].start_s)
        self._all = list(self.pending)   # in the order of :attr:`records`
        self.active: list[tuple[float, Any, Any]] = []  # (end time, FaultDef, Fault)
        self.records: list[dict[str, Any]] = [
            {"kind": fdef.kind, "planned_start_s": round(fdef.start_s, 3), "start_frac": fdef.start_frac,
             "duration_s": fdef.duration_s, "params": jsonable(fault.params), "fired": False,
             "start_s": None, "ended_s": None, "effect": None} for fdef, fault in self.pending]
        self._by_fault = {id(fault): rec for (_, fault), rec in zip(self.pending, self.records)}
        self.record = record
        self._contain = contain if contain is not None else _uncontained

    @property
    def injected(self) -> list[dict[str, Any]]:
        """The faults that fired, in the order they did (summary ``faults_injected``)."""
        return [{k: rec[k] for k in ("kind", "start_s", "duration_s", "params")}
                for rec in self.records if rec["fired"]]

    def update(self, t_s: float, ctx: Any) -> None:
        while self.pending and self.pending[0][0].start_s <= t_s + 1e-9:
            fdef, fault = self.pending.pop(0)
            fault.active = True
            started, _ = self._contain(fdef.kind, fault.start, ctx)
            rec = self._by_fault[id(fault)]
            if not started:
                fault.active = False
                rec.update(fired=True, start_s=round(t_s, 3), ended_s=round(t_s, 3), error="start failed")
                self.record("fault", f"{fdef.kind} failed to start (plugin error)")
                continue
            end = math.inf if fdef.duration_s is None else fdef.start_s + fdef.duration_s
            self.active.append((end, fdef, fault))
            # (the parameters as the fault has them once started: a fault placed ahead of the
            # rover adds where it went)
            rec.update(fired=True, start_s=round(t_s, 3), params=jsonable(fault.params))
            described = self._contain(fdef.kind, fault.describe)[1]
            self.record("fault", f"{fdef.kind} started ({described if described is not None else '?'})")
        for item in [a for a in self.active if a[0] <= t_s + 1e-9]:
            self._contain(item[1].kind, item[2].stop, ctx)
            item[2].active = False
            self.active.remove(item)
            self._by_fault[id(item[2])]["ended_s"] = round(t_s, 3)
            self.record("fault", f"{item[1].kind} ended")

    def finish(self, t_end_s: float, isc_events: list[Any], strategies: list[dict[str, Any]]) -> None:
        """At the end of the run: each fired fault's effect (its own account, :meth:`Fault.effect`,
        and what on-board supervision did from its start on); a warning for each that never fired."""
        for rec, (fdef, fault) in zip(self.records, self._all):
            if not rec["fired"]:
                self.record("warning", f"fault {fdef.kind} (start {fdef.start_s:g} s) never fired: the run "
                                       f"ended at {t_end_s:g} s; it is not counted as handled")
                continue
            rec["params"] = jsonable(fault.params)  # a fault placed after it started now says where
            t0 = rec["start_s"]
            t1 = math.inf if rec["ended_s"] is None else rec["ended_s"]
            after = [e for e in isc_events if e.t_s >= t0]
            rec["effect"] = {
                "fault": self._contain(fdef.kind, fault.effect)[1],
                "isc_events_while_active": sum(1 for e in after if e.t_s <= t1),
                "first_isc_event": None if not after else {"t_s": round(after[0].t_s, 2), "kind": after[0].kind},
                "strategies_after": [x["strategy"] for x in strategies if x["t_s"] >= t0]}

    def active_faults(self, kind: str | None = None) -> list[Any]:
        """The faults active now (of ``kind``), e.g. for a simulated operator's view of the truth."""
        return [f for _, fdef, f in self.active if kind is None or fdef.kind == kind]


def _uncontained(kind: str, method: Callable[..., Any], *args: Any) -> tuple[bool, Any]:
    return True, method(*args)


def jsonable(value: Any) -> Any:
    """Plain JSON types for numpy values and tuples (fault parameters, summaries)."""
    import numpy as np

    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def resolve_fault_starts(faults: list[Any], duration_s: float) -> list[Any]:
    """The faults with each ``start_frac`` turned into a ``start_s`` of a run lasting
    ``duration_s`` (the fault-free run's); the others as they are."""
    import dataclasses

    return [dataclasses.replace(f, start_s=f.start_frac * duration_s) if f.start_frac is not None else f
            for f in faults]


def needs_reference_run(faults: list[Any]) -> bool:
    """True when a fault is placed by ``start_frac`` and not yet resolved."""
    return any(math.isnan(f.start_s) for f in faults)
