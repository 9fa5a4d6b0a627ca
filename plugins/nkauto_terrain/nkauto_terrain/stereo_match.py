"""Dense stereo on a rectified pair: the seed's matcher (§4.1, after its ref. [15]).

1. **Normalised cross correlation** of a small window along the scan line, for every disparity of
   a band known from the geometry (per row: ``[d_lo(y), d_hi(y)]``): a volume (disparities x
   rows x columns) built with box filters, one disparity slice at a time.
2. **Dynamic programming** per scan line (all lines and disparities at once, a loop over columns
   of a few numpy passes each over a contiguous (disparities x lines) slice): the path of
   least ``sum(1 - NCC)`` through the disparity-space image under the **ordering constraint**:
   from one pixel to the next the disparity may stay (free), change by one (``p1``, slanted
   surfaces), fall by two or more (``p2``: a depth edge, right-occluded pixels skipped); it may
   never rise by more than one (that would reverse the order of the right image's pixels, so a
   left-occluded run shows as a ramp that step 4 removes).
3. The same on the mirrored pair gives the **right-to-left** map (the right image as reference);
   the NCC volume is re-indexed (gathered into the DP's costs), not recomputed.
4. **Bidirectional uniqueness**: a left pixel keeps its match only if the right pixel it matches
   matches it back (``|d_LR(x) - d_RL(x - d_LR(x))| <= lr_tol``); the others are **occluded**
   (or mismatched) and get NaN, as do weak matches (NCC below ``min_ncc``), pixels whose window
   straddles a depth edge (the integer disparities in ``edge_window`` around them span more than
   ``edge_tol``: windows there "fatten" the nearer surface) and small islands of disparity
   (``cv2.filterSpeckles``, fewer than ``speckle_px`` pixels).
5. **Sub-pixel**: a parabola through the NCC at ``d - 1, d, d + 1``.

Disparities are ``d = u_left - u_right`` in pixels (float32, NaN = no match).
"""
from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import cv2
import numpy as np

from nkauto.api import jit
from nkauto_terrain import dp_kernel

INVALID_COST = np.float32(2.0)  # 1 - NCC of a pixel whose partner lies outside the other image
_INF = np.float32(1e9)  # the DP's padding (an impossible accumulated cost)


@dataclass
class MatchOptions:
    """Matcher settings (pixels of the rectified images)."""

    window: tuple[int, int] = (15, 3)  # NCC window (width, height), odd: wide and short, as the ground's
    #                                   disparity changes fastest down the image
    p1: float = 0.08          # disparity change of one pixel between neighbours
    p2: float = 0.8           # a fall of two pixels or more (depth edge)
    lr_tol: float = 1.0       # bidirectional check tolerance
    ramp_px: int = 3          # this many consecutive unit rises of the DP path = a left-occluded stretch
    min_ncc: float = 0.3      # weaker best matches are rejected
    eps: float = 1e-3         # variance floor of textureless windows (in units of the image variance)
    edge_tol: int | None = 3  # reject a pixel near a depth edge: integer disparities in the
    edge_window: tuple[int, int] = (15, 5)  # ... window around it (the NCC window + a row) spanning more
    speckle_px: int = 100     # remove islands of fewer pixels than this (disparity steps > 1 px) ...
    coarse_band: int = 32     # a wider band is first searched at half resolution (coarse to fine) ...
    coarse_margin: int = 4    # ... and narrowed per row to what the coarse map found, +- this


@dataclass
class DisparityResult:
    left: np.ndarray                  # (H, W) float32 LR disparity, NaN = occluded / rejected
    right: np.ndarray                 # (H, W) float32 RL disparity (indexed by right pixels)
    occluded_left: np.ndarray         # bool: failed the bidirectional check
    raw_left: np.ndarray              # integer DP disparity before the checks (int16)
    timings: dict[str, float] = field(default_factory=dict)
    ncc_left: np.ndarray | None = None  # NCC at the chosen disparity (a confidence), (H, W) float32

    @property
    def density(self) -> float:
        return float(np.isfinite(self.left).mean())


_workspace = threading.local()


