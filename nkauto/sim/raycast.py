"""Exact terrain ray casting for geometrically consistent images of a heightmap.

:class:`~nkauto.sim.render.SceneRenderer` finds where a pixel's ray meets the terrain with three
fixed-point steps, which is plenty for marker images but leaves centimetre errors at grazing
angles over relief: two cameras then see slightly different "virtual" surfaces, which a
calibration at the 0.01 degree level would notice. Here the ray is marched in uniform steps
between the heights where it enters and leaves the terrain's height range, the first crossing is
bracketed and refined by regula falsi, so every camera sees the same surface to well under a
millimetre. Texture and shading are the renderer's own (``scene.texture``).
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter

from nkauto.camera.pinhole import Camera


def _height(scene, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    r = np.float32(1.0 / scene.res)
    mx = (x - np.float32(scene.origin[0])) * r
    my = (y - np.float32(scene.origin[1])) * r
    return cv2.remap(scene.heights, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def cast_terrain(scene, cam: Camera, R_ws: np.ndarray, P_h: np.ndarray, steps: int = 24,
                 refine: int = 6, max_range_m: float = 200.0) -> tuple[np.ndarray, np.ndarray]:
    """World points (h, w, 3) where each pixel's ray first meets the terrain, and a hit mask.

    ``R_ws``/``P_h``: the sensor frame's rotation and origin in the world.
    """
    W, H = cam.image_size
    d = cv2.transform(cam.rays(), (R_ws @ cam.R.T).astype(np.float32))
    d = d / np.linalg.norm(d, axis=2, keepdims=True)
    dx, dy, dz = cv2.split(d)
    C = (R_ws @ cam.centre_scs + np.asarray(P_h, float)).astype(np.float32)
    hmin, hmax = float(scene.heights.min()), float(scene.heights.max())
    down = dz < -1e-4
    dzs = np.minimum(dz, np.float32(-1e-4))
    t0 = np.clip((C[2] - hmax) / -dzs, 0.0, max_range_m).astype(np.float32)
    t1 = np.clip((C[2] - hmin) / -dzs, 0.0, max_range_m).astype(np.float32)

    def f(t):  # ray height above the terrain
        return C[2] + t * dz - _height(scene, C[0] + t * dx, C[1] + t * dy)

    step = (t1 - t0) / np.float32(steps)
    fs = np.stack([f(t0 + step * k) for k in range(steps + 1)])      # (steps + 1, h, w)
    below = fs <= 0.0
    found = below.any(axis=0)
    first = np.argmax(below, axis=0)                                 # first sample under the surface
    prev = np.maximum(first - 1, 0)
    fhi = np.take_along_axis(fs, first[None], 0)[0]
    flo = np.take_along_axis(fs, prev[None], 0)[0]
    hi = t0 + step * first.astype(np.float32)
    lo = t0 + step * prev.astype(np.float32)
    for _ in range(refine):  # regula falsi inside the bracket
        den = flo - fhi
        tm = np.where(np.abs(den) > 1e-9, lo + (hi - lo) * flo / np.where(np.abs(den) > 1e-9, den, 1.0),
                      0.5 * (lo + hi)).astype(np.float32)
        fm = f(tm)
        above = fm > 0.0
        lo, flo = np.where(above, tm, lo), np.where(above, fm, flo)
        hi, fhi = np.where(above, hi, tm), np.where(above, fhi, fm)
    den = flo - fhi
    t = np.where(np.abs(den) > 1e-9, lo + (hi - lo) * flo / np.where(np.abs(den) > 1e-9, den, 1.0),
                 0.5 * (lo + hi)).astype(np.float32)
    hit = down & found
    X = np.stack([C[0] + t * dx, C[1] + t * dy, C[2] + t * dz], axis=2)
    return X, hit


class DetailTexture:
    """Fine albedo detail, a tile repeated over the ground, with a small mip pyramid so that
    far, grazing pixels average it instead of aliasing. ``SceneRenderer``'s texture is one
    texel per centimetre or coarser, which leaves near-range images of a long-focus camera
    without corners; this adds millimetre detail (a multiplicative factor ``1 + detail``)."""

    def __init__(self, seed: int = 0, texel_m: float = 0.004, size: int = 1024, amplitude: float = 0.18,
                 levels: int = 5):
        rng = np.random.default_rng(seed + 31337)
        base = gaussian_filter(rng.standard_normal((size, size)), 0.8, mode="wrap").astype(np.float32)
        base *= np.float32(amplitude / base.std())
        self.texel_m = float(texel_m)
        self.levels = [base]
        for k in range(1, levels):  # level k: blurred by 2^k texels (wrap-around, same grid)
            self.levels.append(gaussian_filter(base, 0.6 * 2.0 ** k, mode="wrap").astype(np.float32))

    def sample(self, x: np.ndarray, y: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
        u = (x / np.float32(self.texel_m)).astype(np.float32)
        v = (y / np.float32(self.texel_m)).astype(np.float32)
        lev = np.clip(np.log2(np.maximum(footprint_m / self.texel_m, 1e-6)), 0.0, len(self.levels) - 1.0001)
        k0 = np.floor(lev).astype(np.int32)
        w = (lev - k0).astype(np.float32)
        out = np.zeros(x.shape, np.float32)
        for k, L in enumerate(self.levels):
            sel = (k0 == k) | (k0 == k - 1)
            if not sel.any():
                continue
            val = cv2.remap(L, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
            out += np.where(k0 == k, (1.0 - w) * val, 0.0) + np.where(k0 == k - 1, w * val, 0.0)
        return out


def render_terrain(scene, cam: Camera, R_ws: np.ndarray, P_h: np.ndarray, level: float,
                   steps: int = 24, detail: DetailTexture | None = None) -> np.ndarray:
    """Noise-free image (float32 DN) of the textured, shaded terrain; sky is dark."""
    X, hit = cast_terrain(scene, cam, R_ws, P_h, steps)
    k = np.float32(1.0 / scene.tres)
    tx = ((X[..., 0] - np.float32(scene.origin[0])) * k).astype(np.float32)
    ty = ((X[..., 1] - np.float32(scene.origin[1])) * k).astype(np.float32)
    img: np.ndarray = cv2.remap(scene.texture, tx, ty, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    if detail is not None:
        C = (R_ws @ cam.centre_scs + np.asarray(P_h, float)).astype(np.float32)
        rng_m = np.linalg.norm(X - C, axis=2)
        sin_e = np.maximum(np.abs(C[2] - X[..., 2]) / np.maximum(rng_m, 1e-6), 0.05)
        foot = rng_m / np.float32(cam.K[0, 0]) / np.sqrt(sin_e)  # geometric mean of the two footprint axes
        img *= 1.0 + detail.sample(X[..., 0], X[..., 1], foot)
    img *= np.float32(level)
    img[~hit] = np.float32(0.05 * level)
    return img
