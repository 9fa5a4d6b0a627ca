"""Relative calibration of the two cameras from terrain images only (seed 3.3).

Per stereo pair of the panorama: Harris corners in the left image, NCC matches in the right one
(guided by the nominal head through the ground plane, see :mod:`nkauto.camera.features`). The
correspondences of *all* segments are pooled — the rig does not change between segments — and
one fundamental matrix is estimated from the union by RANSAC (normalised 8-point hypotheses,
Sampson distance). Pooling also removes the planar degeneracy: over a flat terrain one pair is a
homography and fixes no F, but the ground plane lies differently in the rig frame in every
segment. Then ``E = K^T F K``, R and t from E (cheirality), ``|t|`` fixed to the nominal
baseline (the one thing images cannot give), and a Levenberg–Marquardt refinement of R and the
direction of t over all segments minimising the symmetric point-to-epipolar-line distances.

Convention: ``X_right = R X_left + t`` (camera frames, metres).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from nkauto.camera import PTU, Camera, StereoRig
from nkauto.camera.features import harris_corners, match_ncc, plane_homography
from nkauto.camera.panorama import Panorama, View, camera_pose_world
from nkauto.errors import UserError


# -- geometry helpers ----------------------------------------------------------------------------
def relative_pose(rig: StereoRig) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with ``X_right = R X_left + t``."""
    R = rig.right.R @ rig.left.R.T
    return R, rig.right.t - R @ rig.left.t


def rotvec(R: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(R, float))[0].ravel()


def rotmat(v) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(v, float).reshape(3, 1))[0]


def angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return math.degrees(np.linalg.norm(rotvec(np.asarray(Ra).T @ np.asarray(Rb))))


def direction_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def rig_from_relative(R: np.ndarray, t: np.ndarray, nominal: StereoRig) -> StereoRig:
    """The rig in the Imaging Head frame of seed 3.4.1: origin midway between the optical
    centres, orientation midway (geodesic) between the two cameras' (the nominal rig's SCS is
    exactly this frame). Intrinsics from ``nominal``."""
    half = rotmat(rotvec(R) / 2.0)
    R_l, R_r = half.T, half                     # R_r R_l^T = R
    t_l = -R.T @ np.asarray(t, float) / 2.0     # X_l of the midpoint of the centres
    t_r = R @ t_l + t
    L, Rc = nominal.left, nominal.right
    return StereoRig(Camera(L.K, L.dist, R_l, t_l, L.image_size, "left"),
                     Camera(Rc.K, Rc.dist, R_r, t_r, Rc.image_size, "right"), nominal.photometry)


def ideal_pixels(cam: Camera, uv: np.ndarray) -> np.ndarray:
    """Measured pixels -> undistorted pixels ``K [x_n, 1]`` (what F relates)."""
    xn = cam.normalise(np.asarray(uv, float))
    return xn @ cam.K[:2, :2].T + cam.K[:2, 2]


def ground_homography(rig: StereoRig, ptu: PTU, head, va: View, wa: str, vb: View, wb: str,
                      ground_z: float) -> np.ndarray:
    """A pixels -> B pixels through the plane z = ``ground_z`` for the given head model."""
    Ra, Ca = camera_pose_world(rig, ptu, head, va.pan_rad, va.tilt_rad, wa)
    Rb, Cb = camera_pose_world(rig, ptu, head, vb.pan_rad, vb.tilt_rad, wb)
    return plane_homography(rig.cameras[wa].K, Ra, Ca, rig.cameras[wb].K, Rb, Cb, np.array([0.0, 0.0, 1.0]), ground_z)


def nominal_ground_z(pano: Panorama) -> float:
    return float(pano.head_position_m[2] - pano.rig.photometry.head_height_m)


# -- stereo correspondences ---------------------------------------------------------------------
@dataclass
class PairMatches:
    """Stereo correspondences of one view: measured pixels (with any added noise)."""

    ring: int
    segment: int
    uv_left: np.ndarray
    uv_right: np.ndarray

    def __len__(self) -> int:
        return len(self.uv_left)


