"""SEQ_DIR format round trip and `nkauto localise` (JSON output, exit 2 on bad input)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from nkauto import camera as cm
from nkauto.cli import main
from nkauto.sim import render as sim_render
from nkauto_vision import bench as V


@pytest.fixture(scope="module")
def seqdir(tmp_path_factory):
    root = tmp_path_factory.mktemp("seq") / "seq1"
    rig = cm.stereo_rig()
    scene = sim_render.SceneRenderer(V._terrain(1), 0.05, (-10.0, -10.0), [], seed=1)
    rng = np.random.default_rng(4)
    sc = V._Scenario(cm, scene, rig, 1.6, rng)
    frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng)
    cm.save_seqdir(cm.SeqData(rig, cm.default_markers(), frames), root)
    return root, sc, frames


def test_round_trip(seqdir):
    root, sc, frames = seqdir
    seq = cm.load_seqdir(root)
    assert len(seq.frames) == 10
    assert all(np.array_equal(a.image, b.image) for a, b in zip(seq.frames, frames))
    assert np.allclose(seq.rig.left.K, cm.stereo_rig().left.K) and np.allclose(seq.markers, cm.default_markers())
    assert [f.leds_on for f in seq.frames] == [f.leds_on for f in frames]


def test_cli_localise_prints_the_pose_as_json(seqdir, capsys):
    root, sc, _ = seqdir
    assert main(["localise", str(root)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "ok"
    assert np.linalg.norm(np.array(out["position_m"]) - sc.p_true) < 0.005
    R = np.array(out["R"])
    assert math.degrees(cm.rotation_angle(R, sc.R_true)) < 1.0
    assert np.allclose(cm.euler_zxz_to_R(*np.radians(out["euler_zxz_deg"])), R, atol=1e-6)
    assert out["markers_used"] == [0, 1, 2, 3] and out["residual_px"] < 1.0
    assert np.array(out["covariance"]).shape == (6, 6)


def _copy(root, tmp_path):
    import shutil

    dst = tmp_path / "bad"
    shutil.copytree(root, dst)
    return dst


def _edit_rig(path, fn):
    d = yaml.safe_load((path / "rig.yaml").read_text())
    fn(d)
    (path / "rig.yaml").write_text(yaml.safe_dump(d))


@pytest.mark.parametrize("case, expect", [
    ("missing_dir", "no such sequence directory"),
    ("missing_file", "no such image file"),
    ("bad_k_shape", "rig.yaml:6:3: left.K: expected 3 x 3 numbers as nested lists; got shape [2, 2]"),
    ("not_rotation", "right.R: not a rotation matrix"),
    ("unreadable", "unreadable image"),
    ("wrong_size", "rig.yaml says"),
    ("no_markers", "markers.yaml:1:10: markers: expected at least 1 item; got 0"),
])
def test_bad_input_is_one_line_and_exit_2(seqdir, tmp_path, capsys, case, expect):
    root, _, _ = seqdir
    d = tmp_path / "nothing" if case == "missing_dir" else _copy(root, tmp_path)
    if case == "missing_file":
        next(d.glob("left_00*.png")).unlink()
    elif case == "bad_k_shape":
        _edit_rig(d, lambda r: r["left"].__setitem__("K", [[1, 0], [0, 1]]))
    elif case == "not_rotation":
        _edit_rig(d, lambda r: r["right"].__setitem__("R", [[1, 0, 0], [0, 2, 0], [0, 0, 1]]))
    elif case == "unreadable":
        next(d.glob("right_05*.png")).write_bytes(b"not a png")
    elif case == "wrong_size":
        f = next(d.glob("left_01*.png"))
        cv2.imwrite(str(f), np.zeros((10, 10), np.uint8))
    elif case == "no_markers":
        (d / "markers.yaml").write_text("markers: []\n")
    assert main(["localise", str(d)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and expect in err, err


def test_prediction_and_gravity_entries_round_trip(seqdir, tmp_path, capsys):
    root, sc, frames = seqdir
    seq = cm.load_seqdir(root)
    seq.extra["v_pred"] = sc.v_pred
    seq.gravity = sc.gravity
    d = cm.save_seqdir(seq, tmp_path / "with_pred")
    back = cm.load_seqdir(d)
    assert np.allclose(back.extra["v_pred"], sc.v_pred) and np.allclose(back.gravity["up_scs"], sc.gravity["up_scs"])
    assert main(["localise", str(d), "--compact"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "ok" and np.linalg.norm(np.array(out["position_m"]) - sc.p_true) < 0.005


def test_capture_writes_a_seqdir_that_localise_reads_back_to_the_truth(tmp_path, capsys):
    """`nkauto capture` renders the mission's rover at a pose; `localise` on it (the simulated
    head as rig.yaml) finds the pose that truth.yaml gives, and a pose off the map is one line."""
    import json as json_

    import yaml

    from nkauto.cli import main

    demo = str(Path(__file__).resolve().parent.parent / "missions" / "demo.yaml")
    seq = tmp_path / "seq"
    assert main(["capture", demo, "--pose", "2.0,0.9,30", "-o", str(seq), "--rig", "true"]) == 0
    truth = yaml.safe_load((seq / "truth.yaml").read_text())
    assert truth["world_pose"]["x_m"] == pytest.approx(2.0, abs=0.01)
    capsys.readouterr()
    assert main(["localise", str(seq), "--compact"]) == 0
    fix = json_.loads(capsys.readouterr().out)
    assert fix["status"] == "ok"
    assert np.linalg.norm(np.subtract(fix["position_m"], truth["ocs_origin_in_scs_m"])) < 0.005
    assert main(["capture", demo, "--pose", "40,0,0", "-o", str(tmp_path / "far")]) == 2
    assert "outside demo's terrain" in capsys.readouterr().err and not (tmp_path / "far").exists()


def test_capture_overwrites_nothing_but_an_earlier_capture(tmp_path, capsys):
    """-o naming a file or a folder that holds other things is refused, untouched; an earlier
    capture's folder is replaced."""
    from nkauto.cli import main

    demo = str(Path(__file__).resolve().parent.parent / "missions" / "demo.yaml")
    mine = tmp_path / "mission.yaml"
    mine.write_text("precious")
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "mine.txt").write_text("precious")
    for target in (mine, folder):
        assert main(["capture", demo, "--pose", "2,0.9,30", "-o", str(target)]) == 2
        assert "is no SEQ_DIR" in capsys.readouterr().err
    assert mine.read_text() == "precious" and (folder / "mine.txt").read_text() == "precious"
    seq = tmp_path / "seq"
    assert main(["capture", demo, "--pose", "2,0.9,30", "-o", str(seq)]) == 0
    assert main(["capture", demo, "--pose", "2.1,0.9,30", "-o", str(seq)]) == 0   # an earlier capture: replaced


