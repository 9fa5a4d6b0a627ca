"""The head's pointing re-estimated on the ground from a downlinked image: has the PTU slipped?

The ground keeps a *reference pair*: a stereo pair the Imaging Head took at a known commanded
pointing (pan, tilt) while its calibration held (the lander takes it with the calibration
panorama, before the run). When the rover suspects a PTU offset (seed §6.3: the fixes jumped
by a rotation about the head), the lander points the head at the reference pointing again and
downlinks one left image. A pan encoder that slipped by ``delta`` makes the head look ``delta``
further round than it reads, so the terrain moves across the image.

The estimate (the ground's computation, all on the images):

1. Harris corners of the reference left image, matched into the reference right image by NCC
   (guided by the homography of the ground plane) and triangulated: terrain points in the world,
   through the calibrated head at the reference pointing;
2. a first ``delta`` on a grid: the one whose predicted image motion (the homography of the
   terrain points), applied to the reference, correlates best with the new image;
3. the terrain points are matched into the new image by NCC around their predicted positions;
4. ``delta`` is the least-squares fit (scipy, soft-L1 loss, so the rover and other moved things
   drop out) of the terrain points' reprojection into the new image, the camera centre moving
   with the pan - the head's cameras sit off the pan axis, so the parallax is modelled, not
   ignored.

Angles in radians; the SCS and the world frame as in :mod:`nkauto.camera.ptu`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from nkauto.camera.features import harris_corners, match_ncc, plane_homography
from nkauto.camera.ptu import PTU
from nkauto.camera.rig import StereoRig
from nkauto.ground.calibration.head import triangulate
from nkauto.types import PointingReference

#: the largest slip looked for (rad); the fault catalogue allows +-10 deg
MAX_SLIP_RAD = math.radians(12.0)
#: fewer terrain points matched into the new image than this: no estimate
MIN_MATCHES = 20
#: a match farther than this from the fitted model (px) is not counted as an inlier
INLIER_PX = 1.5
#: predict-match-fit rounds at most, and the NCC search half-size (px) of the first and later ones
ROUNDS = 3
SEARCH_PX = ((32, 32), (10, 10))
#: the first guess's grid step (rad): its error is at most half of it, well inside SEARCH_PX[0]
FIRST_GUESS_STEP_RAD = math.radians(0.2)


@dataclass(frozen=True)
class PanSlip:
    """The ground's estimate: the head looks ``angle_rad`` further round (about the pan axis)
    than its encoder reads. ``ok`` False (``why`` says why) when the images did not allow one."""

    ok: bool
    angle_rad: float = 0.0
    terrain_points: int = 0       # reference corners triangulated
    matches: int = 0              # of them found in the new image
    inliers: int = 0              # within INLIER_PX of the fit
    rms_px: float = math.nan      # of the inliers
    why: str = ""

    def as_json(self) -> dict:
        return {"ok": self.ok, "angle_deg": round(math.degrees(self.angle_rad), 4),
                "terrain_points": self.terrain_points, "matches": self.matches, "inliers": self.inliers,
                "rms_px": None if not math.isfinite(self.rms_px) else round(self.rms_px, 3), "why": self.why}


def _terrain_points(rig: StereoRig, ptu: PTU, head_m: np.ndarray, ref: PointingReference, ground_z_m: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(reference-left pixels (n, 2), world points (n, 3)) of the reference pair's terrain."""
    R_ws = ptu.R_world_scs(ref.pan_rad, ref.tilt_rad)
    corners = harris_corners(ref.left, max_corners=900, quality=1e-3, min_distance=10)
    if len(corners) == 0:
        return np.zeros((0, 2)), np.zeros((0, 3))
    # the ground plane z = ground_z_m in the SCS: n.X = d
    n_s = R_ws.T @ np.array([0.0, 0.0, 1.0])
    d_s = ground_z_m - float(head_m[2])
    L, R = rig.left, rig.right
    H = plane_homography(L.K, L.R.T, L.centre_scs, R.K, R.R.T, R.centre_scs, n_s, d_s)
    m = match_ncc(ref.left, ref.right, corners, H_ab=H, radius=(24, 12))
    if len(m) == 0:
        return np.zeros((0, 2)), np.zeros((0, 3))
    uv_l = corners[m.index]
    X_s, ok = triangulate(rig, uv_l, m.uv_b)
    X_w = X_s[ok] @ R_ws.T + head_m
    return uv_l[ok], X_w


def _project(rig: StereoRig, ptu: PTU, head_m: np.ndarray, pan: float, tilt: float, delta: float,
             X_w: np.ndarray) -> np.ndarray:
    """Left-camera pixels of world points with the pan slipped by ``delta``."""
    R_ws = ptu.slipped(delta).R_world_scs(pan, tilt)
    return rig.left.project((X_w - head_m) @ R_ws)


