"""What a plugin's return value must be, per role and entry point: types, shapes, finiteness.

Each check takes the value returned and says what is wrong with it (None: nothing). The run's
containment (:class:`nkauto.host.watchdog.Watchdog`) turns a problem into a PluginFault of the
plugin that returned it, so that the core never fails later on a plugin's bad data (and blames
the wrong plugin for it).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from numbers import Real
from typing import Any

import numpy as np

from nkauto.isc.hypotheses import Evidence
from nkauto.types import Fix, PathPlan


def _real(value: Any) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def _finite(value: Any) -> bool:
    return _real(value) and math.isfinite(float(value))


def check_fix(fix: Any) -> str | None:
    """A localiser's ``fix``: a Fix; when ``ok``, finite x, y and yaw and a finite 3x3 covariance
    (or none) whose diagonal is not negative; a finite ``t_s``, ``next_fix_s`` and ``systematic_m``."""
    if not isinstance(fix, Fix):
        return f"expected a Fix, got {type(fix).__name__}"
    if not _finite(fix.t_s):
        return f"Fix with t_s {fix.t_s!r}"
    if not isinstance(fix.ok, (bool, np.bool_)):
        return f"Fix with ok {fix.ok!r} (not a bool)"
    for name in ("next_fix_s", "systematic_m"):
        value = getattr(fix, name)
        if not (value is None and name == "next_fix_s") and (not _finite(value) or value < 0):
            return f"Fix with {name} {value!r}"
    if not fix.ok:
        return None
    for name in ("x", "y", "yaw"):
        value = getattr(fix, name)
        if not _finite(value):
            return f"Fix (ok) with {name} {value!r}"
    if fix.covariance is not None:
        try:
            cov = np.asarray(fix.covariance, dtype=float)
        except (TypeError, ValueError):
            return f"Fix with a covariance that is no array of numbers ({type(fix.covariance).__name__})"
        if cov.shape != (3, 3):
            return f"Fix with a covariance of shape {cov.shape}, not (3, 3)"
        if not np.all(np.isfinite(cov)):
            return "Fix with a covariance that is not finite (NaN or inf)"
        if np.any(np.diag(cov) < 0):
            return "Fix with a negative variance in its covariance"
    return None


def check_plan(plan: Any) -> str | None:
    """A planner's ``plan``: a PathPlan; when ``ok``, at least one waypoint, each (x, y, heading)
    finite, and a cost that is a number (not NaN)."""
    if not isinstance(plan, PathPlan):
        return f"expected a PathPlan, got {type(plan).__name__}"
    if not isinstance(plan.status, str):
        return f"PathPlan with status {plan.status!r} (not a string)"
    if plan.status != "ok":
        return None
    try:
        points = np.asarray(plan.waypoints, dtype=float)
    except (TypeError, ValueError):
        return "PathPlan whose waypoints are not (x, y, heading) numbers"
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        return f"PathPlan (ok) whose waypoints have shape {points.shape}, not (N >= 1, 3)"
    if not np.all(np.isfinite(points)):
        return "PathPlan (ok) with a waypoint that is not finite (NaN or inf)"
    if not _real(plan.cost) or math.isnan(float(plan.cost)):
        return f"PathPlan with cost {plan.cost!r}"
    return None


def check_evidence(evidence: Any) -> str | None:
    """A hypothesis' ``evaluate``: None (the window cannot tell) or Evidence with a bool
    ``present``, a finite severity of at least 0 and a dict estimate."""
    if evidence is None:
        return None
    if not isinstance(evidence, Evidence):
        return f"expected Evidence or None, got {type(evidence).__name__}"
    if not isinstance(evidence.present, (bool, np.bool_)):
        return f"Evidence with present {evidence.present!r} (not a bool)"
    if not _finite(evidence.severity) or evidence.severity < 0:
        return f"Evidence with severity {evidence.severity!r}"
    if not isinstance(evidence.estimate, dict):
        return f"Evidence with estimate {type(evidence.estimate).__name__} (not a dict)"
    return None


def check_text(value: Any) -> str | None:
    """A fault's ``describe``: a string."""
    return None if isinstance(value, str) else f"expected a str, got {type(value).__name__}"


def check_optional_text(value: Any) -> str | None:
    """A fault's ``effect``: a string or None."""
    return None if value is None or isinstance(value, str) else f"expected a str or None, got {type(value).__name__}"


def check_part(value: Any) -> str | None:
    """A fault's ``wrap``: the part (or a wrapper of it), not None."""
    return "returned None instead of the part (or a wrapper of it)" if value is None else None


def check_status(value: Any) -> str | None:
    """A rover's ``status``: a dict (its keys are read with defaults)."""
    return None if isinstance(value, dict) else f"expected a dict, got {type(value).__name__}"


def check_ground_truth(value: Any) -> str | None:
    """A rover's ``ground_truth``: None (no truth) or a pose with finite x, y and yaw."""
    if value is None:
        return None
    for name in ("x", "y", "yaw"):
        if not _finite(getattr(value, name, None)):
            return f"ground truth with {name} {getattr(value, name, None)!r}"
    return None


#: (role, entry point) -> its check
RETURN_CHECKS: dict[tuple[str, str], Callable[[Any], str | None]] = {
    ("localiser", "fix"): check_fix,
    ("planner", "plan"): check_plan,
    ("hypothesis", "evaluate"): check_evidence,
    ("fault", "describe"): check_text,
    ("fault", "effect"): check_optional_text,
    ("fault", "wrap"): check_part,
    ("rover", "status"): check_status,
    ("rover", "ground_truth"): check_ground_truth,
}
