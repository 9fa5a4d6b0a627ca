"""The tether laid on the ground between the lander's anchor and the rover.

It is a polyline: fixed points ``P[0]`` (the anchor) ... ``P[-1]`` plus a live segment from
``P[-1]`` to the rover. The rover pays tether out as it drives: when it is ``decimation_m`` from
``P[-1]`` its position becomes a new fixed point. When it drives back along the last laid segment
(within ``reel_lateral_m`` of it and at least ``reel_back_m`` behind its end) the reel takes the
last point in again. A new fixed segment that properly crosses an older, non-adjacent one is an
entanglement risk and is counted. The laid length is what the budget is compared against.
"""
from __future__ import annotations

import math

import numpy as np

from nkauto.sim.world.traction import outward, reel_in_due


class Tether:
    """Laid-tether polyline with pay-out, reel-in and crossing count."""

    _lx: float  # P[-1]
    _ly: float
    _px: float  # P[-2]
    _py: float

    def __init__(
        self,
        anchor: tuple[float, float],
        start: tuple[float, float],
        budget_m: float,
        decimation_m: float = 0.04,
        reel_back_m: float = 0.01,
        reel_lateral_m: float = 0.03,
    ):
        if not budget_m > 0:
            raise ValueError(f"tether budget must be > 0, got {budget_m}")
        if not (0 < reel_back_m < decimation_m):
            raise ValueError("need 0 < reel_back_m < decimation_m")
        self.budget_m = float(budget_m)
        self.decimation_m = float(decimation_m)
        self._dec2 = self.decimation_m**2
        self._reel_back = float(reel_back_m)
        self._reel_lat = float(reel_lateral_m)
        self._pts = np.zeros((256, 2))
        self._seg: list[float] = []  # length of fixed segment k = P[k] -> P[k+1]
        self._n = 0
        self._fixed = 0.0
        self.crossings = 0
        self._append(float(anchor[0]), float(anchor[1]), check=False)
        sx, sy = float(start[0]), float(start[1])
        if math.hypot(sx - anchor[0], sy - anchor[1]) > 1e-9:
            self._append(sx, sy, check=False)
        self._rx, self._ry = sx, sy
        self.laid_m = self._fixed + math.hypot(sx - self._lx, sy - self._ly)

    # -- geometry -----------------------------------------------------------------------------
    def _append(self, x: float, y: float, check: bool = True) -> None:
        n = self._n
        if check and n >= 3:
            self.crossings += self._count_crossings(x, y)
        if n == len(self._pts):
            self._pts = np.concatenate([self._pts, np.zeros_like(self._pts)])
        if n:
            seg = math.hypot(x - self._lx, y - self._ly)
            self._seg.append(seg)
            self._fixed += seg
            self._px, self._py = self._lx, self._ly  # P[-2]
        self._pts[n] = (x, y)
        self._n = n + 1
        self._lx, self._ly = x, y  # P[-1]

    def _pop(self) -> None:
        self._n -= 1
        self._fixed -= self._seg.pop()
        n = self._n
        self._lx, self._ly = float(self._pts[n - 1, 0]), float(self._pts[n - 1, 1])
        if n >= 2:
            self._px, self._py = float(self._pts[n - 2, 0]), float(self._pts[n - 2, 1])
        if not self._seg:
            self._fixed = 0.0  # no float residue once nothing is laid

    def _count_crossings(self, bx: float, by: float) -> int:
        """Proper crossings of segment P[-1] -> (bx, by) with fixed segments P[k]P[k+1], k <= n-3."""
        n = self._n
        p = self._pts[: n - 1]  # segments k = 0..n-3 use points 0..n-2
        a0, a1 = p[:-1], p[1:]
        ax, ay = self._lx, self._ly
        dx, dy = bx - ax, by - ay

        def side(px, py):
            return dx * (py - ay) - dy * (px - ax)

        s0 = side(a0[:, 0], a0[:, 1])
        s1 = side(a1[:, 0], a1[:, 1])
        ex = a1[:, 0] - a0[:, 0]
        ey = a1[:, 1] - a0[:, 1]
        t0 = ex * (ay - a0[:, 1]) - ey * (ax - a0[:, 0])
        t1 = ex * (by - a0[:, 1]) - ey * (bx - a0[:, 0])
        return int(np.count_nonzero((s0 * s1 < 0.0) & (t0 * t1 < 0.0)))

    # -- per step -----------------------------------------------------------------------------
    def update(self, x: float, y: float) -> None:
        """Follow the rover to (x, y): reel in on retrace, pay out past the decimation distance."""
        self._rx, self._ry = x, y
        while self._n >= 2:
            # Is the rover back on the last fixed segment P[-2] -> P[-1], behind its end?
            seg = self._seg[-1]
            if seg <= 0.0 or not reel_in_due(self._lx, self._ly, self._px, self._py, seg, self._reel_back,
                                             self._reel_lat, x, y):
                break
            self._pop()
        dx = x - self._lx
        dy = y - self._ly
        if dx * dx + dy * dy >= self._dec2:
            self._append(x, y)
            dx = dy = 0.0
        self.laid_m = self._fixed + math.sqrt(dx * dx + dy * dy)

    @property
    def budget_exceeded(self) -> bool:
        return self.laid_m >= self.budget_m

    def outward(self) -> tuple[float, float]:
        """Unit vector from the tether's last fixed point towards the rover (the pay-out direction)."""
        lx, ly, px, py, seg, n, _, _, rx, ry = self.mirror()
        return outward(rx, ry, lx, ly, px, py, n, seg)

    def mirror(self) -> tuple[float, float, float, float, float, float, float, float, float, float]:
        """What the world's velocity update keeps of the tether (:mod:`.traction`): P[-1], P[-2]
        (P[-1] again while there is only the anchor), the last fixed segment's length (0 without
        one), the number of points, the fixed length, the laid length, the rover's position."""
        px, py = (self._px, self._py) if self._n >= 2 else (self._lx, self._ly)
        seg = self._seg[-1] if self._seg else 0.0
        return (self._lx, self._ly, px, py, seg, float(self._n), self._fixed, self.laid_m, self._rx, self._ry)

    def polyline(self) -> np.ndarray:
        """(N, 2) copy: anchor, fixed points, and the rover's current position."""
        out = np.empty((self._n + 1, 2))
        out[: self._n] = self._pts[: self._n]
        out[self._n] = (self._rx, self._ry)
        return out
