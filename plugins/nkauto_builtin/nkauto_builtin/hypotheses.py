"""The built-in fault hypotheses (seed §6.3 categories), registered through
``nkauto_register_hypotheses`` exactly as a plugin adds its own.

Each test reads one window of the predictor-corrector (:class:`nkauto.api.WindowFeatures`)
and returns :class:`nkauto.api.Evidence` (present or not, severity, estimate) or None when the
window cannot tell. Severities use the propagation law where a tendency is involved
(:func:`nkauto.api.propagated_severity`): the cross-track error the fault alone would cause
over the trajectory control's 0.3 m look-ahead, in units of the off-track margin.
"""
from __future__ import annotations

import math

from nkauto.api import Build, Evidence, Registrar, propagated_severity

LOOKAHEAD_M = 0.3


def _moved_enough(w) -> bool:
    """The window saw the rover move between fixes often enough for the motion tests: 4 times in
    a window of fixes at every step, once in a window of sparse fixes (the real chain's, one
    every several seconds: the estimates they read accumulate over windows)."""
    return w.moving >= (1 if w.sparse else 4)


class _Test:
    """Base of the built-in hypothesis tests (the factory passes a Build, which they ignore)."""

    category = "unpredictable"
    #: severity at which the hypothesis interrupts the driving leaves (ISC event ``discrepancy``);
    #: None: never (the leaves' own events - off_track, no_progress, lost - call the pool)
    alarm: float | None = None
    alarm_needs_verified = False
    alarm_windows = 1  # consecutive windows of evidence before the alarm

    def __init__(self, build: Build | None = None):
        pass

    def evaluate(self, w, ctx):  # pragma: no cover - abstract
        raise NotImplementedError


class TrackAsymmetry(_Test):
    """Systematic device error: one track delivers less than the other (least-squares factors)."""

    category = "systematic"
    alarm = 0.5  # once verified: compensate before the asymmetry costs more time or the track
    alarm_needs_verified = True

    def evaluate(self, w, ctx):
        if not _moved_enough(w) or w.information < 1.0:
            return None
        fl, fr = w.fl, w.fr
        comp = ctx.isc.adapt.track_factors
        if comp is not None:  # what is left after the compensation
            fl, fr = fl / max(comp[0], 0.2), fr / max(comp[1], 0.2)
        hi = max(fl, fr, 1e-6)
        asym = abs(fl - fr) / hi
        sev = propagated_severity(LOOKAHEAD_M, w.speed_m_s, ctx.control.off_track_margin_m,
                                  omega_err=(fr - fl) * w.speed_m_s / ctx.rover.track_separation_m)
        return Evidence(asym > 0.2, sev, {"fl": w.fl, "fr": w.fr, "asymmetry": asym})


class Slip(_Test):
    """Unmodelled property: slip between tracks and soil (both tracks slow alike) or a sideways
    slide (lateral drift), worst while turning or on a side slope."""

    category = "unmodelled"

    def evaluate(self, w, ctx):
        if not _moved_enough(w):
            return None
        lateral = abs(w.lateral_m_s)
        slide = lateral > 0.12 * w.speed_m_s
        if _bogging(w) < 0.6:
            return None  # a bogged-down rover tells nothing about slip
        slow = w.slip > 0.35 and w.asymmetry < 0.25 and w.along_ratio > 0.15
        sev = max(w.slip / 0.5, propagated_severity(LOOKAHEAD_M, w.speed_m_s, ctx.control.off_track_margin_m,
                                                    v_lat=lateral))
        return Evidence(slide or slow, sev, {"slip": w.slip, "lateral_m_s": w.lateral_m_s})


def _bogging(w) -> float:
    """Mean progress ratio (achieved / expected travel, over 10 steps) of the last 8 steps;
    1 while there is no evidence."""
    hist = w.ratio_history
    if len(hist) < 8:
        return 1.0
    return sum(hist[-8:]) / 8


class Sinkage(_Test):
    """Unpredictable event: the rover digs itself into soft soil - the progress ratio fades.
    The fixes cannot tell it from the cab on a rock: both are candidates while the rover bogs
    down, and the strategies' attempts decide (a hypothesis whose strategy did not help is
    dropped). Evidence: the ratio of the last 4 steps below 0.6 and below 0.75 x the 12 before
    (fading - a steady slowdown is slip). Severity: 1 when the ratio is down to 0.5; at 1 the
    predictor stops the rover (alarm) before it is dug in beyond recovery."""

    alarm = 1.0
    alarm_windows = 2  # one noisy window is not enough

    def evaluate(self, w, ctx):
        hist = w.ratio_history
        if w.ratios_added == 0 or len(hist) < 12:
            return None
        if abs(w.lateral_m_s) > 0.12 * w.speed_m_s:
            return None  # sliding sideways: slip on a slope, not digging in
        if ctx.isc.adapt.tendency_horizon_s > 0 and ctx.isc.tracker.get("slip") is not None:
            return None  # the slowdown is explained by the slip under supervision
        now, before = sum(hist[-4:]) / 4, sum(hist[-16:-4]) / len(hist[-16:-4])
        fading = now < 0.75 * before or now < 0.2  # a steady slowdown is slip, not digging in
        sev = max(0.0, (1.0 - now) / 0.5)
        return Evidence(fading and now < 0.6, sev, {"progress_ratio": now, "before": before})


