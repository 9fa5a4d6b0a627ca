"""The dry run: a mission's tree driving the rover interface on one simulated clock.

The tree is ticked at the control rate (``control.rate_hz``); between ticks the rover
interface lets time pass (the pymunk world steps at its physics rate). Faults start and
stop on schedule; safety monitors watch the ground truth; every tick is recorded.
"""
from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from nkauto.contract.build import Build
from nkauto.contract.checks import RETURN_CHECKS
from nkauto.contract.keys import FIX_KEY
from nkauto.contract.roles import TerrainPlanner
from nkauto.errors import UserError
from nkauto.ground.operator import ORACLE, answer_request
from nkauto.ground.planning import TRUE_WORLD_PLANS, GroundModelPlanner
from nkauto.host.watchdog import BadReturn, PluginFault, Watchdog
from nkauto.isc import CATEGORIES
from nkauto.run.explain import explain_failure
from nkauto.run.fault_schedule import FaultSchedule, needs_reference_run, resolve_fault_starts
from nkauto.run.prepare import ROLES, Prepared, plugin_choice
from nkauto.run.safety import SafetyMonitor
from nkauto.tree.builder import POOL_NAME, TreeBuilder
from nkauto.tree.context import Contained, RunContext
from nkauto.tree.interlock import InterlockedPlanner, InterlockedRover, SafetyInterlock, map_bounds
from nkauto.types import Fix

log = logging.getLogger("nkauto.run")

#: the report snapshots the tree when a routine of these levels (or an ISC strategy) starts
SNAPSHOT_LEVELS = ("task", "activity")


class TransitionLogger(py_trees.visitors.VisitorBase):
    """Records every status change of a ticked node (like BehaviorTree.CPP's loggers)."""

    def __init__(self, paths: dict[int, str], sink: Callable[[str, str, str], None],
                 feedback: Callable[[str, str], None] | None = None):
        super().__init__(full=False)
        self.paths, self.sink, self.feedback = paths, sink, feedback
        self.last: dict[int, Status] = {}
        self.held: dict[int, py_trees.behaviour.Behaviour] = {}  # nodes last seen in a status other than INVALID
        self.messages: dict[int, str] = {}  # the last feedback_message seen of each node

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        key = id(behaviour)
        old = self.last.get(key, Status.INVALID)
        if behaviour.status != old:
            self.last[key] = behaviour.status
            if behaviour.status == Status.INVALID:
                self.held.pop(key, None)
            else:
                self.held[key] = behaviour
            self.sink(self.paths.get(key, behaviour.name), old.value, behaviour.status.value)
        if self.feedback is not None and behaviour.feedback_message != self.messages.get(key, ""):
            self.messages[key] = behaviour.feedback_message
            self.feedback(self.paths.get(key, behaviour.name), behaviour.feedback_message)

    def settle(self, sink: Callable[[str, str, str], None]) -> None:
        """After a tick: give ``sink`` the nodes a parent reset without ticking them (py_trees'
        ``stop()`` sets them INVALID), which ``run`` never sees. O(nodes holding a status)."""
        last = self.last
        for key, behaviour in [kb for kb in self.held.items() if kb[1].status != last[kb[0]]]:
            old, last[key] = last[key], behaviour.status
            if behaviour.status == Status.INVALID:
                del self.held[key]
            sink(self.paths.get(key, behaviour.name), old.value, behaviour.status.value)


@dataclass
class RunResult:
    summary: dict[str, Any]
    ctx: RunContext
    root: py_trees.behaviour.Behaviour
    driven: np.ndarray  # (N, 2) true positions per tick
    estimated: np.ndarray  # (N, 2) estimated positions per tick (NaN without a fix)
    rover: Any  # the rover interface (unwrapped)
    snapshots: list[tuple[float, str, dict[str, str]]] = field(default_factory=list)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    coverage: dict[str, set[str]] = field(default_factory=dict)  # node path -> statuses it took

    @property
    def world(self) -> Any:
        return getattr(self.rover, "world", None)

    def reached(self, site: str) -> bool:
        return site in self.ctx.sites_reached


