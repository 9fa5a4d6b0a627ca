"""Piloting level: one path segment driven under trajectory control (seed §6.1, §6.4)."""
from __future__ import annotations

import dataclasses

from nkauto.api import (
    PSL_KEY,
    SEGMENT_KEY,
    Registrar,
    Status,
    arrival_radius,
    piloting_command,
    position_sigma,
    spec,
)
from nkauto_builtin._common import DrivingLeaf, piloting_params, unconfirmed

#: a dead-reckoned arrival the next fix refutes: the share of the arrival radius the next one
#: must reach is multiplied by this, down to the floor (TrackSegment)
DR_SHARE_STEP = 0.6
DR_SHARE_FLOOR = 0.3


class TrackSegment(DrivingLeaf):
    """Drive the current segment of ``nav/psl`` (index ``nav/segment``) to its tolerance zone.

    Each tick: take a fix (writes ``nav/fix``), then apply the trajectory control law of
    :func:`nkauto.api.piloting_command`. Beyond the off-track margin it stops at once and
    posts ISC event ``off_track``; no progress for ``stall_s`` while driving posts
    ``no_progress`` (stuck); both end in FAILURE so that the ISC pool takes over. The last
    segment (the site) ends only when the estimate is within :func:`nkauto.api.arrival_radius`
    of it: the tolerance less what the fix's own error may add, so that "reached" holds in truth.
    """

    level = "piloting"
    reads = (PSL_KEY, SEGMENT_KEY)

    def initialise(self) -> None:
        super().initialise()
        self._best = float("inf")
        self._best_t = self.ctx.t_s
        self.last_mode = ""
        # the share of the arrival radius a dead-reckoned pose must reach before the rover stops to
        # check with a fix: each check that finds the rover still outside shrinks it, so that the
        # next stop lies deeper inside (a rover 1 mm outside the radius cannot creep 1 mm)
        self._dr_share = 1.0
        self._checking = False

    def step(self) -> Status:
        fix, status = self.fix_or_status("on a segment")
        if fix is None:
            return status
        plan, index = self.read(PSL_KEY), self.read(SEGMENT_KEY)
        a, b = plan.segment(index)
        self.ctx.isc.segment = (a, b)
        params = piloting_params(self.ctx)
        if index == plan.n_segments - 1:   # the site: inside the tolerance in truth, not only in the estimate
            radius = arrival_radius(params.tolerance_m, position_sigma(fix), fix.systematic_m)
            if fix.dead_reckoned:
                radius *= self._dr_share
            params = dataclasses.replace(params, tolerance_m=radius)
        cmd = piloting_command(fix.x, fix.y, fix.yaw, a, b, params)
        x, y, yaw = self.ctx.isc.control_pose(fix)  # with tendency supervision: where the drift leads
        if cmd.mode not in ("done", "off_track") and (x, y) != (fix.x, fix.y):
            ahead = piloting_command(x, y, yaw, a, b, params)
            if ahead.mode not in ("done", "off_track"):  # margins and the end are judged on the fix
                cmd = ahead
        self.ctx.isc.segment_remaining_m = cmd.remaining_m
        self.last_mode = cmd.mode
        if self._checking and not fix.dead_reckoned:
            self._checking = False
            if cmd.mode != "done":   # the dead reckoning said arrived, the fix does not
                self._dr_share = max(DR_SHARE_FLOOR, self._dr_share * DR_SHARE_STEP)
        if cmd.mode in ("done", "off_track") and not self.settled(fix):
            self._checking = cmd.mode == "done"
            return Status.RUNNING
        if cmd.mode == "done":
            self.ctx.stop()
            if unconfirmed(fix):  # a gross fix the next one has to confirm
                return Status.RUNNING
            return Status.SUCCESS
        if cmd.mode == "off_track":
            self.ctx.stop()
            self.ctx.post_isc_event("off_track", f"cross-track {cmd.cross_m:+.3f} m beyond the "
                                    f"{self.ctx.control.off_track_margin_m:.3f} m margin")
            return Status.FAILURE
        if cmd.mode == "reorient" or cmd.remaining_m < self._best - 0.01:
            self._best, self._best_t = min(self._best, cmd.remaining_m), self.ctx.t_s
        elif self.ctx.t_s - self._best_t > self.args["stall_s"]:
            self.ctx.stop()
            self.ctx.post_isc_event("no_progress", f"less than 1 cm progress in {self.args['stall_s']:g} s")
            return Status.FAILURE
        self.ctx.drive(cmd.left, cmd.right)
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        super().terminate(new_status)
        self.ctx.isc.segment = None


def register(registry: Registrar) -> None:
    registry.add("track_segment", TrackSegment, level="piloting",
                 params={"stall_s": spec.Num(unit="s", min=1, default=60.0,
                                             doc="no progress for this long = stuck")})
