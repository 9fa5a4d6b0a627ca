"""Model-based stereo pose estimation (seed §6.6) as plain numpy functions.

1. :func:`triangulate` the markers seen by both cameras (linear DLT on undistorted coordinates);
2. :func:`linear_pose`: the analytic initial guess ``A = Y X^T (X X^T)^-1``, with the coplanar
   reduction (3rd OCS coordinate and 3rd column of R dropped, r3 = r1 x r2) and an explicit
   orthonormalisation;
3. :func:`gauss_newton` on the image-plane residuals of both cameras over the Euler z-x-z pose
   vector, with a double-sided numerical Jacobian (or the analytic one), optionally with the
   inclinometer's gravity direction as extra residuals;
4. :func:`estimate_pose`: all of it, plus the planar flip check, plausibility and a covariance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from nkauto.api import camera as cm


# -- vectorised geometry -----------------------------------------------------------------------
def euler_zxz_batch(a: np.ndarray, b: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(m,) angles -> (m, 3, 3) rotations Rz(a) Rx(b) Rz(g)."""
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    R = np.empty(a.shape + (3, 3))
    R[..., 0, 0] = ca * cg - sa * cb * sg
    R[..., 0, 1] = -ca * sg - sa * cb * cg
    R[..., 0, 2] = sa * sb
    R[..., 1, 0] = sa * cg + ca * cb * sg
    R[..., 1, 1] = -sa * sg + ca * cb * cg
    R[..., 1, 2] = -ca * sb
    R[..., 2, 0] = sb * sg
    R[..., 2, 1] = sb * cg
    R[..., 2, 2] = cb
    return R


def _euler_derivs(v: np.ndarray) -> list[np.ndarray]:
    """dR/dalpha, dR/dbeta, dR/dgamma at pose vector v."""
    a, b, g = v[:3]
    Rz_a, Rx_b, Rz_g = cm.rot_z(a), cm.rot_x(b), cm.rot_z(g)
    Gz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    Gx = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return [Gz @ Rz_a @ Rx_b @ Rz_g, Rz_a @ Gx @ Rx_b @ Rz_g, Rz_a @ Rx_b @ Gz @ Rz_g]


def project_poses(rig: Any, V: np.ndarray, X_ocs: np.ndarray) -> np.ndarray:
    """Pose vectors (m, 6) -> pixels (m, 2 cameras, n, 2)."""
    V = np.atleast_2d(V)
    R = euler_zxz_batch(V[:, 0], V[:, 1], V[:, 2])
    Xs = np.einsum("mij,nj->mni", R, X_ocs) + V[:, None, 3:6]
    return np.stack([rig.left.project(Xs), rig.right.project(Xs)], axis=1)


# -- steps of the estimator --------------------------------------------------------------------
def triangulate(rig: Any, uv_left: np.ndarray, uv_right: np.ndarray) -> np.ndarray:
    """Linear (DLT) triangulation of pixel pairs (n, 2) -> SCS points (n, 3)."""
    xl = rig.left.normalise(uv_left)
    xr = rig.right.normalise(uv_right)
    Pl, Pr = rig.left.P, rig.right.P
    A = np.stack([xl[:, :1] * Pl[2] - Pl[0], xl[:, 1:] * Pl[2] - Pl[1],
                  xr[:, :1] * Pr[2] - Pr[0], xr[:, 1:] * Pr[2] - Pr[1]], axis=1)
    _, _, Vt = np.linalg.svd(A)
    X = Vt[:, -1, :]
    return X[:, :3] / X[:, 3:]


