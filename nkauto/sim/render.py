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

from nkauto import jit
from nkauto.camera.body import RoverBody
from nkauto.camera.frame import Frame
from nkauto.camera.pinhole import Camera
from nkauto.camera.rig import StereoRig
from nkauto.sim.expose_kernel import QUANTISE, SPOT
from nkauto.sim.paint_kernel import BLEND

SUN = np.array([0.45, -0.35, 0.82]) / np.linalg.norm([0.45, -0.35, 0.82])

#: the rover's box in units of (half length, half width, height): corners, the faces drawn (front,
#: back, left, right, top: the bottom is never seen) as corner indices, their normals and albedos
#: (dark tracks, bright cab top)
_BOX_UNIT = np.array([(x, y, z) for z in (0.0, 1.0) for x, y in ((1, -1), (1, 1), (-1, 1), (-1, -1))], float)
_BOX_FACES = np.array([(0, 1, 5, 4), (3, 2, 6, 7), (2, 1, 5, 6), (3, 0, 4, 7), (7, 4, 5, 6)])
_BOX_NORMALS = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)], float)
_BOX_ALBEDO = (0.35, 0.35, 0.45, 0.45, 1.25)


@dataclass(frozen=True)
class RoverShape:
    """What of the rover's drawing does not depend on the camera (world frame): its box's
    corners, face normals and face centres, each face's sunlight, its markers and its up axis.
    Worked out once per pose and shared by both cameras' drawings and LED spots of it."""

    corners: np.ndarray   # (8, 3)
    normals: np.ndarray   # (5, 3), the faces of _BOX_FACES
    centres: np.ndarray   # (5, 3)
    sun: np.ndarray       # (5,), max(0, normal . SUN)
    markers: np.ndarray   # (n, 3), RoverBody.markers_world()
    up: np.ndarray        # (3,), the OCS z axis

    @classmethod
    def of(cls, rover: RoverBody) -> RoverShape:
        R = rover.R_world
        o = np.array([rover.x, rover.y, rover.z])
        corners = o + (_BOX_UNIT * [rover.length_m / 2, rover.width_m / 2, rover.height_m]) @ R.T
        normals = _BOX_NORMALS @ R.T
        return cls(corners, normals, corners[_BOX_FACES].mean(axis=1), np.maximum(0.0, normals @ SUN),
                   rover.markers_world(R), R[:, 2])


@dataclass
class ImageFaults:
    """Faults injected into one flashing sequence (:func:`render_sequence`) or one capture
    (:func:`render_exposures`, which takes the time-varying ones, vibration and illumination,
    per exposure from :class:`Exposure` instead)."""

    dead_leds: tuple[int, ...] = ()
    vibration_px: float = 0.0            # rms image shift of every frame after the reference
    illumination_gain: float = 1.0       # background gain of the frames after the first LED frame
    overexposure: float = 1.0            # LED signal multiplier (>> 1: saturation and blooming)
    occluders: list[tuple[np.ndarray, float]] = field(default_factory=list)  # extra rocks
    led_gain: dict[int, float] = field(default_factory=dict)  # per-LED signal factor (a shadow), 1 if absent

    @property
    def any(self) -> bool:
        return bool(self.dead_leds or self.vibration_px or self.illumination_gain != 1.0
                    or self.overexposure != 1.0 or self.occluders
                    or any(g != 1.0 for g in self.led_gain.values()))

    def led_factor(self, led: int) -> float:
        """What the faults make of LED ``led``'s signal: 0 when dead, else overexposure x its gain."""
        if led in self.dead_leds:
            return 0.0
        return self.overexposure * self.led_gain.get(led, 1.0)


