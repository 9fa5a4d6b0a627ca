"""The renderer's shortcuts keep its images: terrain tiles kept per head pose, read noise from a
shared bank of normal samples (nkauto.sim.render)."""
from __future__ import annotations

import numpy as np
import pytest

from nkauto import camera as cm
from nkauto.sim import render as sim_render


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(2)
    return sim_render.SceneRenderer(rng.normal(0.0, 0.05, (200, 200)), 0.1, (-10.0, -10.0), [], seed=1)


def _pose(target=(6.0, 1.0, 0.0)):
    ptu, P_h = cm.PTU(), np.array([0.0, 0.0, 1.5])
    return ptu.R_world_scs(*ptu.point_at(P_h, np.array(target))), P_h


def test_tiled_terrain_is_the_windows_own_ray_cast(scene):
    """Tiles give each pixel its own cast: all pixels but some at tile edges are equal, and those
    differ by rounding (OpenCV's vector and scalar paths differ in the last bit, which a grazing
    ray can turn into a few DN; 99.9 % of the pixels are within 0.1 DN)."""
    cam = cm.stereo_rig().cameras["left"]
    R_ws, P_h = _pose()
    scene.forget_terrain()
    for win in [(300, 400, 333, 301), (0, 0, 1024, 1024), (900, 1000, 124, 24), (127, 128, 1, 1)]:
        tiled = scene.terrain(cam, R_ws, P_h, win, 150.0)
        own = scene._background(cam, R_ws, P_h, cam.rays(*win), 150.0)
        assert tiled.shape == own.shape == (win[3], win[2])
        diff = np.abs(tiled - own)
        assert np.mean(diff > 1e-3) < 0.03 and np.median(diff) == 0.0
        assert np.percentile(diff, 99.9) < 0.1          # DN, against 8 DN of read noise


def test_tiles_do_not_depend_on_which_window_cast_them_or_on_an_old_pose(scene):
    cam = cm.stereo_rig().cameras["right"]
    R_ws, P_h = _pose()
    win = (200, 300, 250, 180)
    scene.forget_terrain()
    fresh = scene.terrain(cam, R_ws, P_h, win, 150.0)
    scene.forget_terrain()
    scene.terrain(cam, R_ws, P_h, (150, 250, 90, 70), 150.0)      # a neighbour's tiles first
    assert np.array_equal(scene.terrain(cam, R_ws, P_h, win, 150.0), fresh)
    R2, _ = _pose((6.0, 1.5, 0.0))                                # another pointing: cast afresh
    moved = scene.terrain(cam, R2, P_h, win, 150.0)
    assert not np.array_equal(moved, fresh)
    assert np.array_equal(scene.terrain(cam, R_ws, P_h, win, 150.0), fresh)


def test_banked_read_noise_is_gaussian_of_the_set_sigma_and_seeded():
    img = np.full((300, 320), 150.0, np.float32)
    a = sim_render.expose(img, np.random.default_rng(5), 8.0, 4095.0).astype(float)
    b = sim_render.expose(img, np.random.default_rng(5), 8.0, 4095.0).astype(float)
    c = sim_render.expose(img, np.random.default_rng(6), 8.0, 4095.0).astype(float)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert abs(a.mean() - 150.0) < 0.1 and abs(a.std() - 8.0) < 0.1
    # 3.9 % of normal samples lie beyond 16.5 DN (2.06 sigma): a bank of anything but normals misses it
    assert 0.035 < np.mean(np.abs(a - 150.0) > 16.0) < 0.044


def test_frames_of_one_capture_have_independent_noise_at_each_pixel():
    """The frames of a stacked capture average down as 1 / sqrt(K): no pixel's noise repeats."""
    rng = np.random.default_rng(7)
    img = np.full((120, 130), 400.0, np.float32)
    frames = np.array([sim_render.expose(img, rng, 8.0, 4095.0) for _ in range(16)], float)
    assert abs(frames.mean(axis=0).std() - 8.0 / 4.0) < 0.1
    d = frames - 400.0
    corr = np.corrcoef(d.reshape(16, -1))
    assert np.abs(corr[~np.eye(16, dtype=bool)]).max() < 0.05


