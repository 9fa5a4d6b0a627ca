"""Every call into plugin code contained: a time budget, every exception, a checked return value.

:meth:`Watchdog.call` runs one plugin entry point (a localiser's ``fix``, a leaf's ``update``, a
hypothesis' ``evaluate``, a fault's ``start``, ...). Whatever goes wrong in it becomes a
:class:`PluginFault` naming the plugin and the entry point, recorded once (``on_fault``):

- an exception of any kind, ``SystemExit`` and ``KeyboardInterrupt`` raised by the plugin
  included; the user's own Ctrl-C (SIGINT while the watchdog is installed) is never contained;
- an overrun of the role's time budget (wall clock). In the main thread the call is abandoned:
  ``signal.setitimer(ITIMER_REAL)`` and a SIGALRM handler raise :class:`PluginTimeout` inside it,
  which interrupts ``time.sleep`` and pure-Python loops (a long call into C returns first). A
  stack of deadlines serves nested calls (a leaf's step calling the localiser calling the rover):
  the timer is set for the earliest, and the overrun is blamed on the call whose budget ran out.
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
from dataclasses import dataclass
from typing import Any

from nkauto.mission.model import WatchdogModel

#: the roles with a time budget, and their defaults (s of wall time, 0: none): the mission
#: format's ``watchdog:`` section (:class:`~nkauto.mission.model.WatchdogModel` says why these)
DEFAULT_BUDGETS_S: dict[str, float] = WatchdogModel().budgets()
#: after an overrun, how often the timeout is raised again while the plugin swallows it (s)
_AGAIN_S = 0.05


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


class PluginTimeout(BaseException):
    """Raised inside a plugin call whose budget ran out. A BaseException, so that a plugin's
    ``except Exception`` does not swallow it."""

    def __init__(self, frame: _Frame):
        self.frame = frame
        super().__init__(f"over {frame.budget:g} s, call abandoned")


class BadReturn(Exception):
    """What a plugin returned breaks its role's contract."""


@dataclass(eq=False)
class _Frame:
    """One plugin call in progress."""

    plugin: str
    call: str
    budget: float  # s, 0: none
    deadline: float  # time.monotonic() by which it must return (inf: none)
    label: str | None  # the behaviour (tree node) it belongs to, when it is a leaf's


class Watchdog:
    """Budgets per role and the stack of plugin calls in progress (see the module docstring)."""

    def __init__(self, budgets: Mapping[str, float] | None = None,
                 on_fault: Callable[[PluginFault, str], None] | None = None):
        self.budgets = {**DEFAULT_BUDGETS_S, **(budgets or {})}
        self.pending: list[tuple[PluginFault, str]] = []  # recorded before on_fault was attached
        self._on_fault = on_fault
        self._stack: list[_Frame] = []
        self._signals = False  # SIGALRM handler installed (main thread)
        self._armed = math.inf  # the deadline the timer is set for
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
        self._signals, self._armed = True, math.inf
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
        if not self._stack:
            self._armed = math.inf  # fired, nothing to watch
            return
        if self._busy:  # try again once the stack is settled
            self._armed = -math.inf
            signal.setitimer(signal.ITIMER_REAL, 0.001)
            return
        now = time.monotonic()
        for f in self._stack:  # the outermost call whose budget ran out is abandoned whole
            if f.deadline <= now:
                self._armed = -math.inf
                signal.setitimer(signal.ITIMER_REAL, _AGAIN_S)  # again, should the plugin swallow it
                raise PluginTimeout(f)
        self._armed = -math.inf  # early (clock skew): set again
        self._arm()

    def _arm(self) -> None:
        """Set the timer for the earliest deadline on the stack (or stop it)."""
        if not self._signals:
            return
        nxt = min((f.deadline for f in self._stack), default=math.inf)
        if nxt == self._armed:
            return
        self._armed = nxt
        signal.setitimer(signal.ITIMER_REAL, 0 if nxt == math.inf else max(nxt - time.monotonic(), 1e-6))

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
        budget = float(self.budgets.get(role, 0.0) or 0.0)
        start = time.monotonic()
        frame = _Frame(plugin, call, budget, start + budget if budget > 0 else math.inf, label)
        self._busy = True
        self._stack.append(frame)
        self._arm()
        self._busy = False
        try:
            value = fn(*args, **(kwargs or {}))
            self._busy = True  # (the handler defers from here until the stack is settled)
        except PluginFault:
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
            self._arm()
            self._busy = False
        if budget > 0 and not self._signals and time.monotonic() - start > budget:
            late = BadReturn(f"took {time.monotonic() - start:.3g} s, over its {budget:g} s budget "
                             "(found on return: no signals outside the main thread); result discarded")
            raise self.fault(PluginFault(plugin, call, late), label)
        if check is not None:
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

