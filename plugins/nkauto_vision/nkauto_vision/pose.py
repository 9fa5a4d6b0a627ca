"""Model-based stereo pose estimation (seed §6.6) as plain numpy functions.

1. :func:`triangulate` the markers seen by both cameras (linear DLT on undistorted coordinates);
2. an initial guess: :func:`linear_pose` (``A = Y X^T (X X^T)^-1``, with the coplanar reduction:
   3rd OCS coordinate and 3rd column of R dropped, r3 = r1 x r2, then an explicit
   orthonormalisation) from three or more triangulated markers; from two, the prediction and a
   one-dimensional search of the rotation about the line through them (:func:`axis_candidates`);
3. :func:`gauss_newton` on the image-plane residuals of every marker seen by either camera, over
   the Euler z-x-z pose vector, with a double-sided numerical Jacobian or the analytic one (both
   evaluated in one vectorised pass with the residuals), optionally with the inclinometer's gravity
   direction as extra residuals;
4. :func:`estimate_pose`: all of it, plus the well-posedness judgement (information matrix,
   residual degrees of freedom), the planar flip check, plausibility and a covariance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from nkauto.api import camera as cm

CAMERAS = ("left", "right")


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


def _rot_and_derivs(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R and (3, 3, 3) dR/d(alpha, beta, gamma), from the closed-form entries."""
    ca, sa = math.cos(v[0]), math.sin(v[0])
    cb, sb = math.cos(v[1]), math.sin(v[1])
    cg, sg = math.cos(v[2]), math.sin(v[2])
    R = np.array([[ca * cg - sa * cb * sg, -ca * sg - sa * cb * cg, sa * sb],
                  [sa * cg + ca * cb * sg, -sa * sg + ca * cb * cg, -ca * sb],
                  [sb * sg, sb * cg, cb]])
    dR = np.array([
        [[-sa * cg - ca * cb * sg, sa * sg - ca * cb * cg, ca * sb],     # d/dalpha = Gz R
         [ca * cg - sa * cb * sg, -ca * sg - sa * cb * cg, sa * sb],
         [0.0, 0.0, 0.0]],
        [[sa * sb * sg, sa * sb * cg, sa * cb],                          # d/dbeta
         [-ca * sb * sg, -ca * sb * cg, -ca * cb],
         [cb * sg, cb * cg, -sb]],
        [[-ca * sg - sa * cb * cg, -ca * cg + sa * cb * sg, 0.0],       # d/dgamma = R Gz
         [-sa * sg + ca * cb * cg, -sa * cg - ca * cb * sg, 0.0],
         [sb * cg, -sb * sg, 0.0]]])
    return R, dR


class _Cameras:
    """Both cameras' parameters stacked (index 0 left, 1 right) for vectorised projection."""

    def __init__(self, rig: Any):
        cams = (rig.left, rig.right)
        self.R = np.array([c.R for c in cams])          # (2, 3, 3)
        self.t = np.array([c.t for c in cams])          # (2, 3)
        K = np.array([c.K for c in cams])
        self.fx, self.s, self.cx = K[:, 0, 0], K[:, 0, 1], K[:, 0, 2]
        self.fy, self.cy = K[:, 1, 1], K[:, 1, 2]
        self.dist = np.array([c.dist for c in cams])    # (2, 5)
        # the same intrinsics in both cameras (scalars broadcast faster); only k1 (then the exact
        # same numbers with fewer operations)
        self.same = bool(np.array_equal(K[0], K[1]) and np.array_equal(self.dist[0], self.dist[1]))
        self.k1_only = bool(np.all(self.dist[:, 1:] == 0.0))
        sh = (2, 1)                                     # per camera, broadcast over the markers
        self.intr = tuple(x.reshape(sh) for x in (self.fx, self.s, self.cx, self.fy, self.cy)) + \
            (self.dist.reshape(2, 1, 5),)
        # the k1-only model as matrices: pixels = (x_n (1 + k1 r^2)) @ KT + cc
        self.KT = np.zeros((2, 2, 2))
        self.KT[:, 0, 0], self.KT[:, 1, 0], self.KT[:, 1, 1] = self.fx, self.s, self.fy
        self.cc = np.stack([self.cx, self.cy], axis=-1)[:, None]   # (2, 1, 2)
        self.k1 = self.dist[:, 0].reshape(2, 1, 1)

    def project(self, Xc: np.ndarray, intr: tuple, k1_only: bool) -> np.ndarray:
        """Camera-frame points (..., 3) -> pixels (..., 2); ``intr`` broadcasts against (...)."""
        if k1_only and len(intr) == 3:
            return _k1_project(Xc, *intr)
        return _distort_project(Xc, *intr)


