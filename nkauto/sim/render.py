"""Image synthesis from plain world data: terrain (heightmap) with texture and shading, rocks
as prisms, the rover body as a box, LEDs as blurred spots whose signal falls with distance,
pixel noise, saturation and blooming, and the image faults the perception must flag.

Nothing here knows the simulator: the caller passes heightmap arrays, rock polygons and poses.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from scipy.special import erf

from nkauto.camera.body import RoverBody
from nkauto.camera.frame import Frame
from nkauto.camera.pinhole import Camera
from nkauto.camera.rig import StereoRig

SUN = np.array([0.45, -0.35, 0.82]) / np.linalg.norm([0.45, -0.35, 0.82])


@dataclass
class ImageFaults:
    """Faults injected into one flashing sequence."""

    dead_leds: tuple[int, ...] = ()
    vibration_px: float = 0.0            # rms image shift of every frame after the reference
    illumination_gain: float = 1.0       # background gain of the frames after the first LED frame
    overexposure: float = 1.0            # LED signal multiplier (>> 1: saturation and blooming)
    occluders: list[tuple[np.ndarray, float]] = field(default_factory=list)  # extra rocks

    @property
    def any(self) -> bool:
        return bool(self.dead_leds or self.vibration_px or self.illumination_gain != 1.0
                    or self.overexposure != 1.0 or self.occluders)


class SceneRenderer:
    """Renders a world (heightmap + rocks) for a stereo rig. Build once per world."""

    def __init__(self, heights: np.ndarray, resolution_m: float, origin_m: Sequence[float],
                 rocks: Sequence[tuple[np.ndarray, float]] = (), seed: int = 0,
                 texture_res_m: float = 0.01):
        h = np.asarray(heights, dtype=np.float32)
        self.heights, self.res, self.origin = h, float(resolution_m), (float(origin_m[0]), float(origin_m[1]))
        ny, nx = h.shape
        ext = ((nx - 1) * self.res, (ny - 1) * self.res)
        tres = max(texture_res_m, max(ext) / 2048.0)
        tw, th = int(ext[0] / tres) + 1, int(ext[1] / tres) + 1
        rng = np.random.default_rng(seed)
        albedo = np.zeros((th, tw), np.float32)
        for scale_m, amp in ((0.02, 0.10), (0.06, 0.12), (0.2, 0.10), (0.8, 0.08)):
            shape = (max(2, int(th * tres / scale_m)), max(2, int(tw * tres / scale_m)))
            n = rng.standard_normal(shape).astype(np.float32)
            albedo += amp * cv2.resize(n, (tw, th), interpolation=cv2.INTER_CUBIC)
        albedo = 0.75 + albedo
        # Lambert shading from the heightmap normals, resampled on the texture grid
        gy, gx = np.gradient(h.astype(np.float64), self.res)
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        shade = np.clip(n @ SUN, 0.0, 1.0).astype(np.float32)
        shade = cv2.resize(shade, (tw, th), interpolation=cv2.INTER_LINEAR) / float(SUN[2])
        self.texture = np.clip(albedo * (0.25 + 0.75 * shade), 0.05, 2.0).astype(np.float32)
        self.tres = tres
        self.rocks = [(np.asarray(p, float), float(hh)) for p, hh in rocks]

    # -- geometry --------------------------------------------------------------------------
    def ground_height(self, x: float, y: float) -> float:
        out = cv2.remap(self.heights, np.array([[(x - self.origin[0]) / self.res]], np.float32),
                        np.array([[(y - self.origin[1]) / self.res]], np.float32), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE)
        return float(out[0, 0])

    def _background(self, cam: Camera, R_ws: np.ndarray, P_h: np.ndarray, window, level: float) -> np.ndarray:
        x0, y0, w, h = window
        M = (R_ws @ cam.R.T).astype(np.float32)
        d = cv2.transform(cam.rays(x0, y0, w, h), M)  # world directions (h, w, 3)
        dx, dy, dz = cv2.split(d)
        C = (R_ws @ cam.centre_scs + P_h).astype(np.float32)
        down = dz < -1e-4
        inv = np.float32(-1.0) / np.minimum(dz, np.float32(-1e-4))  # 1 / -dz > 0
        ox, oy, r = np.float32(self.origin[0]), np.float32(self.origin[1]), np.float32(1.0 / self.res)
        t = (C[2] - np.float32(np.median(self.heights))) * inv
        for _ in range(3):
            mx = (C[0] - ox + t * dx) * r
            my = (C[1] - oy + t * dy) * r
            hg = cv2.remap(self.heights, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            t = np.maximum((C[2] - hg) * inv, np.float32(0.0))
        k = np.float32(self.res / self.tres)
        tx = (C[0] - ox + t * dx) * (r * k)
        ty = (C[1] - oy + t * dy) * (r * k)
        img = cv2.remap(self.texture, tx, ty, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        img *= np.float32(level)
        img[~down] = np.float32(0.05 * level)  # sky
        return img

    @staticmethod
    def _fill(img: np.ndarray, pts: np.ndarray, value: float, window) -> None:
        """Anti-aliased convex polygon (pixel coords of the full image) blended into ``img``."""
        x0, y0, w, h = window
        p = pts - [x0, y0]
        lo = np.floor(p.min(axis=0)).astype(int) - 1
        hi = np.ceil(p.max(axis=0)).astype(int) + 2
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [w, h])
        if np.any(hi <= lo):
            return
        sub = img[lo[1]:hi[1], lo[0]:hi[0]]
        mask = np.zeros(sub.shape, np.uint8)
        q = np.round((p - lo) * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, cv2.convexHull(q), 255, cv2.LINE_AA, 4)
        m = mask.astype(np.float32) / 255.0
        sub *= 1.0 - m
        sub += m * value

    def _prism(self, poly: np.ndarray, height: float) -> np.ndarray:
        base = np.array([self.ground_height(*poly.mean(axis=0))] * len(poly))
        lo = np.column_stack([poly, base - 0.02])
        hi = np.column_stack([poly, base + height])
        return np.vstack([lo, hi])

    def occluded(self, a: np.ndarray, b: np.ndarray, extra: Sequence[tuple[np.ndarray, float]] = ()) -> bool:
        """Whether the segment a-b (world) passes through a rock prism."""
        s = np.linspace(0.0, 1.0, 200)[:, None]
        pts = a + s * (b - a)
        for poly, height in list(self.rocks) + list(extra):
            top = self.ground_height(*poly.mean(axis=0)) + height
            near = pts[pts[:, 2] < top]
            if len(near) == 0:
                continue
            path = poly.astype(np.float32).reshape(-1, 1, 2)
            for q in near[:: max(1, len(near) // 60)]:
                if cv2.pointPolygonTest(path, (float(q[0]), float(q[1])), False) >= 0:
                    return True
        return False

    # -- images ----------------------------------------------------------------------------
    def render_scene(self, rig: StereoRig, camera: str, R_ws: np.ndarray, P_h: np.ndarray,
                     rover: RoverBody | None, window=None, extra_rocks=(), level: float | None = None) -> np.ndarray:
        """Noise-free image (float32 DN) of the terrain, rocks and rover, LEDs off."""
        cam = rig.cameras[camera]
        W, H = cam.image_size
        window = window or (0, 0, W, H)
        level = rig.photometry.background_dn if level is None else level
        img = self._background(cam, R_ws, P_h, window, level)
        R_sw = R_ws.T
        C = R_ws @ cam.centre_scs + P_h

        def proj(Xw):
            Xc = cam.to_camera((Xw - P_h) @ R_sw.T)
            return cam.project_camera(Xc), Xc[:, 2]

        objects: list[tuple[float, str, Any, Any]] = []  # distance, kind, image points, prism
        for poly, height in list(self.rocks) + list(extra_rocks):
            P = self._prism(poly, height)
            uv, z = proj(P)
            if np.all(z > 0.05):
                objects.append((float(np.linalg.norm(P.mean(axis=0) - C)), "rock", uv, P))
        if rover is not None:
            objects.append((float(np.linalg.norm(np.array([rover.x, rover.y, rover.z]) - C)), "rover", None, None))
        x0, y0, w, h = window
        for _dist, kind, uv, _P in sorted(objects, key=lambda o: -o[0]):
            if kind == "rock":
                if uv[:, 0].max() < x0 or uv[:, 0].min() > x0 + w or uv[:, 1].max() < y0 or uv[:, 1].min() > y0 + h:
                    continue
                self._fill(img, uv, 0.55 * level, window)
                top = uv[len(uv) // 2:]
                self._fill(img, top, 0.95 * level, window)
            elif rover is not None:  # the one "rover" object
                self._draw_rover(img, rover, proj, C, level, window)
        return img

    def _draw_rover(self, img, rover: RoverBody, proj, C, level, window) -> None:
        L, Wd, Ht = rover.length_m / 2, rover.width_m / 2, rover.height_m
        R = rover.R_world
        o = np.array([rover.x, rover.y, rover.z])
        faces = [((1, 0, 0), [(L, -Wd, 0), (L, Wd, 0), (L, Wd, Ht), (L, -Wd, Ht)]),
                 ((-1, 0, 0), [(-L, -Wd, 0), (-L, Wd, 0), (-L, Wd, Ht), (-L, -Wd, Ht)]),
                 ((0, 1, 0), [(-L, Wd, 0), (L, Wd, 0), (L, Wd, Ht), (-L, Wd, Ht)]),
                 ((0, -1, 0), [(-L, -Wd, 0), (L, -Wd, 0), (L, -Wd, Ht), (-L, -Wd, Ht)]),
                 ((0, 0, 1), [(-L, -Wd, Ht), (L, -Wd, Ht), (L, Wd, Ht), (-L, Wd, Ht)])]
        albedo = {0: 0.35, 1: 0.35, 2: 0.45, 3: 0.45, 4: 1.25}  # dark tracks, bright cab top
        for k, (n, corners) in enumerate(faces):
            nw = R @ np.array(n, float)
            Pw = o + np.array(corners) @ R.T
            if nw @ (C - Pw.mean(axis=0)) <= 0:
                continue
            uv, z = proj(Pw)
            if np.any(z <= 0.05):
                continue
            self._fill(img, uv, level * albedo[k] * (0.3 + 0.7 * max(0.0, float(nw @ SUN))), window)

    def led_spots(self, rig: StereoRig, camera: str, R_ws, P_h, rover: RoverBody, leds: Sequence[int],
                  extra_rocks=()) -> list[tuple[int, float, float, float, float]]:
        """(led, u, v, energy DN, sigma px) of each lit, visible marker in ``camera``."""
        cam = rig.cameras[camera]
        C = R_ws @ cam.centre_scs + P_h
        Mw = rover.markers_world()
        nrm = rover.R_world[:, 2]
        out = []
        for i in leds:
            if i < 0 or i >= len(Mw):
                continue
            v = C - Mw[i]
            dist = float(np.linalg.norm(v))
            sin_e = float(nrm @ v) / dist
            if sin_e <= 0.0 or self.occluded(Mw[i] + 0.003 * nrm, C, extra_rocks):
                continue
            e = math.asin(min(1.0, sin_e))
            Xc = cam.to_camera((Mw[i] - P_h) @ R_ws)
            if Xc[2] <= 0:
                continue
            u, vv = cam.project_camera(Xc[None])[0]
            out.append((i, float(u), float(vv), rig.led_energy_dn(dist, e), rig.spot_sigma_px(dist, e)))
        return out


def add_spot(img: np.ndarray, u: float, v: float, energy: float, sigma: float, origin=(0, 0)) -> None:
    """Add a pixel-integrated Gaussian spot (total ``energy`` DN) centred on (u, v)."""
    u -= origin[0]
    v -= origin[1]
    r = int(math.ceil(4 * sigma)) + 1
    iu, iv = int(round(u)), int(round(v))
    h, w = img.shape
    xa, xb = max(0, iu - r), min(w, iu + r + 1)
    ya, yb = max(0, iv - r), min(h, iv + r + 1)
    if xa >= xb or ya >= yb:
        return
    s = math.sqrt(2.0) * sigma
    xs = np.arange(xa, xb + 1) - 0.5
    ys = np.arange(ya, yb + 1) - 0.5
    ex = np.diff(erf((xs - u) / s)) / 2.0
    ey = np.diff(erf((ys - v) / s)) / 2.0
    img[ya:yb, xa:xb] += (energy * np.outer(ey, ex)).astype(np.float32)


def expose(img: np.ndarray, rng: np.random.Generator, noise_dn: float, saturation: float,
           bloom: bool = True) -> np.ndarray:
    """Blooming of overexposed pixels along columns, read noise, 12-bit quantisation (uint16)."""
    out = img
    if bloom:
        excess = np.maximum(out - np.float32(saturation), np.float32(0.0))
        if excess.any():
            k = np.ones((15, 1), np.float32) / 7.0
            out = np.minimum(out, np.float32(saturation)) + cv2.filter2D(excess, -1, k, borderType=cv2.BORDER_CONSTANT)
    noise = np.empty(out.shape, np.float32)
    cv2.setRNGSeed(int(rng.integers(1, 2**31 - 1)))
    # +0.5: truncation below rounds to nearest
    cv2.randn(noise, 0.5, float(noise_dn))  # type: ignore[call-overload]  # the stubs lack scalar mean/stddev
    noise += out
    np.clip(noise, 0.0, saturation + 0.49, out=noise)
    return noise.astype(np.uint16)


def render_sequence(scene: SceneRenderer, rig: StereoRig, R_ws: np.ndarray, P_h: np.ndarray,
                    rover: RoverBody, rng: np.random.Generator, faults: ImageFaults | None = None,
                    windows: dict[str, Any] | None = None, n_leds: int | None = None,
                    with_truth: bool = False):
    """The active-marker flashing sequence: per camera a reference image (all LEDs off) and one
    image per LED. Returns the frames (and, with ``with_truth``, the true spot centres)."""
    faults = faults or ImageFaults()
    n = len(rover.markers_ocs) if n_leds is None else n_leds
    frames, truth = [], {}
    ph = rig.photometry
    for cam in ("left", "right"):
        W, H = rig.cameras[cam].image_size
        win = (windows or {}).get(cam) or (0, 0, W, H)
        base = scene.render_scene(rig, cam, R_ws, P_h, rover, win, faults.occluders)
        spots = scene.led_spots(rig, cam, R_ws, P_h, rover, range(n), faults.occluders)
        truth[cam] = {i: (u, v) for i, u, v, _, _ in spots}
        sched = [()] + [(i,) for i in range(n)]
        for k, on in enumerate(sched):
            img = base.copy()
            if k >= 2 and faults.illumination_gain != 1.0:
                img *= np.float32(faults.illumination_gain)
            for i, u, v, e, s in spots:
                if i in on and i not in faults.dead_leds:
                    add_spot(img, u, v, e * faults.overexposure, s, win[:2])
            if k >= 1 and faults.vibration_px > 0:
                d = rng.normal(0.0, faults.vibration_px, 2)
                shift = np.array([[1, 0, d[0]], [0, 1, d[1]]], np.float32)
                img = cv2.warpAffine(img, shift, (img.shape[1], img.shape[0]),
                                     flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            frames.append(Frame(cam, tuple(on), expose(img, rng, ph.noise_dn, ph.saturation_dn), tuple(win[:2])))
    return (frames, truth) if with_truth else frames
