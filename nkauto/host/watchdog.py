"""Every call into plugin code contained: a time budget, every exception, a checked return value.

:meth:`Watchdog.call` runs one plugin entry point (a localiser's ``fix``, a leaf's ``update``, a
hypothesis' ``evaluate``, a fault's ``start``, ...). Whatever goes wrong in it becomes a
:class:`PluginFault` naming the plugin and the entry point, recorded once (``on_fault``):

- an exception of any kind, ``SystemExit`` and ``KeyboardInterrupt`` raised by the plugin
  included; the user's own Ctrl-C (SIGINT while the watchdog is installed) is never contained;
- an overrun of the role's time budget (wall clock). In the main thread the call is abandoned:
  ``signal.setitimer(ITIMER_REAL)`` ticks every :data:`TICK_S` while a call with a budget runs,
  and its SIGALRM handler raises :class:`PluginTimeout` inside the call, which interrupts
  ``time.sleep`` and pure-Python loops (a long call into C returns first). A stack of deadlines
  serves nested calls (a leaf's step calling the localiser calling the rover): the overrun is
  blamed on the call whose budget ran out, and only the outermost call sets the timer (two
  system calls), so nested calls cost a few list operations.
  Outside the main thread signals cannot be used: an overrun is found when the call returns,
  recorded the same way and its result discarded;
- a return value that its role's contract refuses (``check``, :mod:`nkauto.contract.checks`).

The innermost contained call sees a failure first, so the blame goes to the plugin whose code
failed, not to the leaf that called it.
"""
from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from nkauto.mission.model import WatchdogModel

#: the roles with a time budget, and their defaults (s of wall time, 0: none): the mission
#: format's ``watchdog:`` section (:class:`~nkauto.mission.model.WatchdogModel` says why these)
DEFAULT_BUDGETS_S: dict[str, float] = WatchdogModel().budgets()
#: how often the timer looks at the deadlines while a call with a budget runs (s): an overrun
#: is found within this, and a timeout the plugin swallows is raised again this often
TICK_S = 0.05


class PluginFault(Exception):
    """A plugin failed (raised, overran its budget, or returned what its role's contract
    refuses); carries the plugin's name, the entry point and what went wrong."""

    def __init__(self, plugin: str, call: str, exc: BaseException):
        self.plugin, self.call, self.exc = plugin, call, exc
        self.recorded = False
        if isinstance(exc, PluginTimeout):
            text = f"plugin '{plugin}' overran its time budget in {call}: {exc}"
        elif isinstance(exc, BadReturn):
            text = f"plugin '{plugin}' returned a bad value from {call}: {exc}"
        else:
            text = f"plugin '{plugin}' raised in {call}: {type(exc).__name__}: {exc}"
        super().__init__(text)


class PassThrough(Exception):
    """Raised by the core through plugin code on purpose (the safety interlock refusing a
    leaf's command): the watchdog lets it through unrecorded, it is no plugin's failure."""


class PluginTimeout(BaseException):
    """Raised inside a plugin call whose budget ran out. A BaseException, so that a plugin's
    ``except Exception`` does not swallow it."""

    def __init__(self, frame: _Frame):
        self.frame = frame
        super().__init__(f"over {frame.budget:g} s, call abandoned")


class BadReturn(Exception):
    """What a plugin returned breaks its role's contract."""


class _Frame:
    """One plugin call in progress: its plugin, entry point, budget (s), the time.monotonic()
    by which it must return (inf: none) and the behaviour (tree node) it belongs to, if a leaf's."""

    __slots__ = ("plugin", "call", "budget", "deadline", "label")

    def __init__(self, plugin: str, call: str, budget: float, deadline: float, label: str | None):
        self.plugin, self.call, self.budget, self.deadline, self.label = plugin, call, budget, deadline, label


