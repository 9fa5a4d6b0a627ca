"""The seed's dense matcher (NCC + DP, LR/RL, occlusions, sub-pixel) on synthetic rectified pairs."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from nkauto import jit
from nkauto_terrain.stereo_match import lr_check, match, opencv_sgbm

H, W = 96, 160


def _texture(rng, h, w, sigma=1.2):
    return cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), sigma)


def _to_dn(img, rng, noise=4.0):
    return (1400.0 + 300.0 * img + rng.normal(0.0, noise, img.shape)).astype(np.float32)


def square_scene(seed=0):
    """Background at disparity 10, a textured square in front at disparity 20 (rows 30..66,
    columns 70..110 of the left image); the 10 left columns just left of it are hidden from the
    right camera (left-occluded)."""
    rng = np.random.default_rng(seed)
    bg = _texture(rng, H, W + 80)
    fg = _texture(rng, H, W + 80)
    d = np.full((H, W), 10.0)
    d[30:66, 70:110] = 20.0
    xs = np.arange(W)
    L = np.where(d == 20.0, fg[:, 40:40 + W], bg[:, 40:40 + W])
    R = bg[:, xs + 10 + 40].copy()
    R[30:66, 50:90] = fg[30:66, 50 + 20 + 40:90 + 20 + 40]
    return _to_dn(L, rng), _to_dn(R, rng), d


def test_matcher_recovers_a_known_disparity_and_flags_the_occlusion():
    L, R, d_true = square_scene()
    res = match(L, R, 4, 28)
    d = res.left
    ok = np.isfinite(d)
    inner_fg, inner_bg = (slice(34, 62), slice(80, 100)), (slice(34, 62), slice(120, 150))
    assert ok[inner_fg].mean() > 0.9 and ok[inner_bg].mean() > 0.9
    err = np.abs(d - d_true)[ok]
    assert np.mean(err < 0.5) > 0.97
    # the left-occluded band (columns 60..69 beside the square) has no partner: flagged, not matched
    occluded = (slice(34, 62), slice(61, 69))
    assert np.mean(~ok[occluded]) > 0.9
    assert res.occluded_left[occluded].mean() > 0.5  # the bidirectional check is what flags most of it


def test_bidirectional_check_rejects_a_mismatch():
    """Uniqueness: two left pixels claiming the same right pixel cannot both keep it; the one
    the right-to-left map points back to does."""
    dL = np.full((1, 40), 5.0, np.float32)
    dR = np.full((1, 40), 5.0, np.float32)
    dL[0, 20] = 8.0  # left 20 claims right 12, which right-to-left belongs to left 17
    okL, okR = lr_check(dL, dR, 1.0)
    assert not okL[0, 20] and okL[0, 17] and okL[0, 5:20].all() and okL[0, 21:].all()
    assert okR[0, 12]
    dR[0, 12] = 8.0  # now right 12 points back to left 20, so left 17 loses it instead
    okL, _ = lr_check(dL, dR, 1.0)
    assert okL[0, 20] and not okL[0, 17]
    assert not okL[0, :5].any()  # their partners would lie left of the right image


def test_matcher_rejects_what_the_right_image_does_not_contain():
    """End to end: a patch of the right image replaced by unrelated texture leaves its left
    partners without a match: they are rejected, their neighbours kept."""
    rng = np.random.default_rng(3)
    tex = _texture(rng, H, W + 40)
    L = _to_dn(tex[:, 20:20 + W], rng)
    R = _to_dn(tex[:, 20 + 12:20 + 12 + W], rng)  # disparity 12 everywhere ...
    R[20:70, 60:100] = _to_dn(_texture(rng, 50, 40), rng)  # ... but here nothing matches
    d = match(L, R, 0, 30).left
    assert np.isfinite(d[24:66, 78:106]).mean() < 0.2
    assert np.isfinite(d[24:66, 120:150]).mean() > 0.9
    assert np.nanmax(np.abs(d[24:66, 120:150] - 12.0)) < 1.0


def test_subpixel_fit_beats_the_integer_disparity():
    rng = np.random.default_rng(5)
    tex = _texture(rng, H, W + 40, sigma=1.6)
    true = 10.3
    x = np.arange(W, dtype=np.float32)
    mx = np.tile(x + 20.0, (H, 1))
    my = np.tile(np.arange(H, dtype=np.float32)[:, None], (1, W))
    L = cv2.remap(tex, mx, my, cv2.INTER_CUBIC)
    R = cv2.remap(tex, mx + true, my, cv2.INTER_CUBIC)  # x_right = x_left - 10.3
    res = match(_to_dn(L, rng, 1.0), _to_dn(R, rng, 1.0), 2, 20)
    ok = np.isfinite(res.left)
    ok[:, :30] = False
    sub = np.sqrt(np.mean((res.left[ok] - true) ** 2))
    integer = np.sqrt(np.mean((res.raw_left[ok] - true) ** 2))
    assert integer > 0.25 and sub < 0.5 * integer


def test_opencv_reference_matchers_share_the_conventions():
    L, R, d_true = square_scene(1)
    d = opencv_sgbm(L, R, 4, 28)
    ok = np.isfinite(d)
    assert ok[34:62, 120:150].mean() > 0.8
    assert np.median(np.abs(d[34:62, 120:150] - 10.0)[ok[34:62, 120:150]]) < 0.5


def _dp_reference(cost: np.ndarray, p1: float, p2: float) -> np.ndarray:
    """The scan-line DP written out with loops, one row at a time: cost (D, H, W) -> (H, W)."""
    D, H, W = cost.shape
    p1f, p2f = np.float32(p1), np.float32(p2)
    out = np.zeros((H, W), np.int16)
    for y in range(H):
        E = np.zeros((W, D), np.float32)
        E[0] = cost[:, y, 0]
        for x in range(1, W):
            for k in range(D):
                b = E[x - 1, k]                                             # stay (free)
                if k > 0:
                    b = min(b, E[x - 1, k - 1] + p1f)                       # rise by one
                if k < D - 1:
                    b = min(b, E[x - 1, k + 1] + p1f)                       # fall by one
                for j in range(k + 2, D):
                    b = min(b, E[x - 1, j] + p2f)                           # fall by two or more
                E[x, k] = cost[k, y, x] + b
        k = int(np.argmin(E[W - 1]))
        out[y, W - 1] = k
        for x in range(W - 1, 0, -1):                                       # predecessor, ties: stay,
            prev = E[x - 1]                                                 # k - 1, k + 1, then the jump
            best, kn = prev[k], k
            if k > 0 and prev[k - 1] + p1f < best:
                best, kn = prev[k - 1] + p1f, k - 1
            if k < D - 1 and prev[k + 1] + p1f < best:
                best, kn = prev[k + 1] + p1f, k + 1
            if k + 2 < D:
                j = k + 2 + int(np.argmin(prev[k + 2:]))
                if prev[j] + p2f < best:
                    kn = j
            k = kn
            out[y, x - 1] = k
    return out


def test_vectorised_dp_equals_the_loop_reference():
    """dp_scanlines (all rows and disparities per numpy step) against the loops above, on random
    costs and on coarsely quantised ones (many exact ties, so the tie order is checked too)."""
    from nkauto_terrain.stereo_match import dp_scanlines

    rng = np.random.default_rng(11)
    for D, H_, W_ in ((1, 2, 5), (2, 3, 7), (3, 2, 9), (7, 5, 23), (12, 4, 31)):
        cost = rng.uniform(0.0, 2.0, (D, H_, W_)).astype(np.float32)
        assert np.array_equal(dp_scanlines(cost, 0.08, 0.8), _dp_reference(cost, 0.08, 0.8))
        q = (rng.integers(0, 4, (D, H_, W_)) * 0.25).astype(np.float32)  # sums exact in float32
        assert np.array_equal(dp_scanlines(q, 0.25, 0.5), _dp_reference(q, 0.25, 0.5))


@pytest.mark.skipif(not jit.AVAILABLE, reason="numba is not installed (or NKAUTO_NUMBA=0)")
def test_the_compiled_dp_gives_the_numpy_dps_indices():
    """dp_kernel (costs read from the volume, both directions) against _dp_inplace on _dp_costs:
    the same indices on random volumes (ties included: quantised NCC) and on a real pair's."""
    from nkauto_terrain.stereo_match import _dp_costs, _dp_inplace, dp_both

    rng = np.random.default_rng(5)
    cases = [(rng.uniform(-1, 1, (9, 7, 31)).astype(np.float32), rng.integers(-4, 12, 7)),
             ((rng.integers(-4, 5, (6, 5, 23)) * 0.25).astype(np.float32), rng.integers(-2, 6, 5)),
             (rng.uniform(-1, 1, (2, 4, 12)).astype(np.float32), rng.integers(0, 3, 4))]
    for vol, d0 in cases:
        want = _dp_inplace(_dp_costs(vol, d0), 0.1, 0.9)
        got = dp_both(vol, d0, 0.1, 0.9)
        with jit.use_compiled(False):
            assert np.array_equal(dp_both(vol, d0, 0.1, 0.9), want)
        assert got.dtype == want.dtype and np.array_equal(got, want)
        assert len(np.unique(want)) > 1  # a path that moves: the transitions are exercised


