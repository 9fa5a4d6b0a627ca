"""Pose from partial constellations: every marker seen by either camera is used, the geometry is
judged, the covariance grows with fewer markers and the result says which markers were used."""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_vision_pose import cents, scenario  # the same rover-and-PTU geometry

from nkauto import camera as cm
from nkauto_vision import pose as P


def observed(uv, left, right):
    c = cents(uv)
    return {"left": {i: c["left"][i] for i in left}, "right": {i: c["right"][i] for i in right}}


def noisy(d=3.0, sigma=0.2, seed=0, **kw):
    rng = np.random.default_rng(seed)
    rig, R_ws, body, R, p, v = scenario(d, **kw)
    uv = P.project_poses(rig, v, body.markers_ocs)[0] + rng.normal(0, sigma, (2, 4, 2))
    return rig, R_ws, body, R, p, v, uv


def pos_sd_mm(res):
    return 1e3 * math.sqrt(np.trace(res.cov[3:, 3:]))


@pytest.mark.parametrize("left, right, detail", [
    ([0, 1, 3], [0, 1, 3], "3 markers: LEDs 0 1 3 in both cameras (LED 2 missing)"),   # a dead LED
    ([0, 1, 2, 3], [0, 1, 3], "4 markers: LEDs 0 1 3 in both cameras, LED 2 left only"),   # occluded in one camera
])
def test_three_markers_seen_by_both_cameras_give_a_fix(left, right, detail):
    rig, _, body, R, p, v, uv = noisy()
    res = P.estimate_pose(rig, body.markers_ocs, observed(uv, left, right))
    assert res.ok, res.status
    assert np.linalg.norm(res.p - p) < 0.003 and math.degrees(cm.rotation_angle(res.R, R)) < 0.5
    assert res.detail == detail
    assert res.used == {"left": left, "right": right}
    assert res.markers_used == sorted(set(left) | set(right))
    assert res.info["n_both"] == 3 and res.info["n_residuals"] == 2 * (len(left) + len(right))


def test_noise_free_partial_constellations_are_exact():
    rig, _, body, R, p, v = scenario(3.0)
    uv = P.project_poses(rig, v, body.markers_ocs)[0]
    for left, right in (([0, 1, 2], [0, 1, 2]), ([0, 1, 2], [0, 1, 3]), ([0, 2, 1], [0, 2])):
        res = P.estimate_pose(rig, body.markers_ocs, observed(uv, left, right))
        assert res.ok, (left, right, res.status)
        assert np.allclose(res.p, p, atol=1e-8) and np.allclose(res.R, R, atol=1e-8)


def test_two_markers_in_both_cameras_and_the_others_in_one_with_a_prediction():
    """Markers 0 and 1 triangulated, 2 seen only by the left camera, 3 only by the right: no
    linear guess; the prediction starts it (and so does the search about the 0-1 line)."""
    rig, R_ws, body, R, p, v, uv = noisy(seed=1)
    c = observed(uv, [0, 1, 2], [0, 1, 3])
    v_pred = v + np.r_[np.radians([1.0, -0.5, 1.0]), 0.01, -0.005, 0.01]
    up = R_ws.T @ np.array([0.0, 0.0, 1.0])
    res = P.estimate_pose(rig, body.markers_ocs, c, v_pred=v_pred, up_world_scs=up)
    assert res.ok, res.status
    assert res.detail == "4 markers: LEDs 0 1 in both cameras, LED 2 left only, LED 3 right only"
    assert res.info["n_both"] == 2 and "linear_guess_error_deg" not in res.info
    assert np.linalg.norm(res.p - p) < 0.004 and math.degrees(cm.rotation_angle(res.R, R)) < 0.5
    # the same optimum without the prediction, and from a prediction 40 degrees off
    for vp in (None, v + np.r_[np.radians([40.0, 0.0, 0.0]), 0.0, 0.0, 0.0]):
        other = P.estimate_pose(rig, body.markers_ocs, c, v_pred=vp, up_world_scs=up)
        assert other.ok, other.status
        assert np.linalg.norm(other.p - res.p) < 1e-6


