"""One simulated clock shared by ground and lander: an event queue that jumps to the next event.

Nothing here reads wall time. ``run_until`` pops events in time order (ties in the order they
were scheduled), so a 2-hour link session with a few thousand frame deliveries runs in well
under a second of wall time.
"""
from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(order=True)
class Event:
    """A scheduled call; ``cancel()`` makes it a no-op when its time comes."""

    at_s: float
    seq: int
    fn: Callable[[], None] = field(compare=False)
    cancelled: bool = field(default=False, compare=False)

    def cancel(self) -> None:
        self.cancelled = True


class SimClock:
    """Discrete-event clock in seconds from the start of the session (t = 0)."""

    def __init__(self, start_s: float = 0.0):
        self._now = float(start_s)
        self._queue: list[Event] = []
        self._seq = itertools.count()
        self.events_run = 0

    @property
    def now_s(self) -> float:
        return self._now

    def schedule(self, at_s: float, fn: Callable[[], None]) -> Event:
        """Call ``fn()`` at simulated time ``at_s`` (never in the past: clamped to now)."""
        if not math.isfinite(at_s):
            raise ValueError(f"event time must be finite, got {at_s}")
        ev = Event(max(float(at_s), self._now), next(self._seq), fn)
        heapq.heappush(self._queue, ev)
        return ev

    def call_later(self, delay_s: float, fn: Callable[[], None]) -> Event:
        return self.schedule(self._now + max(0.0, float(delay_s)), fn)

    def next_event_s(self) -> float | None:
        """Time of the next pending event, or None when the queue is empty."""
        while self._queue and self._queue[0].cancelled:
            heapq.heappop(self._queue)
        return self._queue[0].at_s if self._queue else None

    def step(self) -> bool:
        """Run the next pending event; False when there is none."""
        while self._queue:
            ev = heapq.heappop(self._queue)
            if ev.cancelled:
                continue
            self._now = ev.at_s
            self.events_run += 1
            ev.fn()
            return True
        return False

    def run_until(self, t_end_s: float | None = None, until: Callable[[], bool] | None = None,
                  max_events: int = 10_000_000) -> bool:
        """Run events until ``until()`` is true (checked after each event), time ``t_end_s`` is
        reached, or the queue runs dry. Returns whether ``until`` was met (True when no predicate
        was given and the run ended normally). With ``t_end_s`` the clock ends exactly there."""
        done = until is not None and until()
        n = 0
        while not done:
            nxt = self.next_event_s()
            if nxt is None or (t_end_s is not None and nxt > t_end_s):
                break
            self.step()
            n += 1
            if n >= max_events:
                raise RuntimeError(f"SimClock: more than {max_events} events (runaway schedule?)")
            done = until is not None and until()
        if t_end_s is not None and not done and self._now < t_end_s:
            self._now = float(t_end_s)
        return done if until is not None else True