def _k1_project(Xc: np.ndarray, KT: np.ndarray, cc: np.ndarray, k1: Any) -> np.ndarray:
    """Pixels of camera-frame points (..., 3) with radial k1 alone: ``(x_n (1 + k1 r^2)) @ KT + cc``."""
    Q = Xc[..., :2] / Xc[..., 2:3]
    Q *= 1.0 + k1 * (Q * Q).sum(axis=-1, keepdims=True)
    return Q @ KT + cc


_CAMS: dict[int, tuple[tuple[Any, ...], _Cameras]] = {}


def _cameras(rig: Any) -> _Cameras:
    """The stacked parameters of ``rig``, cached while its cameras hold the same arrays (the
    cache keeps them alive, so an identical set means identical values)."""
    arrays = tuple(getattr(c, a) for c in (rig.left, rig.right) for a in ("K", "dist", "R", "t"))
    hit = _CAMS.get(id(rig))
    if hit is not None and all(x is y for x, y in zip(hit[0], arrays)):
        return hit[1]
    cams = _Cameras(rig)
    if len(_CAMS) >= 16:
        _CAMS.pop(next(iter(_CAMS)))
    _CAMS[id(rig)] = (arrays, cams)
    return cams


def _distort_project(Xc: np.ndarray, fx, s, cx, fy, cy, dist) -> np.ndarray:
    """Camera-frame points (..., 3) -> pixels (..., 2); the intrinsics broadcast against (...)."""
    z = Xc[..., 2]
    xn, yn = Xc[..., 0] / z, Xc[..., 1] / z
    k1, k2, p1, p2, k3 = (dist[..., i] for i in range(5))
    r2 = xn * xn + yn * yn
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = xn * yn
    xd = xn * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xy
    out = np.empty(Xc.shape[:-1] + (2,))
    out[..., 0] = fx * xd + s * yd + cx
    out[..., 1] = fy * yd + cy
    return out


def project_poses(rig: Any, V: np.ndarray, X_ocs: np.ndarray) -> np.ndarray:
    """Pose vectors (m, 6) -> pixels (m, 2 cameras, n, 2)."""
    V = np.atleast_2d(np.asarray(V, float))
    X = np.asarray(X_ocs, float)
    c = _cameras(rig)
    R = _rotm(V[0])[None] if len(V) == 1 else euler_zxz_batch(V[:, 0], V[:, 1], V[:, 2])
    M = c.R @ R[:, None]                                         # (m, 2, 3, 3): camera <- OCS
    T = (V[:, 3:6] @ c.R.transpose(0, 2, 1)).transpose(1, 0, 2) + c.t   # (m, 2, 3)
    Xc = X @ M.transpose(0, 1, 3, 2) + T[:, :, None]             # (m, 2, n, 3)
    return c.project(Xc, (c.KT, c.cc, c.k1) if c.k1_only else c.intr, c.k1_only)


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
    coordinates, then the nearest rotation. Coplanar markers (OCS z = 0) use the reduced form
    (three non-collinear markers suffice)."""
    X = np.asarray(X_ocs, float)
    Y = np.asarray(Y_scs, float)
    n = len(X)
    if np.all(np.abs(X[:, 2]) <= 1e-9):
        Xh = np.column_stack([X[:, 0], X[:, 1], np.ones(n)])  # rank 3: drop the 3rd coordinate
        sol, _, rank, _ = np.linalg.lstsq(Xh, Y, rcond=None)
        if rank < 3:
            raise ValueError("markers are collinear")
        At = sol.T                                             # 3x3: [r1 r2 t]
        M = At.copy()
        r1, r2 = At[:, 0], At[:, 1]
        scale = max(math.sqrt(math.sqrt((r1 @ r1) * (r2 @ r2))), 1e-12)
        M[:, 2] = [(r1[1] * r2[2] - r1[2] * r2[1]) / scale, (r1[2] * r2[0] - r1[0] * r2[2]) / scale,
                   (r1[0] * r2[1] - r1[1] * r2[0]) / scale]          # r1 x r2
    else:
        Xh = np.column_stack([X, np.ones(n)])
        sol, _, rank, _ = np.linalg.lstsq(Xh, Y, rcond=None)
        if rank < 4:
            raise ValueError("degenerate marker layout")
        M = sol.T[:, :3]                                       # 3x4: [R t]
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


_PERTURB: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _perturbations(h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rz(+-h), Rx(+-h) and the 13 x 3 position perturbations of the numerical Jacobian (rows 7..12)."""
    if h not in _PERTURB:
        ch, sh = math.cos(h), math.sin(h)
        Ez = np.array([[[ch, -sh, 0.0], [sh, ch, 0.0], [0.0, 0.0, 1.0]],
                       [[ch, sh, 0.0], [-sh, ch, 0.0], [0.0, 0.0, 1.0]]])
        Ex = np.array([[[1.0, 0.0, 0.0], [0.0, ch, -sh], [0.0, sh, ch]],
                       [[1.0, 0.0, 0.0], [0.0, ch, sh], [0.0, -sh, ch]]])
        P13 = np.zeros((13, 3))
        P13[7 + 2 * np.arange(3), np.arange(3)] = h
        P13[8 + 2 * np.arange(3), np.arange(3)] = -h
        _PERTURB[h] = (Ez, Ex, P13)
    return _PERTURB[h]


