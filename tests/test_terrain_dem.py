"""The seed's regular-grid DEM (vertical lines and their shadows) on a rendered view, the mesh,
the terrain models in the plugin registry and the ``nkauto terrain`` command's bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from nkauto import jit
from nkauto.api import Build
from nkauto.camera import PTU, stereo_rig
from nkauto.sim.panorama import acquire_panorama, panorama_terrain
from nkauto.terrain.mesh import dem_mesh, write_mesh
from nkauto_terrain.bench import stereo_region, truth_on_grid
from nkauto_terrain.models import SeedTerrainModel, TerrainOptions, fill_gaps

ROCK = (2.45, 0.0, 0.15, 0.45)  # x, y, radius, height: a tall rock 2.45 m in front of the head
BEHIND = (3.0, 0.0)             # in its shadow as seen from the head
FRONT = (2.1, 0.0)


@pytest.fixture(scope="module")
def scene():
    h, res, org = panorama_terrain("relief", seed=2, size_m=8.0, resolution_m=0.02)
    h = h * 0.5
    n = h.shape[0]
    xs = org[0] + res * np.arange(n)
    X, Y = np.meshgrid(xs, xs)
    cx, cy, r, top = ROCK
    q = 1.0 - ((X - cx) ** 2 + (Y - cy) ** 2) / r ** 2
    h = (h + top * np.sqrt(np.clip(q, 0.0, None))).astype(np.float32)
    rig = stereo_rig(f_px=625.0, image_size=(256, 256))
    pano = acquire_panorama(h, res, org, rings=1, segments=1, pan_start_deg=0.0, tilt_deg=(-28.0,),
                            rig_true=rig, ptu_true=PTU(), rig_nominal=rig, angle_jitter_deg=0.0,
                            image_size=(256, 256), f_px=625.0, seed=1)
    model = SeedTerrainModel(TerrainOptions(match_width=256))
    res_dem = model.build(pano, rig, PTU(), 0.02, extent=(1.8, -0.7, 3.95, 0.7))
    return pano, res_dem


def _at(dem, x, y):
    j, i = dem.cell(x, y)
    return dem.heights[j, i]


def test_vertical_line_dem_is_accurate_and_leaves_the_rock_shadow_unseen(scene):
    pano, res = scene
    dem = res.dem
    T = truth_on_grid(pano.truth, dem.shape, dem.origin, dem.resolution)
    seen = np.isfinite(dem.heights)
    region = stereo_region([v.pair for v in res.views], T, dem.origin, dem.resolution)
    assert seen[region].mean() > 0.4 and seen[~region].mean() < 0.02  # the rock's shadow is much of it
    err = dem.heights[seen] - T[seen]
    assert np.sqrt(np.mean(err ** 2)) < 0.02
    assert np.median(np.abs(err)) < 0.006
    # in front of the rock: seen and right; behind it (hidden from the head): unseen
    assert abs(_at(dem, *FRONT) - T[dem.cell(*FRONT)]) < 0.02
    assert math.isnan(_at(dem, *BEHIND))
    jb, ib = dem.cell(*BEHIND)
    assert np.isnan(dem.heights[jb - 2:jb + 3, ib - 2:ib + 3]).mean() > 0.8
    # the rock is a rock: its seen cells stand high and true (none is taken for the ground behind)
    gx, gy = np.meshgrid(dem.origin[0] + dem.resolution * np.arange(dem.shape[1]),
                         dem.origin[1] + dem.resolution * np.arange(dem.shape[0]))
    rock = np.hypot(gx - ROCK[0], gy - ROCK[1]) < ROCK[2] * 0.9
    on = rock & seen
    assert on.sum() >= 5 and (dem.heights[on] > T[dem.cell(*FRONT)] + 0.15).mean() > 0.8
    assert np.median(np.abs(dem.heights[on] - T[on])) < 0.035  # (steep walls: a cell spans 20 cm of height)
    assert res.unseen.shape == dem.shape and (res.unseen == ~seen).all()


def test_any_resolution_gives_the_same_surface(scene):
    pano, res = scene
    coarse = SeedTerrainModel(TerrainOptions(match_width=256)).build(
        pano, pano.rig, PTU(), 0.05, extent=(1.8, -0.7, 3.95, 0.7))
    dem = coarse.dem
    T = truth_on_grid(pano.truth, dem.shape, dem.origin, dem.resolution)
    seen = np.isfinite(dem.heights)
    assert dem.resolution == 0.05 and seen.mean() > 0.3
    assert np.median(np.abs(dem.heights[seen] - T[seen])) < 0.008


@pytest.mark.skipif(not jit.AVAILABLE, reason="numba is not installed (or NKAUTO_NUMBA=0)")
def test_the_compiled_line_sampler_gives_the_numpy_heights(scene):
    """dem_kernel (each line walked from the top, stopping at the first crossing) against the numpy
    sampler (every sample of every near view, then the first crossing): the same heights, bit for
    bit, and the same unseen cells, on the scene's view and on two views, one of them with a
    disparity map cut short and holes (samples taken from the other view)."""
    from nkauto_terrain.models import DEMOptions, StereoView, vertical_line_dem

    _, res = scene
    v = res.views[0]
    holed = v.disp_left.copy()
    holed[:, 150:] = np.nan
    holed[40:60, 30:90] = np.nan
    cut = StereoView(v.pair, holed[:200], v.disp_right[:200], "cut")  # another size: padded
    opts = DEMOptions(resolution_m=0.03, extent=(1.8, -0.7, 3.95, 0.7))
    for views in ([v], [cut, v]):
        got, _, _ = vertical_line_dem(views, opts)
        with jit.use_compiled(False):
            want, _, _ = vertical_line_dem(views, opts)
        assert np.isfinite(want).mean() > 0.2
        assert np.array_equal(got, want, equal_nan=True)


def test_fill_gaps_bridges_short_holes_but_not_depth_edges():
    d = np.array([[1, np.nan, np.nan, 1.6, 5, np.nan, np.nan, 9, 9] + [np.nan] * 8 + [9]], np.float32)
    f = fill_gaps(d, 6)
    assert np.allclose(f[0, 1:3], [1.2, 1.4], atol=1e-5)
    assert np.isnan(f[0, 5:7]).all()  # 5 -> 9 is a depth edge: an occlusion stays a hole
    assert np.isnan(f[0, 9:17]).all()  # too long


def test_mesh_triangulates_seen_cells_and_writes_ply_and_obj(tmp_path):
    h = np.zeros((4, 5))
    h[1, 2] = np.nan
    verts, faces, cells = dem_mesh(h, (0.0, 0.0), 0.1)
    assert len(verts) == 19
    # 12 blocks: 8 full (2 triangles), 4 with one corner missing (1 triangle)
    assert len(faces) == 8 * 2 + 4
    assert np.isfinite(h[cells[:, 0], cells[:, 1]]).all() and faces.max() < len(verts)  # no vertex at the hole
    nv, nf = write_mesh(tmp_path / "m.ply", h, (0.0, 0.0), 0.1, texture=np.random.default_rng(0).random(h.shape))
    head = (tmp_path / "m.ply").read_bytes().split(b"end_header\n")[0].decode()
    assert "element vertex 19" in head and "element face 20" in head and (nv, nf) == (19, 20)
    write_mesh(tmp_path / "m.obj", h, (0.0, 0.0), 0.1)
    obj = (tmp_path / "m.obj").read_text()
    assert obj.count("\nv ") == 19 and obj.count("\nf ") == 20 and "mtllib m.mtl" in obj
    assert (tmp_path / "m.png").is_file() and (tmp_path / "m.mtl").is_file()


def test_registry_lists_the_terrain_models():
    from nkauto.host.host import create_host

    host = create_host()
    reg = host.registry("terrain model")
    assert {"seed_ncc_dp", "sgbm"} <= set(reg.names()), host.load_errors
    assert reg.get("seed_ncc_dp").plugin == "terrain"
    model = reg.make("seed_ncc_dp", Build("seed_ncc_dp", {"window": [13, 3], "jump_px": 2.0}))
    assert model.options.match.window == (13, 3) and model.options.dem.jump_px == 2.0


def _nkauto(capsys, *args):
    from nkauto.cli import main

    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("args", [
    ["terrain", "/no/such/panorama", "-o", "DEM.yaml"],
    ["terrain", ".", "-o", "DEM.yaml", "--resolution", "-1"],
    ["terrain", ".", "-o", "DEM.txt"],
    ["terrain", ".", "-o", "DEM.yaml", "--method", "nope"],
    ["terrain", ".", "-o", "DEM.yaml", "--option", "window"],
])
def test_cli_bad_input_is_one_line_and_exit_2(args, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, err = _nkauto(capsys, *args)
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "DEM.yaml").exists()


def test_cli_builds_dem_mesh_and_rog(scene, tmp_path, capsys):
    from nkauto.camera.panorama import save_panorama
    from nkauto.terrain.dem import load_dem

    pano, _ = scene
    save_panorama(pano, tmp_path / "pano")
    rc, out, err = _nkauto(capsys, "terrain", str(tmp_path / "pano"), "--resolution", "0.04",
                           "-o", str(tmp_path / "out" / "DEM.yaml"),
                           "--extent", "1.8,-0.7,3.95,0.7", "--mesh", str(tmp_path / "out" / "t.ply"),
                           "--rog", str(tmp_path / "out" / "rog.png"), "--option", "match_width=256")
    assert rc == 0, err
    assert "NOMINAL" in err  # no calibration.yaml: it says so
    assert "DEM.yaml" in out and "t.ply" in out
    dem = load_dem(tmp_path / "out" / "DEM.yaml")
    assert dem.resolution == 0.04 and np.isnan(dem.heights).any() and np.isfinite(dem.heights).mean() > 0.4
    assert (tmp_path / "out" / "t.ply").is_file() and (tmp_path / "out" / "rog.yaml").is_file()


@pytest.mark.slow
def test_two_views_are_fused_and_a_line_can_span_both():
    """Two rings of one segment: the fused DEM has (about) every cell either view gives alone,
    plus cells near the ring boundary whose vertical line is only whole across the two views."""
    from nkauto_terrain.models import DEMOptions, vertical_line_dem

    h, res, org = panorama_terrain("relief", seed=2, size_m=10.0, resolution_m=0.02)
    rig = stereo_rig(f_px=625.0, image_size=(256, 256))
    pano = acquire_panorama(h, res, org, rings=2, segments=1, pan_start_deg=0.0, tilt_deg=(-30.0, -20.0),
                            rig_true=rig, ptu_true=PTU(), rig_nominal=rig, angle_jitter_deg=0.0,
                            image_size=(256, 256), f_px=625.0, seed=1)
    ext = (1.5, -1.0, 5.0, 1.0)
    built = SeedTerrainModel(TerrainOptions(match_width=256)).build(pano, rig, PTU(), 0.02, extent=ext)
    o = DEMOptions(resolution_m=0.02, extent=ext, z_range=built.info["z_range"])
    both = np.isfinite(vertical_line_dem(built.views, o)[0])
    a = np.isfinite(vertical_line_dem(built.views[:1], o)[0])
    b = np.isfinite(vertical_line_dem(built.views[1:], o)[0])
    assert a.sum() > 3000 and b.sum() > 3000 and (a & b).sum() > 1000  # the rings overlap
    assert (both & (a | b)).sum() >= 0.99 * (a | b).sum()
    assert (both & ~a & ~b).sum() > 0
    T = truth_on_grid(pano.truth, both.shape, (ext[0], ext[1]), 0.02)
    H = built.dem.heights
    m = np.isfinite(H) & np.isfinite(T)
    assert np.sqrt(np.mean((H[m] - T[m]) ** 2)) < 0.01
