"""The seed's dense matcher (NCC + DP, LR/RL, occlusions, sub-pixel) on synthetic rectified pairs."""
from __future__ import annotations

import cv2
import numpy as np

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
