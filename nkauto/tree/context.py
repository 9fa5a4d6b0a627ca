"""What a leaf can reach during a run: the rover, the plugins, the clock and the recorder.

Plugin objects are wrapped in :class:`Contained`: every call into one goes through the run's
:class:`~nkauto.host.watchdog.Watchdog` (a time budget, every exception, its return value checked
against the role's contract), and a failure becomes a :class:`PluginFault` naming the plugin and
the entry point, recorded once. :class:`Leaf` contains its own ``initialise``, ``update`` and
``terminate`` the same way; a failure is FAILURE of the behaviour. The run goes on.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import py_trees
from py_trees.common import Status

from nkauto.contract.build import Build
from nkauto.contract.checks import RETURN_CHECKS
from nkauto.host.watchdog import PluginFault, Watchdog
from nkauto.tree.blackboard import RunBlackboard
from nkauto.tree.interlock import SafetyStopped
from nkauto.tree.supervision import IscSupervisor
from nkauto.types import Fix, IscEvent

log = logging.getLogger("nkauto.run")

__all__ = ["Contained", "Leaf", "PluginFault", "RunContext"]

#: calls outside any run (a part used on its own): no signals, budgets found on return
_UNWATCHED = Watchdog()


class Contained:
    """Proxy to a plugin-provided object: every method call goes through ``watchdog`` under
    ``role``'s budget and return-value check, blamed on ``plugin`` (``fault``: the injected fault
    whose wrapper this is, named in the entry point); an attribute read that raises is contained
    too (AttributeError stays AttributeError, for ``getattr(part, name, default)``)."""

    def __init__(self, obj: Any, plugin: str, role: str, watchdog: Watchdog | None = None,
                 fault: str | None = None):
        self._obj, self._plugin, self._role = obj, plugin, role
        self._watchdog = watchdog or _UNWATCHED
        self._prefix = f"fault {fault}: {role}" if fault else role
        self._entries: dict[str, tuple[str, Any]] = {}  # method -> (entry point, return check)

    @property
    def wrapped(self) -> Any:
        return self._obj

    @property
    def plugin_name(self) -> str:
        return self._plugin

    def __getattr__(self, attr: str) -> Any:
        watchdog, plugin = self._watchdog, self._plugin
        try:
            value = getattr(self._obj, attr)
        except (AttributeError, PluginFault):
            raise
        except BaseException as exc:
            if watchdog.is_user_interrupt(exc):
                raise
            raise watchdog.fault(PluginFault(plugin, f"{self._prefix}.{attr}", exc)) from exc
        if not callable(value):
            return value
        role = self._role
        entry = self._entries.get(attr)
        if entry is None:
            entry = self._entries[attr] = (f"{self._prefix}.{attr}", RETURN_CHECKS.get((role, attr)))
        call, check = entry

        def contained(*args: Any, **kwargs: Any) -> Any:
            return watchdog.call(plugin, role, call, value, args, kwargs, check)

        return contained


@dataclass
class RunContext:
    """Shared services for every behaviour of one run."""

    mission: Any
    rover: Any
    localiser: Any
    planner: Any
    perception: Any = None
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    record: Callable[[str, str], None] = lambda kind, detail: None
    sites_reached: dict[str, float] = field(default_factory=dict)  # site -> final error (m)
    #: every arrival at a site: its true and estimated final error, the fix's sigma, the tolerance
    arrivals: list[dict[str, Any]] = field(default_factory=list)
    strategies_invoked: list[dict[str, Any]] = field(default_factory=list)
    plugin_errors: list[dict[str, Any]] = field(default_factory=list)
    plans: list[Any] = field(default_factory=list)  # every PathPlan made, for the plot
    isc_events: list[IscEvent] = field(default_factory=list)
    recovery_episode: int = 0  # bumped each time a Recovery node starts afresh
    # ---- in-situ classification (docs/isc.md)
    hypothesis_tests: dict[str, Any] = field(default_factory=dict)  # kind -> test (plugins)
    link_one_way_s: float = 600.0  # nominal one-way delay of the ground link
    operator: Any = None  # answers operator requests (ground): callable(request, ctx) -> dict
    tick_hooks: list[Callable[[RunContext], None]] = field(default_factory=list)  # called every tick
    space_link: Any = None  # the simulated space link (nkauto sol-ops): .ask(request) -> exchange with .answer
    blackboard: RunBlackboard = field(default_factory=RunBlackboard)  # this run's own namespace
    fixes_by_mode: dict[str, int] = field(default_factory=dict)  # localisation mode -> fixes taken in it
    travel_sign: float = 1.0   # +1 when the last translating command drove forwards, -1 backwards
    handovers: list[dict[str, Any]] = field(default_factory=list)  # changes of localisation mode
    localisation_notes: list[str] = field(default_factory=list)  # what the localiser said of itself
    faults: Any = None  # the run's fault schedule (what was injected, what is active)
    interlock: Any = None  # the on-board safety interlock (nkauto.tree.interlock), None: none
    watchdog: Watchdog = field(default_factory=Watchdog)  # contains every call into plugin code
    _next_fix: tuple[float, str | None] = (-math.inf, None)  # (when a fix is due, motion kind since)
    _isc: Any = None

    @property
    def isc(self) -> IscSupervisor:
        """The run's ISC state: predictor-corrector, hypotheses, adaptations, link."""
        if self._isc is None:
            self._isc = IscSupervisor.create(self.mission, self.rover, self.hypothesis_tests,
                                             0.005, math.radians(0.4), self.link_one_way_s)
        return self._isc

    @property
    def t_s(self) -> float:
        return self.rover.time_s

    @property
    def control(self) -> Any:
        return self.mission.control

    def take_fix(self, allow_dead_reckoning: bool = False) -> Fix:
        """The rover's pose now: a fix from the localiser, corrected for what ISC knows (a PTU
        offset) and fed to the predictor-corrector (which may replace a rejected outlier by its
        prediction). With ``allow_dead_reckoning`` (driving leaves), between fixes the last one
        carried forward instead (:meth:`fix_due` says when a fix is due)."""
        if allow_dead_reckoning and not self.fix_due():
            carried = self.isc.dead_reckon(self)
            if carried is not None:
                return carried
        fix = self.localiser.fix(self.rover, self.t_s)
        self._note_mode(fix)
        self._take_notes()
        fix = self.isc.correct_fix(fix)
        if self.interlock is not None:
            fix = self.interlock.check_fix(fix)
        fix = self.isc.observe(self, fix)
        trusted = fix.ok and not fix.unconfirmed
        wait = max(float(self.control.fix_interval_s), float(getattr(fix, "next_fix_s", 0.0) or 0.0))
        self._next_fix = (self.t_s + wait if trusted else -math.inf, None)
        return fix

    def fix_due(self) -> bool:
        """True when the next pose must come from the localiser: every tick unless the
        mission's ``control.fix_interval_s`` or the last fix's ``next_fix_s`` allow dead
        reckoning; always after an untrusted or missing fix, and when the rover's motion
        changed kind (standing, driving, turning on the spot) since the tick after the last fix
        (the command that the pose is carried under)."""
        due_at, kind = self._next_fix
        now = _command_kind(self.rover)
        if kind is None:
            self._next_fix = (due_at, now)
            kind = now
        return self.t_s >= due_at - 1e-9 or now != kind

    def want_fix(self) -> None:
        """Make the next pose a localiser fix (a leaf is about to decide on it)."""
        self._next_fix = (-math.inf, self._next_fix[1])

    def _note_mode(self, fix: Fix) -> None:
        """Count fixes per localisation mode and record every handover between modes."""
        mode = fix.mode or fix.source or ("no fix" if not fix.ok else "?")
        self.fixes_by_mode[mode] = self.fixes_by_mode.get(mode, 0) + 1
        last = self.handovers[-1]["to"] if self.handovers else None
        if mode != last:
            self.handovers.append({"t_s": round(self.t_s, 2), "from": last, "to": mode,
                                   "ok": bool(fix.ok), "status": fix.status})
            if last is not None:
                self.record("localisation", f"mode {last} -> {mode}" + ("" if fix.ok else f" ({fix.status})"))

    def _take_notes(self) -> None:
        """Record what the localiser newly says of itself (its optional ``notes`` list: the head
        model it believes, a baseline measured from the markers) as "localisation" events."""
        notes = getattr(self.localiser, "notes", None)
        if not isinstance(notes, list):
            return
        for note in notes[len(self.localisation_notes):]:
            self.localisation_notes.append(str(note))
            self.record("localisation", str(note))

    def drive(self, left_m_s: float, right_m_s: float) -> None:
        """Command the tracks through the ISC adaptations (lower speed, track-speed
        compensation). Every driving leaf uses this instead of ``rover.set_track_speeds``."""
        left, right = self.isc.shape_command(left_m_s, right_m_s, self.rover.max_speed_m_s)
        if left + right:
            self.travel_sign = 1.0 if left + right > 0 else -1.0
        self.rover.set_track_speeds(left, right)

    def stop(self) -> None:
        self.rover.stop()

    def post_isc_event(self, kind: str, detail: str = "", severity: float = 1.0,
                       hypothesis: str | None = None) -> IscEvent:
        """Post an ISC event (``hypothesis``: the one whose alarm raised it; the pool tries the
        strategies for it first)."""
        x, y = float("nan"), float("nan")
        truth = self.rover.ground_truth()
        if truth is not None:
            x, y = truth.x, truth.y
        event = IscEvent(kind, self.t_s, x, y, severity, detail, hypothesis)
        self.isc_events.append(event)
        self.record("isc_event", f"{kind}: {detail}")
        self.isc.classify(self)  # classify now: the pool's guards read the hypotheses
        return event

    def plugin_failed(self, fault: BaseException, behaviour: str) -> None:
        """Record a plugin's failure (the watchdog calls this once per :class:`PluginFault`)."""
        plugin = getattr(fault, "plugin", "?")
        text = str(fault)
        log.warning("%s%s", text, f" (in '{behaviour}')" if behaviour else "")
        self.plugin_errors.append({"t_s": self.t_s, "plugin": plugin, "entry_point": getattr(fault, "call", "?"),
                                   "behaviour": behaviour, "error": text})
        self.record("plugin_error", f"{behaviour}: {text}" if behaviour else text)

    def plugin_error_summary(self) -> list[dict[str, Any]]:
        """The plugin errors per plugin and entry point: how many, when first and last, the
        first behaviour and message (summary.json ``plugin_errors``)."""
        rows: dict[tuple[str, str], dict[str, Any]] = {}
        for e in self.plugin_errors:
            row = rows.get((e["plugin"], e["entry_point"]))
            if row is None:
                rows[(e["plugin"], e["entry_point"])] = {
                    "plugin": e["plugin"], "entry_point": e["entry_point"], "count": 1, "t_s": e["t_s"],
                    "last_t_s": e["t_s"], "behaviour": e["behaviour"], "error": e["error"]}
            else:
                row["count"] += 1
                row["last_t_s"] = e["t_s"]
        return list(rows.values())


