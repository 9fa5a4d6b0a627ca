"""The motion model of a tracked rover used by the predictor (world frame, SI units).

Each track delivers ``factor x command`` (a factor below 1 models a degraded track or slip);
the body moves with ``v = (fl*l + fr*r)/2`` and turns with ``omega = (fr*r - fl*l)/b``
(``b``: distance between the track centre lines).
"""
from __future__ import annotations

import math


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def predict_pose(x: float, y: float, yaw: float, left: float, right: float, dt: float, b: float,
                 fl: float = 1.0, fr: float = 1.0, drift: tuple[float, float] = (0.0, 0.0)
                 ) -> tuple[float, float, float]:
    """Pose after ``dt`` seconds of constant track commands (exact arc integration);
    ``drift`` is an extra world-frame velocity (m/s), e.g. a slide down a slope."""
    v = 0.5 * (fl * left + fr * right)
    w = (fr * right - fl * left) / b
    if abs(w) < 1e-9:
        dx, dy = v * dt * math.cos(yaw), v * dt * math.sin(yaw)
    else:
        r = v / w
        dx = r * (math.sin(yaw + w * dt) - math.sin(yaw))
        dy = -r * (math.cos(yaw + w * dt) - math.cos(yaw))
    return x + dx + drift[0] * dt, y + dy + drift[1] * dt, wrap(yaw + w * dt)


def body_residual(pred: tuple[float, float, float], meas: tuple[float, float, float], yaw_ref: float
                  ) -> tuple[float, float, float]:
    """Measured minus predicted pose: (along, cross, yaw) in the frame of heading ``yaw_ref``."""
    dx, dy = meas[0] - pred[0], meas[1] - pred[1]
    c, s = math.cos(yaw_ref), math.sin(yaw_ref)
    return c * dx + s * dy, -s * dx + c * dy, wrap(meas[2] - pred[2])


def body_motion(prev: tuple[float, float, float], cur: tuple[float, float, float]
                ) -> tuple[float, float, float]:
    """Measured motion between two poses in the frame of the first: (along, cross, dyaw)."""
    return body_residual(prev, cur, prev[2])
