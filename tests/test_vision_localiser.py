"""The stereo_pose localiser's own decisions: how far the passive search must allow the
prediction to be off, and which known rocks it masks in front of the rover."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from nkauto.api import Build, load_prepared
from nkauto.api import camera as cm
from nkauto_vision.localiser import PASSIVE_MIN_ERROR, StereoPoseLocaliser, passive_prediction_error

ROOT = Path(__file__).resolve().parents[1]


def test_the_passive_search_allows_at_least_its_qualified_error_and_the_dead_reckoned_window():
    assert passive_prediction_error(None) == PASSIVE_MIN_ERROR
    assert passive_prediction_error({"gate_m": 0.05, "heading_span_deg": 12.0}) == PASSIVE_MIN_ERROR
    assert passive_prediction_error({"gate_m": 0.8, "heading_span_deg": 35.0}) == (0.8, 35.0)


def _localiser_and_view(rocks=None):
    """far_sites' localiser and the view of a rover 11 m out whose near corner a rock of the
    mission hides from the left camera (the case that once lost the rover)."""
    prepared = load_prepared(ROOT / "missions" / "far_sites.yaml")
    mission = prepared.mission
    if rocks is not None:
        mission = dataclasses.replace(mission, world=dataclasses.replace(mission.world, rocks=rocks))
    options = {**prepared.options["stereo_pose"], "baseline_from_markers": False}
    loc = StereoPoseLocaliser(Build("stereo_pose", options, mission, np.random.default_rng(0)))
    loc.search = {"gate_m": 0.03, "heading_span_deg": 12.0}
    x, y, yaw = 8.854, 6.649, 1.285
    body = cm.RoverBody(x, y, mission.world.terrain.height_at(x, y), 0.0, 0.0, yaw)
    R_ws = loc.ptu.R_world_scs(*loc.ptu.point_at(loc.P_h, body.ocs_origin_world))
    v = cm.pose_to_vector(R_ws.T @ body.R_world, R_ws.T @ (body.ocs_origin_world - loc.P_h))
    return loc, R_ws, body, v


def test_a_known_rock_in_front_of_the_rover_is_masked_and_the_rest_are_not():
    loc, R_ws, body, v = _localiser_and_view()
    occluders = loc._occluders(R_ws, body)
    rover_uv = loc.rig.left.project(np.asarray(cm.vector_to_pose(v)[1])[None])[0]
    W, H = loc.rig.left.image_size
    def near_rover(p: np.ndarray, margin: float = 60.0) -> bool:
        return bool(p[:, 0].min() - margin < rover_uv[0] < p[:, 0].max() + margin
                    and p[:, 1].min() - margin < rover_uv[1] < p[:, 1].max() + margin)

    hits = [p for p in occluders["left"] if near_rover(p)]
    assert hits, "the rock beside the rover's near corner must be masked"
    for polys in occluders.values():   # outlines stay near the view (none folded across it by the lens model)
        for p in polys:
            assert p[:, 0].max() > -W and p[:, 0].min() < 2 * W and p[:, 1].max() > -H and p[:, 1].min() < 2 * H
    none, R2, b2, _ = _localiser_and_view(rocks=[])
    assert none._occluders(R2, b2) == {"left": [], "right": []}
    # the outlines kept for this pointing are the fresh ones; another pointing or head projects afresh
    again = loc._occluders(R_ws, body)
    loc._rock_outlines = (b"", {})
    assert all(np.array_equal(a, b) for c in again for a, b in zip(again[c], occluders[c], strict=True))
    turned = loc.ptu.R_world_scs(*(np.array(loc.ptu.point_at(loc.P_h, body.ocs_origin_world)) + [0.01, 0.0]))
    moved = loc._occluders(turned, body)["left"]
    assert len(moved) == len(occluders["left"]) and not np.array_equal(moved[0], occluders["left"][0])
    loc.rig.left.t = loc.rig.left.t + [0.001, 0.0, 0.0]   # a new calibration of the head
    assert not np.array_equal(loc._occluders(turned, body)["left"][0], moved[0])


def test_a_spin_no_fix_saw_is_dead_reckoned_from_the_track_odometry():
    """A leaf spins the rover for 30 s without taking a fix (the plugin guide's ``spin``); the
    next fix must still find it: the prediction follows the rover's odometry (what was
    commanded all along), not the command at the moment of the fix (stopped), and with the
    heading that uncertain the markers are searched one by one, not as a shifted constellation."""
    import math

    from nkauto_sim.rover import SimRover

    prepared = load_prepared(ROOT / "missions" / "demo.yaml")
    mission = prepared.mission
    loc = StereoPoseLocaliser(Build("stereo_pose", prepared.options["stereo_pose"], mission, np.random.default_rng(0)))
    rover = SimRover(mission.world, rng=np.random.default_rng(1), seed=mission.seed)
    v = rover.max_speed_m_s
    rover.set_track_speeds(-v, v)
    rover.advance(30.0)
    rover.stop()
    rover.advance(2.0)   # settled
    truth = rover.ground_truth()
    assert abs(math.remainder(truth.yaw - mission.world.rover.start_heading_rad, 2 * math.pi)) > math.radians(45)
    fix = loc.fix(rover, rover.time_s)
    assert loc.search["heading_span_deg"] > 45.0     # the dead reckoning knows the heading is uncertain
    assert fix.ok, fix.status
    assert math.hypot(fix.x - truth.x, fix.y - truth.y) < 0.01
    assert abs(math.remainder(fix.yaw - truth.yaw, 2 * math.pi)) < math.radians(2.0)


def test_a_far_fix_says_how_far_the_heads_calibration_may_carry_it():
    """ring_survey's calibrated head is 0.08 mrad off in vergence (the calibration's weak mode):
    a passive fix 13 m out lands ~25 mm too far along the line of sight whatever its own
    covariance says. The fix's ``systematic_m`` must cover that, so that an arrival there aims
    near the site's centre (the floor of the arrival radius)."""
    import math

    from nkauto.api import arrival_radius, position_sigma
    from nkauto_sim.rover import SimRover
    from nkauto_vision.baseline import with_baseline_scale
    from nkauto_vision.bench_policy import _place

    prepared = load_prepared(ROOT / "missions" / "ring_survey.yaml")
    mission = prepared.mission
    world = _place(mission.world, 13.0, np.random.default_rng(4))
    placed = dataclasses.replace(mission, world=world)
    options = {**prepared.options["stereo_pose"], "baseline_from_markers": False}
    loc = StereoPoseLocaliser(Build("stereo_pose", options, placed, np.random.default_rng(0)))
    rover = SimRover(world, rng=np.random.default_rng(2), seed=mission.seed)
    rover.advance(1.0)
    # the baseline as the markers measure it near the lander (here: exactly the true one)
    true_rig, _ = rover.head_truth()
    def baseline(rig) -> float:
        return float(np.linalg.norm(rig.left.centre_scs - rig.right.centre_scs))
    loc.rig = with_baseline_scale(loc.rig, baseline(true_rig) / baseline(loc.rig))
    truth = rover.ground_truth()
    along, shared = [], []
    for _ in range(3):
        loc.pred = [truth.x, truth.y, truth.yaw]
        fix = loc.fix(rover, rover.time_s)
        assert fix.ok and fix.mode == "passive", fix.status
        los = np.array([truth.x, truth.y]) - loc.P_h[:2]
        los /= np.linalg.norm(los)
        along.append(float(np.dot([fix.x - truth.x, fix.y - truth.y], los)))
        shared.append(fix.systematic_m)
    bias = float(np.mean(along))
    assert bias > 0.01                      # the head's vergence error shows ...
    assert bias < 2.0 * min(shared)         # ... and the fix says it may
    r = float(np.linalg.norm(np.array([truth.x, truth.y, 0.0]) - loc.P_h))
    assert shared[0] == pytest.approx(r * r * 1e-4 / baseline(loc.rig), rel=0.05)
    assert position_sigma(fix) < bias < math.inf   # the covariance alone would not
    assert arrival_radius(0.04, position_sigma(fix), fix.systematic_m) == pytest.approx(0.01)


