"""Stereo pose estimation (seed 6.6): exact on noise-free data, statuses for the bad cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from nkauto import camera as cm
from nkauto_vision import pose as P


def scenario(d=3.0, yaw=1.0, roll=0.04, pitch=-0.03, rig=None):
    rig = rig or cm.stereo_rig()
    P_h = np.array([0.0, 0.0, 1.5])
    hz = math.sqrt(d * d - 1.41 ** 2)
    body = cm.RoverBody(hz, 0.2, 0.0, roll, pitch, yaw)
    ptu = cm.PTU()
    R_ws = ptu.R_world_scs(*ptu.point_at(P_h, body.ocs_origin_world))
    R = R_ws.T @ body.R_world
    p = R_ws.T @ (body.ocs_origin_world - P_h)
    return rig, R_ws, body, R, p, cm.pose_to_vector(R, p)


def cents(uv):
    return {c: {i: tuple(uv[k, i]) for i in range(uv.shape[1])} for k, c in enumerate(("left", "right"))}


@pytest.mark.parametrize("d", [1.6, 3.0, 5.0, 7.5])
def test_noise_free_triangulation_linear_guess_and_gauss_newton_are_exact(d):
    rig, _, body, R, p, v = scenario(d)
    X = body.markers_ocs
    uv = P.project_poses(rig, v, X)[0]
    Y = P.triangulate(rig, uv[0], uv[1])
    assert np.allclose(Y, X @ R.T + p, atol=1e-9)
    R0, p0 = P.linear_pose(X, Y)
    assert np.allclose(R0, R, atol=1e-8) and np.allclose(p0, p, atol=1e-9)
    for jac in ("numeric", "analytic"):
        res = P.estimate_pose(rig, X, cents(uv), jacobian=jac)
        assert res.ok, res.status
        assert np.allclose(res.R, R, atol=1e-8) and np.allclose(res.p, p, atol=1e-8)
        assert res.residual_px < 1e-6 and res.cov.shape == (6, 6)
        assert np.all(np.linalg.eigvalsh(res.cov) > 0)


def test_gauss_newton_from_a_perturbed_start_and_non_coplanar_linear_guess():
    rig, _, body, R, p, v = scenario(3.0)
    X = body.markers_ocs
    uv = P.project_poses(rig, v, X)[0]
    for jac in ("numeric", "analytic"):
        g = P.gauss_newton(rig, X, uv, np.ones((2, 4), bool), v + [0.05, -0.03, 0.04, 0.02, -0.02, 0.05], jacobian=jac)
        assert g.converged and np.allclose(g.v, v, atol=1e-9)
    X3 = np.vstack([X, [0.0, 0.0, 0.05]])
    R0, p0 = P.linear_pose(X3, X3 @ R.T + p)
    assert np.allclose(R0, R, atol=1e-9) and np.allclose(p0, p, atol=1e-9)


def test_analytic_jacobian_matches_the_double_sided_numerical_one():
    rig, _, body, R, p, v = scenario(2.0)
    X = body.markers_ocs
    m = np.ones((2, 4), bool)
    uv = P.project_poses(rig, v, X)[0]
    prior = P.gravity_prior(np.eye(3), 0.01, 0.02, 0.003, 0.3)
    for pr in (None, prior):
        Jn = P._jacobian_numeric(rig, v + 0.01, X, uv, m, pr)
        Ja = P._jacobian_analytic(rig, v + 0.01, X, uv, m, pr)
        assert np.allclose(Jn, Ja, rtol=1e-5, atol=1e-4)


def test_a_marker_seen_by_one_camera_only_is_used_and_named():
    rig, _, body, R, p, v = scenario(3.0)
    uv = P.project_poses(rig, v, body.markers_ocs)[0]
    c = cents(uv)
    del c["left"][2]
    res = P.estimate_pose(rig, body.markers_ocs, c)
    assert res.ok, res.status
    assert np.allclose(res.p, p, atol=1e-8)
    assert res.markers_used == [0, 1, 2, 3]
    assert res.used == {"left": [0, 1, 3], "right": [0, 1, 2, 3]}
    assert res.detail == "4 markers: LEDs 0 1 3 in both cameras, LED 2 right only"
    assert res.info["n_residuals"] == 14


def test_too_few_markers_is_a_clear_status():
    rig, _, body, R, p, v = scenario(3.0)
    uv = P.project_poses(rig, v, body.markers_ocs)[0]
    c = cents(uv)
    for i in (1, 2, 3):
        del c["left"][i]
    res = P.estimate_pose(rig, body.markers_ocs, c)
    assert not res.ok and res.status.startswith("too few markers: 1 seen by both cameras, need 2")
    assert "[4 markers: LED 0 in both cameras, LEDs 1 2 3 right only]" in res.status
    assert res.R is None and res.markers_used == [0, 1, 2, 3] and res.used["left"] == [0]


def test_implausible_marker_layout_is_rejected():
    rig, _, body, R, p, v = scenario(3.0)
    uv = P.project_poses(rig, v, body.markers_ocs)[0]
    uv[:, 1] += [6.0, -3.0]  # a false detection in both cameras (a reflection)
    res = P.estimate_pose(rig, body.markers_ocs, cents(uv))
    assert not res.ok and res.status.startswith("implausible")


@pytest.mark.slow
def test_flip_ambiguity_is_flagged_and_the_inclinometer_removes_it():
    # a narrow-baseline rig at 7.5 m: the planar pose ambiguity of four coplanar markers
    rig0 = cm.stereo_rig(baseline_m=0.02, toe_in_deg=0.0)
    found = 0
    rng = np.random.default_rng(3)
    for _k in range(60):
        rig, R_ws, body, R, p, v = scenario(7.5, yaw=rng.uniform(-3, 3), rig=rig0)
        uv = P.project_poses(rig, v, body.markers_ocs)[0] + rng.normal(0, 0.3, (2, 4, 2))
        res = P.estimate_pose(rig, body.markers_ocs, cents(uv))
        if res.status.startswith("flip ambiguity"):
            found += 1
            prior = P.gravity_prior(R_ws, body.roll, body.pitch, math.radians(0.2), 0.3)
            fused = P.estimate_pose(rig, body.markers_ocs, cents(uv), prior=prior)
            assert fused.ok, fused.status
            assert math.degrees(cm.rotation_angle(fused.R, R)) < 5.0
        elif res.ok:  # never a confident flipped pose
            assert math.degrees(cm.rotation_angle(res.R, R)) < 10.0
    assert found >= 1


def test_general_distortion_and_unequal_cameras_project_and_differentiate_exactly():
    """The vectorised projection and both Jacobians against the camera model itself, with every
    distortion coefficient set and different intrinsics in the two cameras (the general path)."""
    base = cm.stereo_rig(dist=(-0.05, 0.02, 0.001, -0.0015, 0.003))
    K2 = base.right.K.copy()
    K2[0, 0], K2[1, 1], K2[0, 1], K2[0, 2] = 2450.0, 2460.0, 0.5, 515.0
    right = cm.Camera(K2, [-0.04, 0.01, -0.0008, 0.0012, 0.0], base.right.R, base.right.t, base.right.image_size)
    rig = cm.StereoRig(base.left, right)
    _, _, body, R, p, v = scenario(2.5, rig=rig)
    X = body.markers_ocs
    uv = P.project_poses(rig, v, X)[0]
    Xs = X @ R.T + p
    assert np.allclose(uv[0], rig.left.project(Xs), atol=1e-9)
    assert np.allclose(uv[1], rig.right.project(Xs), atol=1e-9)
    m = np.ones((2, 4), bool)
    m[0, 2] = False
    prior = P.gravity_prior(np.eye(3), 0.01, 0.02, 0.003, 0.3)
    for pr in (None, prior):
        Jn = P._jacobian_numeric(rig, v + 0.01, X, uv, m, pr)
        Ja = P._jacobian_analytic(rig, v + 0.01, X, uv, m, pr)
        assert Jn.shape == (14 + (3 if pr else 0), 6)
        assert np.allclose(Jn, Ja, rtol=1e-5, atol=1e-4)
    c = cents(uv)
    del c["left"][2]
    res = P.estimate_pose(rig, X, c)
    assert res.ok, res.status
    assert np.allclose(res.p, p, atol=1e-8) and np.allclose(res.R, R, atol=1e-8)
