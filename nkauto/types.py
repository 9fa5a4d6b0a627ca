"""Plain data exchanged between the tree, the plugins and the world (SI units, world frame)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Fix:
    """A localisation fix of the rover (OCS origin) in the world frame.

    ``ok`` False means no usable pose: ``status`` says why ("no markers", "dropout", ...).
    """

    t_s: float
    x: float = float("nan")
    y: float = float("nan")
    yaw: float = float("nan")
    ok: bool = True
    status: str = "ok"
    covariance: np.ndarray | None = None  # 3x3 over (x, y, yaw)
    source: str = ""


@dataclass
class PathPlan:
    """A path segment list (PSL): waypoints (x, y, heading_rad); segment i joins i and i+1."""

    waypoints: list[tuple[float, float, float]]
    status: str = "ok"
    cost: float = 0.0
    planner: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_segments(self) -> int:
        return max(0, len(self.waypoints) - 1)

    def segment(self, i: int) -> tuple[tuple[float, float], tuple[float, float]]:
        a, b = self.waypoints[i], self.waypoints[i + 1]
        return (a[0], a[1]), (b[0], b[1])

    @property
    def length_m(self) -> float:
        w = np.asarray([p[:2] for p in self.waypoints], dtype=float)
        return float(np.sum(np.hypot(*np.diff(w, axis=0).T))) if len(w) > 1 else 0.0


@dataclass
class IscEvent:
    """Something the piloting level could not handle; the ISC pool classifies and recovers."""

    kind: str  # off_track, no_progress, lost, plugin_error, tether, ...
    t_s: float
    x: float
    y: float
    severity: float = 1.0
    detail: str = ""
