"""Passive-feature pose search (nkauto_vision.passive_search, silhouette): from a prediction
0.3 m / 20 deg off to a fix with an honest covariance, or a refusal; the chamfer refinement it
replaced stays reachable with search=False."""
from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from nkauto import camera as cm
from nkauto import jit
from nkauto.camera.frame import Frame
from nkauto.sim import render as sim_render
from nkauto_vision import bench as V
from nkauto_vision import silhouette as sil
from nkauto_vision.passive import PassiveFeaturePerception, prediction_windows


@pytest.fixture(scope="module")
def setup():
    return V.passive_scene(0), cm.with_noise(cm.stereo_rig(), 8.0), cm.default_markers(), PassiveFeaturePerception()


def _localise(pf, sc, frames, rig, markers, **kw):
    return pf.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity, R_ws=sc.R_ws, P_h=sc.P_h, **kw)


def _yaw_err_deg(sc, loc) -> float:
    return sc.errors(loc.pose.R, loc.pose.p)[1]


def _model_views(setup, range_m: float, seed: int, offset):
    """A passive trial at ``range_m``: the attitude, a pose ``offset`` from the truth, the model
    points and both cameras' full-resolution views around the rover."""
    scene, rig, _, _ = setup
    sc, frames = V.passive_trial(cm, scene, rig, range_m, np.random.default_rng(seed))
    att = sil.Attitude(sc.gravity["up_scs"], sc.gravity["roll"], sc.gravity["pitch"])
    th = att.theta_of(sc.R_true, sc.p_true) + np.array(offset)
    P = sil.box_points()
    views = []
    for f in frames:
        L = sil.make_level(f.image, f.origin, (f.origin[0], f.origin[1], f.image.shape[1], f.image.shape[0]), 1)
        uv = L.to_level(sil.project_corners(att, rig.cameras[f.camera], th, P)[0])
        views.append(sil.window_view(f.camera, rig.cameras[f.camera], L, (*(uv.min(axis=0) - 5), *(uv.max(axis=0) + 5)),
                                     8.0))
    return att, th, P, views


def test_silhouette_model_jacobian_matches_finite_differences(setup):
    """The analytic derivatives of the photometric model (coverage ramps, painter's composite,
    variable projection, log-likelihood weights) are those of its cost."""
    att, th, P, views = _model_views(setup, 10.0, 1, [0.02, 0.001, -0.002, 0.003, 0.002, 0.02])
    for omega in (1.0, 2.0):
        model = sil.StereoModel(att, views, P, th, 0.7, omega, inner=0.5)
        g = model.evaluate(th)["g"]
        num = np.zeros(6)
        for k in range(6):  # (the ramps are float32: steps well above its resolution)
            a, b = th.copy(), th.copy()
            a[k] += 1e-4
            b[k] -= 1e-4
            num[k] = (model.evaluate(a, False)["cost"] - model.evaluate(b, False)["cost"]) / 2e-4
        assert np.allclose(g, num, rtol=3e-2, atol=2e-2 * np.abs(num).max()), (g, num)


@pytest.mark.skipif(not jit.AVAILABLE, reason="numba is not installed (or NKAUTO_NUMBA=0)")
@pytest.mark.parametrize("free, inner, one_face_less", [((0, 1, 2, 3, 4, 5), 0.5, False),
                                                        ((0, 3, 4, 5), 1.0, True)])
def test_the_compiled_model_is_the_numpy_model(setup, free, inner, one_face_less):
    """The numba kernels of StereoModel.evaluate give the numpy code's cost, residuals and
    intensities exactly and its derivatives to rounding: all parameters or some held, weighted or
    not, and views with different face counts (padding faces)."""
    att, th, P, views = _model_views(setup, 8.0, 2, [0.03, 0.002, -0.001, 0.004, -0.003, 0.01])
    faces = None
    if one_face_less:
        R0 = att.R(th)
        faces = [sil.visible_faces(att, v.cam, th, P, v.cam.project(sil.pose_points(att, th[None], P))[0], R=R0)
                 for v in views]
        faces[1] = faces[1][1:]
    model = sil.StereoModel(att, views, P, th, 0.7, 1.5, inner=inner, free=free, faces=faces)
    assert not model.fmask.all() if one_face_less else model.fmask.all()
    for t in (th, th + 0.002):
        for want_jac in (True, False):
            fast = model.evaluate(t, want_jac)
            with jit.use_compiled(False):
                assert not jit.enabled()
                ref = model.evaluate(t, want_jac)
            assert fast["cost"] == ref["cost"]
            assert np.array_equal(fast["res"], ref["res"]) and np.array_equal(fast["coef"], ref["coef"])
            if want_jac:
                scale = np.abs(ref["H"]).max()
                assert np.allclose(fast["H"], ref["H"], rtol=1e-9, atol=1e-11 * scale)
                assert np.allclose(fast["g"], ref["g"], rtol=1e-7, atol=1e-9 * np.abs(ref["g"]).max())
                assert np.abs(ref["H"]).max() > 0 and np.abs(ref["g"]).max() > 0


