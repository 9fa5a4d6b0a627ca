"""Stereo rectification of one Imaging Head view (OpenCV), and the geometry of the rectified pair.

The raw 12-bit images are first reduced by ``scale`` (``cv2.INTER_AREA``, intrinsics scaled to
match: the dense matcher works at a modest size), then ``cv2.stereoRectify`` (principal points
shifted apart to keep the toed-in cameras' overlap, ``alpha = 0``: only pixels seen by the source
camera) and ``cv2.initUndistortRectifyMap``
remap both images to standard geometry: epipolar lines are image rows, and a world point at
rectified depth ``z`` has disparity ``d = u_left - u_right = f B / z + doffs`` (``doffs``, the
disparity at infinity, may make ``d`` negative).

:class:`RectifiedPair` keeps what the terrain algorithms need: the rectified images, which of
their pixels are real (``valid_left``/``valid_right``), the common rotation of both rectified
cameras in the world and their centres, so that world points project to ``(u, v, d)`` and back.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from nkauto.api.camera import PTU, Camera, StereoRig


def camera_world_pose(cam: Camera, ptu: PTU, head_position_m, pan_rad: float, tilt_rad: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(R_world_cam, C_world) of one camera: ``X_world = R_world_cam X_cam + C_world``."""
    R_ws = ptu.R_world_scs(pan_rad, tilt_rad)
    return R_ws @ cam.R.T, R_ws @ cam.centre_scs + np.asarray(head_position_m, float)


def scaled_camera(cam: Camera, scale: float) -> Camera:
    """The same camera after resizing its image by ``scale`` (pixel centres at integers)."""
    K = cam.K.copy()
    K[0, 0] *= scale
    K[1, 1] *= scale
    K[0, 1] *= scale
    K[0, 2] = (K[0, 2] + 0.5) * scale - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * scale - 0.5
    w, h = cam.image_size
    return Camera(K, cam.dist, cam.R, cam.t, (int(round(w * scale)), int(round(h * scale))), cam.name)


def reduce_image(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    img = np.asarray(img, dtype=np.float32)
    if (img.shape[1], img.shape[0]) == tuple(size):
        return img
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA)


@dataclass
class RectifiedPair:
    """A rectified stereo pair (float32 images) and its world geometry."""

    left: np.ndarray
    right: np.ndarray
    valid_left: np.ndarray       # bool: rectified pixel maps inside the source image
    valid_right: np.ndarray
    f: float                     # rectified focal length (px)
    cx: float                    # left principal point
    cy: float
    doffs: float                 # cx_left - cx_right: disparity at infinity
    baseline_m: float
    R_world_rect: np.ndarray     # X_world = R_world_rect X_rect + C_left
    C_left: np.ndarray
    C_right: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.left.shape

    def project(self, X_world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World points (..., 3) -> left (u, v), disparity d and rectified depth z (..., each)."""
        Xr = (np.asarray(X_world, float) - self.C_left) @ self.R_world_rect
        z = Xr[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.f * Xr[..., 0] / z + self.cx
            v = self.f * Xr[..., 1] / z + self.cy
            d = self.f * self.baseline_m / z + self.doffs
        return u, v, d, z

    def rays_world(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Directions (..., 3) in the world of the left rectified pixels (u, v), rectified z = 1."""
        x = (np.asarray(u, float) - self.cx) / self.f
        y = (np.asarray(v, float) - self.cy) / self.f
        return np.stack([x, y, np.ones_like(x)], axis=-1) @ self.R_world_rect.T

    def reproject(self, u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
        """World points (..., 3) of left pixels (u, v) with disparity d (> doffs)."""
        z = self.f * self.baseline_m / (np.asarray(d, float) - self.doffs)
        return self.C_left + self.rays_world(u, v) * z[..., None]

    def disparity_band(self, z_lo: float, z_hi: float, margin_px: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """Per-row integer disparity band (d_lo, d_hi), each (H,), covering ground between world
        heights ``z_lo`` and ``z_hi`` (a ray that misses that slab counts as seeing infinity)."""
        h, w = self.shape
        us, vs = np.meshgrid(np.linspace(0, w - 1, 17), np.arange(h, dtype=float))
        ray = self.rays_world(us, vs)
        dz = ray[..., 2]
        ds = []
        for zz in (z_lo, z_hi):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (zz - self.C_left[2]) / dz  # rectified depth at which the ray reaches height zz
            t = np.where((dz < 0) & (t > 0), t, np.inf)
            ds.append(self.f * self.baseline_m / t + self.doffs)
        d = np.concatenate(ds, axis=1)
        return (np.floor(d.min(axis=1)).astype(int) - margin_px, np.ceil(d.max(axis=1)).astype(int) + margin_px)

    def disparity_range(self, z_lo: float, z_hi: float, margin_px: int = 3) -> tuple[int, int]:
        """One band [d_min, d_max] for the whole image (what StereoBM/SGBM take)."""
        lo, hi = self.disparity_band(z_lo, z_hi, margin_px)
        return int(lo.min()), int(max(hi.max(), lo.min() + 8))


def rectify_view(rig: StereoRig, ptu: PTU, head_position_m, pan_rad: float, tilt_rad: float,
                 left: np.ndarray, right: np.ndarray, scale: float = 0.25) -> RectifiedPair:
    """Reduce, undistort and rectify one view's images for the matcher (see module docstring)."""
    cl, cr = scaled_camera(rig.left, scale), scaled_camera(rig.right, scale)
    size = cl.image_size
    # X_right = R X_left + T (both cameras in the same head frame)
    R = cr.R @ cl.R.T
    T = cr.t - R @ cl.t
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(cl.K, cl.dist, cr.K, cr.dist, size, R, T.reshape(3, 1),
                                                flags=0, alpha=0.0)
    out = []
    for cam, img, Rr, P in ((cl, left, R1, P1), (cr, right, R2, P2)):
        mx, my = cv2.initUndistortRectifyMap(cam.K, cam.dist, Rr, P, size, cv2.CV_32FC1)
        src = reduce_image(img, size)
        rect = cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        w, h = size
        valid = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
        out.append((rect, valid))
    R_wc_l, C_l = camera_world_pose(rig.left, ptu, head_position_m, pan_rad, tilt_rad)
    _, C_r = camera_world_pose(rig.right, ptu, head_position_m, pan_rad, tilt_rad)
    baseline = float(-P2[0, 3] / P2[0, 0])
    return RectifiedPair(out[0][0], out[1][0], out[0][1], out[1][1], float(P1[0, 0]), float(P1[0, 2]),
                         float(P1[1, 2]), float(P1[0, 2] - P2[0, 2]), baseline, R_wc_l @ R1.T, C_l, C_r)