class CabOnRock(Sinkage):
    """Unpredictable event: the payload cab sits on a rock or hard soil (see :class:`Sinkage`)."""


class _Status(_Test):
    """Evidence from the statuses of unusable fixes (what the localiser says went wrong)."""

    category = "measurement"
    words: tuple[str, ...] = ()

    def evaluate(self, w, ctx):
        hits = sum(n for status, n in w.statuses.items() if any(word in status for word in self.words))
        if hits:
            return Evidence(True, min(2.0, hits / max(w.steps, 1) * 2.0), {"fixes_lost": hits})
        return Evidence(False) if w.fixes >= 3 else None


class MarkerLoss(_Status):
    """Measurement: too few active markers seen (a dead LED, a marker hidden)."""

    words = ("markers",)


class Illumination(_Status):
    """Measurement: the markers drown in changing illumination part of the time."""

    words = ("illumination", "saturated", "too dark")


class LocaliserDropout(_Status):
    """Measurement: the Imaging Head or its processing delivers nothing."""

    words = ("dropout",)


class FixOutliers(_Test):
    """Measurement: gross outliers among the fixes (Imaging Head vibration), told from real
    motion because the next fix agrees with the prediction again."""

    category = "measurement"

    def evaluate(self, w, ctx):
        if w.suspects and not w.outliers and w.fixes < 3:
            return Evidence(True, 1.0, {"outliers": 0, "suspect": True})  # a gross fix, undecided yet
        if w.fixes < 3:
            return None
        n = w.outliers + w.suspects
        return Evidence(n > 0, min(2.0, n / w.fixes * 5.0), {"outliers": w.outliers, "suspects": w.suspects})


class PtuOffset(_Test):
    """Systematic device error with a risky ambiguity: the fixes jumped and stayed, by a rotation
    about the Imaging Head with the yaw turned by the same angle - a PTU offset, or did the rover
    really move? Raises an alarm (stop now); the operator decides."""

    category = "systematic"
    alarm = 1.0

    def evaluate(self, w, ctx):
        for jump in w.jumps:
            consistent = abs(jump["dyaw_rad"] - jump["angle_rad"]) < math.radians(1.5)
            tangential = abs(jump["dr_m"]) < 0.35 * jump["size_m"] + 0.01
            if consistent and tangential:
                sev = jump["size_m"] / max(ctx.control.tolerance_m, 1e-3)
                return Evidence(True, sev, {"angle_rad": jump["angle_rad"], "size_m": jump["size_m"]})
        return None


class PluginFaultTest(_Test):
    """Measurement chain: a plugin (the localiser) raised during this window."""

    category = "measurement"

    def evaluate(self, w, ctx):
        if w.plugin_errors:
            return Evidence(True, 1.0, {"errors": w.plugin_errors})
        return Evidence(False) if w.fixes >= 3 else None


class TipRisk(_Test):
    """Unpredictable event: the rover tilts towards its tip-over limit (roll or pitch from the
    inclinometer beyond ``WARN`` of the rover's tip limit). Raises an alarm at once: the driving
    leaves stop before the rover tips, and the pool backs it off the slope."""

    category = "unpredictable"
    alarm = 1.0
    WARN = 0.8  # share of the tip limit at which to stop

    def evaluate(self, w, ctx):
        if not math.isfinite(w.tilt_rad):
            return None
        warn = self.WARN * ctx.mission.world.rover.tip_limit_rad
        severity = w.tilt_rad / warn
        if severity >= 1.0:
            return Evidence(True, severity, {"tilt_deg": math.degrees(w.tilt_rad),
                                             "warn_deg": math.degrees(warn)})
        return Evidence(False) if ctx.isc.tracker.get("tip_risk") is not None else None


BUILTIN = {
    "track_asymmetry": TrackAsymmetry, "slip": Slip, "sinkage": Sinkage, "cab_on_rock": CabOnRock,
    "marker_loss": MarkerLoss, "illumination": Illumination, "localiser_dropout": LocaliserDropout,
    "fix_outliers": FixOutliers, "ptu_offset": PtuOffset, "plugin_fault": PluginFaultTest,
    "tip_risk": TipRisk,
}


def register(registry: Registrar) -> None:
    for name, cls in BUILTIN.items():
        assert cls.__doc__ is not None  # every built-in hypothesis has one
        registry.add(name, cls, doc=cls.__doc__.strip().splitlines()[0])
