"""Helpers shared by the built-in leaves."""
from __future__ import annotations

import math

from nkauto.api import (
    DEFAULT_MAX_MISSED,
    FIX_KEY,
    Fix,
    Leaf,
    PilotingParams,
    RunContext,
    Status,
)

#: fixes in a row without a pose before a driving leaf gives up and reports the rover lost
#: (the default; the ``adapt_parameters`` strategy step may raise it: ``ctx.isc.adapt.max_missed_fixes``)
MAX_MISSED_FIXES = DEFAULT_MAX_MISSED


def piloting_params(ctx: RunContext) -> PilotingParams:
    """The mission's trajectory-control settings for this rover."""
    c = ctx.control
    return PilotingParams(on_track_m=c.on_track_margin_m, off_track_m=c.off_track_margin_m,
                          tolerance_m=c.tolerance_m, heading_tolerance_rad=c.heading_tolerance_rad,
                          vmax=ctx.rover.max_speed_m_s, track_separation_m=ctx.rover.track_separation_m)


def fresh_fix(leaf, allow_dead_reckoning: bool = False) -> Fix:
    """Take a fix now and publish it on ``nav/fix`` (the leaf must declare that write);
    ``allow_dead_reckoning``: between fixes, the pose carried forward (driving leaves)."""
    fix = leaf.ctx.take_fix(allow_dead_reckoning)
    if fix.ok:
        leaf.bb.set(FIX_KEY, fix)
    return fix


def unconfirmed(fix: Fix) -> bool:
    """A gross fix the predictor-corrector has not confirmed yet (``suspect``), or its
    prediction standing in for a rejected outlier. Once outlier gating is on (the
    ``precise_relocalise`` strategy verified outliers) driving leaves hold still on such a fix
    instead of driving on it: a real drift would otherwise go on unseen for several ticks."""
    return fix.unconfirmed


def distance(ax: float, ay: float, bx: float, by: float) -> float:
    return math.hypot(bx - ax, by - ay)


class DrivingLeaf(Leaf):
    """A leaf that moves the rover under feedback: a pose every tick (a fix, or between fixes
    the last one dead-reckoned, see ``RunContext.take_fix``; decisions that end the leaf wait
    for a fix, :meth:`settled`), the rover stopped
    while there is none (ISC event ``lost`` after ``ctx.isc.adapt.max_missed_fixes``, 5 by
    default), and the tracks stopped when the leaf is halted. Writes ``nav/fix``.

    It also obeys the predictor-corrector: when a hypothesis raises an alarm (e.g. the fixes
    jumped the way a PTU offset makes them), the rover stops, ISC event ``discrepancy`` is
    posted and the leaf fails so that the pool decides. Leaves drive with ``ctx.drive``, which
    applies the adaptations (track-speed compensation, lower speed)."""

    writes = (FIX_KEY,)
    #: strategy steps set this False: they are the ISC's own reaction and must not be interrupted
    obeys_alarms = True

    def initialise(self) -> None:
        self._missed = 0

    def fix_or_status(self, doing: str) -> tuple[Fix | None, Status]:
        """(fix, RUNNING) with a pose; (None, RUNNING) while waiting; (None, FAILURE) when lost."""
        fix = fresh_fix(self, allow_dead_reckoning=True)
        if self.obeys_alarms and self.ctx.isc.alarm is not None:
            kind = self.ctx.isc.take_alarm()
            self.ctx.stop()
            self.ctx.post_isc_event("discrepancy", f"predictor-corrector: {kind} {doing}", hypothesis=kind)
            return None, Status.FAILURE
        if fix.ok and not (self.ctx.isc.predictor.gate and unconfirmed(fix)):
            self._missed = 0
            return fix, Status.RUNNING
        self.ctx.stop()  # no pose, or (outlier gating on) one the next fix must confirm
        self._missed += 1
        if self._missed >= self.ctx.isc.adapt.max_missed_fixes:
            why = fix.source if fix.ok else fix.status
            self.ctx.post_isc_event("lost", f"no usable fix for {self._missed} ticks {doing}: {why}")
            return None, Status.FAILURE
        return None, Status.RUNNING

    def settled(self, fix: Fix) -> bool:
        """May a decision that ends this leaf (arrived, off track, turned) be taken on ``fix``?
        Not on a dead-reckoned pose: the rover stops and the next tick decides on a fix."""
        if fix.dead_reckoned:
            self.ctx.stop()
            self.ctx.want_fix()
            return False
        return True

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self.ctx.stop()


def patient_fix(leaf) -> tuple[Fix, bool]:
    """For one-shot leaves (localise, plan_path, check_at_site): (fix, waiting). While the
    patience for missing fixes has been raised above the default, a missing fix keeps the
    leaf RUNNING (rover stopped) until that many ticks passed."""
    fix = fresh_fix(leaf)
    patience = leaf.ctx.isc.adapt.max_missed_fixes
    if fix.ok or patience <= MAX_MISSED_FIXES:
        leaf._waited = 0
        return fix, False
    leaf.ctx.stop()
    leaf._waited = getattr(leaf, "_waited", 0) + 1
    if leaf._waited < patience:
        return fix, True
    leaf._waited = 0
    return fix, False
