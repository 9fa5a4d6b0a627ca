"""Telemetry-only "stuck" diagnostic: the tracks were commanded but the rover hardly moved.

The physics never reads it; being stuck emerges from traction and resistance. This just watches
commanded track travel against achieved track travel (so a turn on the spot counts as progress)
over a sliding window, sampled at a fixed number of steps.
"""
from __future__ import annotations

from collections import deque


class StuckMonitor:
    def __init__(self, window_samples: int, min_command_m: float, progress_ratio: float):
        self._len = max(1, int(window_samples)) + 1
        self._hist: deque[tuple[float, float]] = deque(maxlen=self._len)
        self._min_cmd = float(min_command_m)
        self._ratio = float(progress_ratio)
        self.stuck = False

    @property
    def window_len(self) -> int:
        """Samples kept (the window plus its start)."""
        return self._len

    def sample(self, commanded_m: float, achieved_m: float) -> None:
        """Record cumulative commanded and achieved track travel; update ``stuck``."""
        h = self._hist
        h.append((commanded_m, achieved_m))
        if len(h) < self._len:
            self.stuck = False
            return
        dc = commanded_m - h[0][0]
        da = achieved_m - h[0][1]
        self.stuck = dc >= self._min_cmd and da < self._ratio * dc
