"""The PTU offset in the images, and the ground's pointing check on a downlinked image.

The simulated head renders a slipped pan (``ptu_offset``); the calibrated localiser's fixes then
turn about the head; the ground measures the slip from one new image against the lander's
pointing reference (:func:`nkauto.ground.calibration.pointing.estimate_pan_slip`), with the head
as the mission's calibration has it, not the simulator's truth.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nkauto.api import Build
from nkauto.ground.calibration.pointing import estimate_pan_slip
from nkauto.run.prepare import load_prepared

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demo_head():
    """(mission, rover, calibrated localiser) of the demo mission, the rover parked 0.5 m out."""
    from nkauto_sim.rover import SimRover
    from nkauto_vision.localiser import StereoPoseLocaliser

    prepared = load_prepared(ROOT / "missions" / "demo.yaml")
    mission = prepared.mission
    loc = StereoPoseLocaliser(Build("stereo_pose", prepared.options["stereo_pose"], mission, np.random.default_rng(0)))
    rover = SimRover(mission.world, rng=np.random.default_rng(1), seed=mission.seed)
    v = rover.max_speed_m_s
    rover.set_track_speeds(v, v)
    rover.advance(0.5 / v)
    rover.stop()
    rover.advance(2.0)
    return mission, rover, loc


def _slipped_image(rover, slip_deg: float, pointing=None) -> np.ndarray:
    ref = rover.pointing_reference()
    pan, tilt = pointing or (ref.pan_rad, ref.tilt_rad)
    rover.image_faults["ptu_offset"] = {"offset_deg": math.radians(slip_deg), "t_start_s": 0.0}
    try:
        rover.set_ptu(pan, tilt)
        return rover.capture_image("left").image
    finally:
        rover.image_faults.pop("ptu_offset")


def _estimate(mission, rover, loc, now):
    head = loc.head_model()
    ground_z = float(head.position_m[2]) - mission.world.imaging_head_height_m
    return estimate_pan_slip(head.rig, head.ptu, head.position_m, rover.pointing_reference(), now, ground_z)


@pytest.mark.parametrize("slip_deg", [0.0, 0.7, -2.5, 6.0])
def test_the_ground_measures_the_pan_slip_from_one_image(demo_head, slip_deg):
    mission, rover, loc = demo_head
    est = _estimate(mission, rover, loc, _slipped_image(rover, slip_deg))
    assert est.ok, est.why
    assert abs(math.degrees(est.angle_rad) - slip_deg) < 0.02, est.as_json()
    assert est.inliers >= 50 and est.rms_px < 0.5


def test_an_image_that_does_not_show_the_reference_gives_no_estimate(demo_head):
    mission, rover, loc = demo_head
    ref = rover.pointing_reference()
    now = _slipped_image(rover, 0.0, pointing=(ref.pan_rad + math.radians(60.0), ref.tilt_rad))
    est = _estimate(mission, rover, loc, now)
    assert not est.ok and est.why


def test_a_slipped_pan_turns_the_calibrated_fixes_about_the_head(demo_head):
    """The fault acts in the images: the localiser, unaware, puts the rover ~slip further back
    round the head (bearing and yaw), at the same range."""
    mission, rover, loc = demo_head
    truth = rover.ground_truth()
    lx, ly = mission.world.lander.position_m
    bearing = math.atan2(truth.y - ly, truth.x - lx)
    rover.image_faults["ptu_offset"] = {"offset_deg": math.radians(2.0), "t_start_s": 0.0}
    try:
        fix = loc.fix(rover, rover.time_s)
    finally:
        rover.image_faults.pop("ptu_offset")
    assert fix.ok, fix.status
    turned = math.remainder(math.atan2(fix.y - ly, fix.x - lx) - bearing, 2 * math.pi)
    assert abs(math.degrees(turned) + 2.0) < 0.1
    assert abs(math.degrees(math.remainder(fix.yaw - truth.yaw, 2 * math.pi)) + 2.0) < 0.3
    assert abs(math.hypot(fix.x - lx, fix.y - ly) - math.hypot(truth.x - lx, truth.y - ly)) < 0.01


def test_a_real_chain_dry_run_asks_the_ground_which_measures_the_slip_on_the_image(tmp_path):
    """demo on stereo_pose, the PTU slipping 2.5 deg on the way to A: the ISC asks the operator,
    a pointing image goes down with the request, the ground's answer is computed on it (not the
    injected truth), the fixes are turned back by it and A is reached; the round trip is the
    link's two light times plus the image's downlink, the ground's computation and the operator."""
    import shutil

    from nkauto.ground.operator import ORACLE
    from nkauto.run.dry_run import DryRun

    shutil.copytree(ROOT / "missions", tmp_path / "m", ignore=shutil.ignore_patterns("*.py", ".qualification"))
    path = tmp_path / "m" / "demo.yaml"
    text = path.read_text().replace("excursion: {sites: [A, B, C]}", "excursion: {sites: [A]}")
    assert "sites: [A]}" in text
    path.write_text(text + "\nfaults:\n  - {kind: ptu_offset, start_s: 300, offset_deg: 2.5}\n")
    s = DryRun(load_prepared(str(path)), seed=3).run().summary
    assert s["outcome"] == "SUCCESS", s.get("why")
    (req,) = s["operator_requests"]
    assert req["hypothesis"] == "ptu_offset" and req["downlink"] == 0
    answer = req["answer"]
    assert answer["action"] == "correct_pan_slip" and answer["ground"] != ORACLE
    assert abs(math.degrees(answer["slip_rad"]) - 2.5) < 0.02, answer["pointing_check"]
    assert not any(d["role"] == "operator" for d in s["test_doubles"])
    t = req["timing"]
    assert t["image_downlink_s"] == pytest.approx(1024 * 1024 * 2 * 8 / 32000, abs=0.1)
    ground = t["image_downlink_s"] + t["ground_computation_s"] + t["operator_s"]
    assert req["t_answer_s"] - req["t_sent_s"] == pytest.approx(2 * t["one_way_s"] + ground, abs=1.5)
    # the slip is taken out of the fixes: A's true final error is within its tolerance
    (arrival,) = [a for a in s["arrivals"] if a["site"] == "A"]
    assert arrival["true_error_m"] <= arrival["tolerance_m"], arrival
