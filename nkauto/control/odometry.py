"""Track odometry: the pose the commanded track speeds lead to, integrated exactly.

A rover's motor controllers know what they commanded and for how long; integrating it gives
the odometry pose in a frame of its own (it starts at 0, 0, 0 and drifts from the truth with
slip and skid). A localiser takes the change of the odometry pose between two fixes as its
prediction, whatever happened in between (a spin ordered by a leaf that takes no fix, a stop).
Frames: odometry frame x, y (m), yaw (rad), counter-clockwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Odometry:
    """Odometry pose, and the distance driven and the turn made (absolute) so far."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    distance_m: float = 0.0
    turn_rad: float = 0.0

    def advanced(self, left_m_s: float, right_m_s: float, dt_s: float, track_separation_m: float) -> Odometry:
        """After ``dt_s`` at constant track speeds: along the arc they make (exact)."""
        if dt_s <= 0.0:
            return self
        v, w = 0.5 * (left_m_s + right_m_s), (right_m_s - left_m_s) / track_separation_m
        yaw1 = self.yaw + w * dt_s
        if abs(w * dt_s) < 1e-9:
            dx, dy = v * dt_s * math.cos(self.yaw), v * dt_s * math.sin(self.yaw)
        else:
            dx, dy = v / w * (math.sin(yaw1) - math.sin(self.yaw)), -v / w * (math.cos(yaw1) - math.cos(self.yaw))
        return Odometry(self.x + dx, self.y + dy, yaw1, self.distance_m + abs(v) * dt_s,
                        self.turn_rad + abs(w) * dt_s)

    def moved_since(self, before: Odometry, heading_rad: float) -> tuple[float, float, float]:
        """(dx, dy, dyaw) from ``before`` to this, with dx, dy in a frame where the rover's
        heading at ``before`` is ``heading_rad`` (the world's, when that is the fix's)."""
        c = heading_rad - before.yaw
        ex, ey = self.x - before.x, self.y - before.y
        return (math.cos(c) * ex - math.sin(c) * ey, math.sin(c) * ex + math.cos(c) * ey, self.yaw - before.yaw)
