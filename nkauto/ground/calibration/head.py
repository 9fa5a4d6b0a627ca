"""Pan-tilt calibration of the Imaging Head from terrain images only (seed 3.4).

Everything is expressed in the Imaging Head frame IH of seed 3.4.1 (midway between the two
calibrated cameras, :func:`~nkauto.ground.calibration.relative.rig_from_relative`). Seen from the
cameras the tilt axis ``a_t`` is fixed and the pan axis turns with the tilt:
``R_world_IH(pan, tilt) = Rz(pan) M0 Rot(a_t, tilt)``, so the pan axis at commanded tilt 0 is
``a_p0 = M0^T z`` and at tilt ``t`` it is ``Rot(a_t, -t) a_p0``.

Relative transformations between the IH frames of two views (seed 3.4.3):

* **tilt** — the same segment in two rings: features of both stereo pairs are reconstructed
  in 3-D, matched between the two left (and right) images, and the second reconstruction is
  aligned with the first (Kabsch on the 3-D points, refined on the reprojections);
* **pan** — two neighbouring segments of a ring: features reconstructed in one stereo view
  and seen in one image of the next give that camera's pose (PnP, refined);
* then all pairs together as rotations about one common point of the head frame (the axes'
  meeting point), which removes the rotation/translation trade-off of one camera's pose.

Each relative rotation is ``Rot(a_t, -t_B) Rot(a_p0, p_A - p_B) Rot(a_t, t_A)``. The PTU never
holds the other angle exactly: the tilt axis is the axis of a tilt pair once its small pan
change has been undone with the current pan axis, and the pan axis the axis of a pan pair once
its tilt change has been undone with the current tilt axis and brought back to tilt 0 (seed
3.4.4). Alternating the two (seed 3.4.5) converges in about three iterations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from scipy.optimize import least_squares

from nkauto.camera import PTU, Camera, StereoRig
from nkauto.camera.features import match_ncc
from nkauto.camera.panorama import Panorama, View
from nkauto.errors import UserError
from nkauto.ground.calibration.relative import (
    PairMatches,
    RelativeResult,
    direction_error_deg,
    ground_homography,
    nominal_ground_z,
    rotmat,
    rotvec,
)

Z = np.array([0.0, 0.0, 1.0])


def rot(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    return rotmat(a / np.linalg.norm(a) * angle)


# -- per-view reconstruction ---------------------------------------------------------------------
@dataclass
class Recon:
    """Stereo features of one view reconstructed in its IH frame."""

    view: View
    uv_left: np.ndarray          # (n, 2) measured pixels (the corner in the left image)
    uv_right: np.ndarray
    X: np.ndarray                # (n, 3) IH frame


def triangulate(rig: StereoRig, uv_l: np.ndarray, uv_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear triangulation in the rig's frame; returns points and a mask (in front of both
    cameras, reprojection < 2 px)."""
    if len(uv_l) == 0:
        return np.zeros((0, 3)), np.zeros(0, bool)
    xl, xr = rig.left.normalise(uv_l), rig.right.normalise(uv_r)
    Xh = cv2.triangulatePoints(rig.left.P, rig.right.P, xl.T.astype(np.float64), xr.T.astype(np.float64))
    X = (Xh[:3] / Xh[3]).T
    ok = (rig.left.to_camera(X)[:, 2] > 0.2) & (rig.right.to_camera(X)[:, 2] > 0.2) & (np.linalg.norm(X, axis=1) < 60)
    el = np.linalg.norm(rig.left.project(X) - uv_l, axis=1)
    er = np.linalg.norm(rig.right.project(X) - uv_r, axis=1)
    return X, ok & (el < 2.0) & (er < 2.0)


