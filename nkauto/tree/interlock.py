"""The on-board safety interlock: it sits between the tree and the rover interface, and acts.

Every track command goes through :class:`InterlockedRover`; once per control tick the run also
calls :meth:`SafetyInterlock.watch`. The interlock judges only what the rover itself knows (its
pose estimate, fix or dead reckoning; its inclinometer; its tether counter), never the
simulator's truth: the dry run's :class:`~nkauto.run.safety.SafetyMonitor` grades the truth
afterwards. A rule that trips

1. stops the tracks at once (a refused command is replaced by a stop),
2. records a *safety stop* (``summary.json``'s ``safety_stops``) and posts ISC event
   ``safety_stop``,
3. fails the leaf that commanded the motion, so that the ``with_recovery`` above it hands over
   to the ISC pool. The pool's own moves pass the same rules: a move that makes a violation
   worse is refused too, one that leads out of it is allowed.

Rules (the pose ``p``; ``p'`` the pose one lookahead ahead under the command):

- ``outside_map``: ``p'`` lies outside the mission's map (less half a rover length) and farther out
  than ``p``;
- ``tether_reach``: the tether counter reads the budget laid (less ``TETHER_RESERVE_M``), or ``p'``
  lies farther from the anchor than the budget, and ``p'`` is farther from the anchor than ``p``;
- ``attitude``: roll or pitch beyond ``ATTITUDE_TRIP`` of the tip limit while driving (re-armed
  below ``ATTITUDE_REARM``);
- ``off_track``: while a segment is tracked, the estimate is more than ``OFF_TRACK_TRIP`` x the
  off-track margin from it and the rover still drives (the tracking leaf stops at 1 x itself);
- ``red_zone``: a forward move that no segment governs (a strategy's own move, an open-loop or
  plugin leaf) would take ``p'`` into a red cell of the planner's travel cost map from ``p``
  outside one (planners that offer ``zone(x, y)``, e.g. the ground's). A tracked segment was
  planned and validated by simulation to keep out of red, and how far the rover may stray from it
  is the ``off_track`` rule's; backing up retraces ground the rover has just driven;
- ``localiser_distrusted``: a fix contradicts the start pose the rover knows (it stood there,
  surveyed, before its first fix): farther from it than ``DISTRUST_FLOOR_M`` or
  ``DISTRUST_SIGMAS`` of the fix's own error, plus the travel commanded since. Such fixes are
  not followed (they reach the tree as missing, status ``distrusted``) until one agrees.

:meth:`SafetyInterlock.check_plan` refuses a plan before it is flown: non-finite points, points
off the map or beyond the tether's reach, or a path longer than ``MAX_PATH_BUDGETS`` x the
tether budget.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from nkauto.control.trajectory import segment_errors
from nkauto.host.watchdog import PassThrough
from nkauto.isc.model import predict_pose
from nkauto.types import Fix, PathPlan

#: seconds of the command looked ahead (at least one control period)
LOOKAHEAD_S = 1.0
#: tether kept in reserve: the counter at budget less this refuses moves away from the anchor
TETHER_RESERVE_M = 0.05
#: roll or pitch, as a fraction of the tip limit, that stops the rover / re-arms the rule
ATTITUDE_TRIP, ATTITUDE_REARM = 0.9, 0.8
#: the estimate this many off-track margins from its segment, still driving, trips the interlock
OFF_TRACK_TRIP = 1.5
#: a first fix farther than this from the known start pose (or so many sigmas) is distrusted
DISTRUST_FLOOR_M, DISTRUST_SIGMAS = 0.10, 8.0
#: a plan longer than this many tether budgets is absurd
MAX_PATH_BUDGETS = 3.0


class SafetyStopped(PassThrough):
    """Raised into the leaf whose command the interlock refused: the leaf fails (not a plugin
    error) and its ``with_recovery`` hands over to ISC."""

    def __init__(self, stop: dict[str, Any]):
        self.stop = stop
        super().__init__(f"safety interlock: {stop['kind']}: {stop['detail']}")


def map_bounds(mission: Any) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of the mission's terrain, metres."""
    return mission.world.terrain.bounds_m