class Watchdog:
    """Budgets per role and the stack of plugin calls in progress (see the module docstring)."""

    def __init__(self, budgets: Mapping[str, float] | None = None,
                 on_fault: Callable[[PluginFault, str], None] | None = None):
        self.budgets = {role: float(s or 0.0) for role, s in {**DEFAULT_BUDGETS_S, **(budgets or {})}.items()}
        self.pending: list[tuple[PluginFault, str]] = []  # recorded before on_fault was attached
        self._on_fault = on_fault
        self._stack: list[_Frame] = []
        self._timed = 0  # frames on the stack with a deadline: the timer ticks while there are any
        self._signals = False  # SIGALRM handler installed (main thread)
        self._busy = False  # the stack is being changed: the handler waits
        self._old_int: Any = None  # the SIGINT handler before :meth:`installed`
        self.user_interrupted = False

    def attach(self, on_fault: Callable[[PluginFault, str], None]) -> None:
        """Record faults with ``on_fault(fault, behaviour)`` from now on (those before, too)."""
        self._on_fault = on_fault
        for fault, behaviour in self.pending:
            on_fault(fault, behaviour)
        self.pending.clear()

    # ------------------------------------------------------------------ signals
    @contextlib.contextmanager
    def installed(self) -> Iterator[Watchdog]:
        """Within the block, overruns interrupt the call (main thread only; elsewhere they are
        found when the call returns) and SIGINT marks the user's Ctrl-C as not containable."""
        if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
            yield self
            return
        old_alarm = signal.signal(signal.SIGALRM, self._on_alarm)
        old_timer = signal.setitimer(signal.ITIMER_REAL, 0)
        self._old_int = signal.getsignal(signal.SIGINT)
        if self._old_int is not signal.SIG_IGN:
            signal.signal(signal.SIGINT, self._on_sigint)
        self._signals, self._timed = True, 0
        try:
            yield self
        finally:
            self._signals = False
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old_alarm)
            signal.signal(signal.SIGINT, self._old_int)
            if old_timer[0] > 0:
                signal.setitimer(signal.ITIMER_REAL, *old_timer)

    def _on_sigint(self, signum: int, frame: Any) -> None:
        """The user's Ctrl-C: marked, then handled as before (never contained)."""
        self.user_interrupted = True
        if callable(self._old_int) and self._old_int is not signal.default_int_handler:
            self._old_int(signum, frame)
            return
        raise KeyboardInterrupt

    def _on_alarm(self, signum: int, frame: Any) -> None:
        """Every ``TICK_S`` while a call with a budget runs: the outermost call whose budget ran
        out is abandoned whole (and again at the next tick, should the plugin swallow it)."""
        if self._busy or not self._stack:
            return  # the stack is being changed: the next tick looks again
        now = time.monotonic()
        for f in self._stack:
            if f.deadline <= now:
                raise PluginTimeout(f)

    def is_user_interrupt(self, exc: BaseException) -> bool:
        """The user's Ctrl-C (never contained): a KeyboardInterrupt after SIGINT, or any
        KeyboardInterrupt where SIGINT is not watched (no watchdog installed in the main thread)."""
        if not isinstance(exc, KeyboardInterrupt):
            return False
        watched = self._signals or threading.current_thread() is not threading.main_thread()
        return self.user_interrupted or not watched

    # ------------------------------------------------------------------ calls
    def behaviour(self) -> str:
        """The tree node of the innermost leaf call in progress ('' outside any)."""
        return next((f.label for f in reversed(self._stack) if f.label), "")

    def call(self, plugin: str, role: str, call: str, fn: Callable[..., Any], args: tuple[Any, ...] = (),
             kwargs: Mapping[str, Any] | None = None, check: Callable[[Any], str | None] | None = None,
             label: str | None = None) -> Any:
        """``fn(*args, **kwargs)``, a call into ``plugin`` at entry point ``call`` under ``role``'s
        budget, its return value checked by ``check`` (a problem, or None); a failure raises a
        recorded :class:`PluginFault`."""
        budget = self.budgets.get(role, 0.0)
        if budget <= 0 and label is None:  # nothing to watch: only the exceptions (a cheap path)
            try:
                value = fn(*args, **kwargs) if kwargs else fn(*args)
            except (PluginFault, PluginTimeout, PassThrough):
                raise  # (a timeout here is an outer call's)
            except BaseException as exc:
                if self.is_user_interrupt(exc):
                    raise
                raise self.fault(PluginFault(plugin, call, exc), label) from exc
            return value if check is None else self._checked(plugin, call, value, check, label)
        start = time.monotonic()
        frame = _Frame(plugin, call, budget, start + budget if budget > 0 else math.inf, label)
        self._busy = True
        self._stack.append(frame)
        if budget > 0:
            self._timed += 1
            if self._timed == 1 and self._signals:  # the outermost call with a budget starts the timer
                signal.setitimer(signal.ITIMER_REAL, min(TICK_S, budget), TICK_S)
        self._busy = False
        try:
            value = fn(*args, **kwargs) if kwargs else fn(*args)
            self._busy = True  # (the handler defers from here until the stack is settled)
        except (PluginFault, PassThrough):
            raise
        except PluginTimeout as exc:
            if exc.frame is not frame and exc.frame in self._stack[:-1]:
                raise  # an outer call's budget ran out: it is abandoned whole
            culprit = exc.frame
            raise self.fault(PluginFault(culprit.plugin, culprit.call, exc), label) from None
        except BaseException as exc:
            if self.is_user_interrupt(exc):
                raise
            raise self.fault(PluginFault(plugin, call, exc), label) from exc
        finally:
            self._busy = True
            if self._stack and self._stack[-1] is frame:
                self._stack.pop()
            elif frame in self._stack:
                self._stack.remove(frame)
            if budget > 0:
                self._timed -= 1
                if self._timed == 0 and self._signals:
                    signal.setitimer(signal.ITIMER_REAL, 0)
            self._busy = False
        if budget > 0 and not self._signals and time.monotonic() - start > budget:
            late = BadReturn(f"took {time.monotonic() - start:.3g} s, over its {budget:g} s budget "
                             "(found on return: no signals outside the main thread); result discarded")
            raise self.fault(PluginFault(plugin, call, late), label)
        return value if check is None else self._checked(plugin, call, value, check, label)

    def _checked(self, plugin: str, call: str, value: Any, check: Callable[[Any], str | None],
                 label: str | None) -> Any:
        problem = check(value)
        if problem is not None:
            raise self.fault(PluginFault(plugin, call, BadReturn(problem)), label)
        return value

    def fault(self, fault: PluginFault, label: str | None = None) -> PluginFault:
        """Record ``fault`` (once) and return it, to be raised."""
        if not fault.recorded:
            fault.recorded = True
            behaviour = label or self.behaviour()
            if self._on_fault is None:
                self.pending.append((fault, behaviour))
            else:
                self._on_fault(fault, behaviour)
        return fault