def test_an_ill_posed_geometry_is_refused_clearly():
    rig, R_ws, body, R, p, v, uv = noisy()
    # two markers only: the rotation about the line through them is free
    res = P.estimate_pose(rig, body.markers_ocs, observed(uv, [0, 1], [0, 1]))
    assert not res.ok and res.status.startswith("ill-posed: markers 0 and 1 alone leave the rotation")
    assert res.status.endswith("[2 markers: LEDs 0 1 in both cameras (LED 2, 3 missing)]")
    assert res.R is None and res.markers_used == [0, 1]
    # ... which the inclinometer fixes (the gravity direction pins that rotation)
    prior = P.gravity_prior(R_ws, body.roll, body.pitch, math.radians(0.2), 0.3)
    fused = P.estimate_pose(rig, body.markers_ocs, observed(uv, [0, 1], [0, 1]), prior=prior)
    assert fused.ok, fused.status
    assert np.linalg.norm(fused.p - p) < 0.005
    # one marker in both cameras: no stereo depth worth the name
    res = P.estimate_pose(rig, body.markers_ocs, observed(uv, [0, 1, 2, 3], [0]))
    assert res.status.startswith("too few markers: 1 seen by both cameras, need 2")
    # too few residuals left for the check (here demanded: 10 residuals, 4 degrees of freedom)
    res = P.estimate_pose(rig, body.markers_ocs, observed(uv, [0, 1, 2], [0, 1]), min_dof=5)
    assert res.status.startswith("too few markers: 10 residuals leave 4 degrees of freedom")
    # the information matrix judges the rest: a (here absurdly strict) condition limit refuses
    res = P.estimate_pose(rig, body.markers_ocs, observed(uv, [0, 1, 2], [0, 1]), max_cond=10.0)
    assert res.status.startswith("ill-posed: the markers leave the pose undetermined (condition number")


def test_the_covariance_grows_with_fewer_markers():
    rig, _, body, R, p, v = scenario(3.0)
    uv = P.project_poses(rig, v, body.markers_ocs)[0]
    configs = [([0, 1, 2, 3], [0, 1, 2, 3]), ([0, 1, 2, 3], [0, 1, 2]), ([0, 1, 2], [0, 1, 2]),
               ([0, 1, 2], [0, 1])]
    covs = []
    for left, right in configs:
        res = P.estimate_pose(rig, body.markers_ocs, observed(uv, left, right))
        assert res.ok, res.status
        covs.append(res.cov)
    for fewer, more in zip(covs[1:], covs[:-1]):
        ev = np.linalg.eigvalsh(fewer - more)
        assert np.all(ev > -1e-8 * ev.max())                 # never smaller in any direction
        assert np.trace(fewer[3:, 3:]) > 1.05 * np.trace(more[3:, 3:])
    # with noise the reported figure follows: one LED fewer, a larger position uncertainty
    rig, _, body, R, p, v, uv = noisy(seed=2)
    four = P.estimate_pose(rig, body.markers_ocs, observed(uv, [0, 1, 2, 3], [0, 1, 2, 3]))
    three = P.estimate_pose(rig, body.markers_ocs, observed(uv, [0, 1, 3], [0, 1, 3]))
    assert pos_sd_mm(three) > pos_sd_mm(four)


def test_partial_constellations_never_give_a_confident_flipped_pose():
    """The narrow-baseline rig at 7.5 m (planar flip ambiguity): three markers are flagged as
    ambiguous, never returned flipped; the inclinometer resolves them."""
    rig0 = cm.stereo_rig(baseline_m=0.02, toe_in_deg=0.0)
    rng = np.random.default_rng(3)
    flips = 0
    for _ in range(12):
        rig, R_ws, body, R, p, v = scenario(7.5, yaw=rng.uniform(-3, 3), rig=rig0)
        uv = P.project_poses(rig, v, body.markers_ocs)[0] + rng.normal(0, 0.3, (2, 4, 2))
        for left, right in (([0, 1, 2], [0, 1, 2]), ([0, 1, 2], [0, 1, 3])):
            res = P.estimate_pose(rig, body.markers_ocs, observed(uv, left, right))
            if res.ok:
                assert math.degrees(cm.rotation_angle(res.R, R)) < 10.0
            flips += res.status.startswith("flip ambiguity")
            prior = P.gravity_prior(R_ws, body.roll, body.pitch, math.radians(0.2), 0.3)
            fused = P.estimate_pose(rig, body.markers_ocs, observed(uv, left, right), prior=prior)
            assert fused.ok, fused.status
            assert math.degrees(cm.rotation_angle(fused.R, R)) < 5.0
    assert flips >= 12
