"""The lander-side ISC state of one run: the predictor-corrector, the hypotheses, the
adaptations the strategies switch on, the avoid zones and the ground link.

:class:`RunContext` owns one :class:`IscSupervisor` (``ctx.isc``). The pure algorithms live
in :mod:`nkauto.isc`; this module only feeds them from the run and keeps what the strategies
changed.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nkauto.host.watchdog import PluginFault
from nkauto.isc import Evidence, HypothesisTracker, Link, Predictor
from nkauto.types import DEAD_RECKONED_SOURCE, PREDICTED_SOURCE, SUSPECT_SUFFIX, Fix

#: fixes in a row without a pose before a driving leaf gives up (default patience)
DEFAULT_MAX_MISSED = 5


@dataclass
class Adaptations:
    """What the adaptation strategies switched on (seed §6.3, 'adaptation of system parameters')."""

    track_factors: tuple[float, float] | None = None  # compensate: command / factor
    speed_scale: float = 1.0  # lower speed (overshoot avoidance, less slip)
    max_missed_fixes: int = DEFAULT_MAX_MISSED  # patience without a fix (rover stopped meanwhile)
    tendency_horizon_s: float = 0.0  # > 0: control on the pose predicted this far ahead (drift feed-forward)
    fix_rotation_rad: float = 0.0  # correction of the fixes about the Imaging Head (PTU offset)


@dataclass
class IscSupervisor:
    """Glue between the run and :mod:`nkauto.isc` (see the module docstring)."""

    predictor: Predictor
    tracker: HypothesisTracker
    tests: dict[str, Any]  # hypothesis kind -> object with category, alarm and evaluate(features, ctx)
    link: Link
    adapt: Adaptations = field(default_factory=Adaptations)
    avoid_zones: list[tuple[float, float, float]] = field(default_factory=list)
    alarm: str | None = None  # a hypothesis that asks the driving leaves to stop now
    alarms_raised: set[str] = field(default_factory=set)
    segment: Any = None  # ((ax, ay), (bx, by)) of the segment being driven, None otherwise
    segment_remaining_m: float = 0.0
    goal_xy: tuple[float, float] | None = None
    requests: list[dict[str, Any]] = field(default_factory=list)  # operator requests and answers
    #: the data that went down with a request (its ``downlink`` number): images, not JSON
    downlinks: dict[int, Any] = field(default_factory=dict)
    remedies: set[str] | None = None  # hypothesis kinds / categories the pool has a strategy for
    _plugin_errors_seen: int = 0
    _alarming: set[str] = field(default_factory=set)
    _dr: tuple[float, tuple[float, float, float]] | None = None  # (t, pose) dead-reckoned from the last fix

    @classmethod
    def create(cls, mission: Any, rover: Any, tests: dict[str, Any], sigma_m: float, sigma_rad: float,
               one_way_s: float) -> IscSupervisor:
        w = mission.world
        ih = tuple(w.lander.position_m)
        pred = Predictor(rover.track_separation_m, rover.max_speed_m_s, sigma_m, sigma_rad, ih_xy=ih)
        tracker = HypothesisTracker({k: t.category for k, t in tests.items()})
        remedies: set[str] = set()
        for strategy in getattr(mission, "strategies", []):
            if strategy.hypotheses:
                remedies.update(strategy.hypotheses)
            elif strategy.category:
                remedies.add(strategy.category)
        return cls(pred, tracker, tests, Link(one_way_s), remedies=remedies)

    # ------------------------------------------------------------------ per fix
    def observe(self, ctx: Any, fix: Any) -> Any:
        """Feed one fix (or its absence); returns the fix to use (an outlier may be replaced by
        the prediction when gating is on)."""
        p = self.predictor
        cmd = getattr(ctx.rover, "command", None)
        if cmd is not None:
            p.command(ctx.t_s, cmd[0], cmd[1])
        inclinometer = getattr(ctx.rover, "inclinometer", None)
        if callable(inclinometer):  # roll and pitch are watched, not controlled (seed 6.4)
            roll, pitch = inclinometer()
            p.attitude(float(roll), float(pitch))
        verdict, pose = p.observe(ctx.t_s, (fix.x, fix.y, fix.yaw) if fix.ok else None, fix.status,
                                  sigma_m=position_sigma(fix))
        if verdict == "suspect":  # gross, not yet confirmed by the next fix: flagged
            fix = dataclasses.replace(fix, source=fix.source + SUSPECT_SUFFIX)
        if verdict == "outlier" and pose is not None:
            fix = dataclasses.replace(fix, x=pose[0], y=pose[1], yaw=pose[2], ok=True, status="ok",
                                      source=PREDICTED_SOURCE)
        self._dr = (ctx.t_s, (fix.x, fix.y, fix.yaw)) if fix.ok else None
        if p.due():
            self.classify(ctx)
        return fix

    @property
    def latest_pose(self) -> tuple[float, tuple[float, float, float]] | None:
        """(time, (x, y, yaw)) of the latest pose the tree used (a fix or dead reckoning), or
        None after a missing fix."""
        return self._dr

    def dead_reckon(self, ctx: Any) -> Fix | None:
        """Between fixes: the last fix carried forward to now under the command in force since
        the previous tick, with the predictor's model (track factors, drift); None when there
        is nothing to carry. The step counts towards the ISC window; attitude is still watched."""
        if self._dr is None:
            return None
        t0, pose = self._dr
        cmd = getattr(ctx.rover, "command", (0.0, 0.0))
        pose = self.predictor.carry(pose, max(0.0, ctx.t_s - t0), (float(cmd[0]), float(cmd[1])))
        self._dr = (ctx.t_s, pose)
        self.predictor.command(ctx.t_s, cmd[0], cmd[1])
        inclinometer = getattr(ctx.rover, "inclinometer", None)
        if callable(inclinometer):
            roll, pitch = inclinometer()
            self.predictor.attitude(float(roll), float(pitch))
        self.predictor.step_without_fix()
        if self.predictor.due():
            self.classify(ctx)
        return Fix(ctx.t_s, pose[0], pose[1], pose[2], source=DEAD_RECKONED_SOURCE, mode="dead_reckoning")

    def classify(self, ctx: Any) -> list[Any]:
        """Close the current window and update the hypotheses from it."""
        n_err = len(ctx.plugin_errors)
        window = self.predictor.close_window(ctx.t_s, n_err - self._plugin_errors_seen)
        self._plugin_errors_seen = n_err
        evidence: dict[str, Evidence | None] = {}
        for kind, test in self.tests.items():
            try:
                evidence[kind] = test.evaluate(window, ctx)
            except PluginFault:  # contained and recorded (the run's watchdog): this window cannot tell
                evidence[kind] = None
        changed = self.tracker.update(ctx.t_s, evidence)
        for h in changed:
            state = "dropped" if h.dropped else "verified" if h.verified else "new"
            ctx.record("hypothesis", f"{h.kind} ({h.category}) {state} severity {h.severity:.2f}")
        for h in self.tracker.hypotheses.values():
            if h.kind in self.alarms_raised and (h.dropped or h.misses > 0):
                self.alarms_raised.discard(h.kind)  # the evidence went away: re-arm
        for h in self.tracker.active():
            test = self.tests.get(h.kind)
            level = getattr(test, "alarm", None)
            if (level is None or level is False or h.kind in self.alarms_raised or h.severity < float(level)
                    or h.misses > 0 or h.t_last < ctx.t_s  # alarm on fresh evidence only
                    or (getattr(test, "alarm_needs_verified", False) and not h.verified)
                    or h.windows < getattr(test, "alarm_windows", 1)):
                continue
            if self.remedies is not None and h.kind not in self.remedies and h.category not in self.remedies:
                continue  # interrupt only when the pool has a strategy for it
            if self.alarm is None:
                self.alarm = h.kind
            self._alarming.add(h.kind)
        if self.alarm is not None and self.tracker.get(self.alarm) is None:
            self.alarm = None  # dropped meanwhile
        return changed

    # ------------------------------------------------------------------ queries for guards
    def matching(self, category: str | None, kinds: list[str], min_severity: float) -> Any:
        """The most severe active hypothesis that fits, or None."""
        best = None
        for h in self.tracker.active():
            if category and h.category != category:
                continue
            if kinds and h.kind not in kinds:
                continue
            if h.severity < min_severity:
                continue
            if best is None or h.severity > best.severity:
                best = h
        return best

    def take_alarm(self) -> str | None:
        """The alarm, consumed: every hypothesis alarming now is marked raised (re-armed when
        its evidence goes away)."""
        kind, self.alarm = self.alarm, None
        if kind is not None:
            self.alarms_raised.update(self._alarming)
        self._alarming.clear()
        return kind

    def downlinked(self, request: dict[str, Any]) -> Any:
        """What went down with ``request`` (its ``downlink`` number; None when nothing did)."""
        number = request.get("downlink")
        return None if number is None else self.downlinks.get(int(number))

    # ------------------------------------------------------------------ driving
    def shape_command(self, left: float, right: float, vmax: float) -> tuple[float, float]:
        """Apply speed adaptation and track-speed compensation to a command."""
        a = self.adapt
        left, right = left * a.speed_scale, right * a.speed_scale
        if a.track_factors is not None:
            fl, fr = (max(f, 0.2) for f in a.track_factors)
            left, right = left / fl, right / fr
            peak = max(abs(left), abs(right))
            if peak > vmax > 0:
                left, right = left * vmax / peak, right * vmax / peak
        return left, right

    def control_pose(self, fix: Any) -> tuple[float, float, float]:
        """The pose the trajectory control acts on: the fix, or with tendency supervision the
        pose the predicted drift will carry the rover to within the horizon."""
        h = self.adapt.tendency_horizon_s
        if h <= 0 or self.predictor.last_window is None:
            return fix.x, fix.y, fix.yaw
        dx, dy = self.predictor.last_window.drift_xy_m_s
        return fix.x + dx * h, fix.y + dy * h, fix.yaw

    def correct_fix(self, fix: Any) -> Any:
        """Undo a known rotation of the fixes about the Imaging Head."""
        rot = self.adapt.fix_rotation_rad
        if rot == 0.0 or not fix.ok:
            return fix
        return rotate_fix(fix, rot, self.predictor.ih)

    def summary(self) -> list[dict[str, Any]]:
        return [h.as_dict() for h in self.tracker.hypotheses.values()]


def rotate_fix(fix: Any, angle: float, centre: tuple[float, float]) -> Any:
    """The fix rotated by ``angle`` about the vertical axis through ``centre`` (yaw included)."""
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = fix.x - centre[0], fix.y - centre[1]
    return dataclasses.replace(fix, x=centre[0] + c * dx - s * dy, y=centre[1] + s * dx + c * dy,
                               yaw=(fix.yaw + angle + math.pi) % (2 * math.pi) - math.pi)


def position_sigma(fix: Any) -> float | None:
    """A fix's horizontal position sigma (m) from its covariance (the larger axis), or None."""
    cov = getattr(fix, "covariance", None)
    if cov is None:
        return None
    c = np.asarray(cov, float)[:2, :2]
    if not np.all(np.isfinite(c)):
        return None
    return float(math.sqrt(max(0.0, float(np.linalg.eigvalsh(c)[-1]))))