@pytest.mark.skipif(sim_render.QUANTISE is None, reason="numba not installed or NKAUTO_NUMBA=0")
def test_compiled_exposure_is_the_numpy_frame():
    """The one-pass kernel gives OpenCV's frame: saturation, rounding at .5, noise of any sigma."""
    from nkauto import jit

    rng = np.random.default_rng(3)
    img = (rng.random((300, 410)) * 4300.0 - 100.0).astype(np.float32)  # below 0 and above full well
    img[0, :8] = [0.5, 1.5, 4094.5, 4095.4, 4095.5, 4096.0, -0.6, 2047.5]
    for sigma in (8.0, 7.3, 0.0):
        compiled = sim_render.expose(img, np.random.default_rng(11), sigma, 4095.0, bloom=False)
        with jit.use_compiled(False):
            plain = sim_render.expose(img, np.random.default_rng(11), sigma, 4095.0, bloom=False)
        assert compiled.dtype == plain.dtype == np.uint16
        diff = np.abs(compiled.astype(int) - plain.astype(int))
        assert diff.max() <= 1 and np.mean(diff == 0) > 0.999, sigma  # 1 DN where OpenCV rounds twice
        assert compiled.max() == 4095 and compiled.min() == 0


def test_rock_outlines_kept_per_head_pose_are_the_fresh_ones():
    """A view's rocks come from outlines kept per head pose: the rocks drawn are those projected
    afresh, for another pointing too, and a rock that leaves the window is not drawn."""
    rng = np.random.default_rng(4)
    rocks = [(np.array([[5.8, 0.6], [6.2, 0.6], [6.2, 1.0], [5.8, 1.0]]) + [dx, dy], 0.1)
             for dx, dy in ((0.0, 0.0), (0.4, 0.6), (-0.8, 0.2))]
    scene = sim_render.SceneRenderer(rng.normal(0.0, 0.02, (200, 200)), 0.1, (-10.0, -10.0), rocks, seed=1)
    rig = cm.stereo_rig()
    for target in ((6.0, 1.0, 0.0), (6.3, 1.6, 0.0)):
        R_ws, P_h = _pose(target)
        for win in [(300, 300, 400, 400), (0, 0, 1024, 1024), (0, 0, 40, 40)]:
            scene.tile_terrain = True
            kept = [scene.view(rig, "left", R_ws, P_h, win) for _ in range(2)][1]
            scene.tile_terrain = False
            fresh = scene.view(rig, "left", R_ws, P_h, win)
            assert len(kept.rocks) == len(fresh.rocks)
            for (d1, o1, t1), (d2, o2, t2) in zip(kept.rocks, fresh.rocks, strict=True):
                assert d1 == d2 and np.array_equal(o1, o2) and np.array_equal(t1, t2)
    scene.tile_terrain = True
    assert len(scene.view(rig, "left", *_pose(), (300, 300, 400, 400)).rocks) == 3
    assert scene.view(rig, "left", *_pose(), (0, 0, 40, 40)).rocks == []


@pytest.mark.skipif(sim_render.SPOT is None, reason="numba not installed or NKAUTO_NUMBA=0")
def test_a_spot_exposed_on_the_image_as_drawn_is_the_frame_of_the_image_with_the_spot():
    """expose(image, spot=...) (the spot's pixels worked out again, no copy) gives the frame of
    the image with the spot added: a spot inside, one cut by the window's edge, a saturating one
    (blooming), and one outside the window; the image as drawn is not written."""
    rng = np.random.default_rng(8)
    img = (rng.random((120, 150)) * 2000.0 + 800.0).astype(np.float32)
    drawn = img.copy()
    for u, v, energy in ((40.3, 60.7, 5e4), (1.2, 118.4, 8e4), (75.0, 50.0, 4e6), (400.0, 20.0, 5e4)):
        spot = sim_render.spot_patch(u, v, energy, 1.3, (0, 0), img.shape)
        whole = img.copy()
        sim_render.add_spot(whole, u, v, energy, 1.3)
        got = sim_render.expose(img, np.random.default_rng(3), 8.0, 4095.0, spot=spot)
        want = sim_render.expose(whole, np.random.default_rng(3), 8.0, 4095.0)
        assert np.array_equal(got, want), (u, v, energy)
        assert np.array_equal(img, drawn)
    assert spot is None   # the last one is outside