@dataclass
class Exposure:
    """One exposure of a capture, taken by both cameras together (:func:`render_exposures`):
    the LEDs lit, the true rover at mid-exposure and that time, and what the time-varying image
    faults make of it (background gain: illumination; image shift in pixels: head vibration)."""

    leds: tuple[int, ...]
    rover: RoverBody | None
    t_s: float = 0.0
    gain: float = 1.0
    shift_px: tuple[float, float] = (0.0, 0.0)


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
        self._h_median = np.float32(np.median(self.heights))
        #: per rock: (polygon as an OpenCV contour, top height, xy bounding box), for occlusion tests
        self._rock_tests = [self._rock_test(p, hh) for p, hh in self.rocks]
        #: the same tops and boxes as arrays, so that a line of sight is tested against all boxes at once
        self._rock_tops = np.array([top for _, top, _ in self._rock_tests], float)
        self._rock_boxes = np.array([box for _, _, box in self._rock_tests], float).reshape(-1, 4)
        #: every rock's prism (world vertices), stacked once for the views' culling
        self._prisms = [self._prism(p, hh) for p, hh in self.rocks]
        #: every rock's bounding sphere (centre, radius), for the views' culling
        self._rock_centres = np.array([q.mean(axis=0) for q in self._prisms], float).reshape(-1, 3)
        self._rock_radii = np.array([np.linalg.norm(q - c, axis=1).max()
                                     for q, c in zip(self._prisms, self._rock_centres, strict=True)], float)
        #: per camera: (the head pose and level the tiles are of, {tile (col, row): terrain})
        self._tiles: dict[bytes, tuple[bytes, dict[tuple[int, int], np.ndarray]]] = {}
        #: per camera: (the head pose the outlines are of, {rock: (distance, outline, top face) or None})
        self._outlines: dict[bytes, tuple[bytes, dict[int, tuple[float, np.ndarray, np.ndarray] | None]]] = {}
        #: False: every view ray-casts its own window and projects its rocks (the reference
        #: ``nkauto bench render`` times)
        self.tile_terrain = True

    # -- geometry --------------------------------------------------------------------------
    def ground_height(self, x: float, y: float) -> float:
        out = cv2.remap(self.heights, np.array([[(x - self.origin[0]) / self.res]], np.float32),
                        np.array([[(y - self.origin[1]) / self.res]], np.float32), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE)
        return float(out[0, 0])

    def _background(self, cam: Camera, R_ws: np.ndarray, P_h: np.ndarray, rays: np.ndarray, level: float) -> np.ndarray:
        """The terrain (texture under the sun) where each of ``rays`` (the camera's, (h, w, 3))
        meets the heightmap, the sky above the horizon."""
        M = (R_ws @ cam.R.T).astype(np.float32)
        d = cv2.transform(rays, M)  # world directions (h, w, 3)
        dx, dy, dz = cv2.split(d)
        C = (R_ws @ cam.centre_scs + P_h).astype(np.float32)
        down = dz < -1e-4
        inv = np.float32(-1.0) / np.minimum(dz, np.float32(-1e-4))  # 1 / -dz > 0
        ox, oy, r = np.float32(self.origin[0]), np.float32(self.origin[1]), np.float32(1.0 / self.res)
        t = (C[2] - self._h_median) * inv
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

    def forget_terrain(self) -> None:
        """Drop the terrain tiles and rock outlines kept (the next view ray-casts and projects
        afresh, as after re-pointing)."""
        self._tiles.clear()
        self._outlines.clear()

    def terrain(self, cam: Camera, R_ws: np.ndarray, P_h: np.ndarray, window: tuple[int, int, int, int],
                level: float) -> np.ndarray:
        """The terrain and sky (:meth:`_background`) in ``window`` of ``cam``, assembled from
        tiles of :data:`TERRAIN_TILE_PX` that are ray-cast once per head pose: the head holds
        its pointing for many fixes (the PTU's dead band) while the window follows the rover.
        Each pixel is the same as ray-cast on its own (the cast is per pixel)."""
        x0, y0, w, h = (int(v) for v in window)
        if not self.tile_terrain:
            return self._background(cam, R_ws, P_h, cam.rays(x0, y0, w, h), level)
        out = np.empty((h, w), np.float32)
        if not w or not h:
            return out
        tiles = _held(self._tiles, cam, _pose_key(R_ws, P_h) + np.float64(level).tobytes())
        T = TERRAIN_TILE_PX
        W, H = cam.image_size
        for ty in range(y0 // T, (y0 + h - 1) // T + 1):
            for tx in range(x0 // T, (x0 + w - 1) // T + 1):
                tile = tiles.get((tx, ty))
                a, b = tx * T, ty * T
                if tile is None:
                    tw, th = (min(T, W - a), min(T, H - b)) if 0 <= a < W and 0 <= b < H else (T, T)
                    tile = tiles[(tx, ty)] = self._background(cam, R_ws, P_h, cam.rays(a, b, tw, th), level)
                xa, xb = max(a, x0), min(a + tile.shape[1], x0 + w)
                ya, yb = max(b, y0), min(b + tile.shape[0], y0 + h)
                if xa < xb and ya < yb:
                    out[ya - y0:yb - y0, xa - x0:xb - x0] = tile[ya - b:yb - b, xa - a:xb - a]
        return out

    def rock_outlines(self, cam: Camera, R_ws: np.ndarray, P_h: np.ndarray,
                      rocks: Sequence[int]) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(distance from the camera, outline, top face outline) in ``cam``'s pixels of each of the
        scene's ``rocks`` (indices) that is wholly in front of it and not clipped away, in their
        order; kept per head pose as the terrain tiles are (the PTU holds its pointing over many
        captures), each the same as projected afresh."""
        kept = _held(self._outlines, cam, _pose_key(R_ws, P_h)) if self.tile_terrain else {}
        C = R_ws @ cam.centre_scs + P_h
        out = []
        for k in rocks:
            if k not in kept:
                kept[k] = _outline(cam, R_ws, P_h, C, self._prisms[k])
            seen = kept[k]
            if seen is not None:
                out.append(seen)
        return out

    @staticmethod
    def _fill(img: np.ndarray, pts: np.ndarray, value: float, window) -> None:
        """Anti-aliased convex polygon (pixel coords of the full image) blended into ``img``."""
        SceneRenderer._fill_all(img, pts[None], (value,), window)

    @staticmethod
    def _fill_all(img: np.ndarray, polys: np.ndarray, values: Sequence[float], window) -> None:
        """Anti-aliased convex polygons (``(k, n, 2)``, pixel coords of the full image) blended
        into ``img`` one after the other, polygon ``i`` with ``values[i]``: as :meth:`_fill` of
        each in turn, their boxes worked out in one pass."""
        x0, y0, w, h = window
        p = polys - (x0, y0)
        if not np.isfinite(p).all():   # a polygon with an undefined vertex has nothing to draw
            keep = np.isfinite(p).all(axis=(1, 2))
            p, values = p[keep], [v for v, k in zip(values, keep.tolist(), strict=True) if k]
        lo = np.maximum(np.floor(p.min(axis=1)) - 1, 0)
        hi = np.ceil(p.max(axis=1)) + 2
        q_all = np.round((p - lo[:, None, :]) * 16).astype(np.int32)
        for (lo_x, lo_y), (hi_x, hi_y), q, value in zip(lo.astype(int).tolist(), hi.astype(int).tolist(), q_all,
                                                       values, strict=True):
            hi_x, hi_y = min(hi_x, w), min(hi_y, h)
            if hi_x <= lo_x or hi_y <= lo_y:
                continue
            sub = img[lo_y:hi_y, lo_x:hi_x]
            mask = np.zeros(sub.shape, np.uint8)
            cv2.fillConvexPoly(mask, cv2.convexHull(q), 255, cv2.LINE_AA, 4)
            if BLEND is not None and jit.enabled():
                try:   # the same blend in one pass (nkauto.sim.paint_kernel)
                    wide = isinstance(value, np.generic) and np.result_type(np.float32, value) != np.float32
                    BLEND(sub, mask, float(value), wide)
                    continue
                except jit.KernelError:  # numba failed: the numpy code from now on
                    pass
            m = mask.astype(np.float32)
            m /= 255.0
            sub *= 1.0 - m
            m *= value
            sub += m

    def _prism(self, poly: np.ndarray, height: float) -> np.ndarray:
        base = np.array([self.ground_height(*poly.mean(axis=0))] * len(poly))
        lo = np.column_stack([poly, base - 0.02])
        hi = np.column_stack([poly, base + height])
        return np.vstack([lo, hi])

    def _rock_test(self, poly: np.ndarray, height: float) -> tuple[np.ndarray, float, np.ndarray]:
        poly = np.asarray(poly, float)
        top = self.ground_height(*poly.mean(axis=0)) + float(height)
        return poly.astype(np.float32).reshape(-1, 1, 2), top, np.r_[poly.min(axis=0), poly.max(axis=0)]

    def occluded(self, a: np.ndarray, b: np.ndarray, extra: Sequence[tuple[np.ndarray, float]] = ()) -> bool:
        """Whether the segment a-b (world) passes through a rock prism."""
        tests, tops, boxes = self._rock_tests, self._rock_tops, self._rock_boxes
        if extra:
            more = [self._rock_test(p, hh) for p, hh in extra]
            tests = tests + more
            tops = np.concatenate([tops, [top for _, top, _ in more]])
            boxes = np.vstack([boxes, [box for _, _, box in more]])
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        # the segment's box misses a prism's: no point of it is inside (the exact test below agrees)
        near_box = (lo[2] < tops) & (lo[0] <= boxes[:, 2]) & (hi[0] >= boxes[:, 0]) \
            & (lo[1] <= boxes[:, 3]) & (hi[1] >= boxes[:, 1])
        candidates = np.flatnonzero(near_box)
        if not len(candidates):
            return False
        s = np.linspace(0.0, 1.0, 200)[:, None]
        pts = a + s * (b - a)
        for k in candidates:
            path, top, _box = tests[k]
            near = pts[pts[:, 2] < top]
            if len(near) == 0:
                continue
            for q in near[:: max(1, len(near) // 60)]:
                if cv2.pointPolygonTest(path, (float(q[0]), float(q[1])), False) >= 0:
                    return True
        return False

    # -- images ----------------------------------------------------------------------------
    def render_scene(self, rig: StereoRig, camera: str, R_ws: np.ndarray, P_h: np.ndarray,
                     rover: RoverBody | None, window=None, extra_rocks=(), level: float | None = None) -> np.ndarray:
        """Noise-free image (float32 DN) of the terrain, rocks and rover, LEDs off."""
        return self.view(rig, camera, R_ws, P_h, window, extra_rocks, level).image(rover)

    def view(self, rig: StereoRig, camera: str, R_ws: np.ndarray, P_h: np.ndarray, window=None,
             extra_rocks=(), level: float | None = None) -> SceneView:
        """What ``camera`` sees of the static scene from a head pose (terrain, rocks): draw the
        rover into it with :meth:`SceneView.image`, as often as it moves."""
        return SceneView(self, rig, camera, R_ws, P_h, window, extra_rocks, level)

    def _draw_rover(self, img, shape: RoverShape, proj, C, level, window) -> None:
        """The rover's box (four sides and the cab top, no bottom), each face that looks towards
        the camera filled with its albedo under the sun."""
        uv, z = proj(shape.corners)
        facing = np.einsum("ij,ij->i", shape.normals, C - shape.centres) > 0
        in_front = (z[_BOX_FACES] > 0.05).all(axis=1)
        sun = shape.sun.tolist()
        seen = np.flatnonzero(facing & in_front)
        if len(seen):
            self._fill_all(img, uv[_BOX_FACES[seen]], [level * _BOX_ALBEDO[k] * (0.3 + 0.7 * sun[k])
                                                       for k in seen.tolist()], window)

    def led_spots(self, rig: StereoRig, camera: str, R_ws, P_h, rover: RoverBody, leds: Sequence[int],
                  extra_rocks=(), shape: RoverShape | None = None) -> list[tuple[int, float, float, float, float]]:
        """(led, u, v, energy DN, sigma px) of each lit, visible marker in ``camera``;
        ``shape``: the rover's :class:`RoverShape` when the caller has it."""
        cam = rig.cameras[camera]
        C = R_ws @ cam.centre_scs + P_h
        shape = shape or RoverShape.of(rover)
        Mw, nrm = shape.markers, shape.up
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
            u, vv = cam.project_point(Xc)
            out.append((i, u, vv, rig.led_energy_dn(dist, e), rig.spot_sigma_px(dist, e)))
        return out


class SceneView:
    """One camera's view of the static scene for one head pose: the terrain ray-cast once and
    the rocks projected once; :meth:`image` paints the rover in (painter's order with the
    rocks), so a capture of a moving rover redraws only what moves."""

    def __init__(self, scene: SceneRenderer, rig: StereoRig, camera: str, R_ws: np.ndarray, P_h: np.ndarray,
                 window=None, extra_rocks=(), level: float | None = None):
        cam = rig.cameras[camera]
        W, H = cam.image_size
        self.scene, self.cam = scene, cam
        self.window = tuple(window or (0, 0, W, H))
        self.level = rig.photometry.background_dn if level is None else level
        self.R_ws, self.P_h = R_ws, P_h
        self.C = R_ws @ cam.centre_scs + P_h
        x0, y0, w, h = self.window
        rays = cam.rays(x0, y0, w, h)
        self.terrain = scene.terrain(cam, R_ws, P_h, self.window, self.level)
        self.rocks: list[tuple[float, np.ndarray, np.ndarray]] = []  # distance, outline, top face outline
        seen = scene.rock_outlines(cam, R_ws, P_h, _rocks_near_window(scene, cam, R_ws, P_h, rays))
        for poly, height in extra_rocks:
            extra = _outline(cam, R_ws, P_h, self.C, scene._prism(np.asarray(poly, float), float(height)))
            if extra is not None:
                seen.append(extra)
        for dist, outline, top in seen:
            if outline[:, 0].max() < x0 or outline[:, 0].min() > x0 + w or outline[:, 1].max() < y0 \
                    or outline[:, 1].min() > y0 + h:
                continue
            self.rocks.append((dist, outline, top))

    def project(self, Xw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points -> pixels and depth along the camera axis."""
        Xc = self.cam.to_camera((Xw - self.P_h) @ self.R_ws)
        return self.cam.project_camera(Xc), Xc[:, 2]

    def image(self, rover: RoverBody | None, shape: RoverShape | None = None) -> np.ndarray:
        """Noise-free image (float32 DN) of the terrain, the rocks and ``rover``, LEDs off
        (``shape``: its :class:`RoverShape` when the caller has it)."""
        img = self.terrain.copy()
        objects: list[tuple[float, np.ndarray | None, np.ndarray | None]] = list(self.rocks)
        if rover is not None:
            objects.append((float(np.linalg.norm(np.array([rover.x, rover.y, rover.z]) - self.C)), None, None))
        for _dist, outline, top in sorted(objects, key=lambda o: -o[0]):
            if outline is not None and top is not None:
                self.scene._fill(img, outline, 0.55 * self.level, self.window)
                self.scene._fill(img, top, 0.95 * self.level, self.window)
            elif rover is not None:  # the one "rover" object
                self.scene._draw_rover(img, shape or RoverShape.of(rover), self.project, self.C, self.level,
                                       self.window)
        return img


def _outline(cam: Camera, R_ws: np.ndarray, P_h: np.ndarray, C: np.ndarray,
             prism: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
    """A rock prism (world vertices, base then top) as ``cam`` sees it from the optical centre
    ``C``: (distance, outline, top face outline), None when not wholly in front or clipped away."""
    Xc = cam.to_camera((prism - P_h) @ R_ws)
    if not np.all(Xc[:, 2] > 0.05):
        return None
    outline = cam.project_outline(Xc)   # clipped to the field of view before the lens
    top = cam.project_outline(Xc[len(Xc) // 2:])
    if outline is None or top is None:
        return None
    return float(np.linalg.norm(prism.mean(axis=0) - C)), outline, top


def _pose_key(R_ws: np.ndarray, P_h: np.ndarray) -> bytes:
    """A head pose (its rotation and position, exactly) as a key."""
    return np.ascontiguousarray(R_ws, float).tobytes() + np.ascontiguousarray(P_h, float).tobytes()


def _held(store: dict[bytes, tuple[bytes, dict[Any, Any]]], cam: Camera, pose_key: bytes) -> dict[Any, Any]:
    """What ``store`` keeps for ``cam`` (its intrinsics and mount, exactly) at ``pose_key``: a
    fresh dict after the head moved; at most four cameras kept, the oldest dropped."""
    cam_key = b"".join(np.ascontiguousarray(a, float).tobytes() for a in (cam.K, cam.dist, cam.R, cam.t))
    held = store.get(cam_key)
    if held is None or held[0] != pose_key:
        if len(store) >= 4 and cam_key not in store:
            store.pop(next(iter(store)))
        held = store[cam_key] = (pose_key, {})
    return held[1]


def _rocks_near_window(scene: SceneRenderer, cam: Any, R_ws: np.ndarray, P_h: np.ndarray,
                       rays: np.ndarray) -> list[int]:
    """Indices of the scene's rocks that may show in the window whose rays (camera frame,
    (h, w, 3)) are ``rays``: a rock is dropped only when its bounding sphere lies outside the
    cone round the window's centre ray that holds all of its border rays (no ray inside the
    window is further from the centre ray than the furthest on its border), widened by four
    pixels. What is kept goes through the exact per-rock test, so the image is the same as
    without this."""
    if not len(scene._rock_radii) or not rays.size:
        return []
    h, w = rays.shape[:2]
    border = np.concatenate([rays[0], rays[-1], rays[:, 0], rays[:, -1]]).astype(float)
    border /= np.linalg.norm(border, axis=1, keepdims=True)
    axis = rays[h // 2, w // 2].astype(float)
    axis /= np.linalg.norm(axis)
    half_angle = math.acos(min(1.0, float((border @ axis).min()))) + 4.0 / float(cam.K[0, 0])
    Xc = cam.to_camera((scene._rock_centres - P_h) @ R_ws)
    dist = np.linalg.norm(Xc, axis=1)
    inside = dist <= scene._rock_radii
    safe = np.where(inside, 1.0, dist)
    off_axis = np.arccos(np.clip((Xc @ axis) / safe, -1.0, 1.0))
    spread = np.arcsin(np.clip(scene._rock_radii / safe, 0.0, 1.0))
    return [int(k) for k in np.flatnonzero(inside | (off_axis - spread <= half_angle))]


def spot_patch(u: float, v: float, energy: float, sigma: float, origin=(0, 0),
               shape: tuple[int, int] = (0, 0)) -> tuple[int, int, np.ndarray] | None:
    """A pixel-integrated Gaussian spot (total ``energy`` DN) centred on (u, v) in an image of
    ``shape`` whose pixel (0, 0) is ``origin``: (row, column, float32 patch) of its part inside,
    or None when none is."""
    u -= origin[0]
    v -= origin[1]
    r = int(math.ceil(4 * sigma)) + 1
    iu, iv = int(round(u)), int(round(v))
    h, w = shape
    xa, xb = max(0, iu - r), min(w, iu + r + 1)
    ya, yb = max(0, iv - r), min(h, iv + r + 1)
    if xa >= xb or ya >= yb:
        return None
    s = math.sqrt(2.0) * sigma
    xs = np.arange(xa, xb + 1) - 0.5
    ys = np.arange(ya, yb + 1) - 0.5
    cx = erf((xs - u) / s)
    cy = erf((ys - v) / s)
    ex = (cx[1:] - cx[:-1]) / 2.0   # np.diff's own arithmetic, without its per-call cost
    ey = (cy[1:] - cy[:-1]) / 2.0
    return ya, xa, (energy * np.outer(ey, ex)).astype(np.float32)


def add_spot(img: np.ndarray, u: float, v: float, energy: float, sigma: float, origin=(0, 0)) -> None:
    """Add a pixel-integrated Gaussian spot (total ``energy`` DN) centred on (u, v)."""
    patch = spot_patch(u, v, energy, sigma, origin, img.shape)
    if patch is not None:
        _add_patch(img, patch)


def _add_patch(img: np.ndarray, patch: tuple[int, int, np.ndarray]) -> None:
    """Add a :func:`spot_patch` to ``img`` in place."""
    ya, xa, p = patch
    img[ya:ya + p.shape[0], xa:xa + p.shape[1]] += p


#: the side (px) of the terrain tiles :meth:`SceneRenderer.terrain` ray-casts and keeps per head pose
TERRAIN_TILE_PX = 64

#: read noise comes from one bank of standard normal samples (float32), drawn once from a fixed
#: seed: a frame takes a contiguous run of it at an offset drawn from the caller's generator.
#: Drawing 10^5 normals per frame was a third of an image-based dry run; an offset into 2^23
#: samples is one draw. Within a frame the samples are independent; two frames of a capture share
#: (shifted) samples with probability ~2 n / 2^23 per pair, which leaves each pixel's noise
#: independent from frame to frame (docs/vision.md, "Image synthesis").
NOISE_BANK_SIZE = 1 << 23
_noise_bank: np.ndarray | None = None


def noise_bank() -> np.ndarray:
    """The shared bank of N(0, 1) samples (float32, :data:`NOISE_BANK_SIZE`), built on first use."""
    global _noise_bank
    if _noise_bank is None:
        _noise_bank = np.random.default_rng(0x5EED).standard_normal(NOISE_BANK_SIZE, dtype=np.float32)
    return _noise_bank


def read_noise(shape: tuple[int, ...], rng: np.random.Generator, drawn: bool = False) -> np.ndarray:
    """A view of the noise bank (N(0, 1), float32) of ``shape``, at an offset drawn from ``rng``
    (one draw); frames larger than half the bank, or ``drawn``, draw their own samples (the
    reference the bank is benchmarked against, ``nkauto bench render``)."""
    n = math.prod(shape)
    bank = noise_bank()
    if drawn or n > len(bank) // 2:
        return rng.standard_normal(shape, dtype=np.float32)
    start = int(rng.integers(0, len(bank) - n + 1))
    return bank[start:start + n].reshape(shape)


def expose(img: np.ndarray, rng: np.random.Generator, noise_dn: float, saturation: float,
           bloom: bool = True, drawn_noise: bool = False,
           spot: tuple[int, int, np.ndarray] | None = None) -> np.ndarray:
    """Blooming of overexposed pixels along columns, read noise (:func:`read_noise`), 12-bit
    quantisation (uint16). ``spot``: a :func:`spot_patch` added to ``img`` first (``img`` itself
    is not written): where the kernels run and nothing blooms, only the spot's pixels are worked
    out from ``img`` plus the spot, with no copy of the whole image; the same frame either way."""
    unbloomed = False   # known not to bloom
    if spot is not None:
        ya, xa, p = spot
        sub = img[ya:ya + p.shape[0], xa:xa + p.shape[1]]
        if QUANTISE is None or SPOT is None or not jit.enabled() or not img.size \
                or (bloom and max(float(img.max()), float((sub + p).max())) > saturation):
            img = img.copy()   # the spot can only raise a pixel: the image's maximum is one of these
            _add_patch(img, spot)
            spot = None
        else:
            unbloomed = True
    out = img
    if bloom and not unbloomed and out.size and float(out.max()) > saturation:
        excess = np.maximum(out - np.float32(saturation), np.float32(0.0))
        if excess.any():
            k = np.ones((15, 1), np.float32) / 7.0
            out = np.minimum(out, np.float32(saturation)) + cv2.filter2D(excess, -1, k, borderType=cv2.BORDER_CONSTANT)
    if not out.size:
        return np.zeros(out.shape, np.uint16)
    noise = read_noise(out.shape, rng, drawn_noise)
    image = np.ascontiguousarray(out, np.float32)
    if QUANTISE is not None and jit.enabled():
        try:   # the same frame in one pass (nkauto.sim.expose_kernel)
            frame = np.empty(out.shape, np.uint16)
            flat_noise = np.ascontiguousarray(noise).reshape(-1)
            QUANTISE(image.reshape(-1), flat_noise, np.float32(noise_dn), np.float32(saturation + 0.49),
                     frame.reshape(-1))
            if spot is not None and SPOT is not None:   # its pixels again, from the image plus the spot
                SPOT(image, spot[2], spot[0], spot[1], flat_noise, np.float32(noise_dn),
                     np.float32(saturation + 0.49), frame)
            return frame
        except jit.KernelError:  # numba failed: the numpy code from now on
            pass
    if spot is not None:   # (the kernels failed) the spot into a copy, for the numpy code
        image = image.copy()
        _add_patch(image, spot)
    noisy: np.ndarray = np.asarray(cv2.scaleAdd(noise, float(noise_dn), image), np.float32)
    noisy += np.float32(0.5)  # truncation below rounds to nearest
    np.clip(noisy, 0.0, saturation + 0.49, out=noisy)
    return noisy.astype(np.uint16)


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
                gain = faults.led_factor(i)
                if i in on and gain > 0.0:
                    add_spot(img, u, v, e * gain, s, win[:2])
            if k >= 1 and faults.vibration_px > 0:
                d = rng.normal(0.0, faults.vibration_px, 2)
                shift = np.array([[1, 0, d[0]], [0, 1, d[1]]], np.float32)
                img = cv2.warpAffine(img, shift, (img.shape[1], img.shape[0]),
                                     flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            frames.append(Frame(cam, tuple(on), expose(img, rng, ph.noise_dn, ph.saturation_dn), tuple(win[:2])))
    return (frames, truth) if with_truth else frames


def clip_window(window: Sequence[int] | None, image_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """A region of interest ``(x0, y0, w, h)`` clipped to the sensor (None: the full frame)."""
    W, H = image_size
    if window is None:
        return (0, 0, W, H)
    x0, y0, w, h = (int(round(float(v))) for v in window)
    x1, y1 = min(W, x0 + max(0, w)), min(H, y0 + max(0, h))
    x0, y0 = min(max(0, x0), W), min(max(0, y0), H)
    return (x0, y0, max(0, x1 - x0), max(0, y1 - y0))


def _same_pose(a: RoverBody | None, b: RoverBody | None, tol: float = 1e-7) -> bool:
    if a is None or b is None:
        return a is b
    return all(abs(p - q) <= tol for p, q in zip((a.x, a.y, a.z, a.roll, a.pitch, a.yaw),
                                                 (b.x, b.y, b.z, b.roll, b.pitch, b.yaw), strict=True))


def render_exposures(scene: SceneRenderer, rig: StereoRig, R_ws: np.ndarray, P_h: np.ndarray,
                     exposures: Sequence[Exposure], rng: np.random.Generator,
                     faults: ImageFaults | None = None, windows: dict[str, Any] | None = None,
                     cameras: Sequence[str] = ("left", "right"), drawn_noise: bool = False) -> list[Frame]:
    """The frames of a capture in time order: for each exposure, one frame per camera (its
    window of the sensor, stamped with the exposure's ``t_s``), the rover drawn where it is at
    that exposure, the LEDs of the exposure lit.

    The terrain and the rocks are drawn once per camera (the head does not move during a
    capture; its vibration is an image shift), the rover and its LED spots again only when it
    has moved (by more than 0.1 um or 0.1 urad). ``faults`` gives the static image faults (dead
    LEDs, overexposure, occluders, per-LED gains); each :class:`Exposure` its background gain
    and image shift. Noise (and nothing else) is drawn from ``rng``: one draw per frame, in the
    order of the frames.
    """
    faults = faults or ImageFaults()
    ph = rig.photometry
    views, wins = {}, {}
    for cam in cameras:
        win = clip_window((windows or {}).get(cam), rig.cameras[cam].image_size)
        wins[cam] = win
        if win[2] > 0 and win[3] > 0:
            views[cam] = scene.view(rig, cam, R_ws, P_h, win, faults.occluders)
    # per camera: the rover last drawn, its image, its LED spots (led -> u, v, energy, sigma: the
    # visible ones) and the LEDs asked for so far
    drawn: dict[str, tuple[RoverBody | None, np.ndarray, dict[int, tuple[float, float, float, float]], set[int]]] = {}
    lit = sorted({i for ex in exposures for i in ex.leds if faults.led_factor(i) > 0.0})
    frames: list[Frame] = []
    shapes: dict[int, RoverShape] = {}   # by id() of the exposures' rovers: shared by the cameras

    def shape_of(rover: RoverBody) -> RoverShape:
        if id(rover) not in shapes:
            shapes[id(rover)] = RoverShape.of(rover)
        return shapes[id(rover)]

    for ex in exposures:
        for cam in cameras:
            win = wins[cam]
            if cam not in views:  # an empty window: nothing read out
                frames.append(Frame(cam, tuple(ex.leds), np.zeros((win[3], win[2]), np.uint16), win[:2], t_s=ex.t_s))
                continue
            last = drawn.get(cam)
            if last is None or not _same_pose(last[0], ex.rover):
                shape = None if ex.rover is None else shape_of(ex.rover)
                last = drawn[cam] = (ex.rover, views[cam].image(ex.rover, shape), {}, set())
                need = [i for i in ex.leds if faults.led_factor(i) > 0.0]  # a moving rover: this exposure's
            else:
                need = lit  # it stands: every LED of the capture at once
            body, base, spots, asked = last
            need = [i for i in need if i not in asked]
            if need and body is not None:
                asked.update(need)
                for i, u, v, e, sg in scene.led_spots(rig, cam, R_ws, P_h, body, need, faults.occluders,
                                                      shape_of(body)):
                    spots[i] = (u, v, e, sg)
            img: np.ndarray
            lit_here = [i for i in ex.leds if i in spots]
            dx, dy = ex.shift_px
            if ex.gain == 1.0 and len(lit_here) == 1 and not (dx or dy):
                # one spot on the image as drawn: expose adds it (its pixels only, no copy of the image)
                u, v, e, sigma = spots[lit_here[0]]
                spot = spot_patch(u, v, e * faults.led_factor(lit_here[0]), sigma, win[:2], base.shape)
                frames.append(Frame(cam, tuple(ex.leds), expose(base, rng, ph.noise_dn, ph.saturation_dn,
                                                                drawn_noise=drawn_noise, spot=spot), win[:2],
                                    t_s=ex.t_s))
                continue
            if ex.gain != 1.0:
                img = base * np.float32(ex.gain)
            elif lit_here:
                img = base.copy()
            else:
                img = base  # nothing is added to it (expose does not write its input)
            for i in lit_here:
                u, v, e, sigma = spots[i]
                add_spot(img, u, v, e * faults.led_factor(i), sigma, win[:2])
            if dx or dy:
                shift = np.array([[1, 0, dx], [0, 1, dy]], np.float32)
                img = cv2.warpAffine(img, shift, (img.shape[1], img.shape[0]),
                                     flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            frames.append(Frame(cam, tuple(ex.leds), expose(img, rng, ph.noise_dn, ph.saturation_dn,
                                                            drawn_noise=drawn_noise), win[:2],
                                t_s=ex.t_s))
    return frames
