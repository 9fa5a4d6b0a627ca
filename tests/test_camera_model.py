"""The Imaging Head camera model: seed Tables 2 and 3, OpenCV conventions, PTU, rendering."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from nkauto import camera as cm
from nkauto.sim import render as sim_render


@pytest.fixture(scope="module")
def rig():
    return cm.stereo_rig()


def test_table2_marker_image_size_within_5_percent(rig):
    for d, area in cm.SEED_TABLE2_AREA_PX.items():
        assert rig.marker_area_px(d) == pytest.approx(area, rel=0.05), d


def test_table3_mono_range_and_stereo_coverage_within_5_percent(rig):
    for d, mono in cm.SEED_TABLE3_MONO_M.items():
        assert rig.mono_range_m(d) == pytest.approx(mono, rel=0.05), d
        assert rig.stereo_coverage_m(d) == pytest.approx(cm.SEED_TABLE3_STEREO_M[d], rel=0.05), d


def test_marker_snr_is_one_near_7_5_m(rig):
    assert rig.marker_range_m(1.0) == pytest.approx(7.5, abs=0.2)
    assert rig.marker_snr(3.0) > 3 * rig.marker_snr(7.5)
    assert cm.with_noise(rig, 4.0).marker_snr(7.5) == pytest.approx(2.0, rel=0.01)  # LED brightness is physical


def test_rig_geometry(rig):
    assert rig.baseline_m == pytest.approx(0.515)
    assert np.allclose((rig.left.centre_scs + rig.right.centre_scs) / 2, 0.0)  # SCS midway between cameras
    # toe-in: the optical axes cross on the SCS z axis ~2.9 m ahead
    zl = rig.left.R[2]
    t = -rig.left.centre_scs[0] / zl[0]
    assert (rig.left.centre_scs + t * zl)[2] == pytest.approx(0.2575 / math.tan(math.radians(5.08)), rel=1e-6)


def test_projection_matches_opencv():
    cam = cm.Camera(cm.intrinsics(2500, (1024, 1024)), [-0.05, 0.01, 0.001, -0.0005, 0.002],
                    cm.rot_y(0.1) @ cm.rot_x(-0.05), [0.1, -0.02, 0.03], (1024, 1024))
    X = np.random.default_rng(0).uniform([-0.5, -0.5, 2], [0.5, 0.5, 6], (20, 3))
    ref, _ = cv2.projectPoints(X, cv2.Rodrigues(cam.R)[0], cam.t, cam.K, cam.dist)
    assert np.allclose(cam.project(X), ref.reshape(-1, 2), atol=1e-9)
    xy = cam.normalise(cam.project(X))
    Xc = cam.to_camera(X)
    assert np.allclose(xy, Xc[:, :2] / Xc[:, 2:], atol=1e-9)



def test_compiled_projection_and_one_point_projection_are_the_numpy_pixels():
    """project_camera's compiled loop and project_point (one point on Python floats) give the
    numpy code's pixels bit for bit, for any shape of input; a point at depth 0 is the numpy
    code's inf/nan (the kernel hands it back)."""
    from nkauto import jit

    cam = cm.Camera(cm.intrinsics(2500, (1024, 1024)), [-0.05, 0.01, 0.001, -0.0005, 0.002],
                    cm.rot_y(0.1) @ cm.rot_x(-0.05), [0.1, -0.02, 0.03], (1024, 1024))
    cam.K[0, 1] = 0.37   # a skew term, so that every term of the model is exercised
    Xc = np.random.default_rng(1).uniform([-3.0, -3.0, 0.1], [3.0, 3.0, 9.0], (400, 3))
    with jit.use_compiled(False):
        plain = cam.project_camera(Xc)
        plain_grid = cam.project_camera(Xc.reshape(20, 20, 3))
        plain_one = cam.project_camera(Xc[7])
    assert np.array_equal(cam.project_camera(Xc), plain)
    assert np.array_equal(cam.project_camera(Xc.reshape(20, 20, 3)), plain_grid)
    assert np.array_equal(cam.project_camera(Xc[7]), plain_one) and plain_one.shape == (2,)
    assert np.array_equal(cam.project_camera(Xc[::3, :]), plain[::3])     # not contiguous
    assert all(cam.project_point(X) == tuple(p) for X, p in zip(Xc, plain.tolist(), strict=True))
    flat = Xc[:3].copy()
    flat[1, 2] = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        got = cam.project_camera(flat)
        with jit.use_compiled(False):
            want = cam.project_camera(flat)
    assert np.array_equal(got, want, equal_nan=True) and not np.isfinite(got[1]).all()


