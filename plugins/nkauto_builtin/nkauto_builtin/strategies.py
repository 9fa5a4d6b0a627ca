"""Minimal ISC strategy steps (seed §6.3); the full pool is built from these in YAML."""
from __future__ import annotations

import math

import numpy as np

from nkauto.api import FIX_KEY, Fix, Leaf, Status, spec, track_speeds, wrap_angle

from ._common import DrivingLeaf


class StopRover(Leaf):
    """Make the rover safe: stop both tracks."""

    level = "action"

    def step(self) -> Status:
        self.ctx.rover.stop()
        return Status.SUCCESS


class Relocalise(Leaf):
    """Off-line localisation: stand still and average ``fixes`` fixes (one per tick) into
    ``/nav/fix``, with a covariance that shrinks with the number averaged."""

    level = "action"
    writes = (FIX_KEY,)

    def initialise(self) -> None:
        self._fixes: list[Fix] = []
        self._tries = 0
        self.ctx.rover.stop()

    def step(self) -> Status:
        self._tries += 1
        fix = self.ctx.take_fix()
        if fix.ok:
            self._fixes.append(fix)
        if len(self._fixes) >= self.args["fixes"]:
            xs = np.array([[f.x, f.y] for f in self._fixes])
            yaw = math.atan2(sum(math.sin(f.yaw) for f in self._fixes), sum(math.cos(f.yaw) for f in self._fixes))
            cov = np.cov(np.column_stack([xs, [wrap_angle(f.yaw - yaw) for f in self._fixes]]).T)
            mean = xs.mean(axis=0)
            self.bb.set(FIX_KEY, Fix(self.ctx.t_s, float(mean[0]), float(mean[1]), yaw,
                                     covariance=cov / len(self._fixes), source="relocalise"))
            return Status.SUCCESS
        return Status.FAILURE if self._tries >= 10 * self.args["fixes"] else Status.RUNNING


class BackOff(DrivingLeaf):
    """Reverse straight for ``distance_m`` (odometry-free: measured by fixes), e.g. out of a
    sinkage hole or away from a rock under the cab. FAILURE if the rover cannot move."""

    level = "piloting"

    def initialise(self) -> None:
        super().initialise()
        self._start = None
        self._t0 = self.ctx.t_s

    def step(self) -> Status:
        fix, status = self.fix_or_status("while backing off")
        if fix is None:
            return status
        rover = self.ctx.rover
        if self._start is None:
            self._start = fix
        moved = math.hypot(fix.x - self._start.x, fix.y - self._start.y)
        if moved >= self.args["distance_m"]:
            rover.stop()
            return Status.SUCCESS
        limit = 3.0 * self.args["distance_m"] / rover.max_speed_m_s
        if self.ctx.t_s - self._t0 > limit:
            rover.stop()
            return Status.FAILURE
        omega = 2.0 * rover.max_speed_m_s * wrap_angle(self._start.yaw - fix.yaw) / 0.1
        rover.set_track_speeds(*track_speeds(-rover.max_speed_m_s, omega, rover.track_separation_m,
                                             rover.max_speed_m_s))
        return Status.RUNNING


def register(registry) -> None:
    registry.add("stop_rover", StopRover, level="action")
    registry.add("relocalise", Relocalise, level="action",
                 params={"fixes": spec.Int(min=1, max=100, default=5)})
    registry.add("back_off", BackOff, level="piloting",
                 params={"distance_m": spec.Num(unit="m", min=0.01, default=0.15)})