def _first_guess(rig: StereoRig, ptu: PTU, head_m: np.ndarray, ref: PointingReference, now_left: np.ndarray,
                 uv_ref: np.ndarray, X_w: np.ndarray) -> float:
    """The slip that best superimposes the reference on the new left image: for slips on a grid
    over +-MAX_SLIP_RAD, the reference is warped by the homography its terrain points predict and
    compared with the new image (normalised correlation over the overlap, at 1/4 scale)."""
    scale = 0.25
    S = np.diag([scale, scale, 1.0])
    a = cv2.resize(np.asarray(ref.left, np.float32), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    b = cv2.resize(np.asarray(now_left, np.float32), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    h, w = b.shape
    ones = np.ones_like(a)
    best, best_score = 0.0, -math.inf
    for d in np.arange(-MAX_SLIP_RAD, MAX_SLIP_RAD + 1e-12, FIRST_GUESS_STEP_RAD):
        H, _ = cv2.findHomography(uv_ref, _project(rig, ptu, head_m, ref.pan_rad, ref.tilt_rad, float(d), X_w), 0)
        if H is None:
            continue
        Hs = S @ H @ np.linalg.inv(S)
        warped = cv2.warpPerspective(a, Hs, (w, h), flags=cv2.INTER_LINEAR)
        valid = cv2.warpPerspective(ones, Hs, (w, h), flags=cv2.INTER_NEAREST) > 0.5
        if valid.sum() < 0.1 * valid.size:
            continue
        x, y = warped[valid], b[valid]
        x = x - x.mean()
        y = y - y.mean()
        score = float(x @ y / max(math.sqrt(float(x @ x) * float(y @ y)), 1e-9))
        if score > best_score:
            best, best_score = float(d), score
    return best


def estimate_pan_slip(rig: StereoRig, ptu: PTU, head_m: np.ndarray, ref: PointingReference, now_left: np.ndarray,
                      ground_z_m: float) -> PanSlip:
    """The pan slip that maps the reference pair's terrain onto ``now_left``, taken at the
    reference's commanded pointing (see the module doc). ``rig``, ``ptu``, ``head_m``: the head as
    calibrated (the SCS origin in the world); ``ground_z_m``: the ground's height near the lander
    (guides the stereo search only)."""
    head_m = np.asarray(head_m, dtype=np.float64)
    uv_ref, X_w = _terrain_points(rig, ptu, head_m, ref, ground_z_m)
    n_pts = len(X_w)
    if n_pts < MIN_MATCHES:
        return PanSlip(False, terrain_points=n_pts, why=f"only {n_pts} terrain points in the reference pair")
    pan, tilt = ref.pan_rad, ref.tilt_rad

    def residual(p: np.ndarray, X: np.ndarray, uv: np.ndarray) -> np.ndarray:
        return (_project(rig, ptu, head_m, pan, tilt, float(p[0]), X) - uv).ravel()

    delta = _first_guess(rig, ptu, head_m, ref, now_left, uv_ref, X_w)
    best = PanSlip(False, terrain_points=n_pts, why="the new image hardly overlaps the reference")
    for k in range(ROUNDS):  # predict, match, fit; again from the fit while it finds more matches
        pred = _project(rig, ptu, head_m, pan, tilt, delta, X_w)
        inside = rig.left.in_image(pred, margin=20.0)
        if inside.sum() < MIN_MATCHES:
            break
        H, _ = cv2.findHomography(uv_ref[inside], pred[inside], 0)
        if H is None:
            break
        m = match_ncc(ref.left, now_left, uv_ref[inside], H_ab=H, pred_b=pred[inside],
                      radius=SEARCH_PX[min(k, 1)])
        if len(m) <= best.matches:
            break
        X_m, uv_m = X_w[inside][m.index], m.uv_b
        if len(m) < MIN_MATCHES:
            best = PanSlip(False, delta, n_pts, len(m),
                           why=f"only {len(m)} terrain points found again in the new image")
            continue
        sol = least_squares(residual, [delta], args=(X_m, uv_m), loss="soft_l1", f_scale=0.5, x_scale=[1e-3])
        err = np.linalg.norm(residual(sol.x, X_m, uv_m).reshape(-1, 2), axis=1)
        keep = err < INLIER_PX
        delta = float(sol.x[0])
        if keep.sum() < MIN_MATCHES:
            best = PanSlip(False, delta, n_pts, len(m), int(keep.sum()), why="the matches do not agree")
            continue
        sol = least_squares(residual, sol.x, args=(X_m[keep], uv_m[keep]), x_scale=[1e-3])  # inliers, plain
        err = np.linalg.norm(residual(sol.x, X_m[keep], uv_m[keep]).reshape(-1, 2), axis=1)
        delta = float(sol.x[0])
        best = PanSlip(True, delta, n_pts, len(m), int(keep.sum()), float(np.sqrt(np.mean(err ** 2))))
    return best
