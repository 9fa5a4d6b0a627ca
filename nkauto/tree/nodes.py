"""Core composites and decorators that YAML trees may use at any level.

py_trees provides sequence, selector, parallel, retry, repeat and inverter; these add what
a rover mission needs on top: recovery through the ISC pool (like Nav2's RecoveryNode),
iteration over the segments of a path segment list, and a timeout on *simulated* time.
"""
from __future__ import annotations

import math
import typing

import py_trees
from py_trees.common import Access, Status

from nkauto.contract.keys import PSL_KEY, SEGMENT_KEY
from nkauto.tree.blackboard import RunBlackboard
from nkauto.tree.context import RunContext


class Recovery(py_trees.composites.Composite):
    """Tick ``main``; on its FAILURE tick the ISC ``pool``; on the pool's SUCCESS retry ``main``.

    Gives up (FAILURE) when the pool fails or after ``attempts`` recoveries. Each recovery
    starts with the ISC event that explains the failure: if ``main`` failed without posting
    one, a generic ``failed`` event naming the failed node is posted.
    """

    def __init__(self, name: str, main: py_trees.behaviour.Behaviour,
                 pool: py_trees.behaviour.Behaviour, attempts: int, ctx: RunContext | None):
        super().__init__(name, children=[main, pool])
        self.attempts = attempts
        self.ctx: RunContext = typing.cast(RunContext, ctx)  # None only in a tree built to be drawn, never ticked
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
    """Applicability guard of one ISC strategy: SUCCESS when it fits the situation.

    Fits when all hold:

    - the latest ISC event's kind is among ``events`` (empty = any);
    - with a ``category`` (or ``hypotheses``): an active fault hypothesis of that category
      (and of one of those kinds) with at least ``min_severity``;
    - with ``max_remaining_m``: the remaining error (last fix to the goal) is below it;
    - the strategy has run fewer than ``max_attempts`` times in this recovery episode.

    Records the invocation (strategy, event, hypothesis, cost) in ``ctx.strategies_invoked``.
    """

    def __init__(self, name: str, strategy: str, events: list[str], max_attempts: int, ctx: RunContext | None,
                 category: str | None = None, hypotheses: list[str] | None = None, min_severity: float = 0.0,
                 max_remaining_m: float | None = None, cost: float = 1.0):
        super().__init__(name)
        self.strategy, self.events, self.max_attempts = strategy, events, max_attempts
        self.ctx: RunContext = typing.cast(RunContext, ctx)  # None only in a tree built to be drawn, never ticked
        self.category, self.hypotheses = category, list(hypotheses or [])
        self.min_severity, self.max_remaining_m, self.cost = min_severity, max_remaining_m, cost
        self._episode = -1
        self._used = 0

    def update(self) -> Status:
        if not self.ctx.isc_events:
            return Status.FAILURE
        event = self.ctx.isc_events[-1]
        if self.events and event.kind not in self.events:
            return Status.FAILURE
        refute_last_try(self.ctx, event)
        hypothesis = None
        if self.category or self.hypotheses:
            hypothesis = self.ctx.isc.matching(self.category, self.hypotheses, self.min_severity)
            if hypothesis is None:
                return Status.FAILURE
        remaining = remaining_error(self.ctx)
        if self.max_remaining_m is not None and remaining > self.max_remaining_m:
            return Status.FAILURE
        if self._episode != self.ctx.recovery_episode:
            self._episode, self._used = self.ctx.recovery_episode, 0
        if self._used >= self.max_attempts:
            return Status.FAILURE
        self._used += 1
        record = {"t_s": self.ctx.t_s, "strategy": self.strategy, "event": event.kind,
                  "cost": round(effective_cost(self.cost, remaining, self.ctx), 3)}
        record["episode"] = self.ctx.recovery_episode
        if hypothesis is not None:
            record["hypothesis"] = hypothesis.kind
            record["category"] = hypothesis.category
            record["severity"] = round(hypothesis.severity, 3)
        self.ctx.strategies_invoked.append(record)
        self.ctx.isc.predictor.clear_progress()
        self.ctx.isc.alarm = None
        self.ctx.record("strategy", f"{self.strategy} for {event.kind}"
                        + (f" ({hypothesis.kind}, severity {hypothesis.severity:.2f})" if hypothesis else ""))
        return Status.SUCCESS


