"""The panorama: acquisition geometry, the PANORAMA_DIR format and its errors, calibration files."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from nkauto.camera.panorama import (
    camera_pose_world,
    load_calibration,
    load_panorama,
    save_calibration,
    save_panorama,
)
from nkauto.cli import main
from nkauto.errors import UserError
from nkauto.ground.calibration.relative import angle_deg, relative_pose
from nkauto.sim.panorama import (
    acquire_panorama,
    panorama_terrain,
    perturbed_rig_and_ptu,
)
from nkauto.sim.raycast import cast_terrain
from nkauto.sim.render import SceneRenderer

KW = dict(f_px=150.0, image_size=(96, 96))


@pytest.fixture(scope="module")
def tiny():
    rt, pt, rn = perturbed_rig_and_ptu(5, **KW)
    h, res, o = panorama_terrain("relief", 5, size_m=16.0, resolution_m=0.08)
    return acquire_panorama(h, res, o, rings=2, segments=2, rig_true=rt, ptu_true=pt, rig_nominal=rn, seed=5, **KW)


@pytest.fixture()
def saved(tiny, tmp_path):
    return save_panorama(tiny, tmp_path / "pano")


def test_disturbed_head_differs_from_nominal():
    rt, pt, rn = perturbed_rig_and_ptu(1)
    Rt, tt = relative_pose(rt)
    Rn, tn = relative_pose(rn)
    assert 0.2 < angle_deg(Rt, Rn) < 1.5
    assert abs(np.linalg.norm(tt) - np.linalg.norm(tn)) < 0.01
    assert 0.1 < math.degrees(abs(pt.tilt_offset_rad)) < 1.0 and 0.1 < math.degrees(abs(pt.axis_skew_rad)) < 1.0
    assert perturbed_rig_and_ptu(1)[1] == pt and perturbed_rig_and_ptu(2)[1] != pt  # seeded


def test_views_follow_the_grid_and_images_are_textured(tiny):
    assert [(v.ring, v.segment) for v in tiny.views] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    v = tiny.view(1, 1)
    assert abs(math.degrees(v.pan_rad) - (-37.5 + 15.0)) < 1.5 and abs(math.degrees(v.tilt_rad) + 21.0) < 1.5
    for v in tiny.views:
        assert v.left.dtype == np.uint16 and v.left.shape == (96, 96)
        assert v.left.std() > 50 and v.left.max() <= 4095          # texture, 12 bit
    with pytest.raises(KeyError):
        tiny.view(2, 0)


def test_camera_pose_world_matches_the_rendered_geometry(tiny):
    """A pixel's terrain point (from the ray caster that renders the images) projects back onto
    that pixel through camera_pose_world."""
    t = tiny.truth
    scene = SceneRenderer(t["heights"], t["resolution_m"], t["origin_m"])
    v = tiny.view(0, 1)
    for which in ("left", "right"):
        cam = t["rig"].cameras[which]
        X, hit = cast_terrain(scene, cam, t["ptu"].R_world_scs(v.pan_rad, v.tilt_rad), tiny.head_position_m)
        R, C = camera_pose_world(t["rig"], t["ptu"], tiny.head_position_m, v.pan_rad, v.tilt_rad, which)
        for (row, col) in ((10, 20), (50, 48), (80, 70)):
            assert hit[row, col]
            Xc = R.T @ (X[row, col] - C)
            assert Xc[2] > 0.5
            uv = cam.project_camera(Xc[None])[0]
            assert np.allclose(uv, (col, row), atol=0.05)


def test_round_trip(tiny, saved):
    p = load_panorama(saved)
    assert p.path == saved and len(p.views) == len(tiny.views)
    for a, b in zip(tiny.views, p.views):
        assert (a.ring, a.segment) == (b.ring, b.segment)
        assert abs(a.pan_rad - b.pan_rad) < 1e-12 and abs(a.tilt_rad - b.tilt_rad) < 1e-12
        assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert np.allclose(p.rig.right.R, tiny.rig.right.R) and np.allclose(p.rig.left.K, tiny.rig.left.K)
    assert np.allclose(p.head_position_m, tiny.head_position_m)
    assert p.truth["ptu"].tilt_offset_rad == pytest.approx(tiny.truth["ptu"].tilt_offset_rad, abs=1e-12)
    assert np.allclose(p.truth["rig"].right.R, tiny.truth["rig"].right.R)
    assert np.array_equal(p.truth["heights"], tiny.truth["heights"])
    # saving again replaces the directory atomically and leaves no temporary folders
    save_panorama(p, saved)
    assert sorted(x.name for x in saved.parent.iterdir()) == ["pano"]
    assert load_panorama(saved).view(1, 1).pan_rad == pytest.approx(tiny.view(1, 1).pan_rad)


def _edit(path: Path, fn) -> None:
    d = yaml.safe_load(path.read_text())
    fn(d)
    path.write_text(yaml.safe_dump(d, sort_keys=False))


def _fails(capsys, argv, *needles):
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


def test_bad_panorama_directories(saved, tmp_path, capsys):
    _fails(capsys, ["calibrate", str(tmp_path / "nope")], "nope", "no such panorama directory")
    f = saved / "panorama.yaml"
    good = f.read_text()
    f.write_text(good.replace("views:", "views: [\n", 1))
    err = _fails(capsys, ["calibrate", str(saved)], "panorama.yaml:")
    assert any(part.isdigit() for part in err.split(":")[1:3])           # file:line:col
    f.write_text(good)
    _edit(f, lambda d: d.update(format="something/2"))
    _fails(capsys, ["calibrate", str(saved)], "panorama.yaml:", "format")
    f.write_text(good)
    _edit(f, lambda d: d["views"][1].pop("tilt_deg"))
    err = _fails(capsys, ["calibrate", str(saved)], "panorama.yaml:", "views[1]", "tilt_deg")
    f.write_text(good)
    _edit(f, lambda d: d["views"][2].update(ring="one"))
    _fails(capsys, ["calibrate", str(saved)], "views[2].ring")
    f.write_text(good)
    (saved / "r0_s01_right.png").unlink()
    _fails(capsys, ["calibrate", str(saved)], "r0_s01_right.png", "no such image file")
    cv2.imwrite(str(saved / "r0_s01_right.png"), np.zeros((20, 30), np.uint16))
    _fails(capsys, ["calibrate", str(saved)], "r0_s01_right.png", "30x20")
    _edit(saved / "rig.yaml", lambda d: d["left"].update(R=[[1, 0, 0], [0, 2, 0], [0, 0, 1]]))
    _fails(capsys, ["calibrate", str(saved)], "rig.yaml", "not a rotation")


def test_one_ring_is_refused_with_one_line(tiny, tmp_path, capsys):
    one = type(tiny)(tiny.rig, tiny.ptu, tiny.head_position_m, [v for v in tiny.views if v.ring == 0], None)
    d = save_panorama(one, tmp_path / "one_ring")
    _fails(capsys, ["calibrate", str(d), "-q"], "tilt axis", "rings")


def test_calibration_file_round_trip(tiny, tmp_path):
    t = tiny.truth
    p = save_calibration(t["rig"], t["ptu"], tmp_path / "cal.yaml", {"note": 1})
    rig, ptu = load_calibration(p)
    assert np.allclose(rig.left.R, t["rig"].left.R) and np.allclose(rig.right.t, t["rig"].right.t)
    assert ptu.axis_skew_rad == pytest.approx(t["ptu"].axis_skew_rad, abs=1e-12)
    assert list(tmp_path.iterdir()) == [p]
    p.write_text(p.read_text().replace("nkauto-calibration/1", "x"))
    with pytest.raises(UserError, match="cal.yaml"):
        load_calibration(p)
    with pytest.raises(UserError, match="no such calibration file"):
        load_calibration(tmp_path / "missing.yaml")


def test_a_panorama_of_the_missions_own_world_has_the_layout_asked_for(tmp_path, capsys):
    """``--world``: the mission's own terrain and rocks, from its lander, with the rings, tilts
    and pans asked for."""
    root = Path(__file__).resolve().parent.parent
    out = tmp_path / "pano"
    assert main(["panorama", "--mission", str(root / "missions" / "demo.yaml"), "--world", "--size", "128x128",
                 "--rings", "1", "--tilt=-32", "--segments", "3", "--pan-start=-40", str(out)]) == 0
    captured = capsys.readouterr()
    assert "the mission's own terrain" in captured.out
    assert captured.err.count("panorama: pair ") == 3 and "pair 3/3 rendered" in captured.err   # progress
    pano = load_panorama(out)
    assert len(pano.views) == 3
    assert [round(math.degrees(v.tilt_rad)) for v in pano.views] == pytest.approx([-32] * 3, abs=1)
    assert [math.degrees(v.pan_rad) for v in pano.views] == pytest.approx([-40, -25, -10], abs=1.5)


def test_panorama_layout_errors_are_one_line_and_exit_2(tmp_path, capsys):
    root = Path(__file__).resolve().parent.parent
    _fails(capsys, ["panorama", "--world", str(tmp_path / "p")], "--world", "--mission")
    _fails(capsys, ["panorama", "--rings", "2", "--tilt=-30", str(tmp_path / "p")], "--tilt", "one tilt per ring")
    _fails(capsys, ["panorama", "--mission", str(root / "missions" / "demo.yaml"), "--tilt=x", str(tmp_path / "p")],
           "--tilt")
    assert not (tmp_path / "p").exists()