def test_matches_in_a_workspace_are_the_fresh_ones():
    """Matches inside stereo_match.workspace() reuse scratch volumes left dirty by a larger match
    (its NCC and DP costs): the disparities are those of matches without one, compiled or not;
    the buffers are let go at the block's end."""
    from nkauto_terrain import stereo_match as sm

    L, R, _ = square_scene(3)
    L2, R2, _ = square_scene(4)
    for compiled in (True, False):
        with jit.use_compiled(compiled):
            fresh = [sm.match(L, R, 4, 28), sm.match(L2[:60], R2[:60], 0, 24)]
            with sm.workspace():
                sm.match(L2, R2, -2, 40)   # a wider band first: bigger buffers, other contents
                with sm.workspace():
                    again = [sm.match(L, R, 4, 28), sm.match(L2[:60], R2[:60], 0, 24)]
                assert sm._workspace.buffers   # the inner block used the outer one's buffers
            assert sm._workspace.buffers is None
        for a, b in zip(fresh, again, strict=True):
            for field in ("left", "right", "raw_left", "ncc_left"):
                assert np.array_equal(getattr(a, field), getattr(b, field), equal_nan=True), (compiled, field)

def test_vectorised_helpers_equal_their_loops():
    """The right-referenced volume and the DP's costs, the ramp finder and the coarse band's row
    percentiles against straightforward loops."""
    from nkauto_terrain.stereo_match import _dp_costs, _ramps, _right_at, _row_percentiles

    rng = np.random.default_rng(12)
    D, H_, W_ = 5, 6, 17
    vol = rng.uniform(-1, 1, (D, H_, W_)).astype(np.float32)
    d0 = rng.integers(-3, 9, H_)
    ref = np.full_like(vol, -1.0)
    for k in range(D):
        for y in range(H_):
            for xr in range(W_):
                if 0 <= xr + d0[y] + k < W_:
                    ref[k, y, xr] = vol[k, y, xr + d0[y] + k]
    assert np.array_equal(np.stack([_right_at(vol, d0, np.full((H_, W_), k)) for k in range(D)]), ref)
    E = _dp_costs(vol, d0)  # both directions' 1 - NCC, column first, the right ones mirrored
    assert np.array_equal(E[:, 1:D + 1, :H_], (1 - vol).transpose(2, 0, 1))
    assert np.array_equal(E[:, 1:D + 1, H_:], (1 - ref)[:, :, ::-1].transpose(2, 0, 1))

    k = np.cumsum(rng.choice([-1, 0, 1, 1, 2], (7, 40)), axis=1)
    rise = np.zeros(k.shape, bool)
    rise[:, 1:] = np.diff(k, axis=1) == 1
    want = np.zeros(k.shape, bool)
    for y in range(k.shape[0]):
        x = 1
        while x < k.shape[1]:
            if rise[y, x]:
                e = x
                while e + 1 < k.shape[1] and rise[y, e + 1]:
                    e += 1
                if e - x + 1 >= 3:
                    want[y, x - 1:e + 1] = True
                x = e + 1
            else:
                x += 1
    assert np.array_equal(_ramps(k, 3), want)

    c = rng.normal(20, 5, (9, 11)).astype(np.float32)
    c[rng.random(c.shape) < 0.4] = np.nan
    c[4] = np.nan
    lo, hi = _row_percentiles(c, (0.5, 99.5), 8)
    for y in range(c.shape[0]):
        v = c[max(0, y - 1):y + 2]
        v = v[np.isfinite(v)]
        want_y = np.percentile(v, [0.5, 99.5]) if v.size >= 8 else (np.nan, np.nan)
        assert np.array_equal([lo[y], hi[y]], want_y, equal_nan=True)
