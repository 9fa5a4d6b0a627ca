"""TEST DOUBLES that let the spine run end to end before real vision and planning land.

- ``truth_noise`` localiser: the simulator's ground truth plus Gaussian noise. It needs a
  rover interface with ground truth (the simulated world), so it can never fly.
- ``straight_line`` planner: a straight path cut into equal segments; no obstacle avoidance.

Both register through the public hooks exactly as the real plugins will, so a mission
switches to the real ones by changing its ``plugins:`` section only.
"""
from __future__ import annotations

import math

import numpy as np

from nkauto.api import Fix, PathPlan, hookimpl, spec


class TruthNoiseLocaliser:
    """TEST DOUBLE: ground truth + Gaussian noise (sigma_m per axis, sigma_deg on yaw)."""

    def __init__(self, sigma_m: float, sigma_rad: float, rng: np.random.Generator):
        self.sigma_m, self.sigma_rad, self.rng = sigma_m, sigma_rad, rng

    def fix(self, rover, t_s: float) -> Fix:
        truth = rover.ground_truth()
        if truth is None:
            return Fix(t_s, ok=False, status="no ground truth (truth_noise is a simulation test double)")
        n = self.rng.normal(size=3)
        cov = np.diag([self.sigma_m ** 2, self.sigma_m ** 2, self.sigma_rad ** 2])
        return Fix(t_s, truth.x + self.sigma_m * n[0], truth.y + self.sigma_m * n[1],
                   truth.yaw + self.sigma_rad * n[2], covariance=cov, source="truth_noise")


class StraightLinePlanner:
    """TEST DOUBLE: straight line from start to goal, in segments of at most max_segment_m."""

    def __init__(self, max_segment_m: float):
        self.max_segment_m = max_segment_m

    def plan(self, start, goal_xy, mission) -> PathPlan:
        x0, y0 = start[0], start[1]
        x1, y1 = goal_xy
        length = math.hypot(x1 - x0, y1 - y0)
        heading = math.atan2(y1 - y0, x1 - x0)
        n = max(1, math.ceil(length / self.max_segment_m))
        waypoints = [(x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * i / n, heading) for i in range(n + 1)]
        return PathPlan(waypoints, cost=length, planner="straight_line")


@hookimpl
def nkauto_register_localisers(registry):
    def make(mission, options, rng):
        return TruthNoiseLocaliser(options["sigma_m"], options["sigma_deg"], rng)

    registry.add("truth_noise", make, doc="TEST DOUBLE: simulator ground truth plus Gaussian noise",
                 params={"sigma_m": spec.Num(unit="m", min=0, default=0.005),
                         "sigma_deg": spec.Num(unit="deg", min=0, default=0.3)})


@hookimpl
def nkauto_register_planners(registry):
    def make(mission, options, rng):
        return StraightLinePlanner(options["max_segment_m"])

    registry.add("straight_line", make, doc="TEST DOUBLE: straight segments, no obstacle avoidance",
                 params={"max_segment_m": spec.Num(unit="m", min=0.1, default=1.0)})
