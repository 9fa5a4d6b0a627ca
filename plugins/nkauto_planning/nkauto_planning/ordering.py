"""Site ordering around the annulus under a tether budget (seed §5, §5.1).

Sites of interest carry a priority (1 = must visit; larger numbers are optional, see
``must_priority``); points of reference (PORs) mark the broad exploration path. The visits follow
the PORs' sense of rotation around the lander (counter-clockwise without PORs), starting from the
rover's bearing. Before each optional visit the planner checks that the tether left afterwards
still reaches every remaining must-visit site in order; an optional site that would break that is
skipped. Tether used per leg is the leg's path length (the tether is laid along the path).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from nkauto.api import TourSite

#: a site to order (name, x, y, priority, comment): the contract's tour site
Site = TourSite


@dataclass
class Leg:
    frm: str
    to: str
    tether_m: float
    used_m: float
    left_m: float
    estimated: bool = False


@dataclass
class OrderResult:
    order: list[str]
    legs: list[Leg]
    skipped: list[str] = field(default_factory=list)
    unreachable: list[str] = field(default_factory=list)
    budget_m: float = 0.0
    reasons: dict[str, str] = field(default_factory=dict)  # skipped or unreachable site -> why
    ok: bool = True

    @property
    def used_m(self) -> float:
        return self.legs[-1].used_m if self.legs else 0.0

    def table(self) -> str:
        rows = [f"{'leg':>4} {'from':>6} {'to':>6} {'tether m':>9} {'used m':>8} {'left m':>8}"]
        for k, leg in enumerate(self.legs, 1):
            rows.append(f"{k:>4} {leg.frm:>6} {leg.to:>6} {leg.tether_m:>9.2f} {leg.used_m:>8.2f} {leg.left_m:>8.2f}"
                        + (" (est.)" if leg.estimated else ""))
        rows.append(f"visited {len(self.order)} sites, skipped {len(self.skipped)} optional"
                    f"{' (' + ', '.join(self.skipped) + ')' if self.skipped else ''}; tether {self.used_m:.2f} of "
                    f"{self.budget_m:.2f} m" + ("" if self.ok else f"; UNREACHABLE: {', '.join(self.unreachable)}"))
        for name, why in self.reasons.items():
            rows.append(f"  {name}: {why}")
        return "\n".join(rows)


def angular_order(sites: list[Site], centre: tuple[float, float], start: tuple[float, float],
                  pors: list[tuple[float, float]] | None = None) -> list[Site]:
    """Sites sorted by bearing around ``centre`` from the start's bearing, in the PORs' sense."""
    cx, cy = centre
    a0 = math.atan2(start[1] - cy, start[0] - cx)
    sense = 1.0
    if pors and len(pors) >= 2:
        turn = 0.0
        for p, q in zip(pors[:-1], pors[1:]):
            d = math.atan2(q[1] - cy, q[0] - cx) - math.atan2(p[1] - cy, p[0] - cx)
            turn += (d + math.pi) % (2 * math.pi) - math.pi
        sense = 1.0 if turn >= 0 else -1.0
        a0 = math.atan2(pors[0][1] - cy, pors[0][0] - cx)

    def key(s: Site) -> tuple[float, float]:
        a = (sense * (math.atan2(s.y - cy, s.x - cx) - a0)) % (2 * math.pi)
        return a, math.hypot(s.x - cx, s.y - cy)

    return sorted(sites, key=key)


def order_sites(sites: list[Site], start: tuple[float, float], centre: tuple[float, float], budget_m: float,
                leg_tether: Callable[[tuple[float, float], tuple[float, float]], float] | None = None,
                pors: list[tuple[float, float]] | None = None, must_priority: int = 1,
                detour: float = 1.15, used_m: float = 0.0) -> OrderResult:
    """Order the visits; ``leg_tether(a, b)`` gives the tether a leg uses (e.g. a planned path's
    length; default ``detour`` x the straight distance), the look-ahead estimates the remaining
    must-visit chain with ``detour`` x the straight distances."""
    def est(a, b) -> float:
        return detour * math.hypot(b[0] - a[0], b[1] - a[1])

    leg_fn = leg_tether or est
    seq = angular_order(sites, centre, start, pors)
    pos = (float(start[0]), float(start[1]))
    name = "start"
    used = float(used_m)
    out = OrderResult([], [], budget_m=budget_m)
    for k, s in enumerate(seq):
        must = s.priority <= must_priority
        rest = [m for m in seq[k + 1:] if m.priority <= must_priority]
        leg = leg_fn(pos, (s.x, s.y))
        chain = 0.0
        prev = (s.x, s.y)
        for m in rest:
            chain += est(prev, (m.x, m.y))
            prev = (m.x, m.y)
        if not math.isfinite(leg) or (not must and used + leg + chain > budget_m):
            out.reasons[s.name] = ("no path to it" if not math.isfinite(leg) else
                                   f"tether: {used + leg:.1f} m after it + {chain:.1f} m to the remaining "
                                   f"must-visit sites > {budget_m:.1f} m")
            if must:
                out.unreachable.append(s.name)
                out.ok = False
            else:
                out.skipped.append(s.name)
            continue
        if used + leg > budget_m:
            out.reasons[s.name] = f"tether: {used + leg:.1f} m > {budget_m:.1f} m"
            out.unreachable.append(s.name)
            out.ok = False
            continue
        used += leg
        out.order.append(s.name)
        out.legs.append(Leg(name, s.name, leg, used, budget_m - used, estimated=leg_tether is None))
        pos, name = (s.x, s.y), s.name
    return out