def test_a_model_on_band_views_reuses_their_geometry_and_builds_the_same(setup):
    """band_view's pixels carry the model's geometry at the pose they were cut around; a model
    built there takes its faces' projection and its terrain mask from it instead of working them
    out again: the same faces, textures and cost as a model on the same pixels without it, and
    the compiled terrain mask is numpy's (and a geometry of another pose is not used)."""
    import dataclasses

    from nkauto_vision import passive_search as ps

    att, th, P, views = _model_views(setup, 8.0, 2, [0.03, 0.002, -0.001, 0.004, -0.003, 0.01])
    X3 = sil.pose_points(att, th[None], P)
    band = [ps.band_view(v.name, v.cam, v.level, att, th, P, 3.0, 8.0, v.level.img, 400, X3) for v in views]
    assert all(b is not None and b.geo is not None and b.geo_at == th.tobytes() for b in band)
    bare = [dataclasses.replace(b, geo=None, geo_at=b"") for b in band]
    moved = [dataclasses.replace(b, geo_at=(th + 1e-9).tobytes()) for b in band]
    ref = sil.StereoModel(att, bare, P, th, 0.7, 1.5, inner=0.5)
    for vs in (band, moved):
        for on in (True, False):
            with jit.use_compiled(on):
                m = sil.StereoModel(att, vs, P, th, 0.7, 1.5, inner=0.5)
                assert m.faces == ref.faces and m.textures == ref.textures
                assert m.evaluate(th, False)["cost"] == ref.evaluate(th, False)["cost"]
    assert any(len(f) > 1 for f in ref.faces) and all(t > 0 for t in ref.textures)


@pytest.mark.skipif(not jit.AVAILABLE, reason="numba is not installed (or NKAUTO_NUMBA=0)")
def test_the_compiled_terrain_mask_is_numpys():
    """silhouette_kernels.outside against coverage(): the same pixels, on random quads, on pixels
    exactly at a ramp's ends, with a NaN line."""
    from nkauto_vision import silhouette_kernels as kern

    rng = np.random.default_rng(8)
    xs, ys = np.meshgrid(np.arange(0.0, 40.0, 0.5), np.arange(0.0, 30.0, 0.5))
    X = np.column_stack([xs.ravel(), ys.ravel()])
    for trial in range(12):
        nf = int(rng.integers(1, 4))
        lines = rng.normal(0.0, 1.0, (nf, 4, 3))
        lines[..., 2] = rng.uniform(-30, 30, (nf, 4))
        if trial % 3 == 1:
            lines = np.round(lines * 2) / 2   # ramps ending exactly on pixels
        if trial % 3 == 2:
            lines[0, 1, 0] = np.nan
        geo = sil.FaceGeometry(list(range(nf)), lines)
        want = sil.coverage(geo, X, 0.0)[0].sum(axis=0) < 0.01
        got = kern.OUTSIDE(X, lines)
        assert got.dtype == bool and np.array_equal(got, want), trial