class _Problem:
    """The residuals of the observed markers (camera-major order, as ``meas[mask]``) and their
    Jacobian, evaluated together in one vectorised pass."""

    def __init__(self, rig: Any, X_ocs: np.ndarray, meas: np.ndarray, mask: np.ndarray, prior=None,
                 h: float = 1e-6):
        c = self.cams = _cameras(rig)
        X = np.asarray(X_ocs, float)
        self.ci, self.pi = np.nonzero(mask)
        self.k = len(self.ci)
        self.Xh = np.column_stack([X, np.ones(len(X))])  # (n, 4) homogeneous OCS markers
        self.A = c.R[self.ci]                             # (k, 3, 3) camera <- SCS per observation
        sel = [0] if c.same else self.ci
        self.intr = tuple(x[0] if c.same else x for x in (c.fx[sel], c.s[sel], c.cx[sel], c.fy[sel], c.cy[sel],
                                                          c.dist[sel]))
        self.k1_only = c.k1_only
        self.lin = (c.KT[0], c.cc[0, 0], float(c.dist[0, 0])) if c.same and c.k1_only else None
        self.X = X[self.pi]                               # (k, 3)
        self.meas = np.asarray(meas, float)[self.ci, self.pi]   # (k, 2)
        self.prior = prior
        self.h = h
        self.Ez, self.Ex, self.P13 = _perturbations(h)

    def _camera_points(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Rotations (m, 3, 3), positions (m, 3) -> the observed markers in their cameras (m, k, 3)."""
        c = self.cams
        M = np.empty((len(R), 2, 3, 4))
        M[..., :3] = c.R[None] @ R[:, None]                                 # camera <- OCS
        M[..., 3] = (p @ c.R.transpose(0, 2, 1)).transpose(1, 0, 2) + c.t
        return (self.Xh @ M.transpose(0, 1, 3, 2))[:, self.ci, self.pi]

    def _project(self, Xc: np.ndarray) -> np.ndarray:
        if self.lin is not None:
            return _k1_project(Xc, *self.lin)
        return _distort_project(Xc, *self.intr)

    def _pixels(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Rotations (m, 3, 3), positions (m, 3) -> pixels (m, k, 2)."""
        return self._project(self._camera_points(R, p))

    def residuals(self, v: np.ndarray) -> np.ndarray:
        R = _rotm(v)
        r = (self._pixels(R[None], v[None, 3:6])[0] - self.meas).ravel()
        if self.prior is None:
            return r
        up_scs, g_ocs, w = self.prior
        return np.concatenate([r, w * (R.T @ up_scs - g_ocs)])

    def numeric(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and the double-sided numerical Jacobian: v and its 12 perturbations in one
        call (an angle perturbed by h is one more elementary rotation on either side)."""
        h = self.h
        R0 = _rotm(v)
        ca, sa, cb, sb = math.cos(v[0]), math.sin(v[0]), math.cos(v[1]), math.sin(v[1])
        cg, sg = math.cos(v[2]), math.sin(v[2])
        ZX = np.array([[ca, -sa * cb, sa * sb], [sa, ca * cb, -ca * sb], [0.0, sb, cb]])   # Rz(a) Rx(b)
        Zg = np.array([[cg, -sg, 0.0], [sg, cg, 0.0], [0.0, 0.0, 1.0]])
        R = np.empty((13, 3, 3))
        R[0] = R0
        R[1:3] = self.Ez @ R0                             # alpha +- h
        R[3:5] = ZX @ self.Ex @ Zg                        # beta +- h
        R[5:7] = R0 @ self.Ez                             # gamma +- h
        R[7:] = R0
        uv = self._pixels(R, v[3:6] + self.P13)
        r = (uv[0] - self.meas).ravel()
        J = ((uv[1::2] - uv[2::2]).reshape(6, -1) / (2 * h)).T
        if self.prior is None:
            return r, J
        up_scs, g_ocs, w = self.prior
        pr = w * (up_scs @ R[:7])                         # w R^T up for R0 and the angle perturbations
        Jp = np.zeros((3, 6))
        Jp[:, :3] = ((pr[1::2] - pr[2::2]) / (2 * h)).T
        return np.concatenate([r, pr[0] - w * g_ocs]), np.vstack([J, Jp])

    def analytic(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and the analytic Jacobian (chain rule through the distortion model)."""
        R, dR = _rot_and_derivs(v)
        X, A = self.X, self.A
        Xc = self._camera_points(R[None], v[None, 3:6])[0]
        fx, s, cx, fy, cy, dist = self.intr
        iz = 1.0 / Xc[:, 2]
        xn, yn = Xc[:, 0] * iz, Xc[:, 1] * iz
        r2 = xn * xn + yn * yn
        if self.k1_only:
            k1 = dist[..., 0]
            rad = 1.0 + r2 * k1
            xd, yd = xn * rad, yn * rad
            k1x2 = 2.0 * k1
            dxx, dyy = rad + k1x2 * xn * xn, rad + k1x2 * yn * yn
            dxy = dyx = k1x2 * xn * yn
        else:
            k1, k2, p1, p2, k3 = (dist[..., i] for i in range(5))
            rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            drad2 = 2.0 * (k1 + 2.0 * k2 * r2 + 3.0 * k3 * r2 * r2)   # 2 d rad / d r2
            xy = xn * yn
            xd = xn * rad + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xn * xn)
            yd = yn * rad + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xy
            dxx = rad + drad2 * xn * xn + 2.0 * p1 * yn + 6.0 * p2 * xn
            dxy = drad2 * xy + 2.0 * p1 * xn + 2.0 * p2 * yn
            dyx = drad2 * xy + 2.0 * p1 * xn + 2.0 * p2 * yn
            dyy = rad + drad2 * yn * yn + 6.0 * p1 * yn + 2.0 * p2 * xn
        r = np.empty((self.k, 2))
        r[:, 0] = fx * xd + s * yd + cx
        r[:, 1] = fy * yd + cy
        r -= self.meas
        # d(u, v)/d(xn, yn) = [[a_u, b_u], [a_v, b_v]], then d/dXc = [a, b, -(a xn + b yn)] / z
        G = np.empty((self.k, 2, 3))
        G[:, 0, 0] = (fx * dxx + s * dyx) * iz
        G[:, 0, 1] = (fx * dxy + s * dyy) * iz
        G[:, 1, 0] = fy * dyx * iz
        G[:, 1, 1] = fy * dyy * iz
        G[:, :, 2] = -(G[:, :, 0] * xn[:, None] + G[:, :, 1] * yn[:, None])
        GA = G @ A                                            # d(u, v)/d X_scs  (k, 2, 3)
        Jk = np.empty((self.k, 2, 6))
        Jk[:, :, :3] = GA @ (dR @ X.T).transpose(2, 1, 0)     # d X_scs / d angle j = dR_j X
        Jk[:, :, 3:] = GA
        J = Jk.reshape(-1, 6)
        if self.prior is None:
            return r.ravel(), J
        up_scs, g_ocs, w = self.prior
        Jp = np.zeros((3, 6))
        Jp[:, :3] = w * (up_scs @ dR).T                       # w dR_j^T up, column j
        return np.concatenate([r.ravel(), w * (R.T @ up_scs - g_ocs)]), np.vstack([J, Jp])


def _jacobian_numeric(rig, v, X_ocs, meas, mask, prior, h=1e-6):
    return _Problem(rig, X_ocs, meas, mask, prior, h=h).numeric(np.asarray(v, float))[1]


def _jacobian_analytic(rig, v, X_ocs, meas, mask, prior):
    return _Problem(rig, X_ocs, meas, mask, prior).analytic(np.asarray(v, float))[1]


def _step(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The Gauss-Newton correction ``-J^+ r`` (seed eq. 11): normal equations, the SVD
    pseudo-inverse where they are singular."""
    try:
        dv = np.linalg.solve(J.T @ J, -(J.T @ r))
        if np.isfinite(dv).all():
            return dv
    except np.linalg.LinAlgError:
        pass
    return np.linalg.lstsq(J, -r, rcond=None)[0]


def _gauss_newton(prob: _Problem, v0: np.ndarray, jacobian: str = "numeric", max_iter: int = 40,
                  tol: float = 1e-9, stop_above: float | None = None) -> GNResult:
    v = np.asarray(v0, float).copy()
    ev = prob.analytic if jacobian == "analytic" else prob.numeric
    r, J = ev(v)
    c = float(r @ r)
    converged = False
    it, last, dc_last = 0, math.inf, math.inf
    for it in range(1, max_iter + 1):  # noqa: B007 -- after the loop, it is the iteration count
        dv = _step(J, r)
        if not np.isfinite(dv).all():
            break
        size = float(np.max(np.abs(dv)))
        rate = size / last if 0 < last < math.inf else 1.0   # unknown before the second step
        # the pose correction (or, converging at this rate, all that is left of it) fell below the
        # limit (seed 6.6.3): take it on the linear model (it changes neither J nor the cost measurably)
        if size < tol or (rate < 0.5 and size * rate / (1.0 - rate) < tol):
            r = r + J @ dv
            v = v + dv
            c = float(r @ r)
            converged = True
            break
        last = size
        v_new = v + dv
        r_new, J_new = ev(v_new)
        step = 1.0
        while r_new @ r_new > c * (1 + 1e-9) and step > 1e-3:  # safeguard far from the optimum
            step *= 0.5
            v_new = v + step * dv
            r_new = prob.residuals(v_new)
        if step < 1.0:
            r_new, J_new = ev(v_new)
            last = step * size
        c_old, c = c, float(r_new @ r_new)
        v, r, J = v_new, r_new, J_new
        # the pose correction fell below the limit, or the cost stopped changing
        if step * size < tol or abs(c_old - c) <= 1e-12 * max(c_old, 1e-30) + 1e-20:
            converged = True
            break
        # a flip-check run only needs to know that its optimum is clearly worse: the cost
        # decreases converging geometrically; its extrapolated limit stays above the level
        dc = c_old - c
        q = dc / dc_last if 0 < dc_last < math.inf else 1.0
        if stop_above is not None and q < 0.5 and c - dc * q / (1.0 - q) > stop_above:
            converged = True
            break
        dc_last = dc
    return GNResult(v, c, J, r[:2 * prob.k], it, converged)


def gauss_newton(rig: Any, X_ocs: np.ndarray, meas: np.ndarray, mask: np.ndarray, v0: np.ndarray,
                 prior=None, jacobian: str = "numeric", max_iter: int = 40, tol: float = 1e-9) -> GNResult:
    """Gauss-Newton over the z-x-z pose vector. ``meas`` (2 cameras, n, 2) pixels, ``mask``
    (2, n) which are observed (any marker of either camera); ``prior`` (up_scs, g_ocs, weight)
    adds the gravity residuals. Residuals and Jacobian are evaluated together once per
    iteration; a correction below ``tol`` is taken on the linear model and ends it."""
    return _gauss_newton(_Problem(rig, X_ocs, meas, mask, prior), v0, jacobian, max_iter, tol)


# -- the whole estimator -----------------------------------------------------------------------
@dataclass
class PoseResult:
    status: str
    R: np.ndarray | None = None
    p: np.ndarray | None = None
    v: np.ndarray | None = None
    cov: np.ndarray | None = None            # 6x6 over the z-x-z pose vector
    residual_px: float = float("nan")        # rms image residual
    markers_used: list[int] = field(default_factory=list)   # every marker used, by either camera
    iterations: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    used: dict[str, list[int]] = field(default_factory=dict)  # markers used per camera
    detail: str = ""                         # which markers of which camera were used, in words

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def gravity_prior(R_world_scs: np.ndarray, roll: float, pitch: float, sigma_rad: float, sigma_px: float):
    """Inclinometer residuals: world up seen in the OCS must match the measured gravity direction."""
    up_scs = np.asarray(R_world_scs).T @ np.array([0.0, 0.0, 1.0])
    g_ocs = cm.rot_x(-roll) @ cm.rot_y(-pitch) @ np.array([0.0, 0.0, 1.0])
    return up_scs, g_ocs, sigma_px / sigma_rad


def _scs_pose(cam: Any, rv: np.ndarray, tv: np.ndarray) -> np.ndarray:
    Rc = cv2.Rodrigues(rv)[0]
    return cm.pose_to_vector(cam.R.T @ Rc, cam.R.T @ (np.asarray(tv).ravel() - cam.t))


def _pnp_candidates(rig, X_ocs, uv, camera: str = "left"):
    """Monocular poses of one camera, as SCS pose vectors (flip candidates): both IPPE solutions
    with four or more coplanar markers, the P3P solutions with three."""
    cam = rig.left if camera == "left" else rig.right
    X = np.asarray(X_ocs, np.float64)
    uv = np.asarray(uv, np.float64)
    if len(uv) < 3 or not np.all(np.abs(X[:, 2]) <= 1e-8):
        return []
    try:
        if len(uv) >= 4:
            _, rvecs, tvecs, _ = cv2.solvePnPGeneric(X, uv, cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE)
        else:
            _, rvecs, tvecs = cv2.solveP3P(X, uv, cam.K, cam.dist, flags=cv2.SOLVEPNP_P3P)
    except cv2.error:
        return []
    return [_scs_pose(cam, rv, tv) for rv, tv in zip(rvecs, tvecs)]


def axis_candidates(prob: _Problem, X_a: np.ndarray, Y_a: np.ndarray, n_steps: int = 180,
                    keep: int = 3) -> list[np.ndarray]:
    """Initial guesses from two triangulated markers: the rover can only turn about the line
    through them; the observed residuals (the other markers in either camera, the inclinometer)
    are evaluated over that rotation (``n_steps`` samples) and each local minimum is a start."""
    e = X_a[1] - X_a[0]
    a = Y_a[1] - Y_a[0]
    e, a = e / np.linalg.norm(e), a / np.linalg.norm(a)
    # R0 takes e onto a (the smallest rotation), then the family Rot(a, theta) R0
    w = np.cross(e, a)
    s, c = np.linalg.norm(w), float(e @ a)
    Kw = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    R0 = np.eye(3) + Kw + Kw @ Kw * ((1 - c) / (s * s)) if s > 1e-12 else np.eye(3) * (1 if c > 0 else -1)
    if np.linalg.det(R0) < 0:  # e = -a: a half turn about any axis perpendicular to e
        q = np.cross(e, [1.0, 0.0, 0.0] if abs(e[0]) < 0.9 else [0.0, 1.0, 0.0])
        q /= np.linalg.norm(q)
        R0 = 2 * np.outer(q, q) - np.eye(3)
    Ka = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    th = np.linspace(0.0, 2 * math.pi, n_steps, endpoint=False)
    R = (R0[None] + np.sin(th)[:, None, None] * (Ka @ R0)[None]
         + (1 - np.cos(th))[:, None, None] * (Ka @ Ka @ R0)[None])
    p = Y_a.mean(axis=0) - R @ X_a.mean(axis=0)                 # the midpoints coincide
    cost = np.sum((prob._pixels(R, p) - prob.meas) ** 2, axis=(1, 2))
    if prob.prior is not None:
        up_scs, g_ocs, wt = prob.prior
        cost = cost + wt * wt * np.sum((np.einsum("mji,j->mi", R, up_scs) - g_ocs) ** 2, axis=1)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    minima = np.nonzero((cost <= np.roll(cost, 1)) & (cost < np.roll(cost, -1)))[0]
    minima = minima[np.argsort(cost[minima])][:keep]
    return [cm.pose_to_vector(R[i], p[i]) for i in minima if np.isfinite(cost[i])]


def _leds(ids: list[int]) -> str:
    """'LED 2' / 'LEDs 0 1 3': marker ids, never to be read as a count."""
    return f"LED{'s' if len(ids) > 1 else ''} {' '.join(map(str, ids))}"


def _describe(used: dict[str, list[int]], n: int) -> str:
    """'4 markers: LEDs 0 1 2 3 in both cameras' / '3 markers: LEDs 0 1 3 in both cameras (LED 2
    missing)' / '4 markers: LED 2 in both cameras, LEDs 0 1 3 right only'."""
    L, Rr = set(used.get("left", [])), set(used.get("right", []))
    both, allm = sorted(L & Rr), sorted(L | Rr)
    parts = [f"{_leds(both)} in both cameras" if both else "none in both cameras"]
    for name, only in (("left", sorted(L - Rr)), ("right", sorted(Rr - L))):
        if only:
            parts.append(f"{_leds(only)} {name} only")
    missing = sorted(set(range(n)) - set(allm))
    tail = f" (LED {', '.join(map(str, missing))} missing)" if missing else ""
    return f"{len(allm)} marker{'s' if len(allm) != 1 else ''}: " + ", ".join(parts) + tail


def _rotm(v: np.ndarray) -> np.ndarray:
    """Rz(v0) Rx(v1) Rz(v2) from the closed-form entries (what euler_zxz_to_R gives)."""
    ca, sa, cb, sb = math.cos(v[0]), math.sin(v[0]), math.cos(v[1]), math.sin(v[1])
    cg, sg = math.cos(v[2]), math.sin(v[2])
    return np.array([[ca * cg - sa * cb * sg, -ca * sg - sa * cb * cg, sa * sb],
                     [sa * cg + ca * cb * sg, -sa * sg + ca * cb * cg, -ca * sb],
                     [sb * sg, sb * cg, cb]])


def _rot_deg(va: np.ndarray, vb: np.ndarray) -> float:
    """Angle (deg) between the rotations of two pose vectors."""
    c = (float(np.sum(_rotm(va) * _rotm(vb))) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def estimate_pose(rig: Any, X_ocs: np.ndarray, centroids: dict[str, dict[int, tuple[float, float]]], *,
                  sigma_px: float = 0.3, prior=None, jacobian: str = "numeric", check_flip: bool = True,
                  flip_chi2: float = 9.0, max_rms_sigma: float = 4.0, min_both: int = 2, min_dof: int = 2,
                  max_cond: float = 1e10, up_world_scs: np.ndarray | None = None,
                  v_pred: np.ndarray | None = None, gn_tol: float = 1e-8) -> PoseResult:
    """Pose of the OCS in the SCS from marker centroids of both cameras.

    ``centroids[camera][led] = (u, v)``. Every marker seen by either camera is used: at least
    ``min_both`` seen by both cameras (triangulated: depth and the rigidity check), and the
    geometry must be well-posed: the information matrix (image and inclinometer residuals) of
    full rank with a Jacobi-scaled condition number below ``max_cond``, and at least ``min_dof``
    residual degrees of freedom for the residual check. Three or more triangulated markers give
    the linear initial guess; with two, ``v_pred`` (when given) and the rotations about the line
    through them are the starts. Never returns a confident wrong pose: too few markers, an
    ill-posed geometry, a planar flip ambiguity or a failed plausibility check give a status
    other than ``ok``. ``used``/``markers_used``/``detail`` say which markers of which camera.
    """
    X_ocs = np.asarray(X_ocs, float)
    n = len(X_ocs)
    L, Rr = centroids.get("left", {}), centroids.get("right", {})
    meas = np.full((2, n, 2), np.nan)
    mask = np.zeros((2, n), bool)
    for ci, c in enumerate((L, Rr)):
        for i, uv in c.items():
            if 0 <= i < n and math.isfinite(uv[0]) and math.isfinite(uv[1]):
                meas[ci, i] = uv
                mask[ci, i] = True
    both = [i for i in range(n) if mask[0, i] and mask[1, i]]
    used = {cam: [i for i in range(n) if mask[ci, i]] for ci, cam in enumerate(CAMERAS)}
    allm = [i for i in range(n) if mask[0, i] or mask[1, i]]
    detail = _describe(used, n)

    def refuse(status: str, **kw: Any) -> PoseResult:
        return PoseResult(f"{status} [{detail}]", markers_used=allm, used=used, detail=detail, **kw)

    if len(both) < min_both:
        return refuse(f"too few markers: {len(both)} seen by both cameras, need {min_both}")
    n_rows = 2 * int(mask.sum()) + (3 if prior is not None else 0)
    if n_rows - 6 < min_dof:
        return refuse(f"too few markers: {n_rows} residuals leave {n_rows - 6} degrees of freedom "
                      f"for the residual check, need {min_dof}")
    if len(both) == 2 and len(allm) == 2 and prior is None:
        return refuse(f"ill-posed: markers {both[0]} and {both[1]} alone leave the rotation about the "
                      f"line through them free (no other marker, no inclinometer)")
    Xb = X_ocs[both]
    Y = triangulate(rig, meas[0, both], meas[1, both])
    info: dict[str, Any] = {"n_both": len(both), "n_markers": len(allm)}
    # plausibility 1: the triangulated markers must keep the rigid model's distances
    if not np.isfinite(Y).all() or (Y[:, 2] <= 0.1).any():
        return refuse("implausible: markers triangulate behind the cameras")
    dm = np.linalg.norm(Xb[:, None] - Xb[None], axis=-1)
    dy = np.linalg.norm(Y[:, None] - Y[None], axis=-1)
    zmax = float(np.max(Y[:, 2]))
    depth_sigma = zmax ** 2 / (rig.f_px * rig.baseline_m) * sigma_px * 2.0
    tol = 0.005 + 6.0 * depth_sigma
    info["rigidity_error_m"] = float(np.max(np.abs(dy - dm)))
    if info["rigidity_error_m"] > tol:
        return refuse(f"implausible: marker distances off the model by {info['rigidity_error_m'] * 1000:.0f} mm "
                      f"(tolerance {tol * 1000:.0f} mm)", info=info)
    prob = _Problem(rig, X_ocs, meas, mask, prior)
    R0: np.ndarray | None = None
    others: list[np.ndarray] = []           # further starts, for the flip check
    if len(both) >= 3:
        try:
            R0, p0 = linear_pose(Xb, Y)
        except ValueError as exc:
            return refuse(f"implausible: {exc}")
        starts = [cm.pose_to_vector(R0, p0)]
    else:
        starts = axis_candidates(prob, Xb, Y)
        if v_pred is not None:
            starts.insert(0, np.asarray(v_pred, float))
        if not starts:
            return refuse("ill-posed: no initial guess from the two triangulated markers")
        others = starts[1:]
    if check_flip:  # the monocular solutions (IPPE/P3P) of the camera that sees the most markers
        cam = max(CAMERAS, key=lambda c: (len(used[c]), c == "left"))
        ids = used[cam]
        others += _pnp_candidates(rig, X_ocs[ids], meas[CAMERAS.index(cam), ids], cam)
    sols = [_gauss_newton(prob, starts[0], jacobian, tol=gn_tol)]
    tight = {id(sols[0])}
    # another start only has to show whether its optimum can compete: clearly worse ends it early
    level = 10.0 * (sols[0].cost + flip_chi2 * max(sigma_px ** 2, sols[0].cost / max(1, n_rows - 6)))
    for v0 in others if check_flip or len(both) < 3 else ():
        if all(_rot_deg(v0, s.v) > 2.0 for s in sols):  # a start in another basin
            r0 = prob.residuals(v0)
            if float(r0 @ r0) > 10.0 * level:  # to compete it would have to fall 100x below its start
                info["starts_skipped"] = info.get("starts_skipped", 0) + 1
                continue
            sols.append(_gauss_newton(prob, v0, jacobian, tol=1e-6, stop_above=level))
    sols = [s for s in sols if np.isfinite(s.v).all()]
    if not sols:
        return refuse("no convergence of the pose estimation")
    for s in sols:  # back to beta in [0, pi] (a candidate may wander to an equivalent Euler triple)
        s.v[:3] = cm.R_to_euler_zxz(_rotm(s.v))
    first = sols[0]
    sols.sort(key=lambda s: s.cost)
    if sols[0] is not first and _rot_deg(sols[0].v, first.v) < 2.0:
        sols = [first] + [x for x in sols if x is not first]  # the same pose: keep the solution from the first start
    if id(sols[0]) not in tight:  # a flip-check start won: polish it to the full tolerance
        sols[0] = _gauss_newton(prob, sols[0].v, jacobian, tol=gn_tol)
        sols[0].v[:3] = cm.R_to_euler_zxz(_rotm(sols[0].v))
    best = sols[0]
    R, p = _rotm(best.v), best.v[3:6].copy()
    m = best.residuals.size
    rms = float(math.sqrt(np.mean(best.residuals ** 2)))
    dof = max(1, best.J.shape[0] - 6)
    s2 = max(sigma_px ** 2, best.cost / dof)
    info.update(cost=best.cost, n_residuals=m, dof=dof)
    if R0 is not None:
        info["linear_guess_error_deg"] = math.degrees(cm.rotation_angle(R0, R))
    res = PoseResult("ok", R, p, best.v, None, rms, allm, best.iterations, info, used, detail)
    H = best.J.T @ best.J
    d = np.sqrt(np.diag(H))
    cond = float(np.linalg.cond(H / np.outer(d, d))) if np.all(d > 0) else float("inf")
    info["condition"] = cond
    if not cond < max_cond:
        res.status = f"ill-posed: the markers leave the pose undetermined (condition number {cond:.1e}) [{detail}]"
        return res
    try:
        res.cov = s2 * np.linalg.inv(H)
    except np.linalg.LinAlgError:
        res.status = f"implausible: singular pose geometry [{detail}]"
        return res
    if not best.converged:
        res.status = f"no convergence of the pose estimation [{detail}]"
        return res
    if rms > max_rms_sigma * sigma_px and rms > 0.5:
        res.status = f"implausible: image residual {rms:.2f} px (> {max_rms_sigma:g} sigma) [{detail}]"
        return res
    if p[2] <= 0:
        res.status = f"implausible: rover behind the Imaging Head [{detail}]"
        return res

    def tilt_deg(Rm: np.ndarray) -> float:
        assert up_world_scs is not None
        return math.degrees(math.acos(max(-1.0, min(1.0, float(Rm[:, 2] @ up_world_scs)))))

    if up_world_scs is not None:
        info["tilt_deg"] = tilt_deg(R)
        if info["tilt_deg"] > 45.0:
            res.status = f"implausible: rover tilted {info['tilt_deg']:.0f} deg [{detail}]"
            return res
    for other in sols[1:]:
        Ro = _rotm(other.v)
        ang = math.degrees(cm.rotation_angle(R, Ro))
        if ang > 2.0:
            if other.v[5] <= 0 or (up_world_scs is not None and tilt_deg(Ro) > 45.0):
                continue  # an implausible alternative is no ambiguity
            info["flip_cost_ratio"] = other.cost / max(best.cost, 1e-12)
            info["flip_angle_deg"] = ang
            if other.cost - best.cost < flip_chi2 * s2:
                res.status = (f"flip ambiguity: a second pose {ang:.0f} deg away fits as well "
                              f"(cost {other.cost:.2f} vs {best.cost:.2f} px^2) [{detail}]")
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