@contextlib.contextmanager
def workspace() -> Iterator[None]:
    """Matches inside the block reuse one set of scratch volumes (the NCC volume, its transpose, the
    DP's accumulated costs: ~160 MB for a 256 x 256 view at 155 disparities) instead of mapping fresh
    memory for each: the page faults of those fresh pages cost from 0.1 s to over 1 s of a terrain
    build's CPU time on this machine, as much as the matching itself, varying from run to run. The
    results are the same (every scratch cell is written before it is read); the memory is let go at
    the block's end. Per thread; blocks nest (the outer one's buffers are used). An
    :func:`ncc_volume` called inside one returns the workspace's buffer, which the next match reuses."""
    outer = getattr(_workspace, "buffers", None)
    if outer is None:
        _workspace.buffers = {}
    try:
        yield
    finally:
        if outer is None:
            _workspace.buffers = None


def _scratch(name: str, shape: tuple[int, ...]) -> np.ndarray:
    """An uninitialised float32 array of ``shape``: a view of the :func:`workspace` buffer ``name``
    (grown as needed) inside one, else a fresh array."""
    buffers = getattr(_workspace, "buffers", None)
    if buffers is None:
        return np.empty(shape, np.float32)
    n = math.prod(shape)
    buf = buffers.get(name)
    if buf is None or buf.size < n:
        buf = buffers[name] = np.empty(n, np.float32)
    return buf[:n].reshape(shape)


def _box(img: np.ndarray, win) -> np.ndarray:
    return cv2.boxFilter(img, cv2.CV_32F, tuple(win), normalize=True, borderType=cv2.BORDER_REFLECT)


def _band(d_min, n_disp: int, H: int) -> np.ndarray:
    """Per-row first disparity (H,) int from a scalar or per-row ``d_min``."""
    d0 = np.broadcast_to(np.asarray(d_min, dtype=np.int64), (H,)).copy()
    return d0


def ncc_volume(left: np.ndarray, right: np.ndarray, d_min, n_disp: int, window=(15, 3),
               eps: float = 1e-3, valid_left: np.ndarray | None = None,
               valid_right: np.ndarray | None = None) -> np.ndarray:
    """NCC of the ``window`` around left (y, x) and right (y, x - d), ``d = d_min[y] + k``
    (``d_min`` a scalar or one value per row: the band follows the ground's disparity down the
    image), as an array (n_disp, H, W); -1 where the partner is off the image or either window
    touches an invalid pixel. (Inside a :func:`workspace` the array is its scratch buffer.)"""
    L = np.asarray(left, np.float32)
    R = np.asarray(right, np.float32)
    mu, sd = float(L.mean()), float(L.std()) + 1e-6
    L = (L - mu) / sd
    R = (R - mu) / sd
    H, W = L.shape
    d0 = _band(d_min, n_disp, H)
    mL, mR = _box(L, window), _box(R, window)
    vL = np.maximum(_box(L * L, window) - mL * mL, 0) + eps
    vR = np.maximum(_box(R * R, window) - mR * mR, 0) + eps
    sL, sR = np.sqrt(vL), np.sqrt(vR)
    okL = np.ones((H, W), bool) if valid_left is None else cv2.erode(
        valid_left.astype(np.uint8), np.ones(window[::-1], np.uint8)).astype(bool)
    okR = np.ones((H, W), bool) if valid_right is None else cv2.erode(
        valid_right.astype(np.uint8), np.ones(window[::-1], np.uint8)).astype(bool)
    vol = _scratch("ncc", (n_disp, H, W))
    vol.fill(-1.0)
    r, ry = window[0] // 2, window[1] // 2
    rows_all = np.arange(H)
    for d in range(int(d0.min()), int(d0.max()) + n_disp):
        rows = rows_all[(d >= d0) & (d < d0 + n_disp)]
        if len(rows) == 0:
            continue
        x0, x1 = max(d, 0), min(W, W + d)  # left columns whose partner x - d is on the right image
        if x1 - x0 <= 2 * r:
            continue
        ya, yb = int(rows[0]), int(rows[-1]) + 1
        pa, pb = max(0, ya - ry), min(H, yb + ry)  # the block plus the window's half height
        Rs = np.zeros((pb - pa, W), np.float32)
        Rs[:, x0:x1] = R[pa:pb, x0 - d:x1 - d]
        cross = _box(L[pa:pb] * Rs, window)[ya - pa:yb - pa]
        xs = slice(x0 + r, x1 - r)  # both windows wholly inside
        ps = slice(x0 + r - d, x1 - r - d)
        ys = slice(ya, yb)
        val = (cross[:, xs] - mL[ys, xs] * mR[ys, ps]) / (sL[ys, xs] * sR[ys, ps])
        val[~(okL[ys, xs] & okR[ys, ps])] = -1.0
        sel = rows - ya
        vol[d - d0[rows], rows, xs] = val[sel]
    return vol


