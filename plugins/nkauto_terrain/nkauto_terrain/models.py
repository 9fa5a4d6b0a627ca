"""The seed's regular-grid DEM from disparity maps (§4.2, Figs. 7-8), fusing the panorama's views.

For every cell of a top-view grid (any resolution) a **vertical line** is drawn through the cell
centre, sampled from the highest plausible terrain height down to the lowest one (steps that
move its image by about ``z_step_px``). Each sample ``P(z)`` projects into the left rectified image
at ``(u, v)`` with the disparity ``d_line(z)`` it would have. A light at the left camera throws
the line's **shadow** onto the terrain; in the right image the shadow runs through
``u - D_L(u, v)`` (``D_L`` the measured left-to-right disparity there) while the line itself runs
through ``u - d_line(z)``. Above the ground the shadow lies farther than the line
(``f(z) = D_L - d_line < 0``), below it nearer (``f > 0``): the intersection ``C`` of shadow and
line, the first zero of ``f`` from the top, is the terrain height. The right-to-left map gives the
mirror construction (the light at the right camera); where both exist they must agree.

**Occlusion**: where something nearer hides the cell, the shadow jumps across the line at the
occluder's silhouette (``f`` leaps from negative to positive by more than ``jump_px``) or the
disparities there are missing (the matcher's occlusion flags): no intersection exists and the
cell is marked **unseen** (NaN in the DEM).

**Views**: a cell is looked up first in the view where its point at the reference height lies
nearest the image centre (the seed: the pair in which it "would be seen if it had a height of
zero"); samples of the line that fall outside that view, or on its missing disparities, are
taken from the next view that has them, so near ring and segment boundaries one vertical line is
assembled from two stereo views.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import numpy as np

from nkauto.api import TerrainResult, jit
from nkauto_terrain import dem_kernel
from nkauto_terrain.rectify import RectifiedPair
from nkauto_terrain.stereo_match import MatchOptions, workspace

if TYPE_CHECKING:
    pass


#: a view is consulted for a cell whose reference point falls within this many half-images of its centre
NEAR_VIEW = 1.3


@dataclass
class StereoView:
    """One rectified view and its disparity maps (NaN = no match)."""

    pair: RectifiedPair
    disp_left: np.ndarray
    disp_right: np.ndarray
    name: str = ""


@dataclass
class DEMOptions:
    resolution_m: float = 0.02
    extent: tuple[float, float, float, float] | None = None  # x0, y0, x1, y1 (default: what the views see)
    z_range: tuple[float, float] | None = None               # default: from the reprojected disparities
    z_step_px: float = 1.0        # image motion of the line between samples (fine pass)
    coarse: int = 6               # the first pass samples every this many fine steps
    jump_px: float = 1.5          # a larger leap of the shadow is an occluding silhouette
    agree_m: float = 0.04         # LR- and RL-derived heights must agree to this
    fill_gap_px: int = 6          # holes this short in a disparity row are interpolated when both ends
    #                               agree to 1 px (no depth edge, so no occlusion there)
    chunk: int = 4096             # cells per vectorised block


def fill_gaps(disp: np.ndarray, max_gap: int, tol_px: float = 1.0) -> np.ndarray:
    """Linear interpolation along rows across NaN runs of at most ``max_gap`` pixels whose two
    ends differ by at most ``tol_px`` (an occlusion always has a depth edge, so it stays a hole)."""
    d = np.array(disp, np.float32, copy=True)
    if max_gap <= 0:
        return d
    H, W = d.shape
    ok = np.isfinite(d)
    idx = np.where(ok, np.arange(W)[None, :], -1)
    left = np.maximum.accumulate(idx, axis=1)                        # last valid column at or before x
    idx_r = np.where(ok, np.arange(W)[None, :], W)
    right = np.minimum.accumulate(idx_r[:, ::-1], axis=1)[:, ::-1]   # first valid column at or after x
    hole = ~ok & (left >= 0) & (right < W) & (right - left - 1 <= max_gap)
    rows = np.nonzero(hole)[0]
    if len(rows) == 0:
        return d
    a, b = left[hole], right[hole]
    da, db = d[rows, a], d[rows, b]
    good = np.abs(db - da) <= tol_px
    x = np.nonzero(hole)[1]
    w = (x - a) / (b - a)
    vals = da + w * (db - da)
    d[rows[good], x[good]] = vals[good]
    return d


def reprojected_points(views: Sequence[StereoView], step: int = 2) -> np.ndarray:
    """World points (n, 3) of every ``step``-th valid left disparity of every view."""
    pts = []
    for v in views:
        d = v.disp_left[::step, ::step]
        vv, uu = np.nonzero(np.isfinite(d) & (d > v.pair.doffs + 1e-3))
        if len(uu):
            pts.append(v.pair.reproject(uu * step, vv * step, d[vv, uu]))
    return np.concatenate(pts) if pts else np.zeros((0, 3))


class NoDisparity(ValueError):
    """The views hold too few valid disparities for a DEM (a head model that does not fit the
    images): :meth:`_PanoramaModel.build` says so in one line naming the panorama."""


def data_bounds(views: Sequence[StereoView], margin_m: float = 0.05
                ) -> tuple[tuple[float, float, float, float], tuple[float, float]]:
    """((x0, y0, x1, y1), (z_lo, z_hi)) covering the views' reprojected points (robust percentiles)."""
    P = reprojected_points(views)
    if len(P) < 10:
        raise NoDisparity("no valid disparities to build a DEM from")
    lo = np.percentile(P, 0.5, axis=0)
    hi = np.percentile(P, 99.5, axis=0)
    zlo, zhi = np.percentile(P[:, 2], [0.05, 99.95])  # heights: keep the tops of rocks, few points
    zr = float(zhi - zlo)
    return ((float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
            (float(zlo - margin_m - 0.15 * zr), float(zhi + margin_m + 0.15 * zr)))


def _sample(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` (NaN = missing, propagated) at float pixel positions."""
    shp = u.shape
    mu = np.ascontiguousarray(u.reshape(shp[0], -1), dtype=np.float32)
    mv = np.ascontiguousarray(v.reshape(shp[0], -1), dtype=np.float32)
    out = cv2.remap(img, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    return out.reshape(shp)


def _first_crossing(f: np.ndarray, z: np.ndarray, jump_px: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Height of the first sign change - to + of ``f`` (cells x samples, top first) whose two
    samples are finite (and, with ``jump_px``, no farther apart than that), and the bracket's
    index; NaN and -1 where there is none. ``z``: (samples,) or (cells, samples)."""
    a, b = f[:, :-1], f[:, 1:]
    with np.errstate(invalid="ignore"):
        ok = (a < 0) & (b >= 0)
        if jump_px is not None:
            ok &= np.abs(b - a) <= jump_px
    has = ok.any(axis=1)
    k = np.argmax(ok, axis=1)
    rows = np.arange(len(f))
    fa, fb = a[rows, k], b[rows, k]
    w = np.where(has, -fa / np.where(fb - fa == 0, 1.0, fb - fa), 0.0)
    z = np.broadcast_to(z, f.shape)
    zz = z[rows, k] + (z[rows, k + 1] - z[rows, k]) * w
    return np.where(has, zz, np.nan), np.where(has, k, -1)


def _rect_base(pair: RectifiedPair, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """(n, 3) float32: the points (X, Y, 0) relative to the left camera, in the rectified frame
    (written out term by term, so that the compiled sampler computes the same bits)."""
    R, C = pair.R_world_rect, pair.C_left
    dx, dy, dz = X - C[0], Y - C[1], -C[2]
    return np.stack([dx * R[0, j] + dy * R[1, j] + dz * R[2, j] for j in range(3)], axis=1).astype(np.float32)


class _LineSampler:
    """Evaluates the shadow-minus-line functions f_L, f_R of vertical lines, view by view, taking
    each sample from the best view that has it (see the module docstring)."""

    def __init__(self, views: Sequence[StereoView], z_ref: float):
        self.views = views
        self.z_ref = z_ref
        self._packed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the compiled sampler's inputs

    def scores(self, X: np.ndarray, Y: np.ndarray) -> list[np.ndarray]:
        """Per view: how far from the image centre each cell at the reference height falls."""
        out = []
        for v in self.views:
            p = v.pair
            H, W = p.shape
            u, vv, _, z = p.project(np.stack([X, Y, np.full_like(X, self.z_ref)], axis=1))
            s = np.maximum(np.abs(u - (W - 1) / 2) / (W / 2), np.abs(vv - (H - 1) / 2) / (H / 2))
            out.append(np.where((z > 0) & np.isfinite(s), s, np.inf))
        return out

    def f(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray, scores: list[np.ndarray]):
        """f_L, f_R (cells x samples, float32; NaN = no data) at heights Z (cells x samples)."""
        n, m = Z.shape
        Z = np.asarray(Z, np.float32)
        fs = {side: np.full((n, m), np.nan, np.float32) for side in ("L", "R")}
        best = {side: np.full((n, m), np.inf, np.float32) for side in ("L", "R")}
        for v, score in zip(self.views, scores):
            near = score < NEAR_VIEW
            if not near.any():
                continue
            allc = bool(near.all())
            idx = slice(None) if allc else np.flatnonzero(near)
            p = v.pair
            R = p.R_world_rect
            base = _rect_base(p, X[idx], Y[idx])
            Zi = Z[idx]
            xr = base[:, 0:1] + Zi * np.float32(R[2, 0])
            yr = base[:, 1:2] + Zi * np.float32(R[2, 1])
            zr = base[:, 2:3] + Zi * np.float32(R[2, 2])
            behind = zr <= 0.05
            zr[behind] = 1.0
            inv = np.float32(1.0) / zr
            u = xr * inv
            u *= np.float32(p.f)
            u += np.float32(p.cx)
            vv = yr * inv
            vv *= np.float32(p.f)
            vv += np.float32(p.cy)
            u[behind] = -1e4
            d_line = inv * np.float32(p.f * p.baseline_m)
            d_line += np.float32(p.doffs)
            sc = score[idx].astype(np.float32)[:, None]
            for side, disp, uu in (("L", v.disp_left, u), ("R", v.disp_right, None)):
                if not np.isfinite(disp).any():
                    continue
                if uu is None:
                    uu = u - d_line
                f = _sample(disp, uu, vv)
                f -= d_line
                bf, bs = fs[side], best[side]
                if allc:
                    take = np.isfinite(f) & (sc < bs)
                    bf[take] = f[take]
                    np.copyto(bs, np.broadcast_to(sc, bs.shape), where=take)
                else:
                    sub_f, sub_s = bf[idx], bs[idx]
                    take = np.isfinite(f) & (sc < sub_s)
                    sub_f[take] = f[take]
                    np.copyto(sub_s, np.broadcast_to(sc, sub_s.shape), where=take)
                    bf[idx], bs[idx] = sub_f, sub_s
        return fs["L"], fs["R"]

    def heights(self, X: np.ndarray, Y: np.ndarray, scores: list[np.ndarray], zs: np.ndarray, dzc: float,
                nf: int, jump_px: float) -> tuple[np.ndarray, np.ndarray]:
        """Each cell's height by the left and the right function, (zL, zR), NaN where none: the
        first crossing on the coarse samples ``zs`` (top first) brackets it (the left map's, else
        the right map's; ``dzc`` their step), then ``nf`` fine samples from one coarse step above the bracket to one
        below find it, rejecting leaps of more than ``jump_px`` (silhouettes). Compiled
        (:mod:`.dem_kernel`) where numba is on; the same heights either way."""
        if dem_kernel.LINE_HEIGHTS is not None and jit.enabled():
            try:
                return self._compiled_heights(X, Y, scores, zs, dzc, nf, jump_px)
            except jit.KernelError:  # numba failed: the numpy code from now on
                pass
        nz = len(zs)
        fL, fR = self.f(X, Y, np.broadcast_to(zs, (len(X), nz)), scores)
        _, kL = _first_crossing(fL, zs, None)
        _, kR = _first_crossing(fR, zs, None)
        k = np.where(kL >= 0, kL, kR)  # bracket: the left map's, else the right map's
        hit = k >= 0
        zL = np.full(len(X), np.nan)
        zR = np.full(len(X), np.nan)
        if hit.any():
            top = zs[k[hit]] + dzc  # from one coarse step above the bracket to one below
            Zf = top[:, None] - np.arange(nf)[None, :] * (dzc * 3.0 / (nf - 1))
            ffL, ffR = self.f(X[hit], Y[hit], Zf, [s_[hit] for s_ in scores])
            zL[hit] = _first_crossing(ffL, Zf, jump_px)[0]
            zR[hit] = _first_crossing(ffR, Zf, jump_px)[0]
        return zL, zR

    def _compiled_heights(self, X, Y, scores, zs, dzc, nf, jump_px):
        """:meth:`heights` by :data:`.dem_kernel.LINE_HEIGHTS`: each cell's near views sorted by
        score (float32, as the numpy sampler compares them; ties in view order), the disparity
        maps packed once per sampler."""
        kernel = dem_kernel.LINE_HEIGHTS
        assert kernel is not None  # heights() calls this only then
        V = len(self.views)
        S = np.stack([np.asarray(s_, np.float32) for s_ in scores], axis=1)  # (n, V)
        near = np.stack([np.asarray(s_) < NEAR_VIEW for s_ in scores], axis=1)
        order = np.argsort(np.where(near, S, np.inf), axis=1, kind="stable")  # best first, ties: view order
        if self._packed is None:
            Hp = max(v.pair.shape[0] for v in self.views)
            Wp = max(v.pair.shape[1] for v in self.views)
            disp = np.full((2 * V, Hp, Wp), np.nan, np.float32)  # NaN padding: off the image, as remap's
            for i, v in enumerate(self.views):
                for j, d in enumerate((v.disp_left, v.disp_right)):
                    disp[2 * i + j, :d.shape[0], :d.shape[1]] = d
            R2 = np.array([v.pair.R_world_rect[2] for v in self.views], np.float32)
            cam = np.array([[p.f, p.cx, p.cy, np.float32(p.f * p.baseline_m), p.doffs]
                            for p in (v.pair for v in self.views)], np.float32)
            self._packed = (disp, R2, cam)
        disp, R2, cam = self._packed
        base = np.stack([_rect_base(v.pair, X, Y) for v in self.views])
        return kernel(base, order.astype(np.int64), near.sum(axis=1).astype(np.int64), R2, cam, disp,
                      np.asarray(zs, np.float64), float(dzc), int(nf), np.float32(jump_px))


def vertical_line_dem(views: Sequence[StereoView], options: DEMOptions | None = None,
                      progress: Callable[[str], None] | None = None) -> tuple[np.ndarray, tuple[float, float], dict]:
    """Heights (ny, nx) (NaN = unseen), the grid origin, and info (the view used per cell, timings).

    The line is first sampled every ``coarse`` fine steps to bracket the first crossing, then
    resampled finely inside that bracket (and one coarse step either side), where the crossing
    and the silhouette (jump) test are made at full precision."""
    o = options or DEMOptions()
    t0 = time.perf_counter()
    if o.fill_gap_px > 0:
        views = [StereoView(v.pair, fill_gaps(v.disp_left, o.fill_gap_px), fill_gaps(v.disp_right, o.fill_gap_px),
                            v.name) for v in views]
    if o.extent is None or o.z_range is None:
        ext, zr = data_bounds(views)
    ext = o.extent or ext
    z_lo, z_hi = o.z_range or zr
    res = float(o.resolution_m)
    x0, y0, x1, y1 = ext
    nx = int(np.floor((x1 - x0) / res + 1e-9)) + 1
    ny = int(np.floor((y1 - y0) / res + 1e-9)) + 1
    # sample spacing: the nearest view's line must move <= z_step_px per sample
    z_near = min(float(np.percentile(v.pair.f * v.pair.baseline_m / np.maximum(
        v.disp_left[np.isfinite(v.disp_left)] - v.pair.doffs, 1e-3), 1)) for v in views
        if np.isfinite(v.disp_left).any())
    f_max = max(v.pair.f for v in views)
    dz = o.z_step_px * z_near / f_max
    nz = int(np.ceil((z_hi - z_lo) / (dz * o.coarse))) + 1
    zs = np.linspace(z_hi, z_lo, nz)  # coarse samples, top first
    dzc = (z_hi - z_lo) / max(nz - 1, 1)
    nf = 3 * o.coarse + 1
    z_ref = float(np.median(reprojected_points(views, step=4)[:, 2]))
    sampler = _LineSampler(views, z_ref)
    gx, gy = np.meshgrid(x0 + res * np.arange(nx), y0 + res * np.arange(ny))
    cx, cy = gx.ravel(), gy.ravel()
    heights = np.full(cx.shape, np.nan)
    n_chunks = -(-len(cx) // o.chunk)
    for c in range(n_chunks):
        sl = slice(c * o.chunk, (c + 1) * o.chunk)
        X, Y = cx[sl], cy[sl]
        scores = sampler.scores(X, Y)
        seen = np.min(np.stack(scores), axis=0) < NEAR_VIEW
        h = np.full(len(X), np.nan)
        if seen.any():
            X, Y = X[seen], Y[seen]
            scores = [s_[seen] for s_ in scores]
            zL, zR = sampler.heights(X, Y, scores, zs, dzc, nf, o.jump_px)
            both = np.isfinite(zL) & np.isfinite(zR)
            hh = np.where(both, 0.5 * (zL + zR), np.where(np.isfinite(zL), zL, zR))
            hh[both & (np.abs(zL - zR) > o.agree_m)] = np.nan
            h[seen] = hh
        heights[sl] = h
        if progress and (c % 4 == 3 or c == n_chunks - 1):
            progress(f"DEM: {min(len(cx), (c + 1) * o.chunk)}/{len(cx)} cells")
    info = {"z_samples": nz, "z_step_m": dz, "z_range": (z_lo, z_hi), "dem_s": time.perf_counter() - t0}
    return heights.reshape(ny, nx), (float(x0), float(y0)), info


def grid_points(points: np.ndarray, resolution_m: float, extent: tuple[float, float, float, float]
                ) -> np.ndarray:
    """The classical baseline: the mean height of the points falling in each cell (NaN: none)."""
    x0, y0, x1, y1 = extent
    nx = int(np.floor((x1 - x0) / resolution_m + 1e-9)) + 1
    ny = int(np.floor((y1 - y0) / resolution_m + 1e-9)) + 1
    i = np.rint((points[:, 0] - x0) / resolution_m).astype(np.int64)
    j = np.rint((points[:, 1] - y0) / resolution_m).astype(np.int64)
    ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny) & np.isfinite(points[:, 2])
    flat = j[ok] * nx + i[ok]
    s = np.bincount(flat, weights=points[ok, 2], minlength=nx * ny)
    n = np.bincount(flat, minlength=nx * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / n, np.nan).reshape(ny, nx)


def best_view_per_cell(views: Sequence[StereoView], X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Index of the view whose left image sees (X, Y, Z) nearest its centre (-1: none), any shapes."""
    best = np.full(X.shape, -1, np.int16)
    score = np.full(X.shape, np.inf)
    P = np.stack([X, Y, Z], axis=-1)
    for vi, v in enumerate(views):
        H, W = v.pair.shape
        u, vv, _, z = v.pair.project(P)
        s = np.maximum(np.abs(u - (W - 1) / 2) / (W / 2), np.abs(vv - (H - 1) / 2) / (H / 2))
        s = np.where((z > 0) & np.isfinite(s), s, np.inf)
        take = (s < 1.0) & (s < score)
        best[take] = vi
        score[take] = s[take]
    return best


def orthophoto(heights: np.ndarray, origin, resolution_m: float, views: Sequence[StereoView]) -> np.ndarray:
    """Grey level (DN) of every seen cell, sampled from the left rectified image of its best view
    (the texture of the mesh and of the DEM figures); NaN where unseen."""
    ny, nx = heights.shape
    gx, gy = np.meshgrid(origin[0] + resolution_m * np.arange(nx), origin[1] + resolution_m * np.arange(ny))
    seen = np.isfinite(heights)
    Z = np.where(seen, heights, 0.0)
    best = best_view_per_cell(views, gx, gy, Z)
    out = np.full(heights.shape, np.nan, np.float32)
    for vi, v in enumerate(views):
        m = seen & (best == vi)
        if not m.any():
            continue
        u, vv, _, _ = v.pair.project(np.stack([gx[m], gy[m], Z[m]], axis=-1))
        out[m] = _sample(v.pair.left, u[:, None], vv[:, None])[:, 0]
    return out


# -- terrain models: panorama -> DEM (registered by the built-in plugin nkauto_terrain) -------------
@dataclass
class TerrainOptions:
    """Settings shared by the terrain models."""

    match_width: int = 256                   # images are reduced to about this width for matching
    height_band_m: tuple[float, float] = (-0.6, 0.6)  # terrain heights expected around the ground under
    #                                          the head (head z - photometry.head_height_m): the disparity band
    match: MatchOptions = field(default_factory=MatchOptions)
    dem: DEMOptions = field(default_factory=DEMOptions)


def _ground_z(panorama, rig) -> float:
    return float(np.asarray(panorama.head_position_m, float)[2] - rig.photometry.head_height_m)


def rectified_pairs(panorama, rig, ptu, options: TerrainOptions, progress=None):
    """(view, RectifiedPair, per-row disparity band) of every view, rectified with (rig, ptu)."""
    from nkauto_terrain.rectify import rectify_view

    scale = min(1.0, options.match_width / float(rig.image_size[0]))
    zg = _ground_z(panorama, rig)
    out = []
    for k, v in enumerate(panorama.views):
        pair = rectify_view(rig, ptu, panorama.head_position_m, v.pan_rad, v.tilt_rad, v.left, v.right, scale)
        band = pair.disparity_band(zg + options.height_band_m[0], zg + options.height_band_m[1])
        out.append((v, pair, band))
        if progress:
            progress(f"rectified view {k + 1}/{len(panorama.views)} (ring {v.ring}, segment {v.segment})")
    return out


def _make_dem(heights: np.ndarray, origin, resolution_m: float, panorama):
    from nkauto.api import DEM

    hp = np.asarray(panorama.head_position_m, float)
    ground = float(np.nanmedian(heights)) if np.isfinite(heights).any() else 0.0
    return DEM(np.asarray(heights, np.float64), float(resolution_m), (float(origin[0]), float(origin[1])),
               imaging_head=(float(hp[0]), float(hp[1]), float(hp[2] - ground)))


class _PanoramaModel:
    name = ""

    def __init__(self, options: TerrainOptions | None = None):
        self.options = options or TerrainOptions()

    def disparities(self, pair, band):  # -> (left, right) disparity maps
        raise NotImplementedError

    def heights(self, views, dem_options, progress):  # -> (heights, origin, info)
        raise NotImplementedError

    def build(self, panorama, rig, ptu, resolution_m: float, progress=None, extent=None,
              texture: bool = True) -> TerrainResult:
        """DEM of ``panorama`` seen through the head (rig, ptu) at ``resolution_m``: ``extent``
        (x0, y0, x1, y1) defaults to what the views see; ``texture`` adds the per-cell grey levels."""
        import dataclasses

        t0 = time.perf_counter()
        pairs = rectified_pairs(panorama, rig, ptu, self.options, progress)
        t1 = time.perf_counter()
        views = []
        with workspace():   # the views' matches share their scratch volumes
            for k, (v, pair, band) in enumerate(pairs):
                dl, dr = self.disparities(pair, band)
                views.append(StereoView(pair, dl, dr, f"r{v.ring}_s{v.segment:02d}"))
                if progress:
                    progress(f"{self.name}: disparities of view {k + 1}/{len(pairs)}")
        t2 = time.perf_counter()
        dopt = dataclasses.replace(self.options.dem, resolution_m=float(resolution_m),
                                   extent=extent or self.options.dem.extent)
        try:
            h, origin, info = self.heights(views, dopt, progress)
        except NoDisparity as exc:
            from nkauto.api import UserError

            raise UserError(f"{panorama.path or 'the panorama'}: no terrain could be reconstructed ({exc}: does "
                            "the head model fit these images?)") from None
        t3 = time.perf_counter()
        dem = _make_dem(h, origin, resolution_m, panorama)
        tex = orthophoto(dem.heights, dem.origin, dem.resolution, views) if texture else None
        t4 = time.perf_counter()
        timings = {"rectify_s": t1 - t0, "match_s": t2 - t1, "dem_s": t3 - t2, "texture_s": t4 - t3,
                   "total_s": t3 - t0}
        return TerrainResult(dem, ~np.isfinite(dem.heights), views, tex, timings, self.name, info)


class SeedTerrainModel(_PanoramaModel):
    """The seed's method: NCC + dynamic-programming matcher, then the vertical-line regular DEM."""

    name = "seed_ncc_dp"

    def disparities(self, pair, band):
        from nkauto_terrain.stereo_match import match

        r = match(pair.left, pair.right, band[0], band[1], self.options.match, pair.valid_left, pair.valid_right)
        return r.left, r.right

    def heights(self, views, dem_options, progress):
        return vertical_line_dem(views, dem_options, progress)


class SgbmGridTerrainModel(_PanoramaModel):
    """The classical alternative: OpenCV StereoSGBM disparities, reprojected to 3-D points and
    gridded (the mean height of the points in each cell; cells without points are unseen)."""

    name = "sgbm"

    def disparities(self, pair, band):
        from nkauto_terrain.stereo_match import opencv_sgbm

        d = opencv_sgbm(pair.left, pair.right, int(band[0].min()), int(band[1].max()))
        return np.where(pair.valid_left, d, np.nan).astype(np.float32), np.full_like(d, np.nan)

    def heights(self, views, dem_options, progress):
        t0 = time.perf_counter()
        P = reprojected_points(views, step=1)
        ext = dem_options.extent or data_bounds(views)[0]
        h = grid_points(P, dem_options.resolution_m, ext)
        return h, (float(ext[0]), float(ext[1])), {"points": len(P), "dem_s": time.perf_counter() - t0}


def terrain_options(options: dict | TerrainOptions | None = None) -> TerrainOptions:
    """TerrainOptions from a flat mapping of overrides: its own fields (``match_width``,
    ``height_band_m``) and those of MatchOptions (``window``, ``p1``, ...) and DEMOptions
    (``z_step_px``, ``jump_px``, ...); an unknown name raises UserError."""
    import dataclasses

    from nkauto.api import UserError

    if isinstance(options, TerrainOptions):
        return options
    t = TerrainOptions()
    groups: dict[str, TerrainOptions | MatchOptions | DEMOptions] = {"": t, "match": t.match, "dem": t.dem}
    for key, value in dict(options or {}).items():
        for obj in groups.values():
            names = {f.name for f in dataclasses.fields(obj)} - {"match", "dem", "extent", "resolution_m"}
            if key in names:
                cur = getattr(obj, key)
                setattr(obj, key, tuple(value) if isinstance(cur, tuple) else type(cur)(value)
                        if cur is not None else value)
                break
        else:
            known = sorted({f.name for o in groups.values() for f in dataclasses.fields(o)}
                           - {"match", "dem", "extent", "resolution_m"})
            raise UserError(f"unknown terrain option {key!r} (known: {', '.join(known)})")
    return t