@pytest.mark.skipif(sim_render.BLEND is None, reason="numba not installed or NKAUTO_NUMBA=0")
def test_compiled_polygon_blend_is_the_numpy_blend():
    """The one-pass blend of an anti-aliased polygon gives the numpy code's pixels, bit for bit:
    a Python-float value (float32 arithmetic), a numpy float64 one (float64 product) and a
    float32 one, polygons inside, cut by the window and outside it, painted over each other."""
    from nkauto import jit

    rng = np.random.default_rng(12)
    base = (rng.random((90, 120)) * 3000.0).astype(np.float32)
    polys = np.array([[[10.3, 5.2], [70.9, 12.4], [64.1, 80.6], [3.7, 60.2]],
                      [[-20.5, -8.1], [40.2, 3.3], [35.0, 44.4], [-15.1, 30.9]],
                      [[100.2, 60.7], [150.4, 70.1], [140.9, 120.3], [98.8, 99.9]],
                      [[300.0, 300.0], [310.0, 300.0], [310.0, 310.0], [300.0, 310.0]]])
    for values in ([1234.567, 77.7, 3001.2, 5.0],
                   [np.float64(1234.567), np.float64(0.1), np.float64(2999.9), np.float64(8.0)],
                   [np.float32(1234.567), np.float32(0.1), np.float32(2999.9), np.float32(8.0)]):
        compiled = base.copy()
        sim_render.SceneRenderer._fill_all(compiled, polys + (4.0, 2.0), values, (4, 2, 120, 90))
        with jit.use_compiled(False):
            plain = base.copy()
            for poly, value in zip(polys, values, strict=True):
                sim_render.SceneRenderer._fill(plain, poly + (4.0, 2.0), value, (4, 2, 120, 90))
        assert np.array_equal(compiled, plain), type(values[0])
        assert np.mean(compiled != base) > 0.3       # the polygons were painted
    undefined = polys[:2].copy()
    undefined[0, 1, 0] = np.nan                      # a vertex that is not a number: that polygon is skipped
    painted = base.copy()
    sim_render.SceneRenderer._fill_all(painted, undefined, [500.0, 600.0], (0, 0, 120, 90))
    alone = base.copy()
    sim_render.SceneRenderer._fill(alone, polys[1], 600.0, (0, 0, 120, 90))
    assert np.array_equal(painted, alone)


def test_a_driving_capture_is_drawn_as_each_exposure_alone():
    """render_exposures shares the rover's shape between the cameras of an exposure: each frame
    is the one its exposure gives when rendered on its own (the same rover, LEDs and noise
    draw), for a rover that moves and turns between exposures, with kernels on and off."""
    from nkauto import jit
    from nkauto.camera.body import RoverBody

    rig = cm.stereo_rig()
    rng = np.random.default_rng(9)
    scene = sim_render.SceneRenderer(rng.normal(0.0, 0.02, (200, 200)), 0.1, (-10.0, -10.0), [], seed=1)
    R_ws, P_h = _pose((2.5, 0.4, 0.0))
    bodies = [RoverBody(2.5 + 0.01 * k, 0.4, 0.0, 0.02, -0.03, 0.3 + 0.05 * k) for k in range(4)]
    leds = [(), (0,), (1,), (2, 3)]
    exposures = [sim_render.Exposure(on, b, 0.07 * k) for k, (on, b) in enumerate(zip(leds, bodies, strict=True))]
    windows = {"left": (350, 350, 320, 300), "right": (250, 350, 320, 300)}
    for on in (True, False):
        with jit.use_compiled(on):
            together = sim_render.render_exposures(scene, rig, R_ws, P_h, exposures, np.random.default_rng(4),
                                                   windows=windows)
            noise = np.random.default_rng(4)
            alone = [f for ex in exposures
                     for f in sim_render.render_exposures(scene, rig, R_ws, P_h, [ex], noise, windows=windows)]
        assert [(f.camera, f.leds_on) for f in together] == [(f.camera, f.leds_on) for f in alone]
        assert all(np.array_equal(a.image, b.image) for a, b in zip(together, alone, strict=True))
        for cam in (0, 1):   # LED 0 lit in the second exposure, in both cameras' windows
            assert (together[2 + cam].image.astype(float) - together[cam].image.astype(float)).max() > 200.0