class SafetyInterlock:
    """The rules of the module docstring for one run. ``estimate()`` gives the rover's latest
    pose estimate as (time, (x, y, yaw)), or None; between estimates (and for leaves that drive
    without taking fixes) the interlock carries the pose under the commands itself.
    ``zone(x, y)``: the planner's zone name; ``segment()``: the segment being tracked, or None."""

    def __init__(self, mission: Any, rover: Any,
                 estimate: Callable[[], tuple[float, tuple[float, float, float]] | None],
                 record: Callable[[dict[str, Any]], None],
                 zone: Callable[[float, float], str] | None = None, segment: Callable[[], Any] = lambda: None):
        w = mission.world
        self.rover = rover
        self._latest, self.zone, self.segment, self._record = estimate, zone, segment, record
        x0, y0, x1, y1 = map_bounds(mission)
        m = 0.5 * w.rover.length_m
        self.bounds = (x0 + m, y0 + m, x1 - m, y1 - m)
        self.anchor = tuple(w.lander.tether_anchor_m)
        self.budget = float(w.tether_budget_m)
        self.tip_limit = float(w.rover.tip_limit_rad)
        self.track_b = float(rover.track_separation_m)
        self.lookahead_s = max(LOOKAHEAD_S, 1.0 / float(mission.control.rate_hz))
        self.off_track_limit = OFF_TRACK_TRIP * float(mission.control.off_track_margin_m)
        self.start = (float(w.rover.start_position_m[0]), float(w.rover.start_position_m[1]))
        self._pose = (self.start[0], self.start[1], float(w.rover.start_heading_rad))
        self._pose_t = float(rover.time_s)
        self.stops: list[dict[str, Any]] = []
        self.distrusted_fixes = 0
        self.commander: Any = None      # the leaf whose command is in force
        self.current_leaf: Any = None   # the leaf being stepped (set by Leaf.update)
        self._pending: Any = None       # a leaf to fail at its next update (a stop found by watch)
        self._start_confirmed = False
        self._travel_since_start = 0.0  # commanded travel before the first trusted fix (m)
        self._attitude_armed = True

    # ------------------------------------------------------------------ recording
    def _trip(self, kind: str, detail: str, leaf: Any) -> dict[str, Any]:
        stop = {"t_s": round(float(self.rover.time_s), 3), "kind": kind, "detail": detail,
                "leaf": getattr(leaf, "name", None)}
        self.stops.append(stop)
        self._record(stop)
        return stop

    def estimate(self) -> tuple[float, float, float]:
        """The pose now: the latest estimate of the tree's (fix or dead reckoning) when newer
        than the interlock's own, carried to now under the command in force."""
        latest = self._latest()
        if latest is not None and latest[0] >= self._pose_t and all(math.isfinite(v) for v in latest[1]):
            self._pose, self._pose_t = latest[1], float(latest[0])
        t = float(self.rover.time_s)
        if t > self._pose_t:
            left, right = getattr(self.rover, "command", (0.0, 0.0))
            if not self._start_confirmed:
                self._travel_since_start += 0.5 * (abs(left) + abs(right)) * (t - self._pose_t)
            self._pose = predict_pose(*self._pose, float(left), float(right), t - self._pose_t, self.track_b)
            self._pose_t = t
        return self._pose

    # ------------------------------------------------------------------ geometry
    def _outside(self, x: float, y: float) -> float:
        """How far (x, y) lies outside the map less the margin (<= 0: inside)."""
        x0, y0, x1, y1 = self.bounds
        return max(x0 - x, x - x1, y0 - y, y - y1)

    def _range(self, x: float, y: float) -> float:
        return math.hypot(x - self.anchor[0], y - self.anchor[1])

    def _ahead(self, pose: tuple[float, float, float], left: float, right: float) -> tuple[float, float, float]:
        return predict_pose(pose[0], pose[1], pose[2], left, right, self.lookahead_s, self.track_b)

    # ------------------------------------------------------------------ rules
    def command_violation(self, left: float, right: float) -> tuple[str, str] | None:
        """(rule, detail) if the command ``left``, ``right`` (m/s) breaks a rule, else None."""
        if abs(left) + abs(right) < 1e-12:
            return None
        if not (math.isfinite(left) and math.isfinite(right)):
            return "bad_command", f"non-finite track command ({left}, {right})"
        pose = self.estimate()
        if all(math.isfinite(v) for v in pose):
            nxt = self._ahead(pose, left, right)
            out_now, out_next = self._outside(pose[0], pose[1]), self._outside(nxt[0], nxt[1])
            if out_next > 0 and out_next > out_now + 1e-9:
                return "outside_map", (f"the command would take the rover {out_next:.2f} m beyond the map's edge "
                                       f"(estimate {pose[0]:.2f}, {pose[1]:.2f} m)")
            r_now, r_next = self._range(pose[0], pose[1]), self._range(nxt[0], nxt[1])
            laid = float(self.rover.status().get("tether_m", 0.0) or 0.0)
            if r_next > r_now + 1e-9 and (r_next > self.budget or laid >= self.budget - TETHER_RESERVE_M):
                return "tether_reach", (f"{laid:.2f} m of tether laid of {self.budget:g} m, the rover "
                                        f"{r_now:.2f} m from the anchor and moving away")
            # a move no validated plan governs; backing up retraces ground just driven
            if self.zone is not None and self.segment() is None and left + right > 0:
                try:
                    into_red = self.zone(nxt[0], nxt[1]) == "red" and self.zone(pose[0], pose[1]) != "red"
                except Exception:  # noqa: BLE001 - a planner's zone lookup must not stop the rover
                    into_red = False
                if into_red:
                    return "red_zone", (f"the command heads into a red zone of the cost map at "
                                        f"({nxt[0]:.2f}, {nxt[1]:.2f}) m")
        return None

    def state_violation(self) -> tuple[str, str] | None:
        """(rule, detail) for the rover's state under the command in force, else None."""
        left, right = getattr(self.rover, "command", (0.0, 0.0))
        if abs(left) + abs(right) < 1e-12:
            return None
        roll, pitch = self.rover.inclinometer()
        tilt = max(abs(float(roll)), abs(float(pitch)))
        if math.isfinite(tilt):
            if self._attitude_armed and tilt > ATTITUDE_TRIP * self.tip_limit:
                self._attitude_armed = False
                return "attitude", (f"roll {math.degrees(roll):.1f} deg, pitch {math.degrees(pitch):.1f} deg "
                                    f"(tip limit {math.degrees(self.tip_limit):.0f} deg)")
            if tilt < ATTITUDE_REARM * self.tip_limit:
                self._attitude_armed = True
        segment, pose = self.segment(), self.estimate()
        if segment is not None and all(math.isfinite(v) for v in pose):
            _, cross, _ = segment_errors(pose[0], pose[1], *segment)
            if abs(cross) > self.off_track_limit:
                return "off_track", f"estimated cross-track {cross:+.3f} m while still driving"
        return self.command_violation(float(left), float(right))

    # ------------------------------------------------------------------ hooks
    def on_command(self, left: float, right: float) -> None:
        """A track command about to go to the rover: raises :class:`SafetyStopped` (after
        stopping the tracks) when it breaks a rule."""
        self.estimate()   # carried to now under the command in force so far
        why = self.command_violation(left, right)
        if why is None:
            if abs(left) + abs(right) > 1e-12:
                self.commander = self.current_leaf
            return
        self.rover.stop()
        stop = self._trip(*why, leaf=self.current_leaf)
        raise SafetyStopped(stop)

    def watch(self) -> None:
        """Once per control tick, before the tree is ticked: stop the rover when its state
        breaks a rule; the leaf that commanded the motion fails at its next update."""
        why = self.state_violation()
        if why is None:
            return
        self.rover.stop()
        self._trip(*why, leaf=self.commander)
        self._pending = self.commander if self.commander is not None else self.current_leaf

    def take_pending(self, leaf: Any) -> dict[str, Any] | None:
        """The stop that ``leaf`` must fail on, once: the leaf whose command :meth:`watch`
        stopped, or, when that leaf has finished (an open-loop ``set_tracks`` followed by a
        ``wait``), the first leaf ticked after the stop."""
        pending = self._pending
        if pending is None:
            return None
        if pending is not leaf and getattr(getattr(pending, "status", None), "value", None) == "RUNNING":
            return None
        self._pending = None
        return self.stops[-1]

    def check_fix(self, fix: Fix) -> Fix:
        """Until a fix confirms the known start pose: a fix that contradicts it comes back as
        not ok (status ``distrusted``), and a safety stop is recorded (the first time)."""
        if self._start_confirmed or not fix.ok:
            return fix
        sigma = 0.0
        if fix.covariance is not None:
            try:
                sigma = math.sqrt(max(0.0, float(fix.covariance[0][0]) + float(fix.covariance[1][1])))
            except (TypeError, ValueError, IndexError):
                sigma = 0.0
        sigma = math.hypot(sigma, float(fix.systematic_m or 0.0)) if math.isfinite(sigma) else 0.0
        self.estimate()   # the travel commanded up to now
        travel = self._travel_since_start
        allowed = max(DISTRUST_FLOOR_M, DISTRUST_SIGMAS * sigma) + 1.2 * travel
        off = math.hypot(fix.x - self.start[0], fix.y - self.start[1])
        if off <= allowed:
            self._start_confirmed = True
            return fix
        self.distrusted_fixes += 1
        if self.distrusted_fixes == 1:
            self._trip("localiser_distrusted",
                       f"fix {off:.3f} m from the known start pose (1-sigma {sigma * 1000:.1f} mm, "
                       f"{travel:.3f} m commanded since): not followed", leaf=self.current_leaf)
        return dataclasses.replace(fix, ok=False, status="distrusted: contradicts the known start pose")

    def check_plan(self, plan: PathPlan) -> PathPlan:
        """``plan`` itself, or a refused one (status says why) when it is malformed."""
        if plan.status != "ok":
            return plan
        why = self._plan_problem(plan)
        if why is None:
            return plan
        self._trip("plan_refused", why, leaf=self.current_leaf)
        return PathPlan([], status=f"refused by the safety interlock: {why}", cost=plan.cost,
                        planner=plan.planner, info=dict(plan.info))

    def _plan_problem(self, plan: PathPlan) -> str | None:
        try:
            points = [(float(w[0]), float(w[1])) for w in plan.waypoints]
        except (TypeError, ValueError, IndexError):
            return "waypoints are not (x, y, heading) numbers"
        if not points:
            return "no waypoints"
        length = 0.0
        x0, y0, x1, y1 = self.bounds
        for k, (x, y) in enumerate(points):
            if not (math.isfinite(x) and math.isfinite(y)):
                return f"waypoint {k} is not finite ({x}, {y})"
            if self._outside(x, y) > 0 and k > 0:   # the first is where the rover is
                return f"waypoint {k} ({x:.2f}, {y:.2f}) m is off the map [{x0:.2f}, {x1:.2f}] x [{y0:.2f}, {y1:.2f}]"
            if self._range(x, y) > self.budget and k > 0:
                return (f"waypoint {k} ({x:.2f}, {y:.2f}) m is {self._range(x, y):.2f} m from the tether anchor, "
                        f"beyond the {self.budget:g} m budget")
            if k > 0:
                length += math.hypot(x - points[k - 1][0], y - points[k - 1][1])
        if length > MAX_PATH_BUDGETS * self.budget:
            return f"path {length:.1f} m long, over {MAX_PATH_BUDGETS:g} x the {self.budget:g} m tether budget"
        return None


class InterlockedRover:
    """The rover interface as the tree sees it: every track command passes the interlock; the
    rest goes through unchanged."""

    def __init__(self, rover: Any, interlock: SafetyInterlock):
        self._rover, self._interlock = rover, interlock

    @property
    def wrapped(self) -> Any:
        return getattr(self._rover, "wrapped", self._rover)

    def set_track_speeds(self, left_m_s: float, right_m_s: float) -> None:
        self._interlock.on_command(float(left_m_s), float(right_m_s))
        self._rover.set_track_speeds(left_m_s, right_m_s)

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._rover, attr)


class InterlockedPlanner:
    """The planner as the tree sees it: every plan passes :meth:`SafetyInterlock.check_plan`."""

    def __init__(self, planner: Any, interlock: SafetyInterlock):
        self._planner, self._interlock = planner, interlock

    @property
    def wrapped(self) -> Any:
        return getattr(self._planner, "wrapped", self._planner)

    def plan(self, *args: Any, **kwargs: Any) -> PathPlan:
        return self._interlock.check_plan(self._planner.plan(*args, **kwargs))

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._planner, attr)
