"""Pinhole camera with OpenCV's lens-distortion model and conventions.

``X_cam = R X_scs + t``; normalised coordinates ``x' = X/Z, y' = Y/Z``; distortion
``(k1, k2, p1, p2, k3)`` exactly as ``cv2.projectPoints``; pixels ``u = fx x'' + cx``.
Pixel centres are at integer coordinates (OpenCV's convention).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import cv2
import numpy as np

from nkauto import jit
from nkauto.camera.project_kernel import PROJECT

#: normalised coordinates: arrays of any shape, or one point's Python floats
_Coord = TypeVar("_Coord", np.ndarray, float)


def distort(xn: _Coord, yn: _Coord, dist: np.ndarray | Sequence[float]) -> tuple[_Coord, _Coord]:
    """OpenCV's radial + tangential model on normalised coordinates (any shapes, or floats)."""
    k1, k2, p1, p2, k3 = dist
    r2 = xn * xn + yn * yn
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = xn * yn
    xd = xn * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xy
    return xd, yd


#: full-frame ray tables by intrinsics (K, dist, image size); the oldest goes beyond this many
_FULL_RAYS: dict[tuple[bytes, bytes, tuple[int, int]], np.ndarray] = {}
_FULL_RAYS_KEPT = 4


@dataclass
class Camera:
    """One camera: intrinsics ``K`` (3x3), ``dist`` (5), pose in the SCS (``R``, ``t``)."""

    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    image_size: tuple[int, int]  # (width, height)
    name: str = ""
    _rays: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        self.K = np.asarray(self.K, dtype=float).reshape(3, 3)
        self.dist = np.asarray(self.dist, dtype=float).reshape(5)
        self.R = np.asarray(self.R, dtype=float).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=float).reshape(3)
        self.image_size = (int(self.image_size[0]), int(self.image_size[1]))

    @property
    def centre_scs(self) -> np.ndarray:
        """Optical centre in the SCS."""
        return -self.R.T @ self.t

    @property
    def P(self) -> np.ndarray:
        """3x4 projection of normalised (undistorted) coordinates: ``[R | t]``."""
        return np.hstack([self.R, self.t[:, None]])

    def to_camera(self, X_scs: np.ndarray) -> np.ndarray:
        return np.asarray(X_scs, dtype=float) @ self.R.T + self.t

    def project_camera(self, Xc: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) -> pixels (..., 2), with distortion (compiled where
        numba runs: :mod:`nkauto.camera.project_kernel`, the same pixels)."""
        if PROJECT is not None and jit.enabled() and Xc.ndim >= 1 and Xc.shape[-1] == 3 \
                and Xc.dtype == np.float64:
            pts = np.ascontiguousarray(Xc).reshape(-1, 3)
            out = np.empty((len(pts), 2))
            try:
                if PROJECT(pts, self.dist, self.K, out):
                    return out.reshape(Xc.shape[:-1] + (2,))
            except jit.KernelError:  # numba failed: the numpy code from now on
                pass
        z = Xc[..., 2]
        xd, yd = distort(Xc[..., 0] / z, Xc[..., 1] / z, self.dist)
        K = self.K
        return np.stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=-1)

    def project_point(self, Xc: np.ndarray) -> tuple[float, float]:
        """One camera-frame point (3,) -> its pixel (u, v): :meth:`project_camera`'s arithmetic,
        in the same order, on Python floats (the same pixel, bit for bit; numpy's per-call cost
        on a single point was ~30 us, a tenth of a driving AM fix's synthesis)."""
        x, y, z = (float(c) for c in Xc)
        xd, yd = distort(x / z, y / z, self.dist.tolist())
        (fx, s, cx), (_, fy, cy) = self.K[:2].tolist()
        return fx * xd + s * yd + cx, fy * yd + cy

    def project_outline(self, Xc: np.ndarray, margin: float = 1.5) -> np.ndarray | None:
        """Image outline (pixels) of the convex hull of camera-frame points ``Xc`` (all in
        front), clipped before the lens distortion to ``margin`` times the image's half diagonal
        in the undistorted normalised plane: the distortion polynomial folds points far outside
        the field of view back across the image (a rock beside the Imaging Head drew a band
        over the rover). None when nothing of it is left."""
        W, H = self.image_size
        lim = margin * math.hypot(W, H) / (2.0 * min(self.K[0, 0], self.K[1, 1]))
        n = (Xc[:, :2] / Xc[:, 2:3]).astype(np.float32)
        poly = cv2.convexHull(n).reshape(-1, 2).astype(float)
        for axis in (0, 1):
            for sign in (1.0, -1.0):
                poly = _clip_half_plane(poly, axis, sign, lim)
                if len(poly) < 3:
                    return None
        return self.project_camera(np.column_stack([poly, np.ones(len(poly))]))

    def project(self, X_scs: np.ndarray) -> np.ndarray:
        """SCS points (..., 3) -> pixels (..., 2)."""
        return self.project_camera(self.to_camera(X_scs))

    def normalise(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (n, 2) -> undistorted normalised coordinates (n, 2) (iterative, OpenCV)."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-12)
        out = cv2.undistortPoints(pts, self.K, self.dist, criteria=crit)
        return out.reshape(-1, 2)

    def rays(self, x0: int = 0, y0: int = 0, w: int | None = None, h: int | None = None) -> np.ndarray:
        """Ray directions (h, w, 3), z = 1, in the camera frame for a pixel window (the whole
        image's rays are computed once and sliced)."""
        W, H = self.image_size
        w = W - x0 if w is None else w
        h = H - y0 if h is None else h
        if "full" not in self._rays:
            # the rays depend on the intrinsics only: cameras that share them (a rig and the same rig
            # perturbed in its mount) share one table
            key = (self.K.tobytes(), self.dist.tobytes(), self.image_size)
            table = _FULL_RAYS.get(key)
            if table is None:
                u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
                xy = self.normalise(np.stack([u.ravel(), v.ravel()], axis=1)).reshape(H, W, 2)
                table = np.concatenate([xy, np.ones((H, W, 1))], axis=2).astype(np.float32)
                table.flags.writeable = False
                while len(_FULL_RAYS) >= _FULL_RAYS_KEPT:
                    _FULL_RAYS.pop(next(iter(_FULL_RAYS)))
                _FULL_RAYS[key] = table
            self._rays["full"] = table
        full = self._rays["full"]
        if x0 >= 0 and y0 >= 0 and x0 + w <= W and y0 + h <= H:
            return full[y0:y0 + h, x0:x0 + w]
        u, v = np.meshgrid(np.arange(x0, x0 + w, dtype=np.float64), np.arange(y0, y0 + h, dtype=np.float64))
        xy = self.normalise(np.stack([u.ravel(), v.ravel()], axis=1)).reshape(h, w, 2)
        return np.concatenate([xy, np.ones((h, w, 1))], axis=2).astype(np.float32)

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        W, H = self.image_size
        uv = np.asarray(uv)
        return (uv[..., 0] >= margin) & (uv[..., 0] <= W - 1 - margin) & \
            (uv[..., 1] >= margin) & (uv[..., 1] <= H - 1 - margin)


def intrinsics(f_px: float, image_size: tuple[int, int]) -> np.ndarray:
    w, h = image_size
    return np.array([[f_px, 0.0, (w - 1) / 2.0], [0.0, f_px, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


def _clip_half_plane(poly: np.ndarray, axis: int, sign: float, lim: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of the convex polygon ``poly`` where ``sign * p[axis] <= lim``."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        da, db = sign * a[axis] - lim, sign * b[axis] - lim
        if da <= 0:
            out.append(a)
        if da * db < 0:
            out.append(a + (b - a) * (da / (da - db)))
    return np.array(out).reshape(-1, 2)