def test_euler_zxz_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b, g = rng.uniform(-3, 3), rng.uniform(0.05, 3.0), rng.uniform(-3, 3)
        R = cm.euler_zxz_to_R(a, b, g)
        assert cm.is_rotation(R)
        assert np.allclose(cm.euler_zxz_to_R(*cm.R_to_euler_zxz(R)), R, atol=1e-12)
    assert np.allclose(cm.orthonormalise(R + 0.01), cm.orthonormalise(cm.orthonormalise(R + 0.01)))


def test_ptu_points_the_boresight_even_when_misaligned():
    ptu = cm.PTU(pan_offset_rad=0.01, tilt_offset_rad=-0.02, axis_skew_rad=0.005, mount_roll_rad=0.01)
    head, target = np.array([0, 0, 1.5]), np.array([3.0, -1.0, 0.1])
    R = ptu.R_world_scs(*ptu.point_at(head, target))
    d = (target - head) / np.linalg.norm(target - head)
    assert cm.is_rotation(R)
    assert R[:, 2] @ d == pytest.approx(1.0, abs=1e-9)
    assert R[:, 1] @ np.array([0, 0, 1.0]) < 0  # SCS y points down-ish (OpenCV)


def test_render_sequence_spots_and_truth(rig):
    h = np.zeros((80, 80), np.float32)
    scene = sim_render.SceneRenderer(h, 0.05, (-1, -2), [], seed=0)
    P_h = np.array([0.0, 0.0, 1.5])
    body = cm.RoverBody(1.5, 0.2, 0.0, yaw=0.4)
    ptu = cm.PTU()
    R = ptu.R_world_scs(*ptu.point_at(P_h, body.ocs_origin_world))
    frames, truth = sim_render.render_sequence(scene, rig, R, P_h, body, np.random.default_rng(0), with_truth=True)
    assert len(frames) == 10 and all(f.image.dtype == np.uint16 and f.image.shape == (1024, 1024) for f in frames)
    assert [f.leds_on for f in frames[:5]] == [(), (0,), (1,), (2,), (3,)]
    Rp = R.T @ body.R_world
    p = R.T @ (body.ocs_origin_world - P_h)
    expect = rig.left.project(body.markers_ocs @ Rp.T + p)
    assert np.allclose([truth["left"][i] for i in range(4)], expect, atol=1e-6)
    d = frames[1].image.astype(float) - frames[0].image
    u, v = truth["left"][0]
    assert d[int(round(v)) - 2:int(round(v)) + 3, int(round(u)) - 2:int(round(u)) + 3].sum() > 200
    # a window renders the same pixels as the full frame (noise aside)
    full = scene.render_scene(rig, "left", R, P_h, body)
    win = scene.render_scene(rig, "left", R, P_h, body, window=(400, 300, 200, 150))
    diff = np.abs(win - full[300:450, 400:600])
    assert np.mean(diff < 0.5) > 0.99, (diff.max(), np.argwhere(diff > 0.5)[:5])


def test_a_rock_beside_the_head_is_not_folded_into_the_view():
    """The lens polynomial folds points far outside the field of view back into the image: a
    rock 80 deg off the boresight once drew a band across the rover. Outlines are clipped
    before the distortion; a rock in view keeps its outline."""
    cam = cm.stereo_rig().left
    W, H = cam.image_size
    a = math.radians(84.0)
    centre = np.array([math.sin(a), 0.1, math.cos(a)]) * 2.6   # camera frame, in front (z > 0)
    box = centre + np.array([[dx, dy, dz] for dx in (-0.15, 0.15) for dy in (-0.1, 0.1) for dz in (-0.15, 0.15)])
    assert np.all(box[:, 2] > 0.05)
    folded = cam.project_camera(box)
    assert folded[:, 0].min() < 0 and folded[:, 0].max() > W   # unclipped, its outline spans the image
    out = cam.project_outline(box)
    assert out is None or out[:, 0].min() > W   # clipped: nothing of it in the image
    near = np.array([0.0, 0.3, 4.0]) + (box - centre)
    outline = cam.project_outline(near)
    hull = cv2.convexHull(cam.project_camera(near).astype(np.float32)).reshape(-1, 2)
    assert outline is not None and len(outline) == len(hull)
    assert np.allclose(np.sort(outline, axis=0), np.sort(hull, axis=0), atol=0.05)
