"""Action level: closed-loop primitives built on the localiser and the tracks."""
from __future__ import annotations

import math

from nkauto.api import (
    FIX_KEY,
    PSL_KEY,
    SEGMENT_KEY,
    Leaf,
    Registrar,
    Status,
    rotation_command,
    spec,
    track_speeds,
    wrap_angle,
)
from nkauto_builtin._common import DrivingLeaf, distance, patient_fix, piloting_params


class Localise(Leaf):
    """Take one localisation fix; writes ``nav/fix``. FAILURE (ISC event ``lost``) without a pose."""

    level = "action"
    writes = (FIX_KEY,)

    def step(self) -> Status:
        fix, waiting = patient_fix(self)
        if waiting:
            return Status.RUNNING
        if not fix.ok:
            self.ctx.post_isc_event("lost", f"no fix: {fix.status}")
            return Status.FAILURE
        return Status.SUCCESS


class _Rotate(DrivingLeaf):
    """Turn on the spot until the heading is within tolerance of the target heading."""

    level = "action"

    def target_yaw(self, fix) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self) -> Status:
        fix, status = self.fix_or_status("while rotating")
        if fix is None:
            return status
        params = piloting_params(self.ctx)
        left, right, err = rotation_command(fix.yaw, self.target_yaw(fix), params)
        if abs(err) <= params.heading_tolerance_rad:
            if not self.settled(fix):
                return Status.RUNNING
            self.ctx.stop()
            return Status.SUCCESS
        self.ctx.drive(left, right)
        return Status.RUNNING


class RotateTo(_Rotate):
    """Rotate to an absolute heading (world frame)."""

    def target_yaw(self, fix) -> float:
        return self.args["heading_deg"]


class FaceSegmentEnd(_Rotate):
    """Rotate towards the end waypoint of the current segment (reads ``nav/psl``, ``nav/segment``).

    Reorienting first, then translating, is the seed's rule (§6.4): rover motion is very
    sensitive to heading errors.
    """

    reads = (PSL_KEY, SEGMENT_KEY)

    def target_yaw(self, fix) -> float:
        _, (bx, by) = self.read(PSL_KEY).segment(self.read(SEGMENT_KEY))
        if distance(fix.x, fix.y, bx, by) < self.ctx.control.tolerance_m:
            return fix.yaw
        return math.atan2(by - fix.y, bx - fix.x)


class Translate(DrivingLeaf):
    """Drive straight ahead (negative: backwards) by ``distance_m``, holding the start heading."""

    level = "action"

    def initialise(self) -> None:
        super().initialise()
        self._start: tuple[float, float, float] | None = None

    def step(self) -> Status:
        fix, status = self.fix_or_status("while translating")
        if fix is None:
            return status
        if self._start is None:
            self._start = (fix.x, fix.y, fix.yaw)
        x0, y0, yaw0 = self._start
        goal = self.args["distance_m"]
        done = (fix.x - x0) * math.cos(yaw0) + (fix.y - y0) * math.sin(yaw0)
        remaining = abs(goal) - math.copysign(1.0, goal) * done
        if remaining <= self.ctx.control.tolerance_m / 2:
            if not self.settled(fix):
                return Status.RUNNING
            self.ctx.stop()
            return Status.SUCCESS
        rover = self.ctx.rover
        v = math.copysign(min(rover.max_speed_m_s, max(remaining, 0.2 * rover.max_speed_m_s)), goal)
        omega = 2.0 * rover.max_speed_m_s * wrap_angle(yaw0 - fix.yaw) / 0.1
        self.ctx.drive(*track_speeds(v, omega, rover.track_separation_m, rover.max_speed_m_s))
        return Status.RUNNING


class PointPtuAtRover(Leaf):
    """Point the PTU at the last fix (reads ``nav/fix``), keeping the rover mid-image."""

    level = "action"
    reads = (FIX_KEY,)

    def step(self) -> Status:
        fix = self.read(FIX_KEY)
        if fix is None:
            return Status.FAILURE
        lander = self.ctx.mission.world.lander.position_m
        height = self.ctx.mission.world.imaging_head_height_m
        dx, dy = fix.x - lander[0], fix.y - lander[1]
        pan = math.atan2(dy, dx)
        tilt = -math.atan2(height, max(math.hypot(dx, dy), 1e-6))
        self.ctx.rover.set_ptu(pan, tilt)
        return Status.SUCCESS


def register(registry: Registrar) -> None:
    registry.add("localise", Localise, level="action")
    registry.add("rotate_to", RotateTo, level="action", params={"heading_deg": spec.Num(unit="deg")})
    registry.add("face_segment_end", FaceSegmentEnd, level="action")
    registry.add("translate", Translate, level="action", params={"distance_m": spec.Num(unit="m")})
    registry.add("point_ptu_at_rover", PointPtuAtRover, level="action")