@pytest.mark.skipif(not jit.AVAILABLE, reason="numba is not installed (or NKAUTO_NUMBA=0)")
def test_the_compiled_pixel_selection_is_the_numpy_one():
    """The passive search's pixel selection (near a model edge; inside a rock's outline) picks the
    same pixels compiled and in numpy: on edges and corners exactly, with NaN lines, several
    (overlapping, far, degenerate) outlines and pixels at NaN."""
    from nkauto_vision import passive_search as ps

    rng = np.random.default_rng(5)
    xs, ys = np.meshgrid(np.arange(0.0, 60.0), np.arange(0.0, 50.0))
    X = np.column_stack([xs.ravel(), ys.ravel()])
    for trial in range(20):
        nf = int(rng.integers(1, 4))
        ang = np.sort(rng.uniform(0, 2 * np.pi, (nf, 4)), axis=1)
        radius = rng.uniform(5, 12, (nf, 1, 1))
        corners = rng.uniform(15, 40, (nf, 1, 2)) + radius * np.stack([np.cos(ang), np.sin(ang)], -1)
        nxt = np.roll(corners, -1, axis=1)
        normal = np.stack([-(nxt - corners)[..., 1], (nxt - corners)[..., 0]], -1)   # inward (counter-clockwise)
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        lines = np.concatenate([normal, -(normal * corners).sum(-1, keepdims=True)], axis=-1)   # (nf, 4, 3)
        if trial % 5 == 4:
            lines[0, 2] = np.nan   # a degenerate face
        if trial % 5 == 3:
            lines = np.round(lines * 4) / 4   # distances landing exactly on the margin
        margin = float(rng.choice([1.5, 2.0, 3.0]))
        fast = ps._near_edges(X, lines, margin)
        with jit.use_compiled(False):
            ref = ps._near_edges(X, lines, margin)
        assert fast.dtype == ref.dtype == bool and np.array_equal(fast, ref), trial
        assert 0 < ref.sum() < len(X) or trial % 5 == 4
        c = rng.uniform(10, 50, 2)
        poly = np.round(c + rng.uniform(3, 15) * np.column_stack([np.cos(np.sort(ang[0])), np.sin(np.sort(ang[0]))]))
        tri = np.round(rng.uniform(0, 60, (3, 2)))
        polys = [poly, tri, poly + 200.0] + ([np.array([[5.0, 5.0], [np.nan, 9.0], [9.0, 5.0]])] if trial % 2 else [])
        pts = X.copy()
        pts[::97] = np.nan   # points without a position are inside nothing
        for shapes in ([poly], polys):
            fast_in = ps._inside_any(pts, shapes)
            with jit.use_compiled(False):
                ref_in = ps._inside_any(pts, shapes)
            assert fast_in.dtype == ref_in.dtype == bool and np.array_equal(fast_in, ref_in), trial
            assert ref_in.any() or trial % 5 == 4


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_search_from_a_prediction_03m_20deg_off_converges_at_10m(setup, seed):
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(seed)
    sc, frames = V.passive_trial(cm, scene, rig, 10.0, rng, (0.3, 20.0))
    loc = _localise(pf, sc, frames, rig, markers)
    assert loc.ok, loc.status
    pos, yaw = sc.errors(loc.pose.R, loc.pose.p)
    assert pos < 0.03 and yaw < 3.0, (pos, yaw)
    assert loc.world_cov is not None and np.all(np.linalg.eigvalsh(loc.world_cov) > 0)
    assert abs(V._wrap(loc.world[2] - sc.body.yaw)) < math.radians(3.0)


@pytest.mark.slow
def test_search_converges_at_20m(setup):
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(7)
    for _ in range(3):
        sc, frames = V.passive_trial(cm, scene, rig, 20.0, rng, (0.3, 20.0))
        loc = _localise(pf, sc, frames, rig, markers)
        assert loc.ok, loc.status
        pos, yaw = sc.errors(loc.pose.R, loc.pose.p)
        assert pos < 0.15 and yaw < 5.0, (pos, yaw)


def test_refuses_when_the_rover_is_not_in_the_images(setup):
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(2)
    sc, frames = V.passive_trial(cm, scene, rig, 10.0, rng, (0.3, 20.0))
    ph = rig.photometry
    empty = []
    for f in frames:  # the same windows, terrain only
        h, w = f.image.shape
        img = scene.render_scene(rig, f.camera, sc.R_ws, sc.P_h, None, (f.origin[0], f.origin[1], w, h))
        empty.append(Frame(f.camera, (), sim_render.expose(img, rng, ph.noise_dn, ph.saturation_dn), f.origin))
    loc = _localise(pf, sc, empty, rig, markers)
    assert not loc.ok
    assert loc.status.startswith(("rover not found", "implausible", "ambiguous")), loc.status


