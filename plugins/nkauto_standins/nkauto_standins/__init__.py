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

from nkauto.api import (
    XY,
    Build,
    Fix,
    Mission,
    PathPlan,
    Pose2D,
    Registrar,
    RoverInterface,
    SimulatesImageFaults,
    hookimpl,
    rotate_fix,
    spec,
)

NKAUTO_API = "1.0"


class TruthNoiseLocaliser:
    """TEST DOUBLE: ground truth + Gaussian noise (sigma_m per axis, sigma_deg on yaw).

    ``test_double`` says so to the run: its summary and report are marked (a figure made with
    it says nothing of the vision chain).

    It honours the image faults of the simulated Imaging Head (the rover interface's
    ``image_faults``, :class:`nkauto.api.SimulatesImageFaults`) with a deliberately simple
    model - the stand-in's, not the vision pipeline's:

    - ``dead_led``, ``occluding_rock``: one of the four markers is dark or hidden, the three
      left give an ambiguous pose: no fix (status "3 markers") unless the payload-cab levers are
      raised >= 10 deg, which tilts the marker plate towards the Imaging Head so that three
      markers give a unique pose (noise x 1.5);
    - ``lever_shadow``: while the cab levers are raised above ``min_angle_deg``, the markers
      ``leds`` are lost when ``attenuation`` < 0.5 (the stand-in's detection threshold): with
      fewer than three markers left, no fix (status "2 markers");
    - ``blooming``: no fix while it is active (status "saturated": the overexposed spots are
      flagged);
    - ``ih_vibration``: a share ``rate`` of the fixes is blurred into a gross outlier of
      ``size_m`` in a random direction (flagged: status "blurred", still ``ok``);
    - ``illumination_change``: no fix (status "illumination") for ``dark_s`` of every
      ``period_s``, counted from the fault's start;
    - ``ptu_offset``: the fix turned by ``-offset_deg`` about the Imaging Head's vertical (the
      lander's centre), position and yaw, as a slipped pan turns the real chain's fixes.

    The simulated Imaging Head renders each of them into the pixels instead (``nkauto_sim``).
    """

    test_double = "ground truth plus Gaussian noise: no images, no vision"

    def __init__(self, sigma_m: float, sigma_rad: float, rng: np.random.Generator,
                 head_xy_m: tuple[float, float] = (0.0, 0.0)):
        self.sigma_m, self.sigma_rad, self.rng = sigma_m, sigma_rad, rng
        self.head_xy_m = head_xy_m

    def fix(self, rover: RoverInterface, t_s: float) -> Fix:
        truth = rover.ground_truth()
        if truth is None:
            return Fix(t_s, ok=False, status="no ground truth (truth_noise is a simulation test double)")
        n = self.rng.normal(size=3)
        sigma_m, status = self.sigma_m, "ok"
        faults = rover.image_faults if isinstance(rover, SimulatesImageFaults) else {}
        if faults:
            light = faults.get("illumination_change")
            if light is not None and (t_s - light["t_start_s"]) % light["period_s"] < light["dark_s"]:
                return Fix(t_s, ok=False, status="illumination: markers not detected")
            if "blooming" in faults:
                return Fix(t_s, ok=False, status="saturated: LED overexposure (blooming)")
            levers = getattr(rover, "cab_levers_rad", 0.0)
            missing = {int(f["led"]) for kind, f in faults.items() if kind in ("dead_led", "occluding_rock")}
            shadow = faults.get("lever_shadow")
            if shadow is not None and levers > shadow["min_angle_deg"] and shadow["attenuation"] < 0.5:
                missing |= {int(i) for i in shadow["leds"]}
            seen = 4 - len(missing & {0, 1, 2, 3})
            if seen < 3:
                return Fix(t_s, ok=False, status=f"{seen} markers: no pose")
            if seen == 3:
                if levers < math.radians(10.0):
                    return Fix(t_s, ok=False, status="3 markers: ambiguous pose")
                sigma_m *= 1.5
        x, y = truth.x + sigma_m * n[0], truth.y + sigma_m * n[1]
        shake = faults.get("ih_vibration") if faults else None
        if shake is not None and self.rng.random() < shake["rate"]:
            a = self.rng.uniform(0.0, 2.0 * math.pi)
            x, y, status = x + shake["size_m"] * math.cos(a), y + shake["size_m"] * math.sin(a), "blurred"
        cov = np.diag([sigma_m ** 2, sigma_m ** 2, self.sigma_rad ** 2])
        fix = Fix(t_s, x, y, truth.yaw + self.sigma_rad * n[2], status=status, covariance=cov,
                  source="truth_noise")
        slip = faults.get("ptu_offset") if faults else None
        return rotate_fix(fix, -float(slip["offset_deg"]), self.head_xy_m) if slip is not None else fix


class StraightLinePlanner:
    """TEST DOUBLE: straight line from start to goal, in segments of at most max_segment_m."""

    test_double = "straight segments without obstacle avoidance"

    def __init__(self, max_segment_m: float):
        self.max_segment_m = max_segment_m

    def plan(self, start: Pose2D, goal_xy: XY, mission: Mission) -> PathPlan:
        x0, y0 = start[0], start[1]
        x1, y1 = goal_xy
        length = math.hypot(x1 - x0, y1 - y0)
        heading = math.atan2(y1 - y0, x1 - x0)
        n = max(1, math.ceil(length / self.max_segment_m))
        waypoints = [(x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * i / n, heading) for i in range(n + 1)]
        return PathPlan(waypoints, cost=length, planner="straight_line")


def make_truth_noise(build: Build) -> TruthNoiseLocaliser:
    head = build.mission.world.lander.position_m if build.mission is not None else (0.0, 0.0)
    return TruthNoiseLocaliser(build.options["sigma_m"], build.options["sigma_deg"], build.rng,
                               (float(head[0]), float(head[1])))


def make_straight_line(build: Build) -> StraightLinePlanner:
    return StraightLinePlanner(build.options["max_segment_m"])


@hookimpl
def nkauto_register_localisers(registry: Registrar) -> None:
    registry.add("truth_noise", make_truth_noise, doc="TEST DOUBLE: simulator ground truth plus Gaussian noise",
                 params={"sigma_m": spec.Num(unit="m", min=0, default=0.005),
                         "sigma_deg": spec.Num(unit="deg", min=0, default=0.3)})


@hookimpl
def nkauto_register_planners(registry: Registrar) -> None:
    registry.add("straight_line", make_straight_line, doc="TEST DOUBLE: straight segments, no obstacle avoidance",
                 params={"max_segment_m": spec.Num(unit="m", min=0.1, default=1.0)})