def reconstruct(rig: StereoRig, view: View, m: PairMatches, inliers: np.ndarray | None = None) -> Recon:
    uv_l, uv_r = m.uv_left, m.uv_right
    if inliers is not None:
        uv_l, uv_r = uv_l[inliers], uv_r[inliers]
    X, ok = triangulate(rig, uv_l, uv_r)
    return Recon(view, uv_l[ok], uv_r[ok], X[ok])


# -- relative transformation between two views ----------------------------------------------------
@dataclass
class ViewPair:
    kind: str                    # "tilt" | "pan"
    a: View
    b: View
    R: np.ndarray                # X_IH_B = R X_IH_A + t
    t: np.ndarray
    n: int                       # correspondences used
    rms_px: float
    obs: dict = field(default_factory=dict, repr=False)   # {"fwd"/"bwd": {camera: (X, uv)}} kept for the joint fit


def _model_R(ptu: PTU, v: View) -> np.ndarray:
    return ptu.R_world_scs(v.pan_rad, v.tilt_rad)


def _cross_matches(pano: Panorama, rig: StereoRig, ptu: PTU, src: Recon, dst: View, R_pred: np.ndarray,
                   t_pred: np.ndarray, noise_px: float, rng: np.random.Generator, radius: int):
    """src's 3-D features (IH_src) matched into both images of dst: {camera: (index, uv)}."""
    out = {}
    gz = nominal_ground_z(pano)
    for w in ("left", "right"):
        cam = rig.cameras[w]
        Xd = src.X @ R_pred.T + t_pred
        vis = (cam.to_camera(Xd)[:, 2] > 0.2)
        pred = np.full((len(Xd), 2), -1e6)
        pred[vis] = cam.project(Xd[vis])
        vis &= cam.in_image(pred, margin=radius + 12)
        if vis.sum() < 6:
            continue
        H = ground_homography(rig, ptu, pano.head_position_m, src.view, "left", dst, w, gz)
        idx = np.flatnonzero(vis)
        m = match_ncc(src.view.left, dst.image(w), src.uv_left[idx], H, pred_b=pred[idx], radius=(radius, radius))
        if len(m) == 0:
            continue
        uv = m.uv_b + (rng.normal(0, noise_px, m.uv_b.shape) if noise_px > 0 else 0.0)
        out[w] = (idx[m.index], uv)
    return out


