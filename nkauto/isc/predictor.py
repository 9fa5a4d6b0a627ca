"""The model-based predictor-corrector (seed §6.2).

Fed once per control step with the command that was applied and the fix that followed, it

1. predicts the pose from the previous pose and the command with the current model
   (estimated track factors and lateral drift);
2. compares the prediction with the fix (body-frame residual) and flags gross residuals;
3. tells a gross *outlier* (the next fix agrees with the prediction again) from a
   persistent *jump* of the fixes (they agree with each other, not with the motion): a jump
   that is a rotation about the Imaging Head, yaw included, is what a PTU offset looks like;
4. corrects the model: recursive least squares of the track factors, filtered drift;
5. closes a *window* every ``window`` steps (or on demand, when an ISC event needs a
   classification now) and hands its :class:`WindowFeatures` to the hypothesis tests.

Everything is O(1) per step: a few dozen float operations and a 2 x 2 solve per window.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

from nkauto.isc.estimate import TrackFactorEstimator
from nkauto.isc.model import body_motion, body_residual, predict_pose, wrap


@dataclass
class WindowFeatures:
    """What one window of observations shows (the hypothesis tests read these)."""

    t_s: float
    steps: int = 0  # control steps in the window
    fixes: int = 0  # usable fixes
    missing: int = 0  # steps without a usable fix
    statuses: Counter = field(default_factory=Counter)  # statuses of the unusable fixes
    moving: int = 0  # steps with a non-zero command and a fix before and after
    turning: int = 0  # of those, steps turning on the spot
    fl: float = 1.0
    fr: float = 1.0
    information: float = 0.0  # how well the factors are determined
    along_ratio: float = 1.0  # achieved / commanded along-track motion in the window
    lateral_m_s: float = 0.0  # filtered sideways drift (body frame, + left)
    drift_xy_m_s: tuple[float, float] = (0.0, 0.0)  # the same in the world frame
    outliers: int = 0  # gross residuals that the next fix contradicted
    suspects: int = 0  # gross residuals not yet decided when the window closed
    jumps: list[dict[str, float]] = field(default_factory=list)  # persistent jumps of the fixes
    ratio_history: list[float] = field(default_factory=list)  # along ratio per moving step, oldest first
    ratios_added: int = 0  # of those, new in this window
    plugin_errors: int = 0
    speed_m_s: float = 0.0
    yaw_rate_err: float = 0.0  # heading-rate error implied by the factors at full speed (rad/s)
    # attitude (the degrees of freedom the trajectory control does not act on, seed 6.4)
    roll_rad: float = float("nan")  # the latest roll and pitch (inclinometer), NaN without any
    pitch_rad: float = float("nan")
    tilt_rad: float = float("nan")  # the largest of |roll| and |pitch| during the window

    @property
    def sparse(self) -> bool:
        """Fixes were asked for on only some of the window's steps: the real chain takes one every
        several seconds while driving and dead-reckons between (a test double, every step)."""
        return self.fixes + self.missing < self.steps

    @property
    def asymmetry(self) -> float:
        hi = max(self.fl, self.fr)
        return abs(self.fl - self.fr) / hi if hi > 1e-6 else 0.0

    @property
    def slip(self) -> float:
        return max(0.0, 1.0 - 0.5 * (self.fl + self.fr))


#: the expected travel over a progress-ratio window must exceed this many sigmas of the
#: difference of two fixes, or the ratio is not taken (it would be the fixes' noise)
RATIO_MIN_SNR = 3.0


class Predictor:
    """See the module docstring. ``b``: track separation (m); ``sigma_m``/``sigma_rad``: fix noise;
    ``ih_xy``: the Imaging Head's position (for the jump test)."""

    def __init__(self, b: float, vmax: float, sigma_m: float = 0.005, sigma_rad: float = 0.005,
                 ih_xy: tuple[float, float] = (0.0, 0.0), window: int = 5, gross_sigma: float = 8.0):
        self.b, self.vmax = b, vmax
        self.sigma_m, self.sigma_rad = max(sigma_m, 1e-4), max(sigma_rad, 1e-4)
        self._fix_sigma = self.sigma_m  # the latest fix's position sigma (at least sigma_m)
        self.ih = ih_xy
        self.window = window
        self.gross = gross_sigma
        self.rls = TrackFactorEstimator(b, math.sqrt(2) * self.sigma_m, math.sqrt(2) * self.sigma_rad)
        self.pose: tuple[float, float, float] | None = None  # last accepted pose (fix or prediction)
        self.t_pose = 0.0
        self.cmd = (0.0, 0.0)
        self.t_cmd = 0.0
        self.lateral = 0.0  # filtered lateral drift, m/s body frame
        self.gate = False  # reject gross outliers (replace them by the prediction)
        # a gross fix awaiting a verdict, and the prediction it was compared with
        self._suspect: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
        self._ratios: deque[float] = deque(maxlen=240)
        self._track: deque[tuple[float, float, float]] = deque(maxlen=11)  # (commanded travel, x, y)
        self._cum_cmd = 0.0
        self._win = WindowFeatures(0.0)
        self._cmd_along = 0.0
        self._got_along = 0.0
        self.windows: list[WindowFeatures] = []
        self.last_window: WindowFeatures | None = None
        self.fixes_rejected = 0
        self._rejected_in_row = 0
        self._moved = False  # a motion command since the last accepted pose (standing still predicts well)

    # ------------------------------------------------------------------ inputs
    def command(self, t: float, left: float, right: float) -> None:
        """The track command now in force (from ``t``)."""
        self.cmd, self.t_cmd = (left, right), t
        if abs(left) + abs(right) > 1e-9:
            self._moved = True

    def attitude(self, roll: float, pitch: float) -> None:
        """The rover's roll and pitch now (inclinometer, rad)."""
        w = self._win
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            return
        w.roll_rad, w.pitch_rad = roll, pitch
        tilt = max(abs(roll), abs(pitch))
        w.tilt_rad = tilt if not math.isfinite(w.tilt_rad) else max(w.tilt_rad, tilt)

    def factors(self) -> tuple[float, float]:
        return self.rls.factors()

    def predict(self, t: float) -> tuple[float, float, float] | None:
        """The pose predicted for time ``t`` from the last accepted pose and the command."""
        if self.pose is None:
            return None
        return self._predict_from(self.pose, t)

    def _predict_from(self, pose: tuple[float, float, float], t: float) -> tuple[float, float, float]:
        return self.carry(pose, t - self.t_pose, self.cmd)

    def carry(self, pose: tuple[float, float, float], dt: float, cmd: tuple[float, float]
              ) -> tuple[float, float, float]:
        """``pose`` carried ``dt`` seconds forward under the track command ``cmd`` with the
        current model (estimated track factors and drift): a prediction, or dead reckoning."""
        fl, fr = self.factors()
        fl, fr = min(max(fl, 0.0), 1.2), min(max(fr, 0.0), 1.2)
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        drift = (-s * self.lateral, c * self.lateral)
        return predict_pose(x, y, yaw, cmd[0], cmd[1], dt, self.b, fl, fr, drift)

    def step_without_fix(self) -> None:
        """A control step on dead reckoning (no fix was asked for): it counts towards the
        window, so that windows close at the same pace, but neither as a fix nor as a missing one."""
        self._win.steps += 1

    def observe(self, t: float, pose: tuple[float, float, float] | None, status: str = "ok",
                sigma_m: float | None = None) -> tuple[str, tuple[float, float, float] | None]:
        """A fix (``pose`` None: no usable fix, ``status`` says why); ``sigma_m``: its own
        position sigma when the localiser gives one (far fixes are noisier than the predictor's
        nominal ``sigma_m``). Returns (verdict, pose to use): verdict "ok", "first", "outlier"
        (rejected when gating: the prediction is returned instead), "suspect" (gross, not yet
        decided) or "missing"."""
        self._fix_sigma = max(self.sigma_m, sigma_m) if sigma_m is not None and math.isfinite(sigma_m) \
            else self.sigma_m
        w = self._win
        w.steps += 1
        if pose is None:
            w.missing += 1
            w.statuses[status] += 1
            return "missing", None
        w.fixes += 1
        if self.pose is None or (t - self.t_pose > 30.0 and self._moved):  # too long a prediction
            self._accept(t, pose, None)
            return "first", pose
        pred = self._predict_from(self.pose, t)
        res = body_residual(pred, pose, pred[2])
        gross = (math.hypot(res[0], res[1]) > self.gross * self._fix_sigma + 0.002 * (t - self.t_pose)
                 or abs(res[2]) > self.gross * self.sigma_rad + 0.01)
        if self._suspect is not None:
            (sx, spred), self._suspect = self._suspect, None
            # does this fix agree with the suspect one (a jump) or with the prediction (an outlier)?
            agree_suspect = math.hypot(pose[0] - sx[0], pose[1] - sx[1]) < max(
                0.5 * math.hypot(sx[0] - spred[0], sx[1] - spred[1]), 6 * self.sigma_m)
            w.suspects = max(0, w.suspects - 1)  # decided now
            if agree_suspect and gross:
                w.jumps.append(self._jump(spred, sx))
                self._accept(t, pose, None, learn=False)  # the fixes moved: follow them (a strategy decides)
                return "ok", pose
            if not gross:
                w.outliers += 1
        if gross:
            if self.gate and self._rejected_in_row < 3:
                self._rejected_in_row += 1
                self.fixes_rejected += 1
                w.outliers += 1
                self.pose, self.t_pose, self._moved = pred, t, False
                return "outlier", pred
            if self._rejected_in_row >= 3:  # the prediction, not the fixes, went astray: follow them
                self._rejected_in_row = 0
                self._accept(t, pose, None, learn=False)
                return "ok", pose
            self._suspect = (pose, pred)
            w.suspects += 1
            return "suspect", pose
        self._rejected_in_row = 0
        self._accept(t, pose, pred)
        return "ok", pose

    def _jump(self, pred: tuple[float, float, float], meas: tuple[float, float, float]) -> dict[str, float]:
        """A persistent jump: the rotation about the Imaging Head that maps pred to meas."""
        a0 = math.atan2(pred[1] - self.ih[1], pred[0] - self.ih[0])
        a1 = math.atan2(meas[1] - self.ih[1], meas[0] - self.ih[0])
        r0 = math.hypot(pred[0] - self.ih[0], pred[1] - self.ih[1])
        r1 = math.hypot(meas[0] - self.ih[0], meas[1] - self.ih[1])
        return {"angle_rad": wrap(a1 - a0), "dyaw_rad": wrap(meas[2] - pred[2]), "dr_m": r1 - r0,
                "size_m": math.hypot(meas[0] - pred[0], meas[1] - pred[1]), "range_m": r0}

    def _accept(self, t: float, pose: tuple[float, float, float], pred: Any, learn: bool = True) -> None:
        prev, dt = self.pose, t - self.t_pose
        left, right = self.cmd
        if learn and prev is not None and dt > 0 and (abs(left) + abs(right)) > 1e-9:
            along, cross, dyaw = body_motion(prev, pose)
            if left * right > 0:  # translating (or on an arc): turning on the spot scrubs, another model
                self.rls.update(left, right, dt, along, dyaw)
            w = self._win
            w.moving += 1
            if left * right < 0:
                w.turning += 1
            cmd_along = 0.5 * (left + right) * dt
            if abs(cmd_along) > 0.2 * self.vmax * dt:
                # expected travel: the command through the learnt asymmetry only (both factors
                # scaled so the better track is 1) - a common slowdown (sinkage) stays visible
                fl, fr = self.rls.factors()
                fl, fr = min(max(fl, 0.05), 1.5), min(max(fr, 0.05), 1.5)
                top = max(fl, fr)
                expected = 0.5 * (fl * left + fr * right) / top * dt
                if abs(expected) < 0.2 * self.vmax * dt:
                    expected = cmd_along
                # progress ratio over the last 10 translating steps (fix noise averaged out)
                self._cum_cmd += abs(expected)
                self._track.append((self._cum_cmd, pose[0], pose[1]))
                c0, x0, y0 = self._track[0]
                # fixes noisier than the nominal sigma the tests are tuned for (far out): a ratio
                # only where the expected travel is well above the two fixes' noise, or a rover
                # slowing down at its site reads as one digging in
                noisy = self._fix_sigma > self.sigma_m
                if len(self._track) >= 6 and (not noisy or
                                              self._cum_cmd - c0 >= RATIO_MIN_SNR * math.sqrt(2) * self._fix_sigma):
                    got = math.hypot(pose[0] - x0, pose[1] - y0)
                    self._ratios.append(min(got / max(self._cum_cmd - c0, 1e-9), 2.0))
                    self._win.ratios_added += 1
                self._cmd_along += abs(cmd_along)
                self._got_along += along * math.copysign(1.0, cmd_along)
                # lateral drift filtered over ~20 steps (translating only)
                self.lateral += 0.05 * (cross / dt - self.lateral)
        self.pose, self.t_pose, self._moved = pose, t, False

    # ------------------------------------------------------------------ windows
    def due(self) -> bool:
        return self._win.steps >= self.window

    def close_window(self, t: float, plugin_errors: int = 0) -> WindowFeatures:
        w = self._win
        w.t_s = t
        fl, fr = self.factors()
        w.fl, w.fr = fl, fr
        w.information = self.rls.information()
        w.along_ratio = self._got_along / self._cmd_along if self._cmd_along > 0 else 1.0
        w.lateral_m_s = self.lateral
        if self.pose is not None:
            c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
            w.drift_xy_m_s = (-s * self.lateral, c * self.lateral)
        w.ratio_history = list(self._ratios)
        w.plugin_errors = plugin_errors
        w.speed_m_s = self.vmax
        w.yaw_rate_err = (fr - fl) * self.vmax / self.b
        self.last_window = w
        self.windows.append(w)
        if len(self.windows) > 50:
            del self.windows[:-50]
        self._win = WindowFeatures(t)
        self._cmd_along = self._got_along = 0.0
        return w

    def clear_progress(self) -> None:
        """Forget the progress history (a strategy changed the situation: backed off, re-routed)."""
        self._ratios.clear()
        self._track.clear()

    def reset_motion_model(self) -> None:
        """Forget the learnt factors and drift (after a strategy changed the situation)."""
        self.rls = TrackFactorEstimator(self.b, self.rls.wa ** -0.5, self.rls.wy ** -0.5)
        self.lateral = 0.0
        self._ratios.clear()
        self._track.clear()

    def rebase(self, t: float, pose: tuple[float, float, float]) -> None:
        """Take ``pose`` as the state now (e.g. after a correction of the fixes)."""
        self.pose, self.t_pose, self._moved = pose, t, False
        self._suspect = None