class Leaf(py_trees.behaviour.Behaviour):
    """Base of every nkauto leaf: typed arguments, a run context, contained failures.

    Subclasses set ``level`` and implement :meth:`step`; ``reads``/``writes`` list the
    blackboard keys they use (the docstring says what each means). A failure of ``initialise``,
    :meth:`step` or ``terminate`` (an exception of any kind, an overrun of the leaf budget, a step
    returning no Status: a plugin-contributed leaf may be buggy) is recorded and becomes FAILURE.
    """

    level: str = "actuation"
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()

    def __init__(self, build: Build):
        super().__init__(build.name)
        self.args: dict[str, Any] = dict(build.options)
        # None only in a tree built to be drawn or checked (nkauto render), never ticked
        self.ctx: RunContext = cast(RunContext, build.ctx)
        if self.reads or self.writes:
            board = build.ctx.blackboard if build.ctx is not None else RunBlackboard()
            self.bb = board.client(self)
            for key in self.reads:
                self.bb.register_key(key, access=py_trees.common.Access.READ)
            for key in self.writes:
                self.bb.register_key(key, access=py_trees.common.Access.WRITE)

    # ---- every entry point py_trees calls is contained (the run's watchdog): a failure in
    # initialise, update (step) or terminate, or a step returning no Status, is recorded
    # against the leaf's plugin and the behaviour ends in FAILURE
    def tick(self) -> Any:
        if self.status != Status.RUNNING and not self._contained("initialise", self.initialise)[0]:
            self.stop(Status.FAILURE)
            yield self
            return
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def stop(self, new_status: Status = Status.INVALID) -> None:
        self._contained("terminate", self.terminate, new_status)
        self.status = new_status
        self.iterator = self.tick()

    def update(self) -> Status:
        interlock = self.ctx.interlock
        if interlock is not None:
            stop = interlock.take_pending(self)
            if stop is not None:   # the interlock stopped the rover under this leaf's command
                self.feedback_message = f"safety interlock: {stop['kind']}: {stop['detail']}"
                return Status.FAILURE
            interlock.current_leaf = self
        try:
            ok, status = self._contained("update", self.step, check=_check_status)
        except SafetyStopped as stop:   # a command of this leaf was refused: hand over to ISC
            self.feedback_message = str(stop)
            return Status.FAILURE
        return status if ok else Status.FAILURE

    def _contained(self, entry: str, fn: Callable[..., Any], *args: Any,
                   check: Callable[[Any], str | None] | None = None) -> tuple[bool, Any]:
        """(True, ``fn(*args)``) under the leaf budget; (False, None) after a failure (recorded,
        and the feedback message says it)."""
        kind = "strategy" if getattr(self, "nk_kind", "") == "strategy_step" else "leaf"
        plugin = getattr(self, "nk_plugin", type(self).__module__)
        watchdog = self.ctx.watchdog if self.ctx is not None else _UNWATCHED
        try:
            value = watchdog.call(plugin, "leaf", f"{kind}.{entry}", fn, args, None, check, label=self.name)
        except PluginFault as fault:
            watchdog.fault(fault, self.name)  # (a fault another part raised and the step let out)
            self.feedback_message = str(fault)
            return False, None
        return True, value

    def step(self) -> Status:  # pragma: no cover - abstract
        raise NotImplementedError

    def read(self, key: str, default: Any = None) -> Any:
        """Blackboard value of ``key`` (relative, e.g. ``nav/fix``), ``default`` if unset."""
        try:
            return self.bb.get(key)
        except KeyError:
            return default


def _check_status(value: Any) -> str | None:
    """A leaf's step returns a py_trees Status."""
    return None if isinstance(value, Status) else f"expected a py_trees Status, got {value!r}"


def _command_kind(rover: Any) -> str:
    """What the tracks are told to do: stand, drive (forwards or back) or turn on the spot."""
    left, right = getattr(rover, "command", (0.0, 0.0))
    if abs(left) + abs(right) < 1e-9:
        return "stand"
    if left * right < 0:
        return "turn"
    return "forward" if left + right > 0 else "back"