def _right_at(vol: np.ndarray, d0: np.ndarray, k: np.ndarray) -> np.ndarray:
    """The right-referenced NCC ``V_R[k, y, xr] = vol[k, y, xr + d0[y] + k]`` (-1 where that is off
    the image) at one index ``k`` (H, W) per right pixel, read from the left volume (D, H, W)."""
    D, H, W = vol.shape
    xl = np.arange(W)[None, :] + d0[:, None] + k
    inside = (xl >= 0) & (xl < W)
    g = vol[k, np.arange(H)[:, None], np.clip(xl, 0, W - 1)]
    return np.where(inside, g, np.float32(-1.0))


def dp_scanlines(cost: np.ndarray, p1: float, p2: float) -> np.ndarray:
    """Least-cost disparity index per pixel, (D, H, W) costs -> (H, W) int16, all scan lines at once.

    Transitions from column x-1 to x (index k = disparity - d_min): same k free; k +- 1 costs
    ``p1``; a fall of two or more costs ``p2``; a rise of two or more is forbidden (ordering)."""
    D, H, W = cost.shape
    E = _dp_buffer(W, D, H)
    for k in range(D):
        E[:, k + 1, :] = cv2.transpose(np.ascontiguousarray(cost[k], dtype=np.float32))
    return _dp_inplace(E, p1, p2)


def _dp_buffer(W: int, D: int, H: int) -> np.ndarray:
    """(W, D + 2, H) float32 for :func:`_dp_inplace`: the costs go to rows 1..D, rows 0 and D + 1
    are a padding of inf (no disparity below 0 or above D - 1)."""
    E = np.empty((W, D + 2, H), np.float32)
    E[:, 0] = _INF
    E[:, D + 1] = _INF
    return E


