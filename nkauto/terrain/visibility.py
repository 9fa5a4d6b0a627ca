"""What the Imaging Head can see over a height grid: a polar sweep of lines of sight.

The grid is resampled along rays from the head (one per 1.5 cells at the far edge, one sample
per cell along each), the running maximum of the elevation slope of the terrain is taken along
each ray, and a cell is hidden when a point ``target_height_m`` above it lies below the steepest
line of sight over the terrain nearer the head. The result is mapped back to the grid (nearest
ray, nearest sample). Used for two things:

- the cost map's **occlusion** (terrain in a rock's or ridge's shadow: ``target_height_m`` is a
  small tolerance);
- the localisation model's **no-fix zone** (the rover's markers hidden behind a rock:
  ``target_height_m`` is the marker plane's height, ``margin_m`` what the DEM may have smoothed
  off a rock's top, and the terrain within ``exclude_m`` of the target, under the rover itself,
  is not an occluder).
"""
from __future__ import annotations

import math

import numpy as np


def hidden_from_head(heights: np.ndarray, res: float, origin: tuple[float, float],
                     head: tuple[float, float, float], target_height_m: float = 0.0,
                     margin_m: float = 0.0, exclude_m: float = 0.0) -> np.ndarray:
    """Boolean map: True where a point ``target_height_m`` above the cell cannot be seen from
    the Imaging Head at ``head`` (x, y, height above the ground there), because the terrain
    between, raised by ``margin_m`` and leaving out the last ``exclude_m`` before the cell, rises
    above the line of sight. ``heights`` has no NaN (fill unseen cells first)."""
    h = np.asarray(heights, dtype=np.float64)
    ny, nx = h.shape
    ox, oy = origin
    hx, hy, hh = head
    hj = int(np.clip(round((hy - oy) / res), 0, ny - 1))
    hi = int(np.clip(round((hx - ox) / res), 0, nx - 1))
    hz = float(h[hj, hi]) + hh
    corners = np.array([[ox, oy], [ox + (nx - 1) * res, oy], [ox, oy + (ny - 1) * res],
                        [ox + (nx - 1) * res, oy + (ny - 1) * res]])
    rmax = float(np.max(np.hypot(corners[:, 0] - hx, corners[:, 1] - hy))) + res
    # the rays start where the grid does: a head far off the grid (no terrain between, nothing to
    # occlude) sampled from itself outward made arrays of tens of GiB
    rmin = max(0.0, float(np.hypot(max(ox - hx, 0.0, hx - corners[3, 0]), max(oy - hy, 0.0, hy - corners[3, 1]))) - res)
    dr = res
    nr = int(math.ceil((rmax - rmin) / dr))
    nth = int(min(8192, max(64, math.ceil(2 * math.pi * rmax / (1.5 * res)))))
    r = (rmin + (np.arange(nr) + 0.5) * dr).astype(np.float32)
    th = (np.arange(nth) * (2 * math.pi / nth)).astype(np.float32)
    ci = np.rint((hx - ox + np.cos(th)[:, None] * r[None, :]) / res).astype(np.int32)
    cj = np.rint((hy - oy + np.sin(th)[:, None] * r[None, :]) / res).astype(np.int32)
    inside = (ci >= 0) & (ci < nx) & (cj >= 0) & (cj < ny)
    np.clip(ci, 0, nx - 1, out=ci)
    np.clip(cj, 0, ny - 1, out=cj)
    hp = h[cj, ci].astype(np.float32)
    occluder = (hp + np.float32(margin_m) - hz) / r[None, :]
    occluder[~inside] = -np.inf
    steepest = np.maximum.accumulate(occluder, axis=1)
    # the steepest line over the samples at least one sample and exclude_m before each one
    lag = 1 + int(math.floor(exclude_m / dr))
    before = np.full_like(steepest, -np.inf)
    if lag < nr:
        before[:, lag:] = steepest[:, :-lag]
    target = (hp + np.float32(target_height_m) - hz) / r[None, :]
    hidden_p = (before > target) & inside
    jj, ii = np.mgrid[0:ny, 0:nx]
    dx = ox + ii * res - hx
    dy = oy + jj * res - hy
    rr = np.hypot(dx, dy)
    ri = np.clip(((rr - rmin) / dr - 0.5).round().astype(np.int32), 0, nr - 1)
    ti = (np.rint(np.arctan2(dy, dx) * (nth / (2 * math.pi))).astype(np.int32)) % nth
    return hidden_p[ti, ri]
