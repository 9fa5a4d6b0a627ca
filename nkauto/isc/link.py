"""The ground link on the simulated clock: one-way delay, extra delay, blackouts.

A message sent at ``t`` leaves as soon as the link is up (it waits out a blackout), then
takes the one-way delay plus any extra delay in force when it leaves. Delays are up to
20 minutes one way for the seed's missions. Pure arithmetic: the operations issue reuses it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

MAX_ONE_WAY_S = 20 * 60.0


@dataclass
class Blackout:
    start_s: float
    end_s: float = math.inf

    def covers(self, t: float) -> bool:
        return self.start_s <= t < self.end_s


@dataclass
class Link:
    one_way_s: float = 600.0
    blackouts: list[Blackout] = field(default_factory=list)
    extra: list[tuple[float, float, float]] = field(default_factory=list)  # (start, end, extra_s)

    def up_at(self, t: float) -> float:
        """The first time >= t at which no blackout holds the link down."""
        moved = True
        while moved:
            moved = False
            for b in self.blackouts:
                if b.covers(t):
                    t, moved = b.end_s, True
        return t

    def extra_at(self, t: float) -> float:
        return sum(e for s, end, e in self.extra if s <= t < end)

    def arrival(self, sent_s: float) -> float:
        """When a message sent at ``sent_s`` arrives at the other end (inf: never)."""
        leave = self.up_at(sent_s)
        if math.isinf(leave):
            return math.inf
        return leave + self.one_way_s + self.extra_at(leave)

    def round_trip(self, sent_s: float, think_s: float = 0.0) -> float:
        """When the answer to a request sent at ``sent_s`` arrives back (the ground answers
        ``think_s`` after it receives the request; the answer waits out blackouts too)."""
        at_ground = self.arrival(sent_s)
        return math.inf if math.isinf(at_ground) else self.arrival(at_ground + think_s)

    # faults
    def add_blackout(self, start_s: float, end_s: float = math.inf) -> Blackout:
        b = Blackout(start_s, end_s)
        self.blackouts.append(b)
        return b

    def add_extra_delay(self, start_s: float, end_s: float, extra_s: float) -> None:
        self.extra.append((start_s, end_s, extra_s))
