"""Core composites and decorators that YAML trees may use at any level.

py_trees provides sequence, selector, parallel, retry, repeat and inverter; these add what
a rover mission needs on top: recovery through the ISC pool (like Nav2's RecoveryNode),
iteration over the segments of a path segment list, and a timeout on *simulated* time.
"""
from __future__ import annotations

import typing

import py_trees
from py_trees.common import Access, Status

from .context import RunContext

PSL_KEY = "/nav/psl"
SEGMENT_KEY = "/nav/segment"


class Recovery(py_trees.composites.Composite):
    """Tick ``main``; on its FAILURE tick the ISC ``pool``; on the pool's SUCCESS retry ``main``.

    Gives up (FAILURE) when the pool fails or after ``attempts`` recoveries. Each recovery
    starts with the ISC event that explains the failure: if ``main`` failed without posting
    one, a generic ``failed`` event naming the failed node is posted.
    """

    def __init__(self, name: str, main: py_trees.behaviour.Behaviour,
                 pool: py_trees.behaviour.Behaviour, attempts: int, ctx: RunContext):
        super().__init__(name, children=[main, pool])
        self.attempts = attempts
        self.ctx = ctx
        self.used = 0
        self.recovering = False
        self._events_at_start = 0

    def initialise(self) -> None:
        self.used = 0
        self.recovering = False
        self._events_at_start = len(self.ctx.isc_events)
        self.ctx.recovery_episode += 1

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        main, pool = self.children
        if not self.recovering:
            self.current_child = main
            yield from main.tick()
            if main.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            if main.status == Status.SUCCESS:
                self.stop(Status.SUCCESS)
                yield self
                return
            if self.used >= self.attempts:
                self.feedback_message = f"gave up after {self.used} recoveries"
                self.stop(Status.FAILURE)
                yield self
                return
            if len(self.ctx.isc_events) == self._events_at_start:
                tip = main.tip()
                self.ctx.post_isc_event("failed", f"{tip.name if tip else main.name} failed")
            self.used += 1
            self.recovering = True
        self.current_child = pool
        yield from pool.tick()
        if pool.status == Status.RUNNING:
            self.status = Status.RUNNING
        elif pool.status == Status.FAILURE:
            self.feedback_message = "no strategy of the pool fitted"
            self.stop(Status.FAILURE)
        else:
            self.recovering = False
            self._events_at_start = len(self.ctx.isc_events)
            main.stop(Status.INVALID)
            pool.stop(Status.INVALID)
            self.status = Status.RUNNING
        yield self


class StrategyGuard(py_trees.behaviour.Behaviour):
    """Applicability guard of one ISC strategy: SUCCESS when the latest ISC event fits.

    Fits when the event kind is among ``events`` (empty = any) and the strategy has been
    tried fewer than ``max_attempts`` times in this recovery episode. Records the invocation.
    """

    def __init__(self, name: str, strategy: str, events: list[str], max_attempts: int, ctx: RunContext):
        super().__init__(name)
        self.strategy, self.events, self.max_attempts, self.ctx = strategy, events, max_attempts, ctx
        self._episode = -1
        self._used = 0

    def update(self) -> Status:
        if not self.ctx.isc_events:
            return Status.FAILURE
        event = self.ctx.isc_events[-1]
        if self.events and event.kind not in self.events:
            return Status.FAILURE
        if self._episode != self.ctx.recovery_episode:
            self._episode, self._used = self.ctx.recovery_episode, 0
        if self._used >= self.max_attempts:
            return Status.FAILURE
        self._used += 1
        self.ctx.strategies_invoked.append({"t_s": self.ctx.t_s, "strategy": self.strategy,
                                            "event": event.kind})
        self.ctx.record("strategy", f"{self.strategy} for {event.kind}")
        return Status.SUCCESS


class ForEachSegment(py_trees.decorators.Decorator):
    """Run the child once per segment of the current PSL.

    Reads ``/nav/psl`` (a PathPlan); writes ``/nav/segment`` (index of the segment the
    child is driving). SUCCESS after the last segment, FAILURE as soon as the child fails.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour):
        super().__init__(name=name, child=child)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(PSL_KEY, access=Access.READ)
        self.bb.register_key(SEGMENT_KEY, access=Access.WRITE)

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.bb.set(SEGMENT_KEY, 0)
            psl = self.bb.get(PSL_KEY) if self.bb.exists(PSL_KEY) else None
            if psl is None or psl.n_segments == 0:
                self.feedback_message = "no path segment list" if psl is None else "empty PSL"
                self.stop(Status.FAILURE if psl is None else Status.SUCCESS)
                yield self
                return
        yield from self.decorated.tick()
        status = self.decorated.status
        if status == Status.SUCCESS:
            index = self.bb.get(SEGMENT_KEY) + 1
            if index < self.bb.get(PSL_KEY).n_segments:
                self.bb.set(SEGMENT_KEY, index)
                self.decorated.stop(Status.INVALID)
                status = Status.RUNNING
        if status != Status.RUNNING:
            self.stop(status)
        self.status = status
        yield self

    def update(self) -> Status:  # the work is in tick()
        return self.decorated.status


class SimTimeout(py_trees.decorators.Decorator):
    """FAILURE when the child is still RUNNING after ``seconds`` of simulated time."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, seconds: float, ctx: RunContext):
        super().__init__(name=name, child=child)
        self.seconds, self.ctx = seconds, ctx
        self._start = 0.0

    def initialise(self) -> None:
        self._start = self.ctx.t_s

    def update(self) -> Status:
        if self.decorated.status == Status.RUNNING and self.ctx.t_s - self._start >= self.seconds:
            self.feedback_message = f"timed out after {self.seconds:g} s"
            self.decorated.stop(Status.INVALID)
            self.ctx.post_isc_event("timeout", f"{self.decorated.name} ran over {self.seconds:g} s")
            return Status.FAILURE
        return self.decorated.status


