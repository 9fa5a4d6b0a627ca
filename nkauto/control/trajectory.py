"""Trajectory control of one path segment (seed §6.1 and §6.4), as pure functions.

Frames: world frame x, y (m), yaw (rad, counter-clockwise from +x). A segment runs from
waypoint ``a`` to waypoint ``b``; cross-track distance is positive to the left of a->b.

Control law:
- outside the off-track margin: stop and hand over to ISC (no autonomous correction);
- heading error beyond ``reorient_rad``: rotate on the spot first, then translate;
- inside the on-track margin: heading-only control towards ``b``, with a gain inversely
  proportional to the distance to ``b`` (temporary deviations accepted);
- between the margins: autonomous correction, steering back onto the line;
- within ``near_m`` of ``b``: precise rover/waypoint matching at reduced speed;
- the segment is done inside the tolerance zone (radius ``tolerance_m``) around ``b``; at a
  site the estimate must come closer, by what the fix's own error may add
  (:func:`arrival_radius`), so that the rover is inside the tolerance in truth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % TWO_PI - math.pi


#: the radius holding 95 % of a 2-D Gaussian error of sigma per axis is this many sigma (sqrt(-2 ln 0.05))
RADIUS_95_SIGMAS = math.sqrt(-2.0 * math.log(0.05))
#: an arrival aims within this share of the tolerance at most: what a fix's covariance leaves
#: out (the head's calibration, a bias of the terrain) gets the rest (a tighter aim costs more
#: than seconds: on a slipping side slope the rover may not close the last centimetres)
ARRIVAL_SHARE = 0.75
#: ... and at least this share of it (a fix too uncertain for the tolerance still stops near
#: the centre rather than never)
ARRIVAL_FLOOR = 0.25


def arrival_radius(tolerance_m: float, sigma_m: float | None, systematic_m: float = 0.0) -> float:
    """How close the estimated position must come to a site for the true one to lie within
    ``tolerance_m``: the tolerance less the 95 % radius of the fix's horizontal error
    (``sigma_m`` per axis, and ``systematic_m``, the 1 sigma of the error it shares with the fixes
    before it, :attr:`nkauto.types.Fix.systematic_m`), at most :data:`ARRIVAL_SHARE` and at least
    :data:`ARRIVAL_FLOOR` of the tolerance."""
    radius = ARRIVAL_SHARE * tolerance_m
    random = sigma_m if sigma_m is not None and math.isfinite(sigma_m) else 0.0
    shared = systematic_m if math.isfinite(systematic_m) else 0.0
    if random > 0.0 or shared > 0.0:
        radius = min(radius, tolerance_m - RADIUS_95_SIGMAS * math.hypot(random, shared))
    return max(ARRIVAL_FLOOR * tolerance_m, radius)


def segment_errors(x: float, y: float, a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float, float]:
    """(along-track distance from a, signed cross-track distance, segment length)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dx, dy)
    if length < 1e-9:
        return 0.0, 0.0, 0.0
    ux, uy = dx / length, dy / length
    px, py = x - a[0], y - a[1]
    return px * ux + py * uy, ux * py - uy * px, length


def track_speeds(v: float, omega: float, track_separation_m: float, vmax: float) -> tuple[float, float]:
    """Left and right track speeds for body speed ``v`` and yaw rate ``omega``, scaled
    down together (keeping the curvature) so neither exceeds ``vmax``."""
    half = 0.5 * omega * track_separation_m
    left, right = v - half, v + half
    peak = max(abs(left), abs(right))
    if peak > vmax > 0.0:
        scale = vmax / peak
        left, right = left * scale, right * scale
    return left, right


@dataclass(frozen=True)
class PilotingParams:
    on_track_m: float
    off_track_m: float
    tolerance_m: float
    heading_tolerance_rad: float
    vmax: float
    track_separation_m: float
    reorient_rad: float = math.radians(25.0)
    near_m: float = 0.25
    lookahead_m: float = 0.3


@dataclass(frozen=True)
class PilotingCommand:
    mode: str  # done | off_track | reorient | track | correct | match
    left: float
    right: float
    cross_m: float
    remaining_m: float
    heading_error_rad: float


def rotation_command(yaw: float, target_yaw: float, params: PilotingParams) -> tuple[float, float, float]:
    """Track speeds that turn on the spot towards ``target_yaw``, slowing near it; and the error."""
    err = wrap_angle(target_yaw - yaw)
    omega_max = 2.0 * params.vmax / params.track_separation_m
    omega = max(-omega_max, min(omega_max, 1.5 * err * omega_max / 0.5))
    if abs(omega) < 0.2 * omega_max and abs(err) > params.heading_tolerance_rad:
        omega = math.copysign(0.2 * omega_max, err)
    left, right = track_speeds(0.0, omega, params.track_separation_m, params.vmax)
    return left, right, err


def piloting_command(x: float, y: float, yaw: float, a: tuple[float, float], b: tuple[float, float],
                     params: PilotingParams) -> PilotingCommand:
    """One control decision for a rover at (x, y, yaw) on segment a->b."""
    along, cross, length = segment_errors(x, y, a, b)
    remaining = math.hypot(b[0] - x, b[1] - y)
    if remaining <= params.tolerance_m:
        return PilotingCommand("done", 0.0, 0.0, cross, remaining, 0.0)
    if abs(cross) > params.off_track_m:
        return PilotingCommand("off_track", 0.0, 0.0, cross, remaining, 0.0)
    if abs(cross) <= params.on_track_m or length < 1e-9 or along >= length:
        mode, tx, ty = "track", b[0], b[1]
    else:  # between the margins: steer to a point on the line ahead of the rover
        carrot = min(length, max(along, 0.0) + params.lookahead_m)
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        mode, tx, ty = "correct", a[0] + ux * carrot, a[1] + uy * carrot
    if remaining < params.near_m:
        mode, tx, ty = "match", b[0], b[1]
    err = wrap_angle(math.atan2(ty - y, tx - x) - yaw)
    if abs(err) > params.reorient_rad:
        left, right, _ = rotation_command(yaw, yaw + err, params)
        return PilotingCommand("reorient", left, right, cross, remaining, err)
    v = params.vmax if remaining >= params.near_m else params.vmax * max(0.3, remaining / params.near_m)
    # heading-only control, gain inversely proportional to the distance to the target
    omega = v * 2.0 * err / max(min(remaining, math.hypot(tx - x, ty - y)), 0.05)
    left, right = track_speeds(v, omega, params.track_separation_m, params.vmax)
    return PilotingCommand(mode, left, right, cross, remaining, err)