def refute_last_try(ctx: RunContext, event: typing.Any) -> None:
    """Verify or drop over several attempts (seed §6.2): when the same ISC event comes back in
    the same recovery episode after a strategy acted on a hypothesis, that hypothesis did not
    explain the problem - it is dropped, and the next candidate gets its turn."""
    if not ctx.strategies_invoked:
        return
    last = ctx.strategies_invoked[-1]
    if (last.get("episode") == ctx.recovery_episode and last.get("hypothesis") and last["event"] == event.kind
            and last["t_s"] < event.t_s and not last.get("refuted")):
        last["refuted"] = True
        ctx.isc.tracker.drop(last["hypothesis"], ctx.t_s)
        ctx.record("hypothesis", f"{last['hypothesis']} refuted: {event.kind} again after {last['strategy']}")


def remaining_error(ctx: RunContext) -> float:
    """Distance from the last accepted pose to the current goal (inf when unknown)."""
    pose, goal = ctx.isc.predictor.pose, ctx.isc.goal_xy
    if pose is None or goal is None:
        return math.inf
    return math.hypot(goal[0] - pose[0], goal[1] - pose[1])


def effective_cost(cost: float, remaining_m: float, ctx: RunContext) -> float:
    """The seed's rule (§6.3): a strategy's operating cost relative to what may be spent now,
    proportional to the quality sought (1 / tolerance) and inversely proportional to the
    remaining control error. ``cost / budget`` with ``budget = (tolerance_ref / tolerance) /
    max(remaining, tolerance)``; below 1 the strategy is affordable."""
    tol = max(ctx.control.tolerance_m, 1e-3)
    quality = 0.04 / tol  # 1 for the usual 4 cm tolerance
    e = remaining_m if math.isfinite(remaining_m) else 10.0
    budget = 100.0 * quality / max(e, tol)
    return cost / budget


class StrategyPool(py_trees.composites.Selector):
    """The ISC pool: tries its guard -> strategy branches, the first fitted one wins.

    Each time the pool starts, the branches are ordered: first those for the hypothesis whose
    alarm raised the event (a discrepancy names it: the rover stopped because of it, so it is
    answered before a cheaper strategy for another hypothesis still active), then by
    affordability (effective cost below 1, :func:`effective_cost`), then by declared ``cost``,
    then by their order in the YAML; the order is recorded. A selector with memory: a running
    strategy keeps running.
    """

    def __init__(self, name: str, children: list[py_trees.behaviour.Behaviour], costs: list[float],
                 ctx: RunContext | None):
        super().__init__(name, memory=True, children=children)
        self.costs = {id(c): (cost, i) for i, (c, cost) in enumerate(zip(children, costs))}
        self.ctx = ctx

    def order(self, ctx: RunContext) -> list[str]:
        """Sort the branches for a fresh start of the pool (see the class doc); their names."""
        remaining = remaining_error(ctx)
        alarm = ctx.isc_events[-1].hypothesis if ctx.isc_events else None
        raised = ctx.isc.tracker.get(alarm) if alarm is not None else None

        def key(child: py_trees.behaviour.Behaviour) -> tuple[bool, bool, float, int]:
            cost, index = self.costs[id(child)]
            return (raised is not None and not _answers(child, raised),
                    effective_cost(cost, remaining, ctx) > 1.0, cost, index)

        self.children.sort(key=key)
        return [c.name for c in self.children]

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING and self.ctx is not None:
            self.order(self.ctx)
        yield from super().tick()


def _answers(branch: py_trees.behaviour.Behaviour, hypothesis: typing.Any) -> bool:
    """Whether a pool branch (guard, then strategy) is meant for ``hypothesis``: its guard names
    the kind, or names none and has its category."""
    guard = branch.children[0] if branch.children else None
    if not isinstance(guard, StrategyGuard):
        return False
    if guard.hypotheses:
        return hypothesis.kind in guard.hypotheses
    return guard.category is not None and guard.category == hypothesis.category


class ForEachSegment(py_trees.decorators.Decorator):
    """Run the child once per segment of the current PSL.

    Reads ``nav/psl`` (a PathPlan); writes ``nav/segment`` (index of the segment the
    child is driving). SUCCESS after the last segment, FAILURE as soon as the child fails.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, blackboard: RunBlackboard):
        super().__init__(name=name, child=child)
        self.bb = blackboard.client(self)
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

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, seconds: float, ctx: RunContext | None):
        super().__init__(name=name, child=child)
        self.seconds = seconds
        self.ctx: RunContext = typing.cast(RunContext, ctx)  # None only in a tree built to be drawn, never ticked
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


