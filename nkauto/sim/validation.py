"""Validation of path segment candidates by simulating them in the pymunk world.

Each candidate segment is driven in a fresh :class:`nkauto.sim.world.World` built from the mission's
world model, with the rover placed at the segment's start: rotate on the spot to the segment's
heading, then translate under a simple heading controller. The candidate fails when the rover
tips over, gets stuck, overruns its time allowance, ends outside the tolerance or overruns the
tether budget (counting the tether already paid out before the segment).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from nkauto.mission.model import WorldModel
from nkauto.sim.world import World
from nkauto.terrain.dem import with_rover_start


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class SegmentCheck:
    ok: bool
    reason: str = "ok"
    end_error_m: float = 0.0
    sim_time_s: float = 0.0
    tipped: bool = False
    stuck: bool = False
    tether_after_m: float = 0.0
    where: tuple[float, float] = (0.0, 0.0)
    detail: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"ok": self.ok, "reason": self.reason, "end_error_m": round(self.end_error_m, 4),
                "sim_time_s": round(self.sim_time_s, 1), "tether_after_m": round(self.tether_after_m, 3)}


def simulate_segment(world: WorldModel, start: tuple[float, float, float], end: tuple[float, float],
                     tether_used_m: float = 0.0, tether_budget_m: float | None = None,
                     tolerance_m: float = 0.08, time_factor: float = 3.0, control_dt_s: float = 0.5) -> SegmentCheck:
    """Drive one segment in simulation; see the module docstring for what fails it."""
    budget = world.tether_budget_m if tether_budget_m is None else tether_budget_m
    x0, y0, th0 = start
    x1, y1 = end
    length = math.hypot(x1 - x0, y1 - y0)
    seg_heading = math.atan2(y1 - y0, x1 - x0) if length > 1e-9 else th0
    ax, ay = world.lander.tether_anchor_m
    straight = math.hypot(x0 - ax, y0 - ay)
    remaining = budget - tether_used_m
    if remaining - length < 0:
        return SegmentCheck(False, f"tether budget: {tether_used_m + length:.2f} m of {budget:.2f} m",
                            tether_after_m=tether_used_m + length, where=(x0, y0))
    # the world lays tether from the anchor straight to the start: give it what is left on top
    w = World(with_rover_start(world, x0, y0, th0, max(1e-3, straight + remaining)))
    r = world.rover
    v = r.max_speed_m_s
    half_sep = 0.5 * (r.width_m - r.track_width_m)
    turn = abs(_wrap(seg_heading - th0))
    allowance = time_factor * (length / v + turn * half_sep / v) + 60.0
    n_ctrl = max(1, int(round(control_dt_s / w.dt)))
    laid0 = w.tether_laid_m
    phase = "rotate" if turn > 0.03 else "translate"
    t = 0.0
    while True:
        x, y, yaw = w.pose()
        if w.tipped:
            return SegmentCheck(False, "tips over", sim_time_s=t, tipped=True, where=(x, y))
        if phase == "translate" and w.stuck:
            return SegmentCheck(False, "gets stuck", sim_time_s=t, stuck=True, where=(x, y))
        if w.tether_budget_exceeded:
            return SegmentCheck(False, "tether budget exceeded in simulation", sim_time_s=t, where=(x, y))
        if t > allowance:
            return SegmentCheck(False, f"too slow: {t:.0f} s allowed {allowance:.0f} s", sim_time_s=t, where=(x, y))
        if phase == "rotate":
            err = _wrap(seg_heading - yaw)
            if abs(err) <= 0.02:
                phase = "translate"
                continue
            s = v * max(0.15, min(1.0, abs(err) / 0.2)) * (1 if err > 0 else -1)
            w.set_track_speeds(-s, s)
        else:
            ux, uy = math.cos(seg_heading), math.sin(seg_heading)
            along = (x - x0) * ux + (y - y0) * uy
            cross = -(x - x0) * uy + (y - y0) * ux
            togo = length - along
            if togo <= 0.005:
                break
            desired = seg_heading - math.atan2(cross, max(0.1, min(0.5, togo)))
            err = _wrap(desired - yaw)
            speed = v * min(1.0, max(0.2, togo / 0.05))
            om = 2.0 * err * speed / 0.1
            left, right = speed - om * half_sep, speed + om * half_sep
            peak = max(abs(left), abs(right))
            if peak > v:
                left, right = left * v / peak, right * v / peak
            w.set_track_speeds(left, right)
        w.step(n_ctrl)
        t += n_ctrl * w.dt
    w.stop() if hasattr(w, "stop") else w.set_track_speeds(0.0, 0.0)
    x, y, _ = w.pose()
    err = math.hypot(x - x1, y - y1)
    after = tether_used_m + (w.tether_laid_m - laid0)
    if err > tolerance_m:
        return SegmentCheck(False, f"ends {err:.3f} m off its waypoint", end_error_m=err, sim_time_s=t,
                            tether_after_m=after, where=(x, y))
    if after > budget:
        return SegmentCheck(False, f"tether budget: {after:.2f} m of {budget:.2f} m", end_error_m=err,
                            sim_time_s=t, tether_after_m=after, where=(x, y))
    return SegmentCheck(True, end_error_m=err, sim_time_s=t, tether_after_m=after, where=(x, y))
