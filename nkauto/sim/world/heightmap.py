"""Terrain heights on a regular grid, bilinear between cell corners.

The world uses it for the slope force, the rover's attitude (roll, pitch) and the height of the
3-D pose that the cameras see. Outside the grid the height is clamped to the nearest edge value,
so the terrain continues flat and the gradient across the edge is zero.

Two access paths: scalar calls (``height``, ``gradient``) in plain Python floats for the physics
step, where numpy on one point would be slower, and vectorised calls (``heights_at``,
``gradients_at``) for maps, plots and planners.
"""
from __future__ import annotations

import numpy as np

from nkauto.mission.model import TerrainModel


class Heightmap:
    """Bilinear height field: ``heights[j, i]`` is the height at x = ox + i*res, y = oy + j*res."""

    def __init__(self, heights: np.ndarray, resolution_m: float, origin_m: tuple[float, float]):
        h = np.array(heights, dtype=np.float64, order="C", copy=True)  # ours: read-only, contiguous
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise ValueError(f"heights must be a 2-D grid of at least 2x2 cells, got shape {h.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError("heights must be finite")
        if not resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        h.setflags(write=False)
        self.heights = h
        self.resolution_m = float(resolution_m)
        self.origin_m = (float(origin_m[0]), float(origin_m[1]))
        self.ny, self.nx = h.shape
        # Flat memoryview: indexing gives Python floats (fast scalar path, no copy of the grid).
        self._flat = h.reshape(-1).data
        self._inv = 1.0 / self.resolution_m

    @classmethod
    def from_model(cls, terrain: TerrainModel) -> Heightmap:
        return cls(terrain.heights, terrain.resolution_m, terrain.origin_m)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the grid's cell corners."""
        ox, oy = self.origin_m
        r = self.resolution_m
        return (ox, ox + (self.nx - 1) * r, oy, oy + (self.ny - 1) * r)

    # -- scalar path -------------------------------------------------------------------------
    def _cell(self, x: float, y: float):
        """Cell index, fractions and whether x / y lie inside the grid (for the gradient)."""
        fx = (x - self.origin_m[0]) * self._inv
        fy = (y - self.origin_m[1]) * self._inv
        nx1 = self.nx - 1
        ny1 = self.ny - 1
        inx = 0.0 <= fx <= nx1
        iny = 0.0 <= fy <= ny1
        fx = 0.0 if fx < 0.0 else (nx1 if fx > nx1 else fx)
        fy = 0.0 if fy < 0.0 else (ny1 if fy > ny1 else fy)
        i = int(fx)
        j = int(fy)
        if i >= nx1:
            i = nx1 - 1
        if j >= ny1:
            j = ny1 - 1
        return i, j, fx - i, fy - j, inx, iny

    def height(self, x: float, y: float) -> float:
        """Height (m) at world point (x, y)."""
        i, j, tx, ty, _, _ = self._cell(x, y)
        f = self._flat
        k = j * self.nx + i
        h00 = f[k]
        h10 = f[k + 1]
        h01 = f[k + self.nx]
        h11 = f[k + self.nx + 1]
        a = h00 + (h10 - h00) * tx
        b = h01 + (h11 - h01) * tx
        return a + (b - a) * ty

    def gradient(self, x: float, y: float) -> tuple[float, float]:
        """(dh/dx, dh/dy) of the bilinear surface at (x, y); zero across the grid edge outside it."""
        i, j, tx, ty, inx, iny = self._cell(x, y)
        f = self._flat
        k = j * self.nx + i
        h00 = f[k]
        h10 = f[k + 1]
        h01 = f[k + self.nx]
        h11 = f[k + self.nx + 1]
        gx = ((h10 - h00) * (1.0 - ty) + (h11 - h01) * ty) * self._inv if inx else 0.0
        gy = ((h01 - h00) * (1.0 - tx) + (h11 - h10) * tx) * self._inv if iny else 0.0
        return gx, gy

    # -- vectorised path ---------------------------------------------------------------------
    def _cells(self, xs, ys):
        xs = np.asarray(xs, dtype=np.float64)
        ys = np.asarray(ys, dtype=np.float64)
        fx = (xs - self.origin_m[0]) * self._inv
        fy = (ys - self.origin_m[1]) * self._inv
        inx = (fx >= 0.0) & (fx <= self.nx - 1)
        iny = (fy >= 0.0) & (fy <= self.ny - 1)
        fx = np.clip(fx, 0.0, self.nx - 1)
        fy = np.clip(fy, 0.0, self.ny - 1)
        i = np.minimum(fx.astype(np.intp), self.nx - 2)
        j = np.minimum(fy.astype(np.intp), self.ny - 2)
        h = self.heights
        return (fx - i, fy - j, h[j, i], h[j, i + 1], h[j + 1, i], h[j + 1, i + 1], inx, iny)

    def heights_at(self, xs, ys) -> np.ndarray:
        """Heights at arrays of points (any matching shapes)."""
        tx, ty, h00, h10, h01, h11, _, _ = self._cells(xs, ys)
        a = h00 + (h10 - h00) * tx
        b = h01 + (h11 - h01) * tx
        return a + (b - a) * ty

    def gradients_at(self, xs, ys) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) arrays at arrays of points."""
        tx, ty, h00, h10, h01, h11, inx, iny = self._cells(xs, ys)
        gx = ((h10 - h00) * (1.0 - ty) + (h11 - h01) * ty) * self._inv
        gy = ((h01 - h00) * (1.0 - tx) + (h11 - h10) * tx) * self._inv
        return np.where(inx, gx, 0.0), np.where(iny, gy, 0.0)