def test_refuses_a_hopeless_prediction(setup):
    """A prediction 1.5 m off (five times what the search assumes): the rover is outside the
    searched region, so no pose rather than a wrong one."""
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(6)
    sc, _ = V.passive_trial(cm, scene, rig, 10.0, rng, (1.5, 20.0))
    wins = {c: (0, 0, *rig.image_size) for c in ("left", "right")}
    frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, windows=wins, n_leds=0)
    loc = _localise(pf, sc, frames, rig, markers)
    if loc.ok:  # only acceptable if it did find the rover after all
        assert sc.errors(loc.pose.R, loc.pose.p)[0] < 0.05
    else:
        assert loc.status.startswith(("rover not found", "implausible", "ambiguous")), loc.status
    assert not pf.localise(frames, rig, markers, gravity=sc.gravity).ok  # no prediction: a clear status


def test_covariance_scale_is_honest(setup):
    """Position errors against the reported covariance: the normalised squared error (NEES,
    3 dof, median 2.37 if honest) within a factor ~3, per trial never absurdly large."""
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(11)
    nees, yaw_n = [], []
    for _ in range(8):
        sc, frames = V.passive_trial(cm, scene, rig, 10.0, rng, (0.3, 20.0))
        loc = _localise(pf, sc, frames, rig, markers)
        if not loc.ok:
            continue
        e = loc.pose.p - sc.p_true
        nees.append(float(e @ np.linalg.solve(loc.pose.cov[3:6, 3:6], e)))
        yaw_n.append(abs(V._wrap(loc.world[2] - sc.body.yaw)) / math.sqrt(loc.world_cov[2, 2]))
    assert len(nees) >= 6
    assert 0.7 < float(np.median(nees)) < 8.0, nees
    assert 0.2 < float(np.median(yaw_n)) < 2.5, yaw_n


def test_the_half_turn_alternative_is_not_chosen(setup):
    """The box is symmetric under a half turn: the search keeps to the prediction's yaw +- 30 deg,
    so with a prediction 20 deg off it never answers truth + 180 deg. The same rover turned by a
    half turn (and so reading -roll, -pitch on its inclinometer) gives the same image: with that
    prediction the search answers truth + 180 deg; the prediction resolves the ambiguity."""
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(8)
    sc, frames = V.passive_trial(cm, scene, rig, 10.0, rng, (0.3, 20.0))
    loc = _localise(pf, sc, frames, rig, markers)
    assert loc.ok, loc.status
    assert _yaw_err_deg(sc, loc) < 3.0
    g = sc.gravity
    flipped_g = {"up_scs": g["up_scs"], "roll": -g["roll"], "pitch": -g["pitch"]}
    att = sil.Attitude(g["up_scs"], -g["roll"], -g["pitch"])
    R0, p0 = cm.vector_to_pose(sc.v_pred)
    th = att.theta_of(R0 @ cm.rot_z(math.pi), p0)
    flipped = pf.localise(frames, rig, markers, v_pred=att.vector(th), gravity=flipped_g)
    assert flipped.ok, flipped.status
    assert abs(_yaw_err_deg(sc, flipped) - 180.0) < 3.0
    assert np.linalg.norm(flipped.pose.p - loc.pose.p) < 0.01


def test_search_false_is_the_chamfer_refinement(setup):
    scene, rig, markers, _ = setup
    rng = np.random.default_rng(9)
    sc, frames = V.passive_trial(cm, scene, rig, 5.0, rng, (0.005, 0.5))
    old = PassiveFeaturePerception(search=False)
    loc = _localise(old, sc, frames, rig, markers)
    assert loc.pose is not None and "edge_inliers" in loc.pose.info


def test_prediction_windows_hold_the_rover(setup):
    scene, rig, markers, _ = setup
    rng = np.random.default_rng(10)
    for d in (3.0, 20.0):
        sc = V._Scenario(cm, scene, rig, d, rng, pred_offset_m=0.3, pred_offset_deg=20.0)
        wins = prediction_windows(rig, sc.v_pred, sc.gravity)
        for c, cam in rig.cameras.items():
            uv = cam.project(sil.box_points()[:8] @ sc.R_true.T + sc.p_true)
            x0, y0, w, h = wins[c]
            assert np.all((uv[:, 0] >= x0) & (uv[:, 0] <= x0 + w) & (uv[:, 1] >= y0) & (uv[:, 1] <= y0 + h))


