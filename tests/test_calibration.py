"""Terrain-only calibration of the Imaging Head: relative (pooled F, E, LM) and pan-tilt axes.

Small panoramas (256 x 256 px, a 35 deg field of view, 2 rings x 3 segments) keep this fast;
the accuracy figures at the seed's field of view come from ``nkauto bench calibration``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from nkauto.camera.panorama import (
    View,
    camera_pose_world,
    load_calibration,
    save_panorama,
)
from nkauto.cli import main
from nkauto.ground.calibration.head import (
    ViewPair,
    axes_of,
    calibrate_head,
    pan_axis,
    ptu_from_axes,
    rot,
    tilt_axis,
)
from nkauto.ground.calibration.relative import (
    PairMatches,
    all_stereo_matches,
    angle_deg,
    calibrate_relative,
    direction_error_deg,
    epipolar_residuals,
    ideal_pixels,
    null_space_spread,
    ransac_fundamental,
    relative_pose,
    rig_from_relative,
    with_noise,
)
from nkauto.sim.panorama import (
    acquire_panorama,
    panorama_terrain,
    perturbed_rig_and_ptu,
)

KW = dict(f_px=400.0, image_size=(256, 256))
GRID = dict(segments=3, tilt_deg=(-40.0, -24.0), pan_step_deg=18.0)
SEED = 3


@pytest.fixture(scope="module")
def head():
    return perturbed_rig_and_ptu(SEED, **KW)


def _pano(kind, head):
    rt, pt, rn = head
    h, res, o = panorama_terrain(kind, SEED, size_m=24.0, resolution_m=0.05)
    return acquire_panorama(h, res, o, rig_true=rt, ptu_true=pt, rig_nominal=rn, seed=SEED, **GRID, **KW)


@pytest.fixture(scope="module")
def relief(head):
    return _pano("relief", head)


@pytest.fixture(scope="module")
def calibrated(relief, head):
    rt, pt, _ = head
    return calibrate_head(relief, seed=0, noise_px=0.5, iterations=3, truth_axes=axes_of(rt, pt))


# -- estimators on synthetic correspondences (no images) -------------------------------------------
def _synthetic(rig, X_scs, rng, noise=0.3):
    uv_l = rig.left.project(X_scs) + rng.normal(0, noise, (len(X_scs), 2))
    uv_r = rig.right.project(X_scs) + rng.normal(0, noise, (len(X_scs), 2))
    return ideal_pixels(rig.left, uv_l), ideal_pixels(rig.right, uv_r)


def test_ransac_and_lm_on_synthetic_correspondences_with_outliers(head):
    rt, _, rn = head
    rng = np.random.default_rng(0)
    n = 400
    X = np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-1.0, 1.0, n), rng.uniform(2.0, 8.0, n)])
    x1, x2 = _synthetic(rt, X, rng)
    bad = rng.random(n) < 0.3
    x2[bad] += rng.uniform(-40, 40, (bad.sum(), 2))
    fr = ransac_fundamental(x1, x2, rng)
    Rt, tt = relative_pose(rt)
    K = rt.left.K
    xn1, xn2 = (x1 - K[:2, 2]) / K[0, 0], (x2 - K[:2, 2]) / K[0, 0]
    far = np.abs(epipolar_residuals(Rt, tt, xn1, xn2, K[0, 0])[:n]) > 5.0   # off the true epipolar line
    assert far[bad].mean() > 0.8
    assert not (fr.inliers & far).any()                             # no gross outlier kept
    assert fr.inliers[~bad].mean() > 0.95
    rel = calibrate_relative(rn, [PairMatches(0, 0, *(_undo(rt, x1, x2)))], rng)
    Rn, _ = relative_pose(rn)
    assert angle_deg(rel.R, Rt) < 0.3 * angle_deg(Rn, Rt)
    assert abs(np.linalg.norm(rel.t) - rn.baseline_m) < 1e-9         # |t| fixed to the nominal baseline


def _undo(rig, x1, x2):
    """ideal pixels -> measured (distorted) pixels, so calibrate_relative can undistort them."""
    out = []
    for cam, x in ((rig.left, x1), (rig.right, x2)):
        xn = (x - cam.K[:2, 2]) / cam.K[0, 0]
        out.append(cam.project_camera(np.column_stack([xn, np.ones(len(xn))])))
    return out


def test_planar_points_are_degenerate_alone_but_not_pooled(head):
    """Points of one plane leave the 8-point system a 3-D null space; two planes seen from
    different PTU attitudes (two segments) do not."""
    rt, _, _ = head
    rng = np.random.default_rng(1)
    sets = []
    for tilt in (-0.6, -0.35):
        uv = rng.uniform(20, 236, (300, 2))
        xn = rt.left.normalise(uv)
        d = np.column_stack([xn, np.ones(len(xn))]) @ rt.left.R        # rays in the SCS
        n = np.array([0.0, math.cos(tilt), math.sin(tilt)])            # ground normal seen from the head
        X = d * (1.5 / (d @ n))[:, None] + rt.left.centre_scs
        sets.append(_synthetic(rt, X, rng, 0.2))
    for x1, x2 in sets:
        assert null_space_spread(x1, x2) < 2.0
    pooled = [np.vstack([s[k] for s in sets]) for k in (0, 1)]
    assert null_space_spread(*pooled) > 10.0


# -- relative calibration on rendered panoramas ---------------------------------------------------
@pytest.mark.slow
def test_combined_segments_recover_the_disturbed_rotation(calibrated, head):
    rt, _, rn = head
    Rt, tt = relative_pose(rt)
    Rn, tn = relative_pose(rn)
    R, t = calibrated.relative.R, calibrated.relative.t
    assert angle_deg(R, Rt) < 0.2 * angle_deg(Rn, Rt)
    assert direction_error_deg(t, tt) < 0.3 * direction_error_deg(tn, tt)
    assert calibrated.relative.rms_px < 1.0                          # 0.5 px per coordinate, both images
    assert calibrated.relative.n_inliers > 0.9 * calibrated.relative.n_matches > 1500


@pytest.mark.slow
def test_planar_terrain_one_pair_degenerate_combined_works(head):
    rt, _, rn = head
    pano = _pano("planar", head)
    rng = np.random.default_rng(0)
    ms = with_noise(all_stereo_matches(pano), 0.5, rng)
    spreads = [null_space_spread(ideal_pixels(rn.left, m.uv_left), ideal_pixels(rn.right, m.uv_right)) for m in ms]
    assert max(spreads) < 2.0                                        # every pair alone: F not fixed
    pooled = [np.vstack([ideal_pixels(getattr(rn, w), getattr(m, f"uv_{w}")) for m in ms]) for w in ("left", "right")]
    assert null_space_spread(*pooled) > 10.0
    rel = calibrate_relative(rn, ms, rng)
    Rt, _ = relative_pose(rt)
    Rn, _ = relative_pose(rn)
    assert angle_deg(rel.R, Rt) < 0.3 * angle_deg(Rn, Rt)


def test_rig_in_the_head_frame_is_midway():
    rt, _, rn = perturbed_rig_and_ptu(9)
    R, t = relative_pose(rt)
    ih = rig_from_relative(R, t, rn)
    R2, t2 = relative_pose(ih)
    assert np.allclose(R2, R) and np.allclose(t2, t)
    assert np.allclose(ih.left.centre_scs, -ih.right.centre_scs)     # origin midway
    assert angle_deg(ih.left.R.T, np.eye(3)) == pytest.approx(angle_deg(ih.right.R.T, np.eye(3)))
    nominal = rig_from_relative(*relative_pose(rn), rn)              # the nominal SCS is that frame
    assert np.allclose(nominal.left.R, rn.left.R) and np.allclose(nominal.left.t, rn.left.t)


# -- pan and tilt axes -------------------------------------------------------------------------------------
def test_axis_iteration_undoes_the_other_axis(head):
    """Exact relative rotations with PTU jitter: the raw tilt axis is off (the pan changed a
    little), the alternation removes it and has converged by the third iteration."""
    rt, pt, _ = head
    a_t, a_p = axes_of(rt, pt)
    rng = np.random.default_rng(4)

    def view(r, s):
        return View(r, s, math.radians(18 * s + rng.normal(0, 0.5)), math.radians((-40, -24)[r] + rng.normal(0, 0.5)),
                    None, None)

    views = {(r, s): view(r, s) for r in (0, 1) for s in range(4)}

    def R_ba(a, b):
        return rot(a_t, -b.tilt_rad) @ rot(a_p, a.pan_rad - b.pan_rad) @ rot(a_t, a.tilt_rad)

    tilt = [ViewPair("tilt", views[0, s], views[1, s], R_ba(views[0, s], views[1, s]), np.zeros(3), 0, 0)
            for s in range(4)]
    pan = [ViewPair("pan", views[r, s], views[r, s + 1], R_ba(views[r, s], views[r, s + 1]), np.zeros(3), 0, 0)
           for r in (0, 1) for s in range(3)]
    est_t, est_p, errs = np.array([1.0, 0, 0]), None, []
    for _ in range(3):
        est_t = tilt_axis(tilt, est_t, est_p)
        est_p = pan_axis(pan, est_t)
        errs.append((direction_error_deg(est_t, a_t), direction_error_deg(est_p, a_p)))
    assert errs[0][0] > 0.3                                          # raw axis of a tilt pair with a pan change
    assert errs[2][0] < 1e-4 and errs[2][1] < 1e-4
    # the PTU model built from the axes reproduces the head's camera orientations
    ih = rig_from_relative(*relative_pose(rt), rt)
    rig, ptu = ptu_from_axes(ih, est_t, est_p)
    for v in list(views.values())[:3]:
        Ra, _ = camera_pose_world(rig, ptu, np.zeros(3), v.pan_rad, v.tilt_rad, "left")
        Rb, _ = camera_pose_world(rt, pt, np.zeros(3), v.pan_rad, v.tilt_rad, "left")
        assert angle_deg(Ra, Rb) < 1e-4


def test_ptu_axes_from_images_converge(calibrated, head):
    rt, pt, _ = head
    h = calibrated.ptu_result.history
    assert len(h) == 3
    kinds = [p.kind for p in calibrated.ptu_result.pairs]
    assert kinds.count("tilt") == 3 and kinds.count("pan") == 4
    assert h[0]["tilt_error_deg"] > 2 * h[2]["tilt_error_deg"]       # the pan change spoilt the raw tilt axis
    assert h[2]["change_deg"] < 1e-3                                 # converged
    a_t, a_p = axes_of(rt, pt)
    nominal_t = direction_error_deg([1.0, 0, 0], a_t)
    nominal_p = direction_error_deg([0.0, -1.0, 0], a_p)
    # at 256 px the view-pair rotations are good to ~0.05 deg, so the axes to ~0.1 deg (the bench
    # measures the seed's field of view); both must still beat the disturbed nominal axes
    assert h[2]["tilt_error_deg"] < 0.7 * nominal_t, (h, nominal_t)
    assert h[2]["pan_error_deg"] < 0.7 * nominal_p, (h, nominal_p)


@pytest.mark.slow
def test_cli_calibrate_writes_a_readable_calibration(relief, head, tmp_path, capsys):
    rt, pt, rn = head
    d = save_panorama(relief, tmp_path / "pano")
    out = tmp_path / "cal.yaml"
    assert main(["calibrate", str(d), "-o", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "right from left: rotation" in text and f"wrote {out}" in text and "tilt offset" in text
    rig, ptu = load_calibration(out)
    Rt, _ = relative_pose(rt)
    assert angle_deg(relative_pose(rig)[0], Rt) < 0.3 * angle_deg(relative_pose(rn)[0], Rt)
    worse, better = [], []
    for v in relief.views:
        head = relief.head_position_m
        Rtrue, _ = camera_pose_world(rt, pt, head, v.pan_rad, v.tilt_rad, "left")
        better.append(angle_deg(camera_pose_world(rig, ptu, head, v.pan_rad, v.tilt_rad, "left")[0], Rtrue))
        worse.append(angle_deg(camera_pose_world(rn, relief.ptu, head, v.pan_rad, v.tilt_rad, "left")[0], Rtrue))
    assert max(better) < 0.4 * min(worse)
    assert math.isfinite(ptu.tilt_offset_rad) and ptu.mount_roll_rad == 0.0