class DryRun:
    """One seeded simulated run of a prepared mission."""

    def __init__(self, prepared: Prepared, *, seed: int | None = None,
                 telemetry: Any = None, on_tick: Callable[[DryRun], None] | None = None,
                 max_snapshots: int = 12, wrap_component: Callable[[str, Any], Any] | None = None):
        self.prepared = prepared
        self.mission = prepared.mission
        self.seed = self.mission.seed if seed is None else seed
        self.telemetry = telemetry
        self.on_tick = on_tick
        self.max_snapshots = max_snapshots
        #: ``wrap_component(role, obj) -> obj``: lets a caller put its own layer round the rover,
        #: localiser, planner or perception the run makes (e.g. paths uplinked by the ground)
        self.wrap_component = wrap_component
        self.tick_count = 0
        self._localisation_model: Any = None   # the localiser's model of its fixes, for the ground's cost map
        self.events: list[tuple[float, str, str]] = []
        self.coverage: dict[str, set[str]] = {}  # node path -> every status it took
        #: contains every call into plugin code, under the mission's time budgets (``watchdog:``)
        self.watchdog = Watchdog(self.mission.watchdog.budgets() if hasattr(self.mission, "watchdog") else None)
        self.error: BaseException | None = None
        #: (fault schedule, safety monitor, true and estimated positions so far): what an error
        #: result can still report
        self._partial: tuple[FaultSchedule, SafetyMonitor, list[Any], list[Any]] | None = None

    # ------------------------------------------------------------------ set-up
    def _make(self, role: str, rng: np.random.Generator) -> Any:
        """The part for ``role`` from the mission's plugin choice, wrapped by every fault that
        changes it, contained (its exceptions blamed on its plugin)."""
        name = plugin_choice(self.mission, role)
        if name is None:
            return None
        registry = self.prepared.host.registry(ROLES[role])
        part = registry.make(name, Build(name, self.prepared.options[name], self.mission, rng))
        if role == "planner" and self.mission.ground_dem is not None:
            part = self._on_ground_dem(name, part)
        if role == "localiser":
            self._localisation_model = self._model_of(part, registry.get(name).plugin)
        why = getattr(part, "test_double", None)   # a part that says it is a test double marks the run
        if why:
            self.test_doubles.append({"role": role, "plugin": name, "what": str(why)})
        obj = Contained(part, registry.get(name).plugin, role, self.watchdog)
        for fdef, fault in self.prepared.faults:   # each fault's wrapper is contained on its own
            ok, wrapped = self._fault_call(fdef.kind, fault.wrap, role, obj, self.mission)
            if ok and wrapped is not obj:
                obj = Contained(wrapped, self._fault_plugin(fdef.kind), role, self.watchdog, fault=fdef.kind)
        return obj if self.wrap_component is None else self.wrap_component(role, obj)

    def _fault_plugin(self, kind: str) -> str:
        return self.prepared.host.registry("fault type").get(kind).plugin

    def _fault_call(self, kind: str, method: Any, *args: Any) -> tuple[bool, Any]:
        """(True, a fault type's ``method(*args)``) contained (budget ``fault``); (False, None)
        after a failure (recorded against the fault type's plugin)."""
        entry = method.__name__
        try:
            return True, self.watchdog.call(self._fault_plugin(kind), "fault", f"fault {kind}: {entry}", method,
                                            args, check=RETURN_CHECKS.get(("fault", entry)))
        except PluginFault:
            return False, None

    def _on_ground_dem(self, name: str, planner: Any) -> Any:
        """The mission's planner on the ground's DEM when it plans on terrain models
        (:class:`~nkauto.ground.planning.GroundModelPlanner`); a planner that does not is used as
        it is, and the run says so."""
        if not isinstance(planner, TerrainPlanner):
            self.plans_on = (f"planner '{name}' itself: it does not plan on terrain models, so the "
                             f"ground's DEM ({self.mission.ground_dem.name}) is not used")
            self._record("warning", self.plans_on)
            return planner
        part = GroundModelPlanner.on_ground_dem(planner, self.mission, self._localisation_model)
        self.plans_on = part.source
        for site in part.unseen_sites(self.mission):
            self._record("warning", f"site {site} lies in ground that the ground's DEM "
                                    f"{self.mission.ground_dem.name} has not seen: it cannot be planned to "
                                    "(move it where the DEM has seen)")
        return part

    def _model_of(self, localiser: Any, plugin: str) -> Any:
        """The localiser's :class:`~nkauto.contract.roles.LocalisationModel` when it offers one
        (``localisation_model()``), for the ground's cost map; a plugin that raises is noted."""
        make = getattr(localiser, "localisation_model", None)
        if not callable(make):
            return None
        try:   # contained like every plugin call (a plugin error), and the range law stays
            return self.watchdog.call(plugin, "localiser", "localiser.localisation_model", make)
        except PluginFault as fault:
            self._record("warning", f"{fault}; the cost map keeps its own range law")
            return None

    def _hypothesis_tests(self) -> dict[str, Any]:
        tests = {}
        registry = self.prepared.host.registry("hypothesis")
        for name, entry in registry.entries.items():
            try:
                test = registry.make(name, Build(name, {}, self.mission))
            except UserError as exc:
                log.warning("%s", exc)
                continue
            try:
                problem = _hypothesis_problem(test)
            except Exception as exc:  # noqa: BLE001 - a plugin's attribute that raises
                problem = f"{type(exc).__name__}: {exc}"
            if problem is not None:   # left out, recorded: the ISC reads these every window
                self.watchdog.fault(PluginFault(entry.plugin, "hypothesis.attributes", BadReturn(problem)))
                continue
            tests[name] = Contained(test, entry.plugin, "hypothesis", self.watchdog)
        return tests

    def _interlock(self, ctx: RunContext) -> SafetyInterlock:
        """The on-board safety interlock, put between the tree and the rover and planner."""
        def on_stop(stop: dict[str, Any]) -> None:
            self._record("safety_stop", f"{stop['kind']}: {stop['detail']}")
            ctx.post_isc_event("safety_stop", f"{stop['kind']}: {stop['detail']}")

        planner = ctx.planner
        legs = getattr(planner, "legs", None) if planner is not None else None
        zone = getattr(legs, "zone", None) if legs is not None else None
        interlock = SafetyInterlock(self.mission, ctx.rover, lambda: ctx.isc.latest_pose, on_stop,
                                    zone=zone if callable(zone) else None, segment=lambda: ctx.isc.segment)
        ctx.interlock = interlock
        ctx.rover = InterlockedRover(ctx.rover, interlock)
        if planner is not None:
            ctx.planner = InterlockedPlanner(planner, interlock)
        return interlock

    def _record(self, kind: str, detail: str) -> None:
        t = self.ctx.rover.time_s if hasattr(self, "ctx") else 0.0
        self.events.append((t, kind, detail))
        if self.telemetry is not None:
            self.telemetry.event(t, kind, detail)

    # ------------------------------------------------------------------ run
    def run(self) -> RunResult:
        """The run; an error that escapes it is kept (:attr:`error`) for :meth:`error_result`."""
        try:
            with self.watchdog.installed():
                return self._run()
        except BaseException as exc:
            self.error = exc
            raise
        finally:
            if hasattr(self, "ctx"):
                self.ctx.blackboard.close(getattr(self, "root", None))

    def _ground_operator(self, request: dict[str, Any], ctx: RunContext) -> dict[str, Any]:
        """The ground's answer to an operator request, from what went down with it
        (:func:`nkauto.ground.operator.answer_request`); an answer without data to compute on is
        the ground's test double, and the run's summary says so."""
        answer = answer_request(request, ctx.isc.downlinked(request), ctx)
        if answer.get("ground") == ORACLE and not any(d["role"] == "operator" for d in self.test_doubles):
            self.test_doubles.append({"role": "operator", "plugin": "nkauto.ground.operator", "what": ORACLE})
        return answer

    def _run(self) -> RunResult:
        seeds = np.random.SeedSequence(self.seed).spawn(4)
        self.test_doubles: list[dict[str, str]] = []
        self.plans_on = TRUE_WORLD_PLANS
        rover = self._make("rover", np.random.default_rng(seeds[0]))
        self.ctx = RunContext(mission=self.mission, rover=rover,
                              localiser=self._make("localiser", np.random.default_rng(seeds[1])),
                              planner=self._make("planner", np.random.default_rng(seeds[2])),
                              perception=self._make("perception", np.random.default_rng(seeds[3])),
                              rng=np.random.default_rng(seeds[3]), record=self._record,
                              hypothesis_tests=self._hypothesis_tests(), watchdog=self.watchdog)
        ctx = self.ctx
        ctx.operator = self._ground_operator
        self.watchdog.attach(ctx.plugin_failed)
        interlock = self._interlock(ctx)
        builder = TreeBuilder(self.mission, self.prepared.host.registry("leaf type"),
                              self.prepared.host.registry("strategy"), ctx)
        root = builder.build()
        self.root = root
        self.sites_planned = builder.sites_used
        from nkauto.report.tree_render import (  # plain-data renderer, no cycle
            node_list,
            node_paths,
        )

        paths = node_paths(root)
        self.paths = paths
        self.nodes = node_list(root)
        self.by_path = {paths[id(n)]: n for n in self.nodes}
        self._pending_labels: list[str] = []
        self._last_failed_leaf: tuple[str | None, str | None] = (None, None)
        # tick the root ourselves: py_trees' BehaviourTree.tick also walks the whole tree after
        # every tick (for "full" visitors), which costs O(tree size) per tick for nothing here
        transitions = TransitionLogger(paths, self._transition, None if self.telemetry is None else self._feedback)
        if self.telemetry is not None:   # what a replay needs besides the ticks (nkauto replay)
            from nkauto.report.replay import map_outline, tree_outline

            self.telemetry.meta("mission", self.mission.name)
            self.telemetry.meta("seed", str(self.seed))
            self.telemetry.meta("tree", tree_outline(root))
            self.telemetry.meta("map", map_outline(self.mission))
        board = ctx.blackboard
        raw_rover = rover.wrapped   # its clock only: every call of the loop goes through the watchdog
        advance, truth_of, status_of = rover.advance, rover.ground_truth, rover.status
        control = self.mission.control
        period = 1.0 / control.rate_hz
        faults = self.prepared.faults
        if needs_reference_run([fdef for fdef, _ in faults]):
            faults = self._place_relative_faults(faults)
        schedule = FaultSchedule(faults, self._record, contain=self._fault_call)
        ctx.faults = schedule
        safety = SafetyMonitor(control.off_track_margin_m, map_bounds(self.mission))
        driven: list[tuple[float, float]] = []
        estimated: list[tuple[float, float]] = []
        self._partial = (schedule, safety, driven, estimated)
        self._snap_times: list[tuple[float, str, dict[str, str]]] = []
        wall0 = self._wall0 = time.perf_counter()
        while True:
            t = raw_rover.time_s
            schedule.update(t, ctx)
            interlock.watch()
            for hook in ctx.tick_hooks:
                hook(ctx)
            for node in root.tick():
                transitions.run(node)
            if self.telemetry is not None:   # resets, for the replay (not coverage: no node ran)
                transitions.settle(self._reset)
            self.tick_count += 1
            status = root.status
            if self._pending_labels:  # after the tick, so every status in it is settled
                self._snapshot(", ".join(self._pending_labels))
                self._pending_labels.clear()
            truth = truth_of()
            fix = board.get(FIX_KEY)
            fix = fix if isinstance(fix, Fix) else None
            st = status_of()
            driven.append((truth.x, truth.y) if truth is not None else (math.nan, math.nan))
            estimated.append((fix.x, fix.y) if fix is not None else (math.nan, math.nan))
            safety.observe(t, truth, st, ctx.isc.segment)
            if self.telemetry is not None:
                self.telemetry.write(self._telemetry_row(t, truth, fix, st, status))
                changed, removed = board.changes()
                for key, value in changed:
                    self.telemetry.blackboard(self.tick_count, t, key, value)
                for key in removed:
                    self.telemetry.blackboard(self.tick_count, t, key, None, deleted=True)
            if self.on_tick is not None:
                self.on_tick(self)
            if status != Status.RUNNING:
                break
            if t >= control.time_limit_s:
                self._record("timeout", f"time limit {control.time_limit_s:g} s reached")
                break
            # the next tick starts a period after this one did (a capture inside the tick has
            # already used some of it; one longer than a period delays the next tick)
            rest = t + period - raw_rover.time_s
            if rest > 1e-9:
                advance(rest)
        self._snapshot("end")
        if self.telemetry is not None:
            from nkauto.report.replay import plans_outline

            self.telemetry.meta("plans", plans_outline(ctx.plans))
        rover.stop()
        schedule.finish(raw_rover.time_s, ctx.isc_events, ctx.strategies_invoked)
        summary = self._summary(status, time.perf_counter() - wall0, schedule, safety.violations, interlock)
        summary["failure"] = explain_failure(summary, self.events, *self._last_failed_leaf)
        return RunResult(summary, ctx, root, np.asarray(driven, dtype=float).reshape(-1, 2),
                         np.asarray(estimated, dtype=float).reshape(-1, 2), raw_rover,
                         self._snap_times, self.events,
                         {path: self.coverage.get(path, set()) for path in self.by_path})

    # ------------------------------------------------------------------ recording
    def _telemetry_row(self, t: float, truth: Any, fix: Fix | None, st: dict[str, Any],
                       status: Status) -> dict[str, Any]:
        tip = self.root.tip()
        return {
            "tick": self.tick_count, "t_s": t,
            "x": truth.x if truth else None, "y": truth.y if truth else None,
            "yaw": truth.yaw if truth else None,
            "est_x": fix.x if fix else None, "est_y": fix.y if fix else None,
            "est_yaw": fix.yaw if fix else None, "est_mode": (fix.mode or fix.source) if fix else None,
            "cmd_left": st.get("cmd_left"), "cmd_right": st.get("cmd_right"),
            "tree_status": status.value, "active_node": self.paths.get(id(tip), "") if tip else "",
            "sinkage_m": st.get("sinkage_m"), "tether_m": st.get("tether_m"),
            "stuck": int(bool(st.get("stuck")))}

    def _place_relative_faults(self, faults: list[tuple[Any, Any]]) -> list[tuple[Any, Any]]:
        """Faults placed by ``start_frac``: timed against this mission's fault-free run at this
        seed (run here first, so the dry run takes about twice as long)."""
        duration = fault_free_duration(self.prepared, self.seed)
        resolved = resolve_fault_starts([fdef for fdef, _ in faults], duration)
        self._record("fault", f"start_frac placed against the fault-free run at seed {self.seed}: {duration:g} s")
        return [(fdef, fault) for fdef, (_, fault) in zip(resolved, faults)]

    def _summary(self, status: Status, wall: float, schedule: FaultSchedule,
                 violations: list[dict[str, Any]], interlock: SafetyInterlock) -> dict[str, Any]:
        """What summary.json holds. A tree that succeeded with a safety violation in truth is
        UNSAFE, not SUCCESS."""
        ctx, rover = self.ctx, self.ctx.rover.wrapped
        try:
            st = self.ctx.rover.status()
        except PluginFault:   # recorded: the summary of a run a broken rover ended goes on without it
            st = {}
        sim = rover.time_s
        outcome = status.value if status != Status.RUNNING else "TIMEOUT"
        if outcome == Status.SUCCESS.value and violations:
            outcome = "UNSAFE"
        return {
            "mission": self.mission.name,
            "seed": self.seed,
            "outcome": outcome,
            "success": outcome == Status.SUCCESS.value,
            "sites_planned": list(self.sites_planned),
            "sites_reached": [s for s in self.sites_planned if s in ctx.sites_reached],
            "final_position_error_m": {s: round(e, 4) for s, e in ctx.sites_reached.items()},
            "arrivals": list(ctx.arrivals),
            "sim_time_s": round(sim, 3),
            "wall_s": round(wall, 3),
            "realtime_factor": round(sim / wall, 1) if wall > 0 else None,
            "ticks": self.tick_count,
            "path_length_m": round(float(st.get("path_length_m", 0.0)), 3),
            "tether_used_m": round(float(st.get("tether_m", 0.0)), 3),
            "tether_budget_m": self.mission.world.tether_budget_m,
            "tether_crossings": int(st.get("tether_crossings", 0)),
            "faults_injected": schedule.injected,
            "faults": schedule.records,
            "faults_not_fired": [f["kind"] for f in schedule.records if not f["fired"]],
            "strategies_invoked": list(ctx.strategies_invoked),
            "isc_events": [{"t_s": round(e.t_s, 2), "kind": e.kind, "detail": e.detail} for e in ctx.isc_events],
            "plugin_errors": ctx.plugin_error_summary(),   # per plugin and entry point, with a count
            "localisation": {"fixes_by_mode": dict(ctx.fixes_by_mode), "handovers": list(ctx.handovers),
                             "notes": list(ctx.localisation_notes)},
            "isc_hypotheses": ctx.isc.summary(),
            "operator_requests": list(ctx.isc.requests),
            "safety_violations": violations,
            # what the on-board interlock stopped (it judges the rover's own estimate, not truth)
            "safety_stops": list(interlock.stops),
            "fixes_distrusted": interlock.distrusted_fixes,
            "plugins": dict(self.mission.plugins),
            # parts that are test doubles (truth_noise, straight_line): no figure of this run
            # speaks for the real chain
            "test_doubles": list(self.test_doubles),
            # what the plans were made on: the ground's DEM (ground.dem), or the simulated world
            "plans_on": self.plans_on,
        }

    def error_result(self, exc: BaseException) -> RunResult:
        """The result of a run that ``exc`` ended: outcome ERROR (INTERRUPTED for the user's
        Ctrl-C) with the error, and as much of the usual summary as the run got to."""
        outcome = "INTERRUPTED" if isinstance(exc, KeyboardInterrupt) else "ERROR"
        error = {"outcome": outcome, "success": False, "error": f"{type(exc).__name__}: {exc}"}
        ctx = getattr(self, "ctx", None)
        partial = self._partial
        summary: dict[str, Any] = {"mission": self.mission.name, "seed": self.seed}
        if ctx is not None and partial is not None:
            schedule, safety, driven, estimated = partial
            try:
                summary = self._summary(Status.INVALID, time.perf_counter() - self._wall0, schedule,
                                        safety.violations, ctx.interlock)
            except Exception as why:  # noqa: BLE001 - the run broke: report what can be reported
                summary["summary_error"] = f"{type(why).__name__}: {why}"
        else:
            driven = estimated = []
            summary.update(sites_planned=[], sites_reached=[], plugin_errors=[
                {"plugin": f.plugin, "entry_point": f.call, "count": 1, "behaviour": b, "error": str(f)}
                for f, b in self.watchdog.pending])
        summary.update(error)
        if ctx is None:
            ctx = RunContext(mission=self.mission, rover=None, localiser=None, planner=None)
        root = getattr(self, "root", None) or py_trees.behaviours.Dummy(f"mission {self.mission.name} (not built)")
        return RunResult(summary, ctx, root, np.asarray(driven, dtype=float).reshape(-1, 2),
                         np.asarray(estimated, dtype=float).reshape(-1, 2), getattr(ctx.rover, "wrapped", None),
                         getattr(self, "_snap_times", []), self.events, dict(self.coverage))

    def _transition(self, path: str, old: str, new: str) -> None:
        self.coverage.setdefault(path, set()).add(new)
        if new == "FAILURE":
            node = self.by_path.get(path)
            if getattr(node, "nk_kind", None) == "leaf" and POOL_NAME not in path:   # the mission's own leaf
                self._last_failed_leaf = (path, getattr(node, "feedback_message", "") or None)
        t = self.ctx.rover.wrapped.time_s
        if self.telemetry is not None:   # numbered as the ticks row of the tick it happens in
            self.telemetry.transition(self.tick_count + 1, t, path, old, new)
        if new != "RUNNING":
            return
        node = self.by_path.get(path)
        kind, level = getattr(node, "nk_kind", None), getattr(node, "nk_level", None)
        if node is not None and ((kind == "routine" and level in SNAPSHOT_LEVELS) or kind == "strategy"):
            self._pending_labels.append(f"{node.name} started")

    def _reset(self, path: str, old: str, new: str) -> None:
        self.telemetry.transition(self.tick_count + 1, self.ctx.rover.wrapped.time_s, path, old, new)

    def _feedback(self, path: str, message: str) -> None:
        self.telemetry.feedback(self.tick_count + 1, self.ctx.rover.wrapped.time_s, path, message)

    def _snapshot(self, label: str) -> None:
        t = self.ctx.rover.wrapped.time_s
        statuses = {self.paths[id(n)]: n.status.value for n in self.nodes}
        self._snap_times.append((t, label, statuses))
        if len(self._snap_times) > self.max_snapshots:  # keep the first, the last, thin the middle
            del self._snap_times[1:-1:2]


def _hypothesis_problem(test: Any) -> str | None:
    """What is wrong with a hypothesis test's attributes (the ISC reads them every window)."""
    if getattr(test, "category", None) not in CATEGORIES:
        return f"category {getattr(test, 'category', None)!r} is not one of {', '.join(CATEGORIES)}"
    alarm = getattr(test, "alarm", None)
    if alarm is not None and alarm is not False and not (
            isinstance(alarm, (int, float)) and not isinstance(alarm, bool) and math.isfinite(alarm)):
        return f"alarm {alarm!r} is neither None nor a finite severity"
    windows = getattr(test, "alarm_windows", 1)
    if not isinstance(windows, int) or isinstance(windows, bool):
        return f"alarm_windows {windows!r} is not an int"
    return None


def fault_free_duration(prepared: Prepared, seed: int) -> float:
    """Simulated seconds of ``prepared``'s run at ``seed`` without its faults: what faults placed
    by ``start_frac`` are timed against (a dry run's own, or a campaign's for all its runs)."""
    import dataclasses

    return float(DryRun(dataclasses.replace(prepared, faults=[]), seed=seed).run().summary["sim_time_s"])
