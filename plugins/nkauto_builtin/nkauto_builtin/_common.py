"""Helpers shared by the built-in leaves."""
from __future__ import annotations

import math

from nkauto.api import FIX_KEY, Fix, Leaf, PilotingParams, RunContext, Status

#: fixes in a row without a pose before a driving leaf gives up and reports the rover lost
MAX_MISSED_FIXES = 5


def piloting_params(ctx: RunContext) -> PilotingParams:
    """The mission's trajectory-control settings for this rover."""
    c = ctx.control
    return PilotingParams(on_track_m=c.on_track_margin_m, off_track_m=c.off_track_margin_m,
                          tolerance_m=c.tolerance_m, heading_tolerance_rad=c.heading_tolerance_rad,
                          vmax=ctx.rover.max_speed_m_s, track_separation_m=ctx.rover.track_separation_m)


def fresh_fix(leaf) -> Fix:
    """Take a fix now and publish it on ``/nav/fix`` (the leaf must declare that write)."""
    fix = leaf.ctx.take_fix()
    if fix.ok:
        leaf.bb.set(FIX_KEY, fix)
    return fix


def distance(ax: float, ay: float, bx: float, by: float) -> float:
    return math.hypot(bx - ax, by - ay)


class DrivingLeaf(Leaf):
    """A leaf that moves the rover under feedback: a fresh fix every tick, the rover stopped
    while there is none (ISC event ``lost`` after :data:`MAX_MISSED_FIXES`), and the tracks
    stopped when the leaf is halted. Writes ``/nav/fix``."""

    writes = (FIX_KEY,)

    def initialise(self) -> None:
        self._missed = 0

    def fix_or_status(self, doing: str) -> tuple[Fix | None, Status]:
        """(fix, RUNNING) with a pose; (None, RUNNING) while waiting; (None, FAILURE) when lost."""
        fix = fresh_fix(self)
        if fix.ok:
            self._missed = 0
            return fix, Status.RUNNING
        self.ctx.rover.stop()
        self._missed += 1
        if self._missed >= MAX_MISSED_FIXES:
            self.ctx.post_isc_event("lost", f"no fix for {self._missed} ticks {doing}")
            return None, Status.FAILURE
        return None, Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self.ctx.rover.stop()
