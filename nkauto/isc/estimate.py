"""Least-squares estimation of the track factors from commands and measured motion.

Per control step ``i`` with commands ``(l_i, r_i)`` over ``dt_i`` the measured along-track motion
and heading change are linear in the factors::

    along_i = dt_i (fl l_i + fr r_i) / 2          dyaw_i = dt_i (fr r_i - fl l_i) / b

so the factors follow from (weighted) linear least squares. :class:`TrackFactorEstimator`
keeps the normal equations with exponential forgetting, O(1) per step.
"""
from __future__ import annotations

import numpy as np


def design_rows(left: float, right: float, dt: float, b: float) -> np.ndarray:
    """The two rows (along, dyaw) of the design matrix for one step."""
    return np.array([[0.5 * dt * left, 0.5 * dt * right], [-dt * left / b, dt * right / b]])


def fit_track_factors(commands: np.ndarray, motion: np.ndarray, dt: np.ndarray | float, b: float,
                      sigma_along: float = 1.0, sigma_yaw: float = 1.0) -> np.ndarray:
    """Factors ``[fl, fr]`` from ``commands`` (N, 2) = (left, right) and measured ``motion``
    (N, 2) = (along, dyaw) per step of ``dt`` seconds (weighted least squares)."""
    commands = np.asarray(commands, dtype=float)
    motion = np.asarray(motion, dtype=float)
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (len(commands),))
    l, r = commands[:, 0], commands[:, 1]
    rows_a = np.column_stack([0.5 * dt * l, 0.5 * dt * r]) / sigma_along
    rows_w = np.column_stack([-dt * l / b, dt * r / b]) / sigma_yaw
    a = np.vstack([rows_a, rows_w])
    y = np.concatenate([motion[:, 0] / sigma_along, motion[:, 1] / sigma_yaw])
    return np.linalg.lstsq(a, y, rcond=None)[0]


class TrackFactorEstimator:
    """Recursive weighted least squares of ``[fl, fr]`` with forgetting factor ``lam``.

    A weak prior pulls the estimate to ``[1, 1]`` while the data do not tell (standing still).
    """

    def __init__(self, b: float, sigma_along: float, sigma_yaw: float, lam: float = 0.97,
                 prior_weight: float = 1e-3):
        self.b, self.lam = b, lam
        self.wa, self.wy = 1.0 / sigma_along ** 2, 1.0 / sigma_yaw ** 2
        self.prior = prior_weight
        self.ata = np.zeros((2, 2))
        self.aty = np.zeros(2)
        self.n = 0
        self._cached: tuple[float, float] | None = (1.0, 1.0)

    def update(self, left: float, right: float, dt: float, along: float, dyaw: float) -> None:
        ra0, ra1 = 0.5 * dt * left, 0.5 * dt * right
        rw0, rw1 = -dt * left / self.b, dt * right / self.b
        lam, wa, wy = self.lam, self.wa, self.wy
        m = self.ata
        m *= lam
        m[0, 0] += wa * ra0 * ra0 + wy * rw0 * rw0
        m[0, 1] += wa * ra0 * ra1 + wy * rw0 * rw1
        m[1, 1] += wa * ra1 * ra1 + wy * rw1 * rw1
        m[1, 0] = m[0, 1]
        self.aty *= lam
        self.aty[0] += wa * ra0 * along + wy * rw0 * dyaw
        self.aty[1] += wa * ra1 * along + wy * rw1 * dyaw
        self.n += 1
        self._cached = None

    def information(self) -> float:
        """Smallest eigenvalue of the normal matrix: how well the factors are determined."""
        return float(np.linalg.eigvalsh(self.ata)[0])

    def factors(self) -> tuple[float, float]:
        if self._cached is not None:
            return self._cached
        m = self.ata.tolist()
        y0, y1 = self.aty.tolist()
        scale = max(m[0][0] + m[1][1], 1e-12) * self.prior
        a, b, d = m[0][0] + scale, m[0][1], m[1][1] + scale
        y0, y1 = y0 + scale, y1 + scale
        det = a * d - b * b
        self._cached = ((d * y0 - b * y1) / det, (a * y1 - b * y0) / det)
        return self._cached