def _kabsch(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimising |R P + t - Q|."""
    cp, cq = P.mean(axis=0), Q.mean(axis=0)
    U, _, Vt = np.linalg.svd((P - cp).T @ (Q - cq))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cq - R @ cp


def _kabsch_ransac(P, Q, rng, tol_m, iters=300):
    best, best_n = None, -1
    n = len(P)
    for _ in range(iters):
        idx = rng.choice(n, 3, replace=False)
        R, t = _kabsch(P[idx], Q[idx])
        d = np.linalg.norm(P @ R.T + t - Q, axis=1)
        inl = d < tol_m * np.maximum(1.0, np.linalg.norm(Q, axis=1) / 3.0) ** 2  # depth error grows with Z^2
        if inl.sum() > best_n:
            best, best_n = inl, int(inl.sum())
    return _kabsch(P[best], Q[best])


def _refine(rig: StereoRig, R0, t0, fwd, bwd, huber_px=1.0):
    """LM-type refinement (scipy least_squares, robust) of X_B = R X_A + t on reprojections of
    A's points in B's cameras (``fwd``) and of B's points in A's cameras (``bwd``)."""
    def unpack(p):
        return rotmat(p[:3]) @ R0, t0 + p[3:]

    def fun(p):
        R, t = unpack(p)
        res = []
        for w, (X, uv) in fwd.items():
            res.append((rig.cameras[w].project(X @ R.T + t) - uv).ravel())
        for w, (X, uv) in bwd.items():
            res.append((rig.cameras[w].project((X - t) @ R) - uv).ravel())
        return np.concatenate(res) if res else np.zeros(6)

    sol = least_squares(fun, np.zeros(6), loss="huber", f_scale=huber_px, x_scale=np.array([1e-3] * 3 + [1e-2] * 3))
    R, t = unpack(sol.x)
    r = fun(sol.x).reshape(-1, 2)
    return R, t, r


def relative_view_pose(pano: Panorama, rig: StereoRig, ptu: PTU, ra: Recon, rb: Recon, kind: str,
                       noise_px: float, rng: np.random.Generator, radius: int = 16) -> ViewPair | None:
    """T_BA between the IH frames of two views (see module doc); ``ptu`` only predicts."""
    Ma, Mb = _model_R(ptu, ra.view), _model_R(ptu, rb.view)
    R_pred = Mb.T @ Ma                                  # IH_A -> IH_B, rotation about the head centre
    t_pred = np.zeros(3)
    f_ab = _cross_matches(pano, rig, ptu, ra, rb.view, R_pred, t_pred, noise_px, rng, radius)
    f_ba = _cross_matches(pano, rig, ptu, rb, ra.view, R_pred.T, t_pred, noise_px, rng, radius)
    n = sum(len(i) for i, _ in f_ab.values()) + sum(len(i) for i, _ in f_ba.values())
    if n < 12:
        return None
    # initial guess: align the two reconstructions (tilt) or the pose of one camera (pan)
    R0, t0 = R_pred, t_pred
    if kind == "tilt" and {"left", "right"} <= set(f_ab):
        il, ul = f_ab["left"]
        ir, ur = f_ab["right"]
        common, a_l, a_r = np.intersect1d(il, ir, return_indices=True)
        if len(common) >= 8:
            Xb, ok = triangulate(rig, ul[a_l], ur[a_r])
            if ok.sum() >= 8:
                R0, t0 = _kabsch_ransac(ra.X[common][ok], Xb[ok], rng, 0.02)
    elif kind == "pan" and f_ab:
        w = max(f_ab, key=lambda k: len(f_ab[k][0]))
        idx, uv = f_ab[w]
        if len(idx) >= 8:
            cam = rig.cameras[w]
            found, rvec, tvec, _ = cv2.solvePnPRansac(ra.X[idx].astype(np.float64), uv.astype(np.float64), cam.K,
                                                       cam.dist, reprojectionError=3.0, iterationsCount=200)
            if found:
                Rc = rotmat(rvec)                      # X_cam = Rc X_A + tc ;  X_cam = R_cam X_B + t_cam
                R0 = cam.R.T @ Rc
                t0 = cam.R.T @ (tvec.ravel() - cam.t)
    fwd = {w: (ra.X[i], uv) for w, (i, uv) in f_ab.items()}
    bwd = {w: (rb.X[i], uv) for w, (i, uv) in f_ba.items()}
    R, t, r = _refine(rig, R0, t0, fwd, bwd)
    # drop outliers (> 3 px) and refine again without the robust loss's down-weighting
    err = np.linalg.norm(r, axis=1)
    k = 0
    for dct in (fwd, bwd):
        for w in list(dct):
            X, uv = dct[w]
            e = err[k:k + len(X)]
            k += len(X)
            dct[w] = (X[e < 3.0], uv[e < 3.0])
    R, t, r = _refine(rig, R, t, fwd, bwd, huber_px=10.0)
    return ViewPair(kind, ra.view, rb.view, R, t, int(len(r)), float(np.sqrt(np.mean(np.sum(r ** 2, axis=1)))),
                    {"fwd": fwd, "bwd": bwd})


def _pair_residuals(rig: StereoRig, p: ViewPair, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = [(rig.cameras[w].project(X @ R.T + t) - uv).ravel() for w, (X, uv) in p.obs["fwd"].items()]
    out += [(rig.cameras[w].project((X - t) @ R) - uv).ravel() for w, (X, uv) in p.obs["bwd"].items()]
    return np.concatenate(out)


def refine_common_centre(rig: StereoRig, pairs: list[ViewPair], rounds: int = 3) -> np.ndarray:
    """Refine all view pairs as rotations about one common point ``q`` of the head frame (the
    PTU turns the head about its axes, which meet there): ``t_k = (I - R_k) q``. One camera's pose
    from features on one side of its image (a pan pair) trades rotation for translation; tying
    every translation to the shared centre removes that freedom. Alternates the rotations (3
    parameters per pair) and q (3, over all pairs). Updates the pairs' R, t; returns q."""
    q = axis_point(pairs)
    xs = np.full(3, 1e-3)
    for _ in range(rounds):
        for p in pairs:
            R0 = p.R
            sol = least_squares(lambda w, p=p, R0=R0, q=q: _pair_residuals(rig, p, rotmat(w) @ R0,
                                                                             q - rotmat(w) @ R0 @ q),
                                np.zeros(3), loss="huber", f_scale=1.0, x_scale=xs)
            p.R = rotmat(sol.x) @ R0
            p.t = q - p.R @ q
        sol = least_squares(lambda x: np.concatenate([_pair_residuals(rig, p, p.R, x - p.R @ x) for p in pairs]),
                            q, loss="huber", f_scale=1.0, x_scale=np.full(3, 1e-2))
        q = sol.x
    for p in pairs:
        p.t = q - p.R @ q
    return q


# -- the axes --------------------------------------------------------------------------------------------
def _axis(R: np.ndarray, sign: float) -> np.ndarray:
    v = rotvec(R)
    return np.sign(sign) * v / max(np.linalg.norm(v), 1e-15)


def _mean_axis(axes: list[np.ndarray]) -> np.ndarray:
    m = np.mean(axes, axis=0)
    return m / np.linalg.norm(m)


def tilt_axis(pairs: list[ViewPair], a_t: np.ndarray, a_p0: np.ndarray | None) -> np.ndarray:
    """Tilt axis (IH) from the tilt pairs, their pan change undone with ``a_p0`` (None: raw)."""
    axes = []
    for p in pairs:
        R = p.R
        if a_p0 is not None:
            a_pb = rot(a_t, -p.b.tilt_rad) @ a_p0
            R = rot(a_pb, p.a.pan_rad - p.b.pan_rad).T @ R
        axes.append(_axis(R, p.a.tilt_rad - p.b.tilt_rad))
    return _mean_axis(axes)


def pan_axis(pairs: list[ViewPair], a_t: np.ndarray) -> np.ndarray:
    """Pan axis at commanded tilt 0 (IH) from the pan pairs: tilt change undone, then brought
    back from the pair's tilt to tilt 0, with the tilt axis ``a_t``."""
    axes = []
    for p in pairs:
        R = p.R @ rot(a_t, p.a.tilt_rad - p.b.tilt_rad).T
        a_pb = _axis(R, p.a.pan_rad - p.b.pan_rad)
        axes.append(rot(a_t, p.b.tilt_rad) @ a_pb)
    return _mean_axis(axes)


def axis_point(pairs: list[ViewPair]) -> np.ndarray:
    """Least-squares point (IH) on both axes: ``t = (I - R) q`` for every pair."""
    A = np.vstack([np.eye(3) - p.R for p in pairs])
    b = np.concatenate([p.t for p in pairs])
    return np.linalg.lstsq(A, b, rcond=None)[0]


def ptu_from_axes(rig_ih: StereoRig, a_t: np.ndarray, a_p0: np.ndarray) -> tuple[StereoRig, PTU]:
    """Express the calibration in the PTU model: the rig's SCS gets x along the tilt axis (z the
    boresight made perpendicular to it, origin still midway between the cameras); the pan axis at
    tilt 0 gives the axis skew and the tilt offset. The pan axis is the lander's vertical and
    pan 0 its x axis (mount angles and pan offset 0)."""
    x = a_t / np.linalg.norm(a_t)
    z = Z - (Z @ x) * x
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    R_sp_ih = np.vstack([x, y, z])                   # IH -> S'
    ap = R_sp_ih @ a_p0
    skew = -math.asin(max(-1.0, min(1.0, ap[0])))
    toff = math.atan2(ap[2], -ap[1])
    cams = {}
    for w, c in rig_ih.cameras.items():
        cams[w] = Camera(c.K, c.dist, c.R @ R_sp_ih.T, c.t, c.image_size, w)
    return StereoRig(cams["left"], cams["right"], rig_ih.photometry), PTU(tilt_offset_rad=toff, axis_skew_rad=skew)


def axes_of(rig: StereoRig, ptu: PTU) -> tuple[np.ndarray, np.ndarray]:
    """(tilt axis, pan axis at commanded tilt 0) of a head model, in its IH frame (midway
    between the rig's cameras) — what the calibration estimates; for the ground truth."""
    from nkauto.ground.calibration.relative import relative_pose, rig_from_relative

    R, t = relative_pose(rig)
    ih = rig_from_relative(R, t, rig)
    R_s_ih = rig.left.R.T @ ih.left.R                   # IH -> S  (X_cam = R_cam_S X_S = R_cam_IH X_IH)
    a_t = R_s_ih.T @ np.array([1.0, 0.0, 0.0])
    mount = ptu.R_world_scs(0.0, 0.0) @ np.linalg.inv(PTU(axis_skew_rad=ptu.axis_skew_rad,
                                                          tilt_offset_rad=ptu.tilt_offset_rad,
                                                          pan_offset_rad=ptu.pan_offset_rad).R_world_scs(0.0, 0.0))
    up = mount @ Z                                        # pan axis in the world
    a_p0 = (ptu.R_world_scs(0.0, 0.0) @ R_s_ih).T @ up
    return a_t, a_p0


@dataclass
class PTUResult:
    rig: StereoRig               # calibrated rig, SCS x along the tilt axis
    ptu: PTU
    tilt_axis_ih: np.ndarray
    pan_axis_ih: np.ndarray      # at commanded tilt 0
    axis_point_ih: np.ndarray
    history: list[dict] = field(default_factory=list)   # per iteration: tilt_axis, pan_axis (+ errors)
    pairs: list[ViewPair] = field(default_factory=list)


def calibrate_ptu(pano: Panorama, rig_ih: StereoRig, matches: list[PairMatches], inliers: list[np.ndarray] | None,
                  rng: np.random.Generator, noise_px: float = 0.0, iterations: int = 3, progress=None,
                  truth_axes: tuple[np.ndarray, np.ndarray] | None = None, common_centre: bool = True) -> PTUResult:
    """Pan and tilt axes from the panorama's overlaps (see module doc). ``rig_ih``: the
    relatively calibrated rig in the IH frame; ``matches``/``inliers``: its stereo matches.
    With ``truth_axes`` each iteration also records its axis errors (degrees)."""
    recon = {}
    for k, m in enumerate(matches):
        v = pano.view(m.ring, m.segment)
        recon[(v.ring, v.segment)] = reconstruct(rig_ih, v, m, None if inliers is None else inliers[k])
    ptu0 = pano.ptu
    pairs: list[ViewPair] = []
    rings, segs = pano.rings, pano.segments
    jobs = [("tilt", (r0, s), (r1, s)) for r0, r1 in zip(rings[:-1], rings[1:]) for s in segs]
    jobs += [("pan", (r, s0), (r, s1)) for r in rings for s0, s1 in zip(segs[:-1], segs[1:])]
    for kind, ka, kb in jobs:
        if ka not in recon or kb not in recon:
            continue
        p = relative_view_pose(pano, rig_ih, ptu0, recon[ka], recon[kb], kind, noise_px, rng)
        if progress:
            progress(f"{kind} pair {ka} -> {kb}: " + ("no overlap found" if p is None else f"{p.n} reprojections, "
                                                        f"rms {p.rms_px:.2f} px"))
        if p is not None:
            pairs.append(p)
    tilt_pairs = [p for p in pairs if p.kind == "tilt"]
    pan_pairs = [p for p in pairs if p.kind == "pan"]
    q = None
    if common_centre and tilt_pairs and pan_pairs:
        q = refine_common_centre(rig_ih, pairs)
    if not tilt_pairs:
        raise UserError(f"{pano.path or 'panorama'}: no pair of overlapping rings in one segment; the tilt axis needs "
                        "two rings that overlap")
    if not pan_pairs:
        raise UserError(f"{pano.path or 'panorama'}: no pair of overlapping neighbouring segments; the pan axis needs "
                        "two segments that overlap")
    a_p0: np.ndarray | None = None
    a_t = np.array([1.0, 0.0, 0.0])
    history: list[dict[str, Any]] = []
    for it in range(1, iterations + 1):
        a_t = tilt_axis(tilt_pairs, a_t, a_p0)
        a_p0 = pan_axis(pan_pairs, a_t)
        h: dict[str, Any] = {"iteration": it, "tilt_axis": a_t.copy(), "pan_axis": a_p0.copy()}
        if truth_axes is not None:
            h["tilt_error_deg"] = direction_error_deg(a_t, truth_axes[0])
            h["pan_error_deg"] = direction_error_deg(a_p0, truth_axes[1])
        if history:
            h["change_deg"] = max(direction_error_deg(a_t, history[-1]["tilt_axis"]),
                                  direction_error_deg(a_p0, history[-1]["pan_axis"]))
        history.append(h)
    if a_p0 is None:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    rig_cal, ptu_cal = ptu_from_axes(rig_ih, a_t, a_p0)
    return PTUResult(rig_cal, ptu_cal, a_t, a_p0, axis_point(pairs) if q is None else q, history, pairs)


# -- the whole chain -------------------------------------------------------------------------------------
@dataclass
class HeadCalibration:
    """Result of :func:`calibrate_head`: the calibrated rig (SCS x along the tilt axis) and PTU,
    with the intermediate results."""

    rig: StereoRig
    ptu: PTU
    relative: RelativeResult
    ptu_result: PTUResult
    matches: list[PairMatches]
    timings_s: dict = field(default_factory=dict)


def calibrate_head(pano: Panorama, seed: int = 0, noise_px: float = 0.0, iterations: int = 3, progress=None,
                   truth_axes: tuple[np.ndarray, np.ndarray] | None = None, **match_kw) -> HeadCalibration:
    """Relative calibration (seed 3.3) then pan-tilt calibration (seed 3.4) of a panorama.
    ``noise_px`` adds N(0, noise_px) to every matched feature position (benchmarks)."""
    import time

    from nkauto.ground.calibration.relative import (
        all_stereo_matches,
        calibrate_relative,
        with_noise,
    )

    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    matches = with_noise(all_stereo_matches(pano, progress=progress, **match_kw), noise_px, rng)
    t1 = time.perf_counter()
    try:
        rel = calibrate_relative(pano.rig, matches, rng)
    except UserError as err:   # too few correspondences: said of this panorama
        raise UserError(f"{pano.path or 'panorama'}: {err}") from None
    if progress:
        progress(f"relative calibration: {rel.n_inliers}/{rel.n_matches} inliers, epipolar rms {rel.rms_px:.3f} px")
    t2 = time.perf_counter()
    res = calibrate_ptu(pano, rel.rig(pano.rig), matches, rel.inliers, rng, noise_px, iterations, progress, truth_axes)
    t3 = time.perf_counter()
    return HeadCalibration(res.rig, res.ptu, rel, res, matches,
                           {"stereo matching": t1 - t0, "relative calibration": t2 - t1,
                            "pan-tilt calibration": t3 - t2})
