"""The base of every fault type: how an injected fault acts on a run, through the contract only.

A fault changes what the run's parts do, never a field of the run context:

- :meth:`Fault.wrap` is called once per part when the run makes it (``"rover"``, ``"localiser"``,
  ``"planner"``, ``"perception"``): it returns the part, or a wrapper (:class:`PartWrapper`) that
  behaves differently while the fault is active;
- :meth:`Fault.start` and :meth:`Fault.stop` are called on the simulated clock at ``start_s`` and
  after ``duration_s``; a fault that acts on the world (a soil patch, a rock) or on the link does it
  here, through ``ctx.rover`` (see :func:`nkauto.api.sim.sim_world`) or ``ctx.isc.link``.

``active`` is True between start and stop.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .build import Build

if TYPE_CHECKING:
    from ..mission.model import Mission
    from ..tree.context import RunContext


class Fault:
    """An injected fault (see the module docstring). ``params`` are already checked against the
    fault type's parameter specs and converted to SI units."""

    def __init__(self, build: Build):
        self.kind = build.name
        self.params: dict[str, Any] = dict(build.options)
        self.active = False

    def wrap(self, role: str, part: Any, mission: Mission) -> Any:
        """The part the run should use for ``role``: ``part`` itself unless this fault changes it."""
        return part

    def start(self, ctx: RunContext) -> None:
        """The fault begins (``self.active`` is already True)."""

    def stop(self, ctx: RunContext) -> None:
        """Undo the fault; the default leaves a lasting effect in place."""

    def effect(self) -> str | None:
        """What the fault did, in its own words (e.g. "12 LED images dark"), for the run's
        record of it; None when it keeps no account."""
        return None

    def describe(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.params.items())


class PartWrapper:
    """A fault's wrapper round a run part: every attribute not defined on the wrapper is the
    wrapped part's, so a wrapper overrides only what the fault changes."""

    def __init__(self, part: Any):
        self.wrapped_part = part

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["wrapped_part"], name)