def test_the_ptu_follows_the_rover_only_beyond_its_dead_band():
    """The head holds its pointing while the predicted rover stays within the dead band (2 deg
    by default, the option ptu_deadband_deg), so that the PTU does not move for every fix."""
    import math as _m

    loc = StereoPoseLocaliser.__new__(StereoPoseLocaliser)
    loc.ptu_deadband_rad = _m.radians(2.0)
    assert loc.repoint(None, (0.1, -0.2))
    assert not loc.repoint((0.1, -0.2), (0.1 + _m.radians(1.9), -0.2 - _m.radians(1.9)))
    assert loc.repoint((0.1, -0.2), (0.1 + _m.radians(2.1), -0.2))
    assert loc.repoint((0.1, -0.2), (0.1, -0.2 - _m.radians(2.1)))
    assert not loc.repoint((_m.pi - 0.01, 0.0), (-_m.pi + 0.01, 0.0))   # across the wrap of the pan


def test_hidden_share_is_the_silhouettes_area_under_the_occluders():
    """The share of the predicted rover's outline that known rocks' image outlines cover: none,
    all, and left of a vertical line through the silhouette's centroid (about half)."""
    import cv2

    from nkauto_vision.localiser import box_corners_ocs, hidden_share
    from nkauto_vision.pose import project_poses

    rig = cm.stereo_rig()
    v = np.array([0.2, 1.3, 0.1, 0.05, 0.9, 10.0])   # a rover 10 m out, seen from above
    assert hidden_share(rig, v, {}) == {"left": 0.0, "right": 0.0}
    box = project_poses(rig, v, box_corners_ocs())[0]
    whole, half = {}, {}
    for ci, cam in enumerate(("left", "right")):
        lo, hi = box[ci].min(axis=0) - 5, box[ci].max(axis=0) + 5
        m = cv2.moments(cv2.convexHull(box[ci].astype(np.float32)))
        cx = m["m10"] / m["m00"]
        whole[cam] = [np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])]
        half[cam] = [np.array([[lo[0], lo[1]], [cx, lo[1]], [cx, hi[1]], [lo[0], hi[1]]])]
    assert all(s > 0.99 for s in hidden_share(rig, v, whole).values())
    assert all(0.4 < s < 0.6 for s in hidden_share(rig, v, half).values())