def test_bench_table_of_the_search(setup, capsys):
    args = argparse.Namespace(seed=0, trials=1, passive_trials=1, passive_distances="10", prediction_error="0.3,20",
                              passive_baseline=False)
    V._bench_passive_search(args, cm, cm.stereo_rig(), cm.default_markers())
    out = capsys.readouterr().out
    assert "(e) passive search" in out and "NEES" in out


def test_the_predictions_prior_holds_the_yaw_the_images_leave_loose(setup):
    """A prediction 4 deg off in yaw: without a prior the search finds the true yaw; with a
    (deliberately far too confident) prior it stays near the prediction. A search that ignored
    the prior in its fits would return the same yaw both times."""
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(3)
    sc, frames = V.passive_trial(cm, scene, rig, 10.0, rng, (0.01, 4.0))
    free = _localise(pf, sc, frames, rig, markers)
    held = _localise(pf, sc, frames, rig, markers, prior=(0.01, 0.05))
    assert free.ok and held.ok, (free.status, held.status)
    assert _yaw_err_deg(sc, free) < 1.5
    assert _yaw_err_deg(sc, held) > 3.0    # pulled to the prediction, 4 deg off


def _tracking_trial(scene, rig, d, rng, off_m, off_deg):
    sc = V._Scenario(cm, scene, rig, d, rng, pred_offset_m=off_m, pred_offset_deg=off_deg)
    wins = prediction_windows(rig, sc.v_pred, sc.gravity, pred_error_m=0.3, pred_error_deg=20.0)
    return sc, sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, windows=wins, n_leds=0)


def test_tracking_from_a_close_prediction_is_as_accurate_as_the_search(setup):
    """From 3 cm / 3 deg off (a fix and 25 mm of dead reckoning) the tracked refinement is kept
    and lands within a few millimetres of where the full search does, on the same frames."""
    from nkauto_vision.localiser import passive_prior, passive_track_bound

    scene, rig, markers, pf = setup
    search = {"gate_m": 0.0325, "heading_span_deg": 12.0}
    prior, track = passive_prior(search), passive_track_bound(search)
    rng = np.random.default_rng(21)
    kept = 0
    for _ in range(4):
        sc, frames = _tracking_trial(scene, rig, 10.0, rng, 0.03, 3.0)
        full = _localise(pf, sc, frames, rig, markers, prior=prior)
        trk = _localise(pf, sc, frames, rig, markers, prior=prior, track=track)
        assert full.ok and trk.ok, (full.status, trk.status)
        kept += bool(trk.pose.info.get("tracked"))
        assert sc.errors(trk.pose.R, trk.pose.p)[0] < 0.03
        assert np.linalg.norm(np.asarray(trk.pose.p) - np.asarray(full.pose.p)) < 0.015
    assert kept >= 3


def test_a_tracked_fit_that_strays_falls_back_to_the_full_search(setup):
    """A prediction 15 cm / 10 deg off, worse than the bound says: the tracked fit is not kept
    (it would have to move further than the bound), and the outcome is the full search's own."""
    scene, rig, markers, pf = setup
    rng = np.random.default_rng(22)
    for _ in range(2):
        sc, frames = _tracking_trial(scene, rig, 10.0, rng, 0.15, 10.0)
        full = _localise(pf, sc, frames, rig, markers, prior=(0.02, 6.0))
        trk = _localise(pf, sc, frames, rig, markers, prior=(0.02, 6.0), track=(0.05, 6.0))
        assert not trk.pose.info.get("tracked") and trk.pose.info.get("track_failed")
        assert trk.status == full.status
        assert np.allclose(trk.pose.p, full.pose.p, atol=1e-9)


def test_the_texture_median_is_numpys():
    """silhouette._median (np.partition on the middle order statistics) gives np.median's value,
    ties, both parities and NaN included."""
    rng = np.random.default_rng(4)
    for n in [*range(1, 30), 999, 1000]:
        for trial in range(8):
            a = rng.normal(0.0, 5.0, n)
            if trial % 3 == 0:
                a = np.round(a)
            if trial % 4 == 3 and n > 2:
                a[rng.integers(n)] = np.nan
            want, got = float(np.median(a)), sil._median(a)
            assert got == want or (np.isnan(got) and np.isnan(want)), (n, trial)