def stereo_matches(pano: Panorama, view: View, rig: StereoRig | None = None, max_corners: int = 1500,
                   min_distance: float = 5.0, radius: tuple[int, int] | None = None) -> PairMatches:
    """Harris corners of the left image matched by NCC in the right image (guided by the ground
    plane seen through ``rig`` or the panorama's nominal rig)."""
    rig = rig or pano.rig
    if radius is None:  # disparity spread of the relief and ~1 deg of rig misalignment, scaled with f
        s = rig.f_px / 1250.0
        radius = (int(48 * s), int(20 * s))
    pts = harris_corners(view.left, max_corners=max_corners, min_distance=min_distance)
    H = ground_homography(rig, pano.ptu, pano.head_position_m, view, "left", view, "right", nominal_ground_z(pano))
    m = match_ncc(view.left, view.right, pts, H, radius=radius)
    return PairMatches(view.ring, view.segment, pts[m.index], m.uv_b)


def all_stereo_matches(pano: Panorama, progress=None, **kw) -> list[PairMatches]:
    out = []
    for k, v in enumerate(pano.views):
        out.append(stereo_matches(pano, v, **kw))
        if progress:
            progress(f"stereo matches ring {v.ring} segment {v.segment}: {len(out[-1])} ({k + 1}/{len(pano.views)})")
    return out


def with_noise(matches: list[PairMatches], noise_px: float, rng: np.random.Generator) -> list[PairMatches]:
    """The matches with N(0, noise_px) added to every coordinate of both images."""
    if noise_px <= 0:
        return matches
    return [PairMatches(m.ring, m.segment, m.uv_left + rng.normal(0, noise_px, m.uv_left.shape),
                        m.uv_right + rng.normal(0, noise_px, m.uv_right.shape)) for m in matches]


# -- fundamental matrix ---------------------------------------------------------------------------
def _hartley(x: np.ndarray) -> np.ndarray:
    c = x.mean(axis=0)
    s = math.sqrt(2.0) / max(np.mean(np.linalg.norm(x - c, axis=1)), 1e-12)
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


