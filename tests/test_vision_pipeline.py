"""Active-marker pipeline from rendered images: accuracy, injected faults flagged, motion fragments,
the plugin's registrations and the stereo_pose localiser on a simulated rover."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nkauto import camera as cm
from nkauto.api import Build
from nkauto.host import create_host
from nkauto.sim import render as sim_render
from nkauto_vision import bench as V
from nkauto_vision import make_perception
from nkauto_vision.localiser import StereoPoseEstimator


def estimator_for(perception, inclinometer=True):
    return StereoPoseEstimator(perception, use_inclinometer=inclinometer)

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def parts():
    cls, am = None, make_perception("active_marker")
    scene = sim_render.SceneRenderer(V._terrain(0), 0.05, (-10.0, -10.0), [], seed=0)
    return cls, am, scene, cm.stereo_rig(), cm.default_markers()


def test_plugin_registers_perceptions_and_localiser():
    host = create_host()
    assert {"active_marker", "passive_feature"} <= set(host.registry("perception").names())
    assert "stereo_pose" in host.registry("localiser").names()
    assert host.registry("localiser").get("stereo_pose").plugin == "vision"


@pytest.mark.parametrize("d", [1.6, 3.0])
def test_am_pipeline_from_images_is_accurate(parts, d):
    cls, am, scene, rig, markers = parts
    est = estimator_for(am, inclinometer=True)
    rng = np.random.default_rng(5)
    for _ in range(2):
        sc = V._Scenario(cm, scene, rig, d, rng)
        frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng)
        loc = est.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity, R_ws=sc.R_ws, P_h=sc.P_h)
        assert loc.ok, loc.status
        pos, yaw = sc.errors(loc.pose.R, loc.pose.p)
        assert pos < 0.005 and yaw < 1.0
        assert loc.world_cov.shape == (3, 3) and np.all(np.linalg.eigvalsh(loc.world_cov) > 0)
        assert abs(loc.world[2] - sc.body.yaw) < math.radians(1.0)


def fault_fixes(parts, fault, trials=2):
    """(scenario, injected faults, AM fix with the inclinometer) of sequences rendered at 3 m."""
    cls, am, scene, rig, markers = parts
    est = estimator_for(am, inclinometer=True)
    rng = np.random.default_rng(11)
    for _ in range(trials):
        sc = V._Scenario(cm, scene, rig, 3.0, rng)
        faults = V.make_fault(cm, fault, sc, rng)
        frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, faults=faults)
        yield sc, faults, est.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity)


@pytest.mark.parametrize("fault", ["vibration", "illumination", "overexposure"])
def test_each_injected_image_fault_is_flagged(parts, fault):
    for _, _, loc in fault_fixes(parts, fault):
        assert not loc.ok and loc.status.startswith("flagged"), (fault, loc.status)


@pytest.mark.parametrize("fault", ["dead_led", "occluding_rock"])
def test_a_missing_marker_is_noted_and_the_other_three_give_the_fix(parts, fault):
    """A dead LED or a rock in front of one marker is no image-quality flag: the detector keeps
    the markers it found, the pose uses them and says which. (The gated search's lower threshold
    takes noise for a dead LED's spot in one camera about once in twelve sequences at 3 m: the
    dead LED must be missing from both cameras in most trials, from one in every trial.)"""
    both = 0
    trials = 6
    for sc, faults, loc in fault_fixes(parts, fault, trials=trials):
        det = loc.detection
        assert not det.flags and det.missing and det.notes, (det.flags, det.missing)
        assert loc.ok, loc.status
        assert sc.errors(loc.pose.R, loc.pose.p)[0] < 0.005
        lost = sorted(set(range(4)) - set(loc.pose.markers_used))
        if fault == "dead_led":
            dead = list(faults.dead_leds)
            assert any(det.missing.get(c) == dead for c in ("left", "right")), det.missing
            if lost == dead and det.missing == {"left": lost, "right": lost}:
                both += 1
                assert f"(LED {lost[0]} missing)" in loc.pose.detail
    if fault == "dead_led":
        assert both >= trials - 1, f"the dead LED was missing from both cameras in {both} of {trials} trials"
        for cam, miss in det.missing.items():
            assert not set(miss) & set(loc.pose.used[cam])
            assert any(f"marker(s) {', '.join(map(str, miss))} not found in {cam}" in n for n in det.notes)


@pytest.mark.slow
def test_stacked_sequences_give_a_fix_where_one_sequence_cannot(parts):
    """Off-line maximum precision: at 5 m the nominal camera's marker SNR is about 2 (no fix);
    averaging 8 sequences of the standing rover raises it by sqrt(8)."""
    cls, am, scene, rig, markers = parts
    est = estimator_for(am, inclinometer=False)
    rng = np.random.default_rng(4)
    sc = V._Scenario(cm, scene, rig, 5.0, rng)
    sequences = [sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng) for _ in range(8)]
    single = est.localise(sequences[0], rig, markers, v_pred=sc.v_pred)
    assert not single.ok and single.status.startswith(("flagged", "too few markers")), single.status
    stacked = est.localise([f for seq in sequences for f in seq], rig, markers, v_pred=sc.v_pred)
    assert stacked.ok, stacked.status
    assert stacked.detection.quality["stacked"] == {"left": 8, "right": 8}
    assert sc.errors(stacked.pose.R, stacked.pose.p)[0] < 0.01


def test_beyond_the_marker_range_never_a_confident_wrong_pose(parts):
    cls, am, scene, rig, markers = parts
    est = estimator_for(am, inclinometer=False)
    rng = np.random.default_rng(2)
    for _ in range(3):
        sc = V._Scenario(cm, scene, rig, 9.0, rng)
        frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng)
        loc = est.localise(frames, rig, markers, v_pred=sc.v_pred)
        if loc.ok:
            assert sc.errors(loc.pose.R, loc.pose.p)[0] < 0.05


def test_motion_fragment_analysis_finds_the_moved_rover(parts):
    from nkauto_vision.detect import motion_fragments

    cls, am, scene, rig, markers = parts
    rng = np.random.default_rng(0)
    sc = V._Scenario(cm, scene, rig, 3.0, rng)
    a = sim_render.expose(scene.render_scene(rig, "left", sc.R_ws, sc.P_h, sc.body), rng, 8.0, 4095)
    b2 = cm.RoverBody(sc.body.x + 0.05, sc.body.y, sc.body.z, sc.body.roll, sc.body.pitch, sc.body.yaw + 0.2)
    b = sim_render.expose(scene.render_scene(rig, "left", sc.R_ws, sc.P_h, b2), rng, 8.0, 4095)
    box = motion_fragments(a, b)
    uv = rig.left.project(sc.p_true)
    assert box is not None
    x0, y0, w, h = box
    assert x0 <= uv[0] <= x0 + w and y0 <= uv[1] <= y0 + h and w * h < 0.1 * 1024 * 1024


def test_passive_features_refine_a_prediction(parts):
    cls, am, scene, rig, markers = parts
    pf = make_perception("passive_feature")
    est = estimator_for(pf)
    rng = np.random.default_rng(0)
    sc = V._Scenario(cm, scene, rig, 3.0, rng, pred_sigma_m=0.005, pred_sigma_deg=0.5)
    frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng)
    loc = est.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity)
    assert loc.pose is not None
    if loc.ok:
        assert sc.errors(loc.pose.R, loc.pose.p)[0] < 0.05
    assert not est.localise(frames, rig, markers).ok  # no prediction: a clear status


def test_stereo_pose_localiser_on_the_simulated_rover():
    from nkauto.run.prepare import load_prepared
    from nkauto_sim.rover import SimRover

    prepared = load_prepared(str(ROOT / "missions" / "demo.yaml"))
    mission = prepared.mission
    loc = prepared.host.registry("localiser").make("stereo_pose",
                                                   Build("stereo_pose", prepared.options["stereo_pose"], mission))
    rover = SimRover(mission.world)
    for _k in range(3):
        fix = loc.fix(rover, rover.time_s)
        truth = rover.ground_truth()
        assert fix.ok, fix.status
        assert math.hypot(fix.x - truth.x, fix.y - truth.y) < 0.005
        assert abs(fix.yaw - truth.yaw) < math.radians(1.0)
        assert fix.covariance.shape == (3, 3)
        rover.set_track_speeds(0.005, 0.004)
        rover.advance(2.0)
    assert rover.ptu != (0.0, 0.0)  # the PTU follows the rover
