"""Passive-feature pose search (seed §6.5.2: beyond ~7.5 m the markers fade, the rover's
silhouette does not): from a prediction that may be off by decimetres and tens of degrees to a
pose with a covariance, or a refusal.

1. Attitude from the inclinometer (roll, pitch); unknowns: yaw about the vertical and the
   position (:class:`.silhouette.Attitude`).
2. Coarse search on a pyramid level where the rover is ~24 px long: templates of the box
   (one per yaw step and depth slice) are shifted over each camera's region of interest and
   scored by region contrast (R^2 of terrain / side faces / cab top, the sides darker than the
   terrain, the top brighter than the sides); each camera's best shifts are paired with the
   other camera's score along the epipolar line (the depth comes from the disparity).
3. The few best distinct hypotheses are refined by photometric least squares over both
   cameras (:func:`.silhouette.fit`: blurred then sharp, the yaw and position first, then all
   six parameters with the inclinometer prior), compared on the same pixels, and the winner is
   refined on a finer level.
4. Plausibility: refuse rather than return a confident wrong pose when the rover does not
   explain the images (contrast, uniform faces, residual), when the winner left the search
   region, or when a distinct second hypothesis fits nearly as well.

The box is symmetric under a half turn: the search covers only the prediction's yaw +- the
window (30 deg by default), so the prediction resolves the 180 deg ambiguity.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from nkauto.api import camera as cm
from nkauto.api import jit
from nkauto_vision import band_kernels as bk
from nkauto_vision import silhouette as sil


@dataclass
class SearchOptions:
    pred_error_m: float = 0.3          # how far the prediction may be off (position) ...
    pred_error_deg: float = 20.0       # ... and in yaw
    search_scale: float = 1.5          # search radius = search_scale * pred_error_m
    yaw_margin_deg: float = 10.0       # yaw window = pred_error_deg + this
    yaw_step_deg: float = 15.0         # coarse yaw step of the templates
    template_px: float = 16.0          # rover length (px) on the level of the template search
    coarse_px: float = 24.0            # ... of the first fits
    fine_px: float = 36.0              # ... on the refinement level (at most)
    edge_offset_px: float = 0.7        # the image's edges lie this far outside the true ones (camera edge response)
    incl_sigma_deg: float = 0.2        # inclinometer (roll, pitch) 1 sigma
    inner: float = 0.5                 # the faces' pixel sigma: max(read noise, this * terrain texture)
    candidates: int = 4                # distinct template hypotheses kept ...
    rival_chi2: float = 40.0           # ... the best refined with its mirror image, the runner-up too when closer
    yaw_seeds_deg: tuple[float, ...] = (-8.0, 8.0)   # ... with its mirror image and fits this far in yaw
    probe_iterations: int = 2          # ... of that many steps
    attempts: int = 3                  # template hypotheses tried in turn while the fits are implausible
    max_plain_px: int = 400            # pixels away from the model's edges kept per view (subsampled)
    cov_inflation: float = 5.5         # correlated terrain texture: the Gauss-Newton covariance is too small by this
    edge_floor_px: float = 0.03        # ... and the edge model is not better than this (fine-level px)
    min_contrast: float = 1.5          # darkest side vs terrain, in terrain-texture sigmas
    max_face_std: float = 0.45         # residual spread on the faces / terrain texture
    min_r2: float = 0.5                # variance of the window the model explains, per camera
    min_side_px: float = 15.0          # a view with fewer pixels of the sides (fine level) is not checked
    ambiguity_chi2: float = 9.0        # a distinct second hypothesis closer than this (chi^2, inflated) refuses ...
    broad_yaw_deg: float = 10.0        # ... unless within this yaw ...
    broad_m: float = 0.2               # ... and distance: one broad minimum, the covariance spans both
    prior_m: float | None = None       # the prediction as a Gaussian prior when hypotheses are compared:
    prior_deg: float | None = None     # 1 sigma of its horizontal position and yaw (None: no prior)
    track: tuple[float, float] | None = None   # (m, deg) a close prediction (the last fix dead-reckoned):
    #                                    refine from it first; kept when plausible and within this of it


@dataclass
class SearchOutcome:
    status: str
    theta: np.ndarray | None = None
    att: sil.Attitude | None = None
    cov_theta: np.ndarray | None = None
    fit: sil.FitResult | None = None
    info: dict = field(default_factory=dict)


def attitude_from(gravity, R_ws, v_pred) -> tuple[sil.Attitude, bool]:
    """The attitude model; True when the inclinometer gives the tilt."""
    R0, _ = cm.vector_to_pose(v_pred)
    if gravity is not None:
        return sil.Attitude(gravity["up_scs"], gravity["roll"], gravity["pitch"]), True
    up = R_ws.T[:, 2] if R_ws is not None else R0[:, 2]
    # tilt of the prediction in a frame whose z is up
    att = sil.Attitude(up, 0.0, 0.0)
    M = att.A.T @ R0
    roll, pitch = math.atan2(M[2, 1], M[2, 2]), -math.asin(max(-1.0, min(1.0, M[2, 0])))
    return sil.Attitude(up, roll, pitch), False


def reference_images(frames) -> dict[str, tuple[np.ndarray, tuple[int, int]]]:
    """Per camera the mean of its reference frames (LEDs off; all frames when none is)."""
    out: dict[str, tuple[np.ndarray, tuple[int, int]]] = {}
    for cam in ("left", "right"):
        fs = [f for f in frames if f.camera == cam and not f.leds_on] or [f for f in frames if f.camera == cam]
        if not fs:
            continue
        same = [f for f in fs if f.origin == fs[0].origin and f.image.shape == fs[0].image.shape]
        img = same[0].image.astype(np.float32) if len(same) == 1 else np.mean([f.image for f in same], axis=0,
                                                                                dtype=np.float32)
        out[cam] = (np.asarray(img, np.float32), (int(fs[0].origin[0]), int(fs[0].origin[1])))
    return out


def _hull_window(pts: np.ndarray, margin: float, size: tuple[int, int]) -> tuple[int, int, int, int]:
    x0, y0 = np.floor(pts.min(axis=0) - margin).astype(int)
    x1, y1 = np.ceil(pts.max(axis=0) + margin).astype(int)
    W, H = size
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(W, x1), min(H, y1)
    return int(x0), int(y0), int(max(0, x1 - x0)), int(max(0, y1 - y0))


def search_windows(rig, att: sil.Attitude, th_pred, radius_m: float, yaw_win: float,
                   margin_px: float = 12.0) -> dict[str, tuple[int, int, int, int]]:
    """Per camera the full-resolution window that holds the rover for every position within
    ``radius_m`` (horizontal, +-0.1 m vertical) and yaw within ``yaw_win`` of ``th_pred``."""
    P = sil.box_points()
    a1, a2, up = att.A[:, 0], att.A[:, 1], att.A[:, 2]
    TH = []
    for dx in (-1.0, 0.0, 1.0):
        for dy in (-1.0, 0.0, 1.0):
            for dz in (-0.1, 0.1):
                for dpsi in (-yaw_win, 0.0, yaw_win):
                    t = np.array(th_pred, float)
                    t[0] += dpsi
                    t[3:6] += radius_m * (dx * a1 + dy * a2) + dz * up
                    TH.append(t)
    out = {}
    for name, cam in rig.cameras.items():
        uv = sil.project_corners(att, cam, np.array(TH), P).reshape(-1, 2)
        out[name] = _hull_window(uv, margin_px, cam.image_size)
    return out


def prediction_windows(rig, v_pred, gravity=None, R_ws=None, pred_error_m: float = 0.3,
                       pred_error_deg: float = 20.0, opts: SearchOptions | None = None) -> dict:
    """The region of interest to read out (render) for a search from ``v_pred``: what the
    localiser should ask the cameras for (the prediction widened by its uncertainty)."""
    o = opts or SearchOptions(pred_error_m=pred_error_m, pred_error_deg=pred_error_deg)
    att, _ = attitude_from(gravity, R_ws, v_pred)
    R0, p0 = cm.vector_to_pose(v_pred)
    th = att.theta_of(R0, p0)
    return search_windows(rig, att, th, o.search_scale * o.pred_error_m,
                          math.radians(o.pred_error_deg + o.yaw_margin_deg), margin_px=16.0)


def _contains(L: sil.Level, win: tuple[int, int, int, int]) -> bool:
    h, w = L.shape
    return (L.x0 <= win[0] and L.y0 <= win[1] and win[0] + win[2] <= L.x0 + w * L.s
            and win[1] + win[3] <= L.y0 + h * L.s)


def _peaks(score: np.ndarray, n: int, rad: int = 2, rel: float = 0.5) -> list[tuple[float, float, float]]:
    """Up to ``n`` local maxima (value, x, y) above ``rel`` times the highest, with sub-pixel
    (parabolic) positions."""
    if score.size == 0:
        return []
    sc = score.astype(np.float32)
    dil = cv2.dilate(sc, np.ones((2 * rad + 1, 2 * rad + 1), np.uint8))
    top = float(sc.max())
    if top <= 0:
        return []
    ys, xs = np.nonzero((sc >= dil) & (sc >= rel * top))
    order = np.argsort(-sc[ys, xs])[:n]
    out = []
    H, W = sc.shape
    for i in order:
        y, x = int(ys[i]), int(xs[i])
        fx = fy = 0.0
        if 0 < x < W - 1:
            a, b, c = sc[y, x - 1], sc[y, x], sc[y, x + 1]
            den = a - 2 * b + c
            fx = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den < 0 else 0.0
        if 0 < y < H - 1:
            a, b, c = sc[y - 1, x], sc[y, x], sc[y + 1, x]
            den = a - 2 * b + c
            fy = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den < 0 else 0.0
        out.append((float(sc[y, x]), x + fx, y + fy))
    return out


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    H, W = img.shape
    ok = (x >= 0) & (y >= 0) & (x <= W - 1) & (y <= H - 1)
    xc, yc = np.clip(x, 0, W - 1.001), np.clip(y, 0, H - 1.001)
    x0, y0 = np.floor(xc).astype(int), np.floor(yc).astype(int)
    fx, fy = xc - x0, yc - y0
    v = (img[y0, x0] * (1 - fx) * (1 - fy) + img[y0, x0 + 1] * fx * (1 - fy)
         + img[y0 + 1, x0] * (1 - fx) * fy + img[y0 + 1, x0 + 1] * fx * fy)
    return np.where(ok, v, 0.0)


def _epipolar(camA, camB, levA: sil.Level, levB: sil.Level, mapB: sil.ScoreMap, uvA: np.ndarray,
              rho: tuple[float, float]) -> tuple[float, np.ndarray]:
    """Best score of ``mapB`` along the ray of camera A's level pixel ``uvA`` (the template's
    reference point) between ranges ``rho``; returns (score, SCS point)."""
    xn = camA.normalise(levA.to_full(uvA)[None])[0]
    d = camA.R.T @ np.array([xn[0], xn[1], 1.0])
    d /= np.linalg.norm(d)
    C = camA.centre_scs
    ends = camB.project(np.array([C + rho[0] * d, C + rho[1] * d]))
    span = float(np.linalg.norm(ends[1] - ends[0])) / levB.s
    n = int(min(400, max(3, math.ceil(span / 0.5) + 1)))
    lam = np.linspace(rho[0], rho[1], n)
    X = C + lam[:, None] * d
    uv = levB.to_level(camB.project(X))
    vals = _bilinear(mapB.score, uv[:, 0] - mapB.ref[0], uv[:, 1] - mapB.ref[1])
    k = int(np.argmax(vals))
    lk = lam[k]
    if 0 < k < n - 1:  # parabolic refinement of the range
        a, b, c = vals[k - 1], vals[k], vals[k + 1]
        den = a - 2 * b + c
        if den < 0:
            lk = lam[k] + float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) * (lam[1] - lam[0])
    return float(vals[k]), C + lk * d


@dataclass
class _Hyp:
    score: float
    theta: np.ndarray
    fit: sil.FitResult | None = None
    cost: float = math.inf


def search_pose(frames, rig, v_pred, gravity=None, R_ws=None, opts: SearchOptions | None = None,
                occluders: dict[str, list[np.ndarray]] | None = None) -> SearchOutcome:
    """The search (module doc). ``occluders``: per camera, convex image polygons (full-resolution
    pixels) of what is known to stand in front of the rover (rocks of the terrain model); their
    pixels are left out of the fits, so a rock hiding a corner of the rover neither biases the
    pose nor makes the faces look non-uniform."""
    t_start = time.perf_counter()
    o = opts or SearchOptions()
    occluders = occluders or {}
    att, have_incl = attitude_from(gravity, R_ws, v_pred)
    incl_sigma = math.radians(o.incl_sigma_deg if have_incl else 3.0)
    P = sil.box_points()
    R0, p0 = cm.vector_to_pose(v_pred)
    th_pred = att.theta_of(R0, p0)
    refs = reference_images(frames)
    if set(refs) != {"left", "right"}:
        return SearchOutcome("passive features need a reference image of each camera")
    rho0 = float(np.linalg.norm(p0))
    f = rig.f_px
    L_px = 0.3 * f / max(rho0, 0.3)
    lt = int(np.clip(math.floor(math.log2(max(L_px / o.template_px, 1.0))), 0, 6))
    lc = int(np.clip(math.floor(math.log2(max(L_px / o.coarse_px, 1.0))), 0, lt))
    lf = int(np.clip(math.floor(math.log2(max(L_px / o.fine_px, 1.0))), 0, lc))
    radius = o.search_scale * o.pred_error_m
    yaw_win = math.radians(o.pred_error_deg + o.yaw_margin_deg)
    wins = search_windows(rig, att, th_pred, radius, yaw_win)
    noise = rig.photometry.noise_dn
    levels: dict[int, dict[str, sil.Level]] = {}

    def level(k: int, th=None) -> dict[str, sil.Level] | None:
        """Level ``k`` of the search windows; below the coarse-fit level only a window around the
        model at ``th`` (rebuilt when the model leaves it)."""
        have = levels.get(k)
        need = None
        if k < lc and th is not None:
            need = {}
            for c in ("left", "right"):
                uv = sil.project_corners(att, rig.cameras[c], th, P)[0]
                need[c] = _hull_window(uv, 24.0 * 2 ** k, rig.cameras[c].image_size)
            if have is not None and all(_contains(have[c], need[c]) for c in have):
                return have
        if have is not None and need is None:
            return have
        w = need or wins
        got = {c: sil.make_level(refs[c][0], refs[c][1], w[c], 2 ** k) for c in ("left", "right")}
        if any(v is None for v in got.values()):
            return None
        levels[k] = {c: v for c, v in got.items() if v is not None}
        for key in [key for key in blurred if key[0] == k]:
            del blurred[key]
        return levels[k]

    blurred: dict[tuple[int, float], dict[str, np.ndarray]] = {}
    Lt = level(lt)
    if Lt is None or level(lc) is None:
        return SearchOutcome("the search region is not in the images (prediction outside the field of view?)")
    info: dict = {"levels": (lt, lc, lf)}
    cams = rig.cameras
    # -- photometric refinement of each hypothesis on the coarse level -------------------------------

    def views_at(k: int, th, omega: float, margin: float) -> list[sil.View] | None:
        Ls = level(k, th)
        if Ls is None:
            return None
        sb = math.sqrt(max(0.0, (omega ** 2 - 1.0) / 12.0))
        key = (k, round(sb, 3))
        if key not in blurred:
            blurred[key] = {c: (cv2.GaussianBlur(L.img, (0, 0), sb) if sb > 0.05 else L.img) for c, L in Ls.items()}
        out = []
        X3 = sil.pose_points(att, np.asarray(th, float)[None], P)   # the model, for both cameras
        for c, L in Ls.items():
            # pixels where a known rock hides the rover (or its terrain) are left out
            v = band_view(c, cams[c], L, att, th, P, margin, noise, blurred[key][c], o.max_plain_px, X3,
                          hidden=occluders.get(c))
            if v is None:
                return None
            out.append(v)
        return out


    textures: dict[tuple[int, float], list[float]] = {}   # per level and blur: the terrain's texture

    def refine(th, k: int, stages, want_cov: bool = False, stop=None) -> sil.FitResult | None:
        """Fit from ``th`` on level ``k``, stage after stage (``omega``, parameters, iterations); the
        covariance of the last one with ``want_cov``; ``stop``: see :func:`.silhouette.fit`."""
        res = None
        for i, (omega, free, iters) in enumerate(stages):
            vs = views_at(k, th, omega, 1.5 + 1.5 * omega)
            if vs is None:
                return res
            key = (k, omega)
            r = sil.fit(att, vs, th, P, delta_full=o.edge_offset_px, incl_sigma=incl_sigma, omega=omega,
                        free=free, max_iter=iters, tol=0.1 if omega > 1 else 0.05, inner=o.inner,
                        textures=textures.get(key), want_cov=want_cov and i == len(stages) - 1, stop=stop,
                        yaw_prior=yaw_prior)
            if not np.isfinite(r.cost):
                return res
            textures.setdefault(key, r.textures)
            res, th = r, r.theta
        return res

    four = (0, 3, 4, 5)
    six = (0, 1, 2, 3, 4, 5)

    # the prediction's yaw as a prior of the fits too (MAP): where the images leave the yaw loose
    # (a 31 px rover at 20 m) the dead reckoning holds it; in the cost's units, whose residuals
    # are over-confident by cov_inflation
    yaw_prior = (float(th_pred[0]), o.cov_inflation / math.radians(o.prior_deg) ** 2) if o.prior_deg else None

    def prior_cost(th) -> float:
        """The prediction's prior (``prior_m``, ``prior_deg``) in the units of the photometric
        cost (:func:`_dchi2` of two costs is then the chi^2 difference, prior included): among
        poses that fit nearly as well, the one the dead reckoning expects wins."""
        cost = 0.0
        if yaw_prior is not None:
            cost += 0.5 * yaw_prior[1] * _wrap(float(th[0]) - yaw_prior[0]) ** 2
        if o.prior_m:
            dp = np.asarray(th[3:6], float) - np.asarray(th_pred[3:6], float)
            dp = dp - float(dp @ att.up) * att.up
            cost += 0.5 * o.cov_inflation * float(dp @ dp) / o.prior_m ** 2
        return cost

    def costs_with_prior(thetas, views_for) -> list[float]:
        return [c + prior_cost(th) for c, th in zip(_costs(att, thetas, views_for, P, o), thetas)]
    baseline = rig.baseline_m

    def covariance(res: sil.FitResult, k: int) -> np.ndarray | None:
        """The Gauss-Newton covariance scaled by the residual and by ``cov_inflation`` (the terrain
        texture is correlated over pixels), plus a floor for the edge model's own accuracy
        (``edge_floor_px`` on level ``k``: across the line of sight and, through the disparity,
        along it)."""
        if res.cov is None:
            return None
        cov = res.cov * max(1.0, res.chi2 / max(1, res.n)) * o.cov_inflation
        rho = float(np.linalg.norm(res.theta[3:6]))
        u = np.asarray(res.theta[3:6]) / rho
        e = o.edge_floor_px * 2 ** k
        s_lat, s_dep = e * rho / f, math.sqrt(2.0) * e * rho * rho / (f * baseline)
        cov = cov.copy()
        cov[3:6, 3:6] += s_lat ** 2 * (np.eye(3) - np.outer(u, u)) + s_dep ** 2 * np.outer(u, u)
        return cov

    coarse_stage = [(2.0, four, 5)]   # a hypothesis's first fit, on the coarse level
    fine_stages = [(1.0, six, 4)] if lf == lc else [(1.5, four, 3), (1.0, six, 4)]

    def outcome_of(final: sil.FitResult, info: dict) -> SearchOutcome:
        """A fine-level fit as an outcome: status "ok", its covariance, its diagnostics in ``info``."""
        out = SearchOutcome("ok", final.theta, att, None, final, info)
        out.cov_theta = covariance(final, lf)
        info.update(iterations=final.iterations, chi2_per_px=final.chi2 / max(1, final.n), per_view=final.per_view)
        return out

    def fine_outcome(theta, info: dict) -> SearchOutcome | None:
        """The fit from ``theta`` refined on the fine level (:func:`outcome_of`); None when the
        refinement left the images."""
        final = refine(theta, lf, fine_stages, want_cov=True)
        return None if final is None else outcome_of(final, info)

    def attempt(best: _Hyp, info: dict) -> SearchOutcome:
        """Fit ``best``; probe other yaws at its place with a few steps each (its mirror image about
        the line of sight: a box seen from low elevation looks nearly the same at yaw psi and
        2 psi_view - psi; +-8 deg, as far out yaw trades against depth); keep the best on the same
        pixels, refine it on the fine level, check a distinct runner-up and plausibility."""
        best.fit = refine(best.theta, lc, coarse_stage)
        rivals: list[_Hyp] = []
        if best.fit is not None:
            tb = best.fit.theta
            ym = _mirror_yaw(att, tb, th_pred[0])
            if abs(_wrap(ym - th_pred[0])) <= yaw_win and abs(_wrap(ym - tb[0])) > math.radians(5.0):
                rivals.append(_Hyp(0.0, np.array([ym, 0.0, 0.0, *tb[3:6]])))
            for dy in o.yaw_seeds_deg:   # from the template's place and yaw
                t = best.theta.copy()
                t[0] += math.radians(dy)
                if abs(_wrap(t[0] - th_pred[0])) <= yaw_win:
                    rivals.append(_Hyp(0.0, t))
            if yaw_prior is not None and _distinct(th_pred, tb, None):
                # with a prior the prediction itself is a hypothesis: a template that scored a
                # wrong basin best must still beat the place the dead reckoning expects
                rivals.append(_Hyp(0.0, np.array(th_pred, float)))
        for h in rivals:   # probes: a few steps tell the basin
            h.fit = refine(h.theta, lc, [(2.0, four, o.probe_iterations)])
        probed = rivals
        done = [h for h in [best] + probed if h.fit is not None]
        info["ms_coarse"] = round((time.perf_counter() - t_start) * 1e3, 1)
        info["fits"] = [(np.round(h.fit.theta, 4).tolist(), round(h.fit.cost, 1)) for h in done if h.fit]
        if not done:
            return SearchOutcome("rover not found: no hypothesis could be fitted", info=info)
        if len(done) > 1:
            for hd, cost in zip(done, costs_with_prior([hd.fit.theta for hd in done if hd.fit is not None],
                                                       lambda th: views_at(lc, th, 2.0, 5.0))):
                hd.cost = cost
            done.sort(key=lambda h: h.cost)
        winner = done[0]
        assert winner.fit is not None
        found = fine_outcome(winner.fit.theta, info)
        if found is None or found.fit is None:
            return SearchOutcome("rover not found: the refinement left the images", info=info)
        info["ms_fine"] = round((time.perf_counter() - t_start) * 1e3, 1)
        out, final = found, found.fit
        # a distinct runner-up that fits nearly as well on the coarse level is refined on the fine
        # one and compared with the winner on the same pixels
        for h in done[1:]:
            assert h.fit is not None
            if _dchi2(h.cost, winner.cost, o) > o.rival_chi2 or not _distinct(h.fit.theta, final.theta,
                                                                              out.cov_theta):
                continue
            # (a runner-up that reaches the winner is the winner: no need to fit it further)
            f2 = refine(h.fit.theta, lf, [(1.0, four, 5)],
                        stop=lambda th, t=final.theta, c=out.cov_theta: not _distinct(th, t, c))
            if f2 is None or not _distinct(f2.theta, final.theta, out.cov_theta):
                continue
            c1, c2 = costs_with_prior([final.theta, f2.theta], lambda th: views_at(lf, th, 1.0, 4.0))
            if c2 < c1:   # the runner-up is the better on the fine level: it wins (refined in six parameters)
                f3 = refine(f2.theta, lf, [(1.0, six, 5)], want_cov=True)
                if f3 is not None:
                    final, f2 = f3, final
                    out = outcome_of(final, info)
                    info["swapped"] = True
                    c1, c2 = costs_with_prior([final.theta, f2.theta], lambda th: views_at(lf, th, 1.0, 4.0))
            d2 = _dchi2(c2, c1, o)
            info["second"] = {"theta": f2.theta.tolist(), "dchi2": d2}
            gap = f2.theta - final.theta
            gap[0] = _wrap(gap[0])
            if d2 < o.ambiguity_chi2 and abs(gap[0]) <= math.radians(o.broad_yaw_deg) and \
                    float(np.linalg.norm(gap[3:6])) <= o.broad_m:
                # one broad minimum (far out, along the line of sight), not two poses: a fix whose
                # covariance spans both
                if out.cov_theta is not None:
                    out.cov_theta = out.cov_theta + np.outer(gap, gap)
                info["broad"] = {"yaw_deg": math.degrees(abs(gap[0])), "m": float(np.linalg.norm(gap[3:6]))}
                continue
            if d2 < o.ambiguity_chi2:
                out.status = (f"ambiguous: a second pose {math.degrees(abs(_wrap(f2.theta[0] - final.theta[0]))):.0f}"
                              f" deg / {np.linalg.norm(f2.theta[3:6] - final.theta[3:6]) * 100:.0f} cm away fits "
                              f"nearly as well (chi2 difference {d2:.1f})")
                return out
        out.status = _plausibility(final, att, th_pred, radius, yaw_win, o)
        return out

    def template_hypotheses() -> list[_Hyp]:
        """The coarse search (module doc, 2): the distinct best template hypotheses, best first."""
        # templates may hang over the image border (near the head the rover is often partly out of
        # view): the template level padded with the terrain's median grey
        pad = int(math.ceil(0.6 * L_px / 2 ** lt)) + 4
        Lc = {c: sil.Level(cv2.copyMakeBorder(L.img, pad, pad, pad, pad, cv2.BORDER_CONSTANT,
                                              value=float(np.median(L.img))),
                           L.x0 - pad * L.s, L.y0 - pad * L.s, L.s) for c, L in Lt.items()}
        # -- coarse search: templates over yaw (and depth, near the head) -----------------------------
        n_yaw = int(round(yaw_win / math.radians(o.yaw_step_deg)))
        yaws = th_pred[0] + math.radians(o.yaw_step_deg) * np.arange(-n_yaw, n_yaw + 1)
        rel = 2 * radius / rho0
        n_sl = 1 if rel < 0.6 else int(math.ceil(rel / 0.3))
        scales = np.linspace(1 - radius / rho0, 1 + radius / rho0, n_sl + 2)[1:-1] if n_sl > 1 else np.array([1.0])
        integ = {c: cv2.integral2(L.img, sdepth=cv2.CV_64F, sqdepth=cv2.CV_64F) for c, L in Lc.items()}
        ring = 2.0 + 0.05 * o.coarse_px
        delta_c = o.edge_offset_px / 2 ** lt
        hyps: list[_Hyp] = []
        c_box = P[8]
        for sc in scales:
            for yaw in yaws:
                th = np.array([yaw, 0.0, 0.0, *(p0 * sc)])
                maps = {}
                X3 = sil.pose_points(att, th[None], P)
                for c in ("left", "right"):
                    geo = sil.face_geometry(att, cams[c], Lc[c], th, P, jac=False, X3=X3)
                    m = sil.region_score_maps(Lc[c], integ[c], geo, delta_c, ring)
                    if m is not None:
                        maps[c] = m
                if len(maps) < 2:
                    continue
                R = att.R(th)
                for a, b in (("left", "right"), ("right", "left")):
                    for val, x, y in _peaks(maps[a].score, 2, rel=0.9):
                        uvA = np.array([x + maps[a].ref[0], y + maps[a].ref[1]])
                        rc = float(np.linalg.norm(R @ c_box + th[3:6] - cams[a].centre_scs))
                        rng = (max(0.2, rc - 1.2 * radius), rc + 1.2 * radius)
                        vb, X = _epipolar(cams[a], cams[b], Lc[a], Lc[b], maps[b], uvA, rng)
                        if vb <= 0:
                            continue
                        hyps.append(_Hyp(val + vb, np.array([yaw, 0.0, 0.0, *(X - R @ c_box)])))
        info["ms_templates"] = round((time.perf_counter() - t_start) * 1e3, 1)
        hyps.sort(key=lambda h: -h.score)
        chosen: list[_Hyp] = []
        for h in hyps:
            if all(np.linalg.norm(h.theta[3:6] - g.theta[3:6]) > 0.06 or abs(h.theta[0] - g.theta[0]) > math.radians(15)
                   for g in chosen):
                chosen.append(h)
            if len(chosen) >= o.candidates:
                break
        info["coarse_scores"] = [round(h.score, 3) for h in chosen]
        return chosen

    def tracked(track: tuple[float, float]) -> SearchOutcome | None:
        """The fine refinement straight from the prediction (the last fix, dead-reckoned a few
        centimetres): the outcome when plausible and within ``track`` (m, deg) of the
        prediction, else None (then the full search runs)."""
        coarse = refine(np.array(th_pred, float), lc, coarse_stage)   # as a hypothesis is (attempt)
        if coarse is None:
            return None
        out = fine_outcome(coarse.theta, dict(info, tracked=True))
        if out is None or out.fit is None:
            return None
        final = out.fit
        dp = np.asarray(final.theta[3:6]) - np.asarray(th_pred[3:6])
        dh = float(np.linalg.norm(dp - float(dp @ att.up) * att.up))
        if dh > track[0] or abs(_wrap(final.theta[0] - th_pred[0])) > math.radians(track[1]):
            return None
        if _plausibility(final, att, th_pred, radius, yaw_win, o) != "ok":
            return None
        return out

    if o.track is not None:
        got = tracked(o.track)
        if got is not None:
            got.info["ms"] = round((time.perf_counter() - t_start) * 1e3, 1)
            return got
        info["track_failed"] = True
        textures.clear()   # estimated round a fit that is not kept: the search starts afresh
    chosen = template_hypotheses()
    if not chosen:
        return SearchOutcome("rover not found: no silhouette of the expected contrast in both images", info=info)
    # the best template hypothesis first; when its pose is implausible (a wrong yaw basin, a dark
    # stone), the next ones of another yaw or place
    tried: list[_Hyp] = []
    first = None
    for h in chosen:
        if len(tried) >= o.attempts:
            break
        if any(abs(_wrap(h.theta[0] - g.theta[0])) < math.radians(10.0) and
               np.linalg.norm(h.theta[3:6] - g.theta[3:6]) < 0.1 for g in tried):
            continue
        tried.append(h)
        res = attempt(h, dict(info))
        info.setdefault("attempt_status", []).append(res.status[:80])   # (diagnostics)
        first = first or res
        if res.status == "ok" or res.status.startswith("ambiguous"):
            first = res
            break
    assert first is not None
    first.info.update(attempts=len(tried), ms=round((time.perf_counter() - t_start) * 1e3, 1))
    return first


def _mirror_yaw(att: sil.Attitude, th, yaw_ref: float) -> float:
    """The yaw whose silhouette mirrors that of ``th`` about the line of sight (of the two,
    differing by the box's half-turn symmetry, the one nearer ``yaw_ref``)."""
    p = np.asarray(th[3:6], float)
    psi_v = math.atan2(float(p @ att.A[:, 1]), float(p @ att.A[:, 0]))
    ym = 2 * psi_v - th[0]
    return ym if abs(_wrap(ym - yaw_ref)) <= abs(_wrap(ym + math.pi - yaw_ref)) else ym + math.pi


def _dchi2(c_other: float, c_best: float, o: SearchOptions) -> float:
    """Cost difference of two hypotheses on the same pixels, as a chi^2 with the correlated texture
    accounted for (``cov_inflation``)."""
    return 2.0 * (c_other - c_best) / o.cov_inflation


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _distinct(a, b, cov) -> bool:
    """Two poses are distinct hypotheses when they differ by more than what matters (5 deg of yaw,
    5 cm) and by more than 3 sigma of ``cov`` (when given)."""
    dyaw = abs(_wrap(a[0] - b[0]))
    dpos = float(np.linalg.norm(np.asarray(a[3:6]) - np.asarray(b[3:6])))
    s_yaw, s_pos = 0.0, 0.0
    if cov is not None:
        s_yaw = math.sqrt(max(0.0, float(cov[0, 0])))
        s_pos = math.sqrt(max(0.0, float(np.trace(cov[3:6, 3:6]))))
    return dyaw > max(math.radians(5.0), 3 * s_yaw) or dpos > max(0.05, 3 * s_pos)


def _costs(att, thetas: list[np.ndarray], views_for, P, o: SearchOptions, margin: float = 4.0) -> list[float]:
    """Cost of each hypothesis on the same pixels: per camera the window that holds all of them."""
    base = views_for(thetas[0])
    if base is None:
        return [math.inf] * len(thetas)
    union = []
    TH = np.array(thetas, float)
    for v0 in base:
        uv = v0.level.to_level(sil.project_corners(att, v0.cam, TH, P).reshape(-1, 2))
        lo, hi = uv.min(axis=0) - margin, uv.max(axis=0) + margin
        u = sil.window_view(v0.name, v0.cam, v0.level, (lo[0], lo[1], hi[0], hi[1]), v0.noise * v0.level.s, v0.img)
        if u is None:
            return [math.inf] * len(thetas)
        union.append(u)
    tex = [sil.texture_sigma(v.I, v.xc, v.noise) for v in union]
    return [sil.cost_at(att, union, th, P, o.edge_offset_px, tex, o.inner) for th in thetas]


def _inside_any(uv: np.ndarray, polygons: list[np.ndarray]) -> np.ndarray:
    """Which of the points ``uv`` (N, 2) lie inside any of the convex ``polygons`` (K, 2):
    compiled where the kernels run (:mod:`.band_kernels`), the same answer either way."""
    inside = np.zeros(len(uv), bool)
    if not len(uv):
        return inside
    if bk.INSIDE_ANY is not None and jit.enabled() and polygons:
        try:
            verts = np.ascontiguousarray(np.concatenate([np.asarray(p, float).reshape(-1, 2) for p in polygons]))
            starts = np.concatenate([[0], np.cumsum([len(p) for p in polygons])]).astype(np.int64)
            return np.asarray(bk.INSIDE_ANY(np.ascontiguousarray(uv, float), verts, starts))
        except jit.KernelError:  # numba failed: the numpy code from now on
            pass
    lo_uv, hi_uv = uv.min(axis=0), uv.max(axis=0)
    for poly in polygons:
        a = np.asarray(poly, float)
        lo, hi = a.min(axis=0), a.max(axis=0)
        if np.any(lo > hi_uv) or np.any(hi < lo_uv):
            continue   # the polygon's box misses every point
        near = np.flatnonzero((uv[:, 0] >= lo[0]) & (uv[:, 0] <= hi[0]) & (uv[:, 1] >= lo[1]) & (uv[:, 1] <= hi[1]))
        if not len(near):
            continue
        q = uv[near]
        b = np.roll(a, -1, axis=0)
        inside[near] |= _in_polygon(np.ascontiguousarray(q), a, b)
    return inside


def _in_polygon(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Which points ``q`` lie inside (or on) the convex polygon ``a`` (its next vertices ``b``):
    compiled where the kernels run (:mod:`.band_kernels`), the same answer either way."""
    if bk.INSIDE is not None and jit.enabled():
        try:
            return np.asarray(bk.INSIDE(q, np.ascontiguousarray(a), np.ascontiguousarray(b)))
        except jit.KernelError:  # numba failed: the numpy code from now on
            pass
    cross = ((b[:, 0] - a[:, 0])[None] * (q[:, 1:2] - a[:, 1][None])
             - (b[:, 1] - a[:, 1])[None] * (q[:, :1] - a[:, 0][None]))
    return np.asarray(np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1))


def band_view(name: str, cam, L: sil.Level, att: sil.Attitude, th, P: np.ndarray, margin: float, noise: float,
              img: np.ndarray, max_plain: int, X3: np.ndarray | None = None,
              hidden: list[np.ndarray] | None = None) -> sil.View | None:
    """The pixels of the window around the model at ``th`` that lie within ``margin`` of an edge of
    a visible face, plus a regular subsample of the others (at most ``max_plain``), less those
    inside any of the outlines ``hidden`` (full-image pixels); ``X3``: the model points at ``th``,
    when known."""
    geo = sil.face_geometry(att, cam, L, th, P, jac=False, X3=X3)
    uv = geo.uv
    box = (uv[:, 0].min() - margin, uv[:, 1].min() - margin, uv[:, 0].max() + margin, uv[:, 1].max() + margin)
    px = sil.window_pixels(L, box, img)
    if px is None:
        return None
    X, I = px
    if len(I) > max_plain and geo.faces:
        near = _near_edges(X, geo.lines.reshape(len(geo.faces), 4, 3), margin)
        rest = np.flatnonzero(~near)
        k = max(1, math.ceil(len(rest) / max_plain))
        keep = np.sort(np.concatenate([np.flatnonzero(near), rest[::k]]))
        X, I = X[keep], I[keep]
    if hidden:
        shown = ~_inside_any(L.to_full(X), hidden)
        X, I = X[shown], I[shown]
    return sil.View(name, cam, L, X, I, noise / L.s, img=img, geo=geo, geo_at=np.asarray(th, float).tobytes())


def _near_edges(X: np.ndarray, lines: np.ndarray, margin: float) -> np.ndarray:
    """Which pixels ``X`` (N, 2) lie within ``margin`` of a face (its nearest of four edge lines,
    ``lines`` (nf, 4, 3)): compiled where the kernels run (:mod:`.band_kernels`), the same pixels
    either way."""
    if bk.NEAR_EDGES is not None and jit.enabled():
        try:
            return np.asarray(bk.NEAR_EDGES(np.ascontiguousarray(X, float), np.ascontiguousarray(lines, float),
                                            float(margin)))
        except jit.KernelError:  # numba failed: the numpy code from now on
            pass
    nf = len(lines)
    ln = lines.reshape(nf * 4, 3)
    d = (X[:, 0] * ln[:, :1] + X[:, 1] * ln[:, 1:2] + ln[:, 2:]).reshape(nf, 4, len(X)).min(axis=1)
    return np.asarray(np.any(np.abs(d) < margin, axis=0))


def _plausibility(res: sil.FitResult, att: sil.Attitude, th_pred, radius: float, yaw_win: float,
                  o: SearchOptions) -> str:
    if res.cov is None or not np.all(np.isfinite(res.cov)):
        return "implausible: singular pose geometry"
    dp = np.asarray(res.theta[3:6]) - np.asarray(th_pred)[3:6]
    dz = float(dp @ att.up)
    dh = float(np.linalg.norm(dp - dz * att.up))
    if dh > 1.15 * radius or abs(dz) > 0.1 + 0.15 * radius:
        return f"implausible: {np.linalg.norm(dp):.2f} m from the prediction (searched {radius:.2f} m)"
    dyaw = abs(_wrap(res.theta[0] - th_pred[0]))
    if dyaw > yaw_win + math.radians(3):
        return f"implausible: heading {math.degrees(dyaw):.0f} deg from the prediction"
    seen = 0
    for name, pv in res.per_view.items():
        if pv["side_px"] < o.min_side_px:   # the rover's sides (nearly) out of this view: nothing to check
            continue
        seen += 1
        tex = pv["texture"]
        sides = [a for a, k in zip(pv["faces"], pv["face_ids"]) if k != sil.TOP]
        contrast = (pv["terrain"] - min(sides)) / tex if sides else 0.0
        if contrast < o.min_contrast:
            return f"implausible: no dark rover body in the {name} image (contrast {contrast:.1f} sigma)"
        if pv["face_std"] > o.max_face_std * tex:
            return (f"implausible: the model faces are not uniform in the {name} image "
                    f"({pv['face_std']:.0f} DN against terrain {tex:.0f} DN)")
        if pv["r2"] < o.min_r2:
            return f"implausible: the silhouette explains {100 * pv['r2']:.0f}% of the {name} window"
    if not seen:
        return "implausible: the rover's sides are out of both views"
    return "ok"
