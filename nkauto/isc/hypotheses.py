"""Fault hypotheses of the seed's three categories, verified over several windows.

Each window of observations (:class:`nkauto.isc.predictor.WindowFeatures`) gives, per
hypothesis kind, an :class:`Evidence` (present or not, a severity, an estimate) or ``None``
when the window cannot tell (e.g. the rover stood still and asymmetry needs motion). A
hypothesis is *verified* after ``verify_after`` consecutive windows of evidence and
*dropped* after ``drop_after`` consecutive informative windows without it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: the seed's categories (§6.3), plus the measurement chain (Imaging Head, localiser, link)
CATEGORIES = ("systematic", "unmodelled", "unpredictable", "measurement")


@dataclass
class Evidence:
    present: bool
    severity: float = 0.0
    estimate: dict[str, Any] = field(default_factory=dict)


@dataclass
class Hypothesis:
    kind: str
    category: str
    t_first: float
    t_last: float
    severity: float = 0.0
    windows: int = 0  # consecutive windows with evidence
    misses: int = 0  # consecutive informative windows without evidence
    verified: bool = False
    dropped: bool = False
    estimate: dict[str, Any] = field(default_factory=dict)

    @property
    def active(self) -> bool:
        return not self.dropped

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "category": self.category, "severity": round(self.severity, 3),
                "verified": self.verified, "windows": self.windows, "t_first": round(self.t_first, 1),
                "estimate": {k: (round(v, 4) if isinstance(v, float) else v) for k, v in self.estimate.items()}}


class HypothesisTracker:
    """Keeps the current hypotheses; ``update`` takes one window's evidence per kind."""

    def __init__(self, categories: dict[str, str], verify_after: int = 3, drop_after: int = 3):
        self.categories = dict(categories)  # kind -> category
        self.verify_after, self.drop_after = verify_after, drop_after
        self.hypotheses: dict[str, Hypothesis] = {}
        self.history: list[dict[str, Any]] = []  # verified / dropped transitions

    def update(self, t: float, evidence: dict[str, Evidence | None]) -> list[Hypothesis]:
        """Apply one window; returns the hypotheses that changed state (new, verified, dropped)."""
        changed = []
        for kind, ev in evidence.items():
            if ev is None:
                continue
            h = self.hypotheses.get(kind)
            if ev.present:
                if h is None or h.dropped:
                    h = Hypothesis(kind, self.categories.get(kind, "unpredictable"), t, t)
                    self.hypotheses[kind] = h
                    changed.append(h)
                h.windows += 1
                h.misses = 0
                h.t_last = t
                h.severity = ev.severity
                h.estimate = dict(ev.estimate)
                if not h.verified and h.windows >= self.verify_after:
                    h.verified = True
                    self.history.append({"t_s": t, "kind": kind, "change": "verified"})
                    changed.append(h)
            elif h is not None and not h.dropped:
                h.misses += 1
                h.windows = 0 if not h.verified else h.windows
                if h.misses >= self.drop_after:
                    h.dropped = True
                    self.history.append({"t_s": t, "kind": kind, "change": "dropped"})
                    changed.append(h)
        return changed

    def confirm(self, kind: str, t: float, severity: float | None = None, **estimate: Any) -> Hypothesis:
        """Mark ``kind`` verified by an outside decision (e.g. the operator's answer)."""
        h = self.hypotheses.get(kind)
        if h is None or h.dropped:
            h = Hypothesis(kind, self.categories.get(kind, "unpredictable"), t, t)
            self.hypotheses[kind] = h
        h.verified, h.t_last = True, t
        h.windows = max(h.windows, self.verify_after)
        if severity is not None:
            h.severity = severity
        h.estimate.update(estimate)
        self.history.append({"t_s": t, "kind": kind, "change": "verified"})
        return h

    def drop(self, kind: str, t: float) -> None:
        h = self.hypotheses.get(kind)
        if h is not None and not h.dropped:
            h.dropped = True
            self.history.append({"t_s": t, "kind": kind, "change": "dropped"})

    def active(self) -> list[Hypothesis]:
        return [h for h in self.hypotheses.values() if not h.dropped]

    def get(self, kind: str) -> Hypothesis | None:
        h = self.hypotheses.get(kind)
        return h if h is not None and not h.dropped else None