def test_capture_writes_the_missions_own_calibration_by_default_and_localise_finds_a_fix(tmp_path, capsys):
    """With no --rig, rig.yaml is the calibration the mission's localiser names (so localise on
    a fresh capture gives a fix, where the nominal head gives none); a localiser that cannot
    localise a sequence is one line, exit 2."""
    import json as json_

    import yaml

    from nkauto.cli import main

    demo = str(Path(__file__).resolve().parent.parent / "missions" / "demo.yaml")
    seq, nominal = tmp_path / "seq", tmp_path / "nominal"
    assert main(["capture", demo, "--pose", "2.0,0.5,10", "-o", str(seq)]) == 0
    assert "rig.yaml is the calibration" in capsys.readouterr().out
    calibration = yaml.safe_load((Path(demo).parent / "calibration" / "demo.yaml").read_text())
    rig = yaml.safe_load((seq / "rig.yaml").read_text())
    assert rig["left"]["R"][1][0] == pytest.approx(calibration["rig"]["left"]["R"][1][0]) != 0.0
    assert main(["localise", str(seq), "--compact"]) == 0
    assert json_.loads(capsys.readouterr().out)["status"] == "ok"
    assert main(["capture", demo, "--pose", "2.0,0.5,10", "-o", str(nominal), "--rig", "nominal"]) == 0
    capsys.readouterr()
    assert main(["localise", str(nominal), "--compact"]) == 1   # the disturbed head, believed nominal
    capsys.readouterr()
    assert main(["localise", str(seq), "--localiser", "truth_noise"]) == 2
    err = capsys.readouterr().err
    assert "cannot localise a sequence directory" in err and err.count("\n") == 1, err
