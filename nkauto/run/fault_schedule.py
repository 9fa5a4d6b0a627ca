"""Starts and stops a run's injected faults on the simulated clock."""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any


class FaultSchedule:
    """Faults as (FaultDef, Fault) pairs; :meth:`update` applies what is due at ``t_s``."""

    def __init__(self, faults: list[tuple[Any, Any]], record: Callable[[str, str], None]):
        self.pending = sorted(faults, key=lambda f: f[0].start_s)
        self.active: list[tuple[float, Any, Any]] = []  # (end time, FaultDef, Fault)
        self.injected: list[dict[str, Any]] = []  # what summary.json reports
        self.record = record

    def update(self, t_s: float, ctx: Any) -> None:
        while self.pending and self.pending[0][0].start_s <= t_s + 1e-9:
            fdef, fault = self.pending.pop(0)
            fault.active = True
            fault.start(ctx)
            end = math.inf if fdef.duration_s is None else fdef.start_s + fdef.duration_s
            self.active.append((end, fdef, fault))
            self.injected.append({"kind": fdef.kind, "start_s": round(t_s, 3), "duration_s": fdef.duration_s,
                                  "params": jsonable(fault.params)})
            self.record("fault", f"{fdef.kind} started ({fault.describe()})")
        for item in [a for a in self.active if a[0] <= t_s + 1e-9]:
            item[2].stop(ctx)
            item[2].active = False
            self.active.remove(item)
            self.record("fault", f"{item[1].kind} ended")


    def active_faults(self, kind: str | None = None) -> list[Any]:
        """The faults active now (of ``kind``), e.g. for a simulated operator's view of the truth."""
        return [f for _, fdef, f in self.active if kind is None or fdef.kind == kind]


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