def _design(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Rows of ``x2^T F x1 = 0`` (x: (..., n, 2) normalised), shape (..., n, 9)."""
    u1, v1, u2, v2 = x1[..., 0], x1[..., 1], x2[..., 0], x2[..., 1]
    o = np.ones_like(u1)
    return np.stack([u2 * u1, u2 * v1, u2, v2 * u1, v2 * v1, v2, u1, v1, o], axis=-1)


def _rank2(F: np.ndarray) -> np.ndarray:
    U, s, Vt = np.linalg.svd(F)
    s[..., 2] = 0.0
    return U @ (s[..., :, None] * Vt)


def eight_point(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Normalised 8-point F (rank 2, ``x2^T F x1 = 0``) from n >= 8 pixel correspondences."""
    T1, T2 = _hartley(x1), _hartley(x2)
    a = (x1 @ T1[:2, :2].T) + T1[:2, 2]
    b = (x2 @ T2[:2, :2].T) + T2[:2, 2]
    _, _, Vt = np.linalg.svd(_design(a, b), full_matrices=False)
    F = _rank2(Vt[-1].reshape(3, 3))
    F = T2.T @ F @ T1
    return F / np.linalg.norm(F)


def null_space_spread(x1: np.ndarray, x2: np.ndarray) -> float:
    """Degeneracy of correspondences for F: ``sigma_7 / sigma_9`` of the normalised 8-point
    system. Points of one plane satisfy a homography, the system then has (up to noise) a
    three-dimensional null space and F is not fixed (ratio near 1); a general scene leaves one
    null vector (ratio >> 1)."""
    T1, T2 = _hartley(x1), _hartley(x2)
    a = (x1 @ T1[:2, :2].T) + T1[:2, 2]
    b = (x2 @ T2[:2, :2].T) + T2[:2, 2]
    s = np.linalg.svd(_design(a, b), compute_uv=False)
    return float(s[6] / max(s[8], 1e-300))


def sampson(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson distances (pixels) of correspondences for one F (3, 3) or a stack (k, 3, 3)."""
    h1 = np.hstack([x1, np.ones((len(x1), 1))])
    h2 = np.hstack([x2, np.ones((len(x2), 1))])
    Fx1 = h1 @ np.swapaxes(F, -1, -2)        # (..., n, 3)
    Ftx2 = h2 @ F
    e = np.sum(h2 * Fx1, axis=-1)
    den = Fx1[..., 0] ** 2 + Fx1[..., 1] ** 2 + Ftx2[..., 0] ** 2 + Ftx2[..., 1] ** 2
    return np.abs(e) / np.sqrt(np.maximum(den, 1e-300))


@dataclass
class FResult:
    F: np.ndarray
    inliers: np.ndarray      # bool over the pooled correspondences
    iterations: int


def ransac_fundamental(x1: np.ndarray, x2: np.ndarray, rng: np.random.Generator, threshold_px: float = 2.0,
                       confidence: float = 0.999, max_iter: int = 3000, batch: int = 128) -> FResult:
    """RANSAC over normalised 8-point hypotheses (batched), Sampson distance; the consensus set
    is refitted (8-point on all inliers) until it stops growing."""
    n = len(x1)
    if n < 8:
        raise UserError(f"fundamental matrix: only {n} correspondences, need at least 8")
    T1, T2 = _hartley(x1), _hartley(x2)
    a = (x1 @ T1[:2, :2].T) + T1[:2, 2]
    b = (x2 @ T2[:2, :2].T) + T2[:2, 2]
    best: np.ndarray | None = None
    best_count, it, need = -1, 0, max_iter
    while it < min(need, max_iter):
        k = min(batch, max_iter - it)
        idx = rng.integers(0, n, (k, 8))  # a rare repeated index only wastes a hypothesis
        A = _design(a[idx], b[idx])                           # (k, 8, 9)
        _, _, Vt = np.linalg.svd(A)
        F = _rank2(Vt[:, -1].reshape(k, 3, 3))
        F = np.swapaxes(T2, 0, 1) @ F @ T1
        d = sampson(F, x1, x2)                                 # (k, n)
        counts = (d < threshold_px).sum(axis=1)
        j = int(np.argmax(counts))
        if counts[j] > best_count:
            best_count, best = int(counts[j]), F[j]
            w = best_count / n
            need = int(math.ceil(math.log(1 - confidence) / math.log(max(1e-12, 1 - w ** 8)))) if w < 1 else 0
        it += k
    if best is None:  # the first batch always sets it
        raise ValueError(f"max_iter must be >= 1, got {max_iter}")
    inl = sampson(best, x1, x2) < threshold_px
    F = best
    for _ in range(5):
        F = eight_point(x1[inl], x2[inl])
        new = sampson(F, x1, x2) < threshold_px
        if new.sum() <= inl.sum():
            inl = new if new.sum() >= 8 else inl
            break
        inl = new
    return FResult(F, inl, it)


# -- from F to R, t ------------------------------------------------------------------------------------
def essential_from_F(F: np.ndarray, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    """``E = K2^T F K1`` projected on the essential manifold (singular values 1, 1, 0)."""
    E = K2.T @ F @ K1
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def pose_from_E(E: np.ndarray, xn1: np.ndarray, xn2: np.ndarray, baseline_m: float) -> tuple[np.ndarray, np.ndarray]:
    """R, t from E by the cheirality test (the most points in front of both cameras, OpenCV's
    decomposition), ``|t|`` = ``baseline_m``."""
    _, R, t, _ = cv2.recoverPose(E, xn1.astype(np.float64), xn2.astype(np.float64), np.eye(3))
    return R, t.ravel() / np.linalg.norm(t) * baseline_m


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def epipolar_residuals(R: np.ndarray, t: np.ndarray, xn1: np.ndarray, xn2: np.ndarray, f_px: float) -> np.ndarray:
    """Symmetric point-to-epipolar-line distances (pixels; 2n values) for normalised points."""
    E = _skew(t) @ R
    h1 = np.hstack([xn1, np.ones((len(xn1), 1))])
    h2 = np.hstack([xn2, np.ones((len(xn2), 1))])
    l2 = h1 @ E.T
    l1 = h2 @ E
    e = np.sum(h2 * l2, axis=1)
    return f_px * np.concatenate([e / np.hypot(l2[:, 0], l2[:, 1]), e / np.hypot(l1[:, 0], l1[:, 1])])


def refine_lm(R0: np.ndarray, t0: np.ndarray, xn1: np.ndarray, xn2: np.ndarray,
              f_px: float) -> tuple[np.ndarray, np.ndarray, object]:
    """Levenberg–Marquardt (scipy ``least_squares``, method 'lm') over the rotation (3) and the
    direction of t (2, |t| fixed) minimising :func:`epipolar_residuals`."""
    b = float(np.linalg.norm(t0))
    d0 = np.asarray(t0, float) / b
    u1 = np.cross(d0, [0.0, 1.0, 0.0] if abs(d0[1]) < 0.9 else [1.0, 0.0, 0.0])
    u1 /= np.linalg.norm(u1)
    u2 = np.cross(d0, u1)

    def unpack(p):
        d = d0 + p[3] * u1 + p[4] * u2
        return rotmat(p[:3]) @ R0, b * d / np.linalg.norm(d)

    def fun(p):
        R, t = unpack(p)
        return epipolar_residuals(R, t, xn1, xn2, f_px)

    sol = least_squares(fun, np.zeros(5), method="lm", x_scale=np.full(5, 1e-3))
    R, t = unpack(sol.x)
    return R, t, sol


# -- the whole relative calibration ------------------------------------------------------------------
@dataclass
class RelativeResult:
    R: np.ndarray                 # X_right = R X_left + t
    t: np.ndarray
    R_linear: np.ndarray          # from the pooled F only (before LM)
    t_linear: np.ndarray
    inliers: list[np.ndarray]     # per pair, bool
    n_matches: int
    n_inliers: int
    rms_px: float                 # symmetric epipolar distance RMS over the inliers after LM
    ransac_iterations: int
    info: dict = field(default_factory=dict)

    def rig(self, nominal: StereoRig) -> StereoRig:
        return rig_from_relative(self.R, self.t, nominal)


def _pooled(rig: StereoRig, matches: list[PairMatches]):
    x1 = np.vstack([ideal_pixels(rig.left, m.uv_left) for m in matches if len(m)] or [np.zeros((0, 2))])
    x2 = np.vstack([ideal_pixels(rig.right, m.uv_right) for m in matches if len(m)] or [np.zeros((0, 2))])
    return x1, x2


def calibrate_relative(rig_nominal: StereoRig, matches: list[PairMatches], rng: np.random.Generator,
                       threshold_px: float = 2.0, refine: bool = True) -> RelativeResult:
    """Pooled RANSAC F -> E -> (R, t) -> LM over every pair given in ``matches`` (one pair alone
    is the single-pair estimate)."""
    x1, x2 = _pooled(rig_nominal, matches)
    if len(x1) < 8:
        raise UserError(f"relative calibration: only {len(x1)} stereo correspondences in the panorama, need >= 8 "
                        "(too little texture or overlap?)")
    fr = ransac_fundamental(x1, x2, rng, threshold_px)
    K1, K2 = rig_nominal.left.K, rig_nominal.right.K
    E = essential_from_F(fr.F, K1, K2)
    xn1 = (x1 - K1[:2, 2]) @ np.linalg.inv(K1[:2, :2]).T
    xn2 = (x2 - K2[:2, 2]) @ np.linalg.inv(K2[:2, :2]).T
    inl = fr.inliers
    R_lin, t_lin = pose_from_E(E, xn1[inl], xn2[inl], rig_nominal.baseline_m)
    f = 0.5 * (K1[0, 0] + K2[0, 0])
    R, t = R_lin, t_lin
    if refine:
        R, t, _ = refine_lm(R_lin, t_lin, xn1[inl], xn2[inl], f)
        r = epipolar_residuals(R, t, xn1, xn2, f).reshape(2, -1)
        inl = np.max(np.abs(r), axis=0) < threshold_px
        R, t, _ = refine_lm(R, t, xn1[inl], xn2[inl], f)
    r = epipolar_residuals(R, t, xn1[inl], xn2[inl], f)
    per, k = [], 0
    for m in matches:
        per.append(inl[k:k + len(m)])
        k += len(m)
    return RelativeResult(R, t, R_lin, t_lin, per, len(x1), int(inl.sum()), float(np.sqrt(np.mean(r ** 2))),
                          fr.iterations)


def essential_anchor(rig: StereoRig, m: PairMatches, threshold_px: float = 1.0) -> tuple[np.ndarray, np.ndarray] | None:
    """The baseline method: OpenCV ``findEssentialMat`` (5-point RANSAC) + ``recoverPose`` on one
    pair; ``|t|`` = nominal baseline. None when OpenCV finds no E."""
    if len(m) < 5:
        return None
    x1, x2 = ideal_pixels(rig.left, m.uv_left), ideal_pixels(rig.right, m.uv_right)
    K = rig.left.K
    E, mask = cv2.findEssentialMat(x1, x2, K, cv2.RANSAC, 0.999, threshold_px)
    if E is None or E.shape != (3, 3):
        return None
    _, R, t, _ = cv2.recoverPose(E, x1, x2, K, mask=mask)
    return R, t.ravel() / np.linalg.norm(t) * rig.baseline_m