def test_the_next_searchs_yaw_weighs_the_fix_against_the_dead_reckoning():
    """A fix's yaw close to the dead reckoning moves the prediction by the variances' share; one
    far off (a half-hidden rover) is refused, until three in a row say so (a turn the odometry
    did not see)."""
    import math as _m

    from nkauto_vision.localiser import Localisation

    loc = StereoPoseLocaliser.__new__(StereoPoseLocaliser)
    loc.yaw_var, loc.yaw_outliers = _m.radians(1.0) ** 2, 0
    fix_var = _m.radians(1.0) ** 2 / 2.5           # x2.5 inside: then as certain as the dead reckoning

    def fix(yaw):
        return Localisation("ok", world=(0.0, 0.0, yaw), world_cov=np.diag([1e-4, 1e-4, fix_var]))

    assert abs(loc._fused_yaw(fix(_m.radians(2.0)), 0.0) - _m.radians(1.0)) < 1e-9
    assert abs(loc.yaw_var - _m.radians(1.0) ** 2 / 2) < 1e-12
    far = _m.radians(30.0)
    assert loc._fused_yaw(fix(far), 0.0) == 0.0 and loc._fused_yaw(fix(far), 0.0) == 0.0
    assert loc._fused_yaw(fix(far), 0.0) == far      # the third in a row: the fix is believed
    assert loc.yaw_outliers == 0