def linear_pose(X_ocs: np.ndarray, Y_scs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Analytic initial guess (seed eq. 3-5): least-squares ``A`` with ``Y = A X`` in homogeneous
    coordinates, then the nearest rotation. Coplanar markers (OCS z = 0) use the reduced form."""
    X = np.asarray(X_ocs, float)
    Y = np.asarray(Y_scs, float)
    n = len(X)
    if np.allclose(X[:, 2], 0.0, atol=1e-9):
        Xh = np.column_stack([X[:, 0], X[:, 1], np.ones(n)])  # rank 3: drop the 3rd coordinate
        if np.linalg.matrix_rank(Xh) < 3:
            raise ValueError("markers are collinear")
        At = np.linalg.lstsq(Xh, Y, rcond=None)[0].T           # 3x3: [r1 r2 t]
        r1, r2, t = At[:, 0], At[:, 1], At[:, 2]
        scale = math.sqrt(np.linalg.norm(r1) * np.linalg.norm(r2))
        M = np.column_stack([r1, r2, np.cross(r1, r2) / max(scale, 1e-12)])
    else:
        Xh = np.column_stack([X, np.ones(n)])
        if np.linalg.matrix_rank(Xh) < 4:
            raise ValueError("degenerate marker layout")
        At = np.linalg.lstsq(Xh, Y, rcond=None)[0].T           # 3x4: [R t]
        M, t = At[:, :3], At[:, 3]
    R = cm.orthonormalise(M)
    # with R fixed, the best translation is the centroid difference
    t = Y.mean(axis=0) - R @ X.mean(axis=0)
    return R, t


@dataclass
class GNResult:
    v: np.ndarray
    cost: float            # sum of squared residuals (px^2, priors included)
    J: np.ndarray
    residuals: np.ndarray  # image residuals only (px)
    iterations: int
    converged: bool


def _residuals(rig, v, X_ocs, meas, mask, prior):
    uv = project_poses(rig, v, X_ocs)[0]
    r = (uv - meas)[mask]
    if prior is None:
        return r.ravel()
    up_scs, g_ocs, w = prior
    R = cm.euler_zxz_to_R(*v[:3])
    return np.concatenate([r.ravel(), w * (R.T @ up_scs - g_ocs)])


def _jacobian_numeric(rig, v, X_ocs, meas, mask, prior, h=1e-6):
    V = np.repeat(v[None], 12, axis=0)
    for i in range(6):
        V[2 * i, i] += h
        V[2 * i + 1, i] -= h
    uv = project_poses(rig, V, X_ocs)
    cols = (uv[0::2] - uv[1::2])[:, mask].reshape(6, -1) / (2 * h)
    J = cols.T
    if prior is not None:
        up_scs, g_ocs, w = prior
        pr = np.array([w * (cm.euler_zxz_to_R(*V[k, :3]).T @ up_scs) for k in range(12)])
        J = np.vstack([J, ((pr[0::2] - pr[1::2]) / (2 * h)).T])
    return J


def _jacobian_analytic(rig, v, X_ocs, meas, mask, prior):
    R = cm.euler_zxz_to_R(*v[:3])
    dR = _euler_derivs(v)
    Xs = X_ocs @ R.T + v[3:6]
    blocks = []
    for _ci, cam in enumerate((rig.left, rig.right)):
        Xc = cam.to_camera(Xs)
        x, y, z = Xc[:, 0], Xc[:, 1], Xc[:, 2]
        xn, yn = x / z, y / z
        k1, k2, p1, p2, k3 = cam.dist
        r2 = xn * xn + yn * yn
        rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        drad = k1 + 2 * k2 * r2 + 3 * k3 * r2 * r2  # d rad / d r2
        dxd_dx = rad + xn * drad * 2 * xn + 2 * p1 * yn + 6 * p2 * xn
        dxd_dy = xn * drad * 2 * yn + 2 * p1 * xn + 2 * p2 * yn
        dyd_dx = yn * drad * 2 * xn + 2 * p1 * xn + 2 * p2 * yn
        dyd_dy = rad + yn * drad * 2 * yn + 6 * p1 * yn + 2 * p2 * xn
        K = cam.K
        # d(u,v)/d(xn,yn)
        A = np.empty((len(x), 2, 2))
        A[:, 0, 0] = K[0, 0] * dxd_dx + K[0, 1] * dyd_dx
        A[:, 0, 1] = K[0, 0] * dxd_dy + K[0, 1] * dyd_dy
        A[:, 1, 0] = K[1, 1] * dyd_dx
        A[:, 1, 1] = K[1, 1] * dyd_dy
        # d(xn,yn)/d Xc
        B = np.zeros((len(x), 2, 3))
        B[:, 0, 0] = 1 / z
        B[:, 0, 2] = -x / (z * z)
        B[:, 1, 1] = 1 / z
        B[:, 1, 2] = -y / (z * z)
        AB = A @ B @ cam.R  # d(u,v)/d X_scs  (n, 2, 3)
        dX = np.stack([X_ocs @ D.T for D in dR] + [np.broadcast_to(e, X_ocs.shape) for e in np.eye(3)], axis=2)
        blocks.append(AB @ dX)  # (n, 2, 6)
    J = np.stack(blocks, axis=0)[mask]  # (k, 2, 6) ordered as the residuals
    J = J.reshape(-1, 6)
    if prior is not None:
        up_scs, g_ocs, w = prior
        J = np.vstack([J, np.column_stack([w * (D.T @ up_scs) for D in dR] + [np.zeros((3, 3))])])
    return J


def gauss_newton(rig: Any, X_ocs: np.ndarray, meas: np.ndarray, mask: np.ndarray, v0: np.ndarray,
                 prior=None, jacobian: str = "numeric", max_iter: int = 40, tol: float = 1e-9) -> GNResult:
    """Gauss-Newton over the z-x-z pose vector. ``meas`` (2 cameras, n, 2) pixels, ``mask``
    (2, n) which are observed; ``prior`` (up_scs, g_ocs, weight) adds the gravity residuals."""
    v = np.asarray(v0, float).copy()
    jac = _jacobian_analytic if jacobian == "analytic" else _jacobian_numeric
    r = _residuals(rig, v, X_ocs, meas, mask, prior)
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 -- after the loop, it is the iteration count
        J = jac(rig, v, X_ocs, meas, mask, prior)
        dv = np.linalg.lstsq(J, -r, rcond=None)[0]   # pseudo-inverse solution (seed eq. 11)
        v_new = v + dv
        r_new = _residuals(rig, v_new, X_ocs, meas, mask, prior)
        step = 1.0
        while r_new @ r_new > r @ r * (1 + 1e-9) and step > 1e-3:  # safeguard far from the optimum
            step *= 0.5
            v_new = v + step * dv
            r_new = _residuals(rig, v_new, X_ocs, meas, mask, prior)
        c_old, c_new = float(r @ r), float(r_new @ r_new)
        v, r = v_new, r_new
        # the pose correction fell below the limit (seed 6.6.3), or the cost stopped changing
        if np.max(np.abs(step * dv)) < tol or abs(c_old - c_new) <= 1e-12 * max(c_old, 1e-30) + 1e-20:
            converged = True
            break
    J = jac(rig, v, X_ocs, meas, mask, prior)
    n_img = int(mask.sum()) * 2
    return GNResult(v, float(r @ r), J, r[:n_img], it, converged)


# -- the whole estimator -----------------------------------------------------------------------
@dataclass
class PoseResult:
    status: str
    R: np.ndarray | None = None
    p: np.ndarray | None = None
    v: np.ndarray | None = None
    cov: np.ndarray | None = None            # 6x6 over the z-x-z pose vector
    residual_px: float = float("nan")        # rms image residual
    markers_used: list[int] = field(default_factory=list)
    iterations: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def gravity_prior(R_world_scs: np.ndarray, roll: float, pitch: float, sigma_rad: float, sigma_px: float):
    """Inclinometer residuals: world up seen in the OCS must match the measured gravity direction."""
    up_scs = np.asarray(R_world_scs).T @ np.array([0.0, 0.0, 1.0])
    g_ocs = cm.rot_x(-roll) @ cm.rot_y(-pitch) @ np.array([0.0, 0.0, 1.0])
    return up_scs, g_ocs, sigma_px / sigma_rad


def _pnp_candidates(rig, X_ocs, uv_left):
    """Both IPPE solutions of the left camera, as SCS pose vectors (flip candidates)."""
    if len(uv_left) < 4 or not np.allclose(X_ocs[:, 2], 0.0):
        return []
    try:
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(X_ocs.astype(np.float64), uv_left.astype(np.float64),
                                                 rig.left.K, rig.left.dist, flags=cv2.SOLVEPNP_IPPE)
    except cv2.error:
        return []
    out = []
    for rv, tv in zip(rvecs, tvecs):
        Rc = cv2.Rodrigues(rv)[0]
        R = rig.left.R.T @ Rc
        p = rig.left.R.T @ (tv.ravel() - rig.left.t)
        out.append(cm.pose_to_vector(R, p))
    return out


def estimate_pose(rig: Any, X_ocs: np.ndarray, centroids: dict[str, dict[int, tuple[float, float]]], *,
                  sigma_px: float = 0.3, prior=None, jacobian: str = "numeric", check_flip: bool = True,
                  flip_chi2: float = 9.0, max_rms_sigma: float = 4.0, min_markers: int = 4,
                  up_world_scs: np.ndarray | None = None) -> PoseResult:
    """Pose of the OCS in the SCS from marker centroids of both cameras.

    ``centroids[camera][led] = (u, v)``. Never returns a confident wrong pose: too few markers,
    a planar flip ambiguity or a failed plausibility check give a status other than ``ok``.
    """
    X_ocs = np.asarray(X_ocs, float)
    n = len(X_ocs)
    L, Rr = centroids.get("left", {}), centroids.get("right", {})
    both = sorted(i for i in L if i in Rr and 0 <= i < n)
    if len(both) < min_markers:
        missing = sorted(set(range(n)) - set(both))
        return PoseResult(f"too few markers: {len(both)} seen by both cameras, need {min_markers} "
                          f"(missing LED {', '.join(map(str, missing))})", markers_used=both)
    meas = np.full((2, n, 2), np.nan)
    mask = np.zeros((2, n), bool)
    for ci, c in enumerate((L, Rr)):
        for i in both:
            meas[ci, i] = c[i]
            mask[ci, i] = True
    Xb = X_ocs[both]
    Y = triangulate(rig, meas[0, both], meas[1, both])
    info: dict[str, Any] = {}
    # plausibility 1: the triangulated markers must keep the rigid model's distances
    dm = np.linalg.norm(Xb[:, None] - Xb[None], axis=-1)
    dy = np.linalg.norm(Y[:, None] - Y[None], axis=-1)
    zmax = float(np.max(Y[:, 2])) if np.all(np.isfinite(Y)) else float("inf")
    if not np.all(np.isfinite(Y)) or np.any(Y[:, 2] <= 0.1):
        return PoseResult("implausible: markers triangulate behind the cameras", markers_used=both)
    depth_sigma = zmax ** 2 / (rig.f_px * rig.baseline_m) * sigma_px * 2.0
    tol = 0.005 + 6.0 * depth_sigma
    info["rigidity_error_m"] = float(np.max(np.abs(dy - dm)))
    if info["rigidity_error_m"] > tol:
        return PoseResult(f"implausible: marker distances off the model by {info['rigidity_error_m'] * 1000:.0f} mm "
                          f"(tolerance {tol * 1000:.0f} mm)", markers_used=both, info=info)
    try:
        R0, p0 = linear_pose(Xb, Y)
    except ValueError as exc:
        return PoseResult(f"implausible: {exc}", markers_used=both)
    sols = [gauss_newton(rig, X_ocs, meas, mask, cm.pose_to_vector(R0, p0), prior, jacobian)]
    if check_flip:  # GN from each IPPE solution of the left camera that lies in another basin
        R1 = cm.euler_zxz_to_R(*sols[0].v[:3])
        for v0 in _pnp_candidates(rig, Xb, meas[0, both]):
            if math.degrees(cm.rotation_angle(cm.euler_zxz_to_R(*v0[:3]), R1)) > 2.0:
                sols.append(gauss_newton(rig, X_ocs, meas, mask, v0, prior, jacobian))
    sols = [s for s in sols if np.all(np.isfinite(s.v))]
    for s in sols:  # back to beta in [0, pi] (a candidate may wander to an equivalent Euler triple)
        s.v[:3] = cm.R_to_euler_zxz(cm.euler_zxz_to_R(*s.v[:3]))
    first = sols[0]
    sols.sort(key=lambda s: s.cost)
    if sols[0] is not first and math.degrees(cm.rotation_angle(cm.euler_zxz_to_R(*sols[0].v[:3]),
                                                                cm.euler_zxz_to_R(*first.v[:3]))) < 2.0:
        sols = [first] + [x for x in sols if x is not first]  # the same pose: keep the solution from the linear guess
    best = sols[0]
    R, p = cm.vector_to_pose(best.v)
    m = best.residuals.size
    rms = float(math.sqrt(np.mean(best.residuals ** 2)))
    dof = max(1, best.J.shape[0] - 6)
    s2 = max(sigma_px ** 2, best.cost / dof)
    info.update(linear_guess_error_deg=math.degrees(cm.rotation_angle(R0, R)), cost=best.cost, n_residuals=m)
    res = PoseResult("ok", R, p, best.v, None, rms, both, best.iterations, info)
    try:
        res.cov = s2 * np.linalg.inv(best.J.T @ best.J)
    except np.linalg.LinAlgError:
        res.status = "implausible: singular pose geometry"
        return res
    if not best.converged:
        res.status = "no convergence of the pose estimation"
        return res
    if rms > max_rms_sigma * sigma_px and rms > 0.5:
        res.status = f"implausible: image residual {rms:.2f} px (> {max_rms_sigma:g} sigma)"
        return res
    if p[2] <= 0:
        res.status = "implausible: rover behind the Imaging Head"
        return res
    if up_world_scs is not None:
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(R[:, 2] @ up_world_scs)))))
        info["tilt_deg"] = tilt
        if tilt > 45.0:
            res.status = f"implausible: rover tilted {tilt:.0f} deg"
            return res
    for other in sols[1:]:
        Ro = cm.euler_zxz_to_R(*other.v[:3])
        ang = math.degrees(cm.rotation_angle(R, Ro))
        if ang > 2.0:
            info["flip_cost_ratio"] = other.cost / max(best.cost, 1e-12)
            info["flip_angle_deg"] = ang
            if other.cost - best.cost < flip_chi2 * s2:
                res.status = (f"flip ambiguity: a second pose {ang:.0f} deg away fits as well "
                              f"(cost {other.cost:.2f} vs {best.cost:.2f} px^2)")
                return res
            break
    return res


def joint_optimum(rig: Any, X_ocs: np.ndarray, meas: np.ndarray, v_true: np.ndarray) -> np.ndarray:
    """Reference: the joint stereo least-squares optimum found by scipy from the true pose
    (the best any estimator can do with those centroids)."""
    from scipy.optimize import least_squares

    mask = np.all(np.isfinite(meas), axis=-1)
    def f(v: np.ndarray) -> np.ndarray:
        return (project_poses(rig, v, X_ocs)[0] - meas)[mask].ravel()

    return least_squares(f, v_true, method="lm", xtol=1e-14, ftol=1e-14).x
