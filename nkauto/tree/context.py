"""What a leaf can reach during a run: the rover, the plugins, the clock and the recorder.

Plugin objects are wrapped in :class:`Contained`: an exception raised inside a plugin becomes
a :class:`PluginFault`, which :class:`Leaf` turns into FAILURE of the calling behaviour,
logged and recorded with the plugin's name. The run goes on.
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
from nkauto.tree.blackboard import RunBlackboard
from nkauto.tree.interlock import SafetyStopped
from nkauto.tree.supervision import IscSupervisor
from nkauto.types import Fix, IscEvent

log = logging.getLogger("nkauto.run")


class PluginFault(Exception):
    """A plugin raised; carries the plugin's name and what was called."""

    def __init__(self, plugin: str, call: str, exc: BaseException):
        self.plugin, self.call, self.exc = plugin, call, exc
        super().__init__(f"plugin '{plugin}' raised in {call}: {type(exc).__name__}: {exc}")


class Contained:
    """Proxy to a plugin-provided object whose method exceptions become :class:`PluginFault`."""

    def __init__(self, obj: Any, plugin: str, role: str):
        self._obj, self._plugin, self._role = obj, plugin, role

    @property
    def wrapped(self) -> Any:
        return self._obj

    @property
    def plugin_name(self) -> str:
        return self._plugin

    def __getattr__(self, attr: str) -> Any:
        value = getattr(self._obj, attr)
        if not callable(value):
            return value
        plugin, role = self._plugin, self._role

        def call(*args: Any, **kwargs: Any) -> Any:
            try:
                return value(*args, **kwargs)
            except PluginFault:
                raise
            except Exception as exc:
                raise PluginFault(plugin, f"{role}.{attr}", exc) from exc

        return call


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
    handovers: list[dict[str, Any]] = field(default_factory=list)  # changes of localisation mode
    localisation_notes: list[str] = field(default_factory=list)  # what the localiser said of itself
    faults: Any = None  # the run's fault schedule (what was injected, what is active)
    interlock: Any = None  # the on-board safety interlock (nkauto.tree.interlock), None: none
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
        self.rover.set_track_speeds(left, right)

    def stop(self) -> None:
        self.rover.stop()

    def post_isc_event(self, kind: str, detail: str = "", severity: float = 1.0) -> IscEvent:
        x, y = float("nan"), float("nan")
        truth = self.rover.ground_truth()
        if truth is not None:
            x, y = truth.x, truth.y
        event = IscEvent(kind, self.t_s, x, y, severity, detail)
        self.isc_events.append(event)
        self.record("isc_event", f"{kind}: {detail}")
        self.isc.classify(self)  # classify now: the pool's guards read the hypotheses
        return event

    def plugin_failed(self, fault: BaseException, behaviour: str) -> None:
        plugin = getattr(fault, "plugin", "?")
        text = str(fault)
        log.warning("%s -> FAILURE of '%s'", text, behaviour)
        self.plugin_errors.append({"t_s": self.t_s, "plugin": plugin, "behaviour": behaviour,
                                   "error": text})
        self.record("plugin_error", f"{behaviour}: {text}")


class Leaf(py_trees.behaviour.Behaviour):
    """Base of every nkauto leaf: typed arguments, a run context, contained failures.

    Subclasses set ``level`` and implement :meth:`step`; ``reads``/``writes`` list the
    blackboard keys they use (the docstring says what each means). Any exception escaping
    :meth:`step` (a plugin-contributed leaf may be buggy) is recorded and becomes FAILURE.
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

    def update(self) -> Status:
        interlock = self.ctx.interlock
        if interlock is not None:
            stop = interlock.take_pending(self)
            if stop is not None:   # the interlock stopped the rover under this leaf's command
                self.feedback_message = f"safety interlock: {stop['kind']}: {stop['detail']}"
                return Status.FAILURE
            interlock.current_leaf = self
        try:
            return self.step()
        except SafetyStopped as stop:   # a command of this leaf was refused: hand over to ISC
            self.feedback_message = str(stop)
            return Status.FAILURE
        except Exception as exc:  # contained: logged, recorded, FAILURE
            fault = exc if isinstance(exc, PluginFault) else PluginFault(
                getattr(self, "nk_plugin", type(self).__module__), f"{self.name}.update", exc)
            self.ctx.plugin_failed(fault, self.name)
            self.feedback_message = str(fault)
            return Status.FAILURE

    def step(self) -> Status:  # pragma: no cover - abstract
        raise NotImplementedError

    def read(self, key: str, default: Any = None) -> Any:
        """Blackboard value of ``key`` (relative, e.g. ``nav/fix``), ``default`` if unset."""
        try:
            return self.bb.get(key)
        except KeyError:
            return default


def _command_kind(rover: Any) -> str:
    """What the tracks are told to do: stand, drive (forwards or back) or turn on the spot."""
    left, right = getattr(rover, "command", (0.0, 0.0))
    if abs(left) + abs(right) < 1e-9:
        return "stand"
    if left * right < 0:
        return "turn"
    return "forward" if left + right > 0 else "back"