def _dp_costs(vol: np.ndarray, d0: np.ndarray) -> np.ndarray:
    """The DP's costs ``1 - NCC`` of both directions in a :func:`_dp_buffer` (W, D + 2, 2H): the left
    scan lines (``vol`` transposed), then the right-referenced ones mirrored, gathered from ``vol``
    by cv2.remap (nearest, -1 off the image: exact copies), so no right volume is built."""
    D, H, W = vol.shape
    E = _dp_buffer(W, D, 2 * H)
    one = np.float32(1.0)
    # right scan line y, mirrored column x = right pixel W - 1 - x = left pixel W - 1 - x + d0[y] + k
    mx0 = ((W - 1) - np.arange(W, dtype=np.float32))[:, None] + d0[None, :].astype(np.float32)
    my = np.ascontiguousarray(np.broadcast_to(np.arange(H, dtype=np.float32)[None, :], (W, H)))
    mx = np.empty_like(mx0)
    for k in range(D):
        np.subtract(one, cv2.transpose(vol[k]), out=E[:, k + 1, :H])
        np.add(mx0, np.float32(k), out=mx)
        g = cv2.remap(vol[k], mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
        np.subtract(one, g, out=E[:, k + 1, H:])
    return E


def dp_both(vol: np.ndarray, d0: np.ndarray, p1: float, p2: float) -> np.ndarray:
    """The DP of both directions on the NCC volume: (2H, W) int16 indices, the left scan lines then
    the right-referenced ones mirrored. Compiled (:mod:`.dp_kernel`) where numba is on, else
    :func:`_dp_inplace` on :func:`_dp_costs`; both give the same indices."""
    if dp_kernel.DP_BOTH is not None and jit.enabled():
        D, H, W = vol.shape
        volT = _scratch("ncc_t", (D, W, H))
        for k in range(D):
            cv2.transpose(np.ascontiguousarray(vol[k], np.float32), dst=volT[k])
        acc = _scratch("dp_acc", (W, D + 2, 2 * H))
        try:
            return dp_kernel.DP_BOTH(volT, np.ascontiguousarray(d0, np.int64), float(p1), float(p2), acc)
        except jit.KernelError:  # numba failed: the numpy code from now on
            pass
    return _dp_inplace(_dp_costs(vol, d0), p1, p2)


def _dp_inplace(E: np.ndarray, p1: float, p2: float) -> np.ndarray:
    """The DP on a :func:`_dp_buffer` holding the costs column first: every step of the recurrence
    (one column, all rows and disparities) is a few numpy passes over a contiguous (D, H) slice,
    the accumulated costs replacing the costs in place. -> (H, W) int16."""
    W, D, H = E.shape[0], E.shape[1] - 2, E.shape[2]
    p1f, p2f = np.float32(p1), np.float32(p2)
    inf = _INF
    # accumulated costs: no renormalisation needed, they grow by < 3 per column, float32 keeps
    # ~1e-4 at W ~ 10^3
    G = np.empty((W, H), np.float32)  # the least accumulated cost of each column (all k)
    # the suffix minimum min(E[x-1, k:]) by doubling: ceil(log2 D) np.minimum passes over shifted
    # slices, between two buffers padded with inf (np.minimum.accumulate along axis 0 is a serial
    # loop, ~25x slower per element here); the first pass reads E[x-1] (its own pad row is inf)
    steps = []
    s = 2
    while s < D:
        steps.append(s)
        s *= 2
    pad = steps[-1] if steps else 0
    bufs = (np.full((D + pad, H), inf, np.float32), np.full((D + pad, H), inf, np.float32))
    best = np.empty((D, H), np.float32)
    for x in range(1, W):
        Ep = E[x - 1]
        np.minimum(Ep[:D], Ep[2:], out=best)              # change by one: min(a, b) + p1
        best += p1f                                       # == min(a + p1, b + p1) exactly
        np.minimum(Ep[1:D + 1], best, out=best)           # ... or stay (free)
        src = Ep[1:]                                      # rows k = 0..D (k = D: the inf pad)
        np.minimum(src[:D], src[1:D + 1], out=bufs[0][:D])
        src = bufs[0]
        for i, s in enumerate(steps):
            dst = bufs[(i + 1) % 2]
            np.minimum(src[:D], src[s:s + D], out=dst[:D])
            src = dst
        G[x - 1] = src[0]
        if D > 2:                                         # fall by two or more: + p2
            spare = bufs[1] if src is bufs[0] else bufs[0]
            np.add(src[2:D], p2f, out=spare[:D - 2])
            np.minimum(best[:D - 2], spare[:D - 2], out=best[:D - 2])
        E[x, 1:D + 1] += best                             # cost + best
    G[W - 1] = E[W - 1].min(axis=0)
    # backtracking, all rows at once: from column x back to x - 1 the predecessor of k is the
    # cheapest of k (stay), k - 1, k + 1 (+ p1) and the best k' >= k + 2 (+ p2), ties in that order
    out = np.empty((H, W), np.int16)
    k = np.argmin(E[W - 1, 1:D + 1], axis=0)
    out[:, W - 1] = k
    cols = np.arange(H)
    kk = np.arange(D)[:, None]
    offs = np.array([0, -H, H])[:, None]                  # stay, from k - 1, from k + 1 (pads: inf)
    pen = np.array([0.0, p1f, p1f], np.float32)[:, None]  # + 0 is exact
    step = np.array([0, -1, 1])
    for x in range(W - 1, 0, -1):
        Ep = E[x - 1]
        cand = Ep.reshape(-1)[(k + 1) * H + cols + offs]   # (3, H)
        cand += pen
        choice = np.argmin(cand, axis=0)                  # the first of equal ones
        bst = cand.min(axis=0)
        kn = k + step[choice]
        # a jump needs the column's least cost + p2 below bst: check those columns exactly
        c = np.flatnonzero(G[x - 1] + p2f < bst)
        if len(c):
            sub = np.where(kk >= (k[c] + 2)[None, :], Ep[1:D + 1, c], inf)
            jump = sub.min(axis=0) + p2f
            j = np.flatnonzero(jump < bst[c])
            if len(j):
                kn[c[j]] = np.argmin(sub[:, j], axis=0)
        k = kn
        out[:, x - 1] = k
    return out


def _subpixel(vol: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parabola through the NCC at k-1, k, k+1: (offset in [-0.5, 0.5], NCC at k), both (H, W)."""
    D = vol.shape[0]
    k = k.astype(np.intp)[None]
    c0 = np.take_along_axis(vol, k, axis=0)[0]
    cm = np.take_along_axis(vol, np.maximum(k - 1, 0), axis=0)[0]
    cp = np.take_along_axis(vol, np.minimum(k + 1, D - 1), axis=0)[0]
    return _parabola(c0, cm, cp, k[0], D)


def _subpixel_right(vol: np.ndarray, d0: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_subpixel` of the right-referenced volume, read from the left one (:func:`_right_at`)."""
    D = vol.shape[0]
    k = k.astype(np.intp)
    c0 = _right_at(vol, d0, k)
    cm = _right_at(vol, d0, np.maximum(k - 1, 0))
    cp = _right_at(vol, d0, np.minimum(k + 1, D - 1))
    return _parabola(c0, cm, cp, k, D)


def _parabola(c0, cm, cp, k, D: int) -> tuple[np.ndarray, np.ndarray]:
    den = cm - 2.0 * c0 + cp
    inner = (k > 0) & (k < D - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where((den < -1e-6) & inner, 0.5 * (cm - cp) / den, 0.0)
    return np.clip(off, -0.5, 0.5).astype(np.float32), c0


def lr_check(dL: np.ndarray, dR: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Bidirectional uniqueness: left pixel x keeps its match only if the right pixel it lands
    on, ``x - dL(x)``, has a right-to-left disparity within ``tol`` of ``dL(x)`` (and likewise
    for right pixels). Returns the (left, right) masks of consistent pixels."""
    H, W = dL.shape
    xs = np.arange(W, dtype=np.float32)[None, :]
    out = []
    for a, b, sign in ((dL, dR, -1.0), (dR, dL, 1.0)):
        x2 = np.rint(xs + sign * np.nan_to_num(a, nan=1e6)).astype(np.int64)
        inside = (x2 >= 0) & (x2 < W) & np.isfinite(a)
        back = np.take_along_axis(b, np.clip(x2, 0, W - 1), axis=1)
        with np.errstate(invalid="ignore"):
            out.append(inside & (np.abs(back - a) <= tol))
    return out[0], out[1]


def _ramps(k: np.ndarray, min_run: int) -> np.ndarray:
    """Pixels on runs of ``min_run`` or more consecutive unit rises of the DP disparity: the
    path's signature of a left-occluded stretch (every pixel of it claims the same partner)."""
    H, W = k.shape
    rise = np.zeros((H, W), bool)
    rise[:, 1:] = np.diff(k.astype(np.int32), axis=1) == 1
    # column 0 never rises, so in the flattened image a run never spans two rows: number the
    # runs, count each one's rises, give every rise its run's length
    r = rise.ravel()
    start = r.copy()
    start[1:] &= ~r[:-1]
    run_id = np.cumsum(start)
    length = np.bincount(run_id[r], minlength=int(run_id[-1]) + 1 if r.size else 1)
    total = np.where(r, length[run_id], 0).reshape(H, W)
    out = rise & (total >= min_run)
    out[:, :-1] |= out[:, 1:] & ~rise[:, :-1]  # and the pixel each run rises from
    return out


def _smooth_window(k: np.ndarray, window, tol: int) -> np.ndarray:
    """Pixels whose matching window holds integer disparities spanning at most ``tol``."""
    kf = k.astype(np.float32)
    se = np.ones((int(window[1]), int(window[0])), np.uint8)
    return (cv2.dilate(kf, se) - cv2.erode(kf, se)) <= tol


def _despeckle(d: np.ndarray, size: int) -> np.ndarray:
    """``cv2.filterSpeckles``: NaN out connected regions (steps <= 1 px) of fewer than ``size`` pixels."""
    if size <= 0:
        return d
    nodata = -32000
    d16 = np.where(np.isfinite(d), np.clip(d * 16.0, -30000, 30000), nodata).astype(np.int16)
    cv2.filterSpeckles(d16, nodata, int(size), 16)
    return np.where(d16 == nodata, np.nan, d).astype(np.float32)


def _row_percentiles(c: np.ndarray, q: tuple[float, float], min_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row y, ``np.percentile`` (linear) of the finite values of rows y-1..y+1 of ``c``, at
    the two percentiles ``q``; NaN where fewer than ``min_count`` values. All rows at once: the
    blocks sorted (NaN last), the same interpolation as numpy's, so the same values."""
    H2, W2 = c.shape
    nanrow = np.full((1, W2), np.nan, c.dtype)
    B = np.concatenate([np.concatenate([nanrow, c[:-1]]), c, np.concatenate([c[1:], nanrow])], axis=1)
    B.sort(axis=1)
    n = np.isfinite(B).sum(axis=1)
    outs = []
    rows = np.arange(H2)
    for qq in np.true_divide(np.asarray(q, np.float64), 100):
        vi = (n - 1) * qq                       # numpy's "linear": (n - 1) * q, then _lerp
        prev = np.floor(vi)
        gamma = vi - prev.astype(np.intp)
        a = B[rows, np.clip(prev, 0, None).astype(np.intp)]
        b = B[rows, np.clip(prev + 1, 0, W2 * 3 - 1).astype(np.intp)]
        diff = b - a
        val = a + diff * gamma
        val = np.where(gamma >= 0.5, b - diff * (1 - gamma), val)
        outs.append(np.where(n >= min_count, val, np.nan))
    return outs[0], outs[1]


def _coarse_band(left, right, d0, d1, o: MatchOptions, valid_left, valid_right):
    """Narrow a per-row band with a match at half resolution: per row, the span of the coarse
    disparities found in the rows around it (x2), +- ``coarse_margin``, inside the given band."""
    def half(img):
        return cv2.pyrDown(np.asarray(img, np.float32))

    def half_mask(m):
        return None if m is None else cv2.resize(m.astype(np.uint8), None, fx=0.5, fy=0.5,
                                                 interpolation=cv2.INTER_NEAREST).astype(bool)
    L2, R2 = half(left), half(right)
    H2 = L2.shape[0]
    H = len(d0)
    rows = np.minimum(np.arange(H2) * 2, H - 1)
    rows1 = np.minimum(rows + 1, H - 1)
    lo2 = np.floor(np.minimum(d0[rows], d0[rows1]) / 2).astype(int) - 1
    hi2 = np.ceil(np.maximum(d1[rows], d1[rows1]) / 2).astype(int) + 1
    c = match(L2, R2, lo2, hi2, o, half_mask(valid_left), half_mask(valid_right)).left
    c = np.where(np.isfinite(c), 2.0 * c, np.nan)
    cmin, cmax = _row_percentiles(c, (0.5, 99.5), min_count=8)
    yc = np.minimum(np.arange(H) // 2, H2 - 1)
    lo, hi = cmin[yc], cmax[yc]
    ok = np.isfinite(lo)
    n0 = np.where(ok, np.maximum(d0, np.floor(np.nan_to_num(lo)).astype(int) - o.coarse_margin), d0)
    n1 = np.where(ok, np.minimum(d1, np.ceil(np.nan_to_num(hi)).astype(int) + o.coarse_margin), d1)
    bad = n1 - n0 < 2
    return np.where(bad, d0, n0), np.where(bad, d1, n1)


def match(left: np.ndarray, right: np.ndarray, d_lo, d_hi, options: MatchOptions | None = None,
          valid_left: np.ndarray | None = None, valid_right: np.ndarray | None = None) -> DisparityResult:
    """LR and RL disparity maps of a rectified pair over the band [d_lo, d_hi] (scalars, or one
    pair per row, see :meth:`~nkauto.ground.rectify.RectifiedPair.disparity_band`)."""
    o = options or MatchOptions()
    t0 = time.perf_counter()
    H, W = np.asarray(left).shape[:2]
    # a disparity beyond the image's width matches nothing: a head model far off (a principal point
    # at 0) asked for bands of 4000 px in 128 px images, a minute of matching to find nothing
    d0 = np.clip(_band(d_lo, 1, H), -(W - 1), W - 1)
    d1 = np.clip(_band(d_hi, 1, H), d0, W - 1)
    if int(np.max(d1 - d0)) + 1 > o.coarse_band and min(np.asarray(left).shape) >= 64:
        d0, d1 = _coarse_band(left, right, d0, d1, o, valid_left, valid_right)
    n = int(np.max(d1 - d0)) + 1
    volL = ncc_volume(left, right, d0, n, o.window, o.eps, valid_left, valid_right)
    t1 = time.perf_counter()
    # both directions in one pass: the right-referenced scan lines are mirrored (so that the same
    # ordering rule applies) and stacked under the left ones
    both = dp_both(volL, d0, o.p1, o.p2)
    kL, kR = both[:H], both[H:, ::-1]
    rampL, rampR = _ramps(both[:H], o.ramp_px), _ramps(both[H:], o.ramp_px)[:, ::-1]
    t2 = time.perf_counter()
    offL, nccL = _subpixel(volL, kL)
    offR, nccR = _subpixel_right(volL, d0, kR)
    dL = (d0[:, None] + kL + offL).astype(np.float32)
    dR = (d0[:, None] + kR + offR).astype(np.float32)
    consistent, consistentR = lr_check(dL, dR, o.lr_tol)
    consistent &= ~rampL
    consistentR &= ~rampR
    okL = consistent & (nccL >= o.min_ncc)
    okR = consistentR & (nccR >= o.min_ncc)
    if valid_left is not None:
        okL &= valid_left
    if valid_right is not None:
        okR &= valid_right
    if o.edge_tol is not None:
        okL &= _smooth_window(kL, o.edge_window, o.edge_tol)
        okR &= _smooth_window(kR, o.edge_window, o.edge_tol)
    outL = _despeckle(np.where(okL, dL, np.nan).astype(np.float32), o.speckle_px)
    outR = _despeckle(np.where(okR, dR, np.nan).astype(np.float32), o.speckle_px)
    t3 = time.perf_counter()
    return DisparityResult(outL, outR,
                           ~consistent, (d0[:, None] + kL).astype(np.int16),
                           {"ncc_s": t1 - t0, "dp_s": t2 - t1, "checks_s": t3 - t2}, nccL.astype(np.float32))


# -- OpenCV matchers on the same pairs (benchmark references and the "sgbm" terrain model) -------------
def _to8(img: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.clip((np.asarray(img, np.float32) - lo) * (255.0 / max(hi - lo, 1e-6)), 0, 255).astype(np.uint8)


def _opencv_run(matcher, left, right, m0: int, n: int) -> np.ndarray:
    """Run an OpenCV matcher on 8-bit copies; both images are padded on the left so that the
    columns OpenCV leaves unmatched (x < minDisparity + numDisparities) fall in the padding."""
    lo, hi = np.percentile(left, [0.5, 99.5])
    a, b = _to8(left, lo, hi), _to8(right, lo, hi)
    pad = max(0, m0 + n)
    a = cv2.copyMakeBorder(a, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
    b = cv2.copyMakeBorder(b, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)
    d = matcher.compute(a, b).astype(np.float32)[:, pad:] / 16.0
    return np.where(d >= m0, d, np.nan).astype(np.float32)


def _band_shift(d_min: int, d_max: int) -> tuple[int, int]:
    n = int(np.ceil((d_max - d_min + 1) / 16.0)) * 16
    return int(d_min), n


def opencv_bm(left, right, d_min: int, d_max: int, block: int = 11) -> np.ndarray:
    """cv2.StereoBM over the same band (its own uniqueness and texture checks), NaN = no match."""
    m0, n = _band_shift(d_min, d_max)
    bm = cv2.StereoBM.create(numDisparities=n, blockSize=block)
    bm.setMinDisparity(m0)
    bm.setUniquenessRatio(10)
    bm.setTextureThreshold(10)
    bm.setSpeckleWindowSize(50)
    bm.setSpeckleRange(2)
    bm.setDisp12MaxDiff(1)
    return _opencv_run(bm, left, right, m0, n)


def opencv_sgbm(left, right, d_min: int, d_max: int, block: int = 5) -> np.ndarray:
    """cv2.StereoSGBM (3-way) over the same band, left-right checked, NaN = no match."""
    m0, n = _band_shift(d_min, d_max)
    sg = cv2.StereoSGBM.create(minDisparity=m0, numDisparities=n, blockSize=block,
                               P1=8 * block * block, P2=32 * block * block, disp12MaxDiff=1,
                               uniquenessRatio=10, speckleWindowSize=50, speckleRange=2,
                               mode=cv2.StereoSGBM_MODE_SGBM_3WAY)
    return _opencv_run(sg, left, right, m0, n)
