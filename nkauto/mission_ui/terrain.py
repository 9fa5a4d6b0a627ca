"""The Mission Interface's map image: the terrain with the Red-Orange-Green overlay.

The base is the terrain's texture where there is one: in simulation that is the ground's
appearance as the simulated Imaging Head cameras see it (:class:`nkauto.sim.render.SceneRenderer`
seeded with the mission's seed, as the vision localiser builds it); otherwise a shaded relief of
the ground planner's DEM (rocks raised as prisms). The ROG classes come from the ground planner's
travel cost map (:mod:`nkauto_planning.tcm`) and are blended over it. North (+y) is up; the image
spans exactly the DEM's extent ``[x0, x1] x [y0, y1]`` (cell centres), so the page's world <->
pixel transform is ``px = (x - x0) / (x1 - x0) * width``, ``py = (y1 - y) / (y1 - y0) * height``.
"""
from __future__ import annotations

import cv2
import numpy as np

MAX_PX = 1024  # longest side of the map image
SUN = np.array([0.45, -0.35, 0.82]) / np.linalg.norm([0.45, -0.35, 0.82])  # as the camera renderer
SAND = np.array([0.93, 0.82, 0.66])  # tint of the grey base (RGB)
# ROG colours (RGB, as nkauto_planning.tcm.rog_rgb) and how strongly each is blended over the terrain
ROG_RGB = np.array([[0.30, 0.75, 0.30], [1.0, 0.62, 0.10], [0.85, 0.10, 0.10], [0.55, 0.55, 0.55]])
ROG_ALPHA = np.array([0.16, 0.45, 0.55, 0.70])


def image_size(shape: tuple[int, int], resolution: float, max_px: int = MAX_PX) -> tuple[int, int]:
    """(width, height) in pixels of the map of a (ny, nx) grid: the longest side ``max_px``,
    square pixels."""
    ny, nx = shape
    w_m, h_m = (nx - 1) * resolution, (ny - 1) * resolution
    scale = max_px / max(w_m, h_m)
    return max(2, int(round(w_m * scale))), max(2, int(round(h_m * scale)))


def hillshade(heights: np.ndarray, resolution: float) -> np.ndarray:
    """Lambert shading (0..1) of a heightmap lit from the camera renderer's sun; NaN -> 0."""
    h = np.where(np.isfinite(heights), heights, np.nanmin(heights) if np.isfinite(heights).any() else 0.0)
    gy, gx = np.gradient(h.astype(np.float64), resolution)
    n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    shade = np.clip(n @ SUN / SUN[2], 0.0, 1.2) / 1.2
    shade[~np.isfinite(heights)] = 0.0
    return shade


def base_image(dem, size: tuple[int, int], texture: np.ndarray | None = None) -> np.ndarray:
    """Grey base (h, w) float 0..1, row 0 = lowest y: the texture resampled, or the DEM's
    shaded relief."""
    w, h = size
    if texture is not None:
        t = cv2.resize(np.asarray(texture, np.float32), (w, h), interpolation=cv2.INTER_AREA)
        g = np.clip(t / max(float(np.percentile(t, 99.5)), 1e-6), 0.0, 1.0)
        # the texture is of the bare ground: shade the DEM on top so rocks stand out
        rel = cv2.resize(hillshade(dem.heights, dem.resolution).astype(np.float32), (w, h),
                         interpolation=cv2.INTER_LINEAR)
        return np.clip(g * (0.55 + 0.45 * rel / max(float(np.median(rel)), 1e-6)), 0.0, 1.0)
    rel = hillshade(dem.heights, dem.resolution).astype(np.float32)
    return cv2.resize(0.15 + 0.85 * rel, (w, h), interpolation=cv2.INTER_AREA)


def render_map(dem, rog: np.ndarray | None, size: tuple[int, int], texture: np.ndarray | None = None) -> np.ndarray:
    """RGB uint8 image (h, w, 3), north up: tinted base with the ROG classes blended over it."""
    w, h = size
    g = base_image(dem, size, texture)
    rgb = g[..., None] * SAND[None, None, :]
    if rog is not None:
        cls = cv2.resize(np.asarray(rog, np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
        a = ROG_ALPHA[cls][..., None]
        rgb = rgb * (1.0 - a) + ROG_RGB[cls] * a
    img = np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return img[::-1]  # row 0 at the top = highest y


def png_bytes(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 RGB
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
