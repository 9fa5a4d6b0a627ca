"""Trajectory control law (seed §6.1, §6.4) as pure functions."""
from __future__ import annotations

import math

import pytest

from nkauto.control.trajectory import (
    PilotingParams,
    piloting_command,
    rotation_command,
    segment_errors,
    track_speeds,
    wrap_angle,
)

P = PilotingParams(on_track_m=0.05, off_track_m=0.25, tolerance_m=0.04, heading_tolerance_rad=0.05,
                   vmax=0.005, track_separation_m=0.115)
A, B = (0.0, 0.0), (4.0, 0.0)


def omega_of(cmd) -> float:
    return (cmd.right - cmd.left) / P.track_separation_m


def test_segment_errors_signs():
    along, cross, length = segment_errors(1.0, 0.3, A, B)
    assert (along, cross, length) == pytest.approx((1.0, 0.3, 4.0))
    assert segment_errors(1.0, -0.3, A, B)[1] == pytest.approx(-0.3)  # right of a->b is negative


def test_wrap_angle_range():
    for a in (-7.0, -math.pi, 0.0, 3.5, 10.0):
        w = wrap_angle(a)
        assert -math.pi <= w < math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)


def test_track_speeds_keep_curvature_within_vmax():
    left, right = track_speeds(0.005, 0.1, 0.115, 0.005)
    assert max(abs(left), abs(right)) == pytest.approx(0.005)
    raw_l, raw_r = 0.005 - 0.1 * 0.115 / 2, 0.005 + 0.1 * 0.115 / 2
    assert left / right == pytest.approx(raw_l / raw_r)


def test_done_inside_tolerance_zone_only():
    assert piloting_command(3.97, 0.0, 0.0, A, B, P).mode == "done"
    assert piloting_command(3.9, 0.0, 0.0, A, B, P).mode != "done"


def test_beyond_off_track_margin_stops():
    cmd = piloting_command(2.0, 0.26, 0.0, A, B, P)
    assert cmd.mode == "off_track" and cmd.left == cmd.right == 0.0


def test_large_heading_error_reorients_on_the_spot_first():
    cmd = piloting_command(1.0, 0.0, math.radians(90), A, B, P)
    assert cmd.mode == "reorient"
    assert cmd.left == pytest.approx(-cmd.right) and cmd.left > 0  # clockwise, back towards +x


def test_between_margins_steers_back_to_the_line():
    cmd = piloting_command(1.0, 0.10, 0.0, A, B, P)  # left of the line, heading parallel
    assert cmd.mode == "correct"
    assert omega_of(cmd) < 0  # turn right, back towards the line
    inside = piloting_command(1.0, 0.03, 0.0, A, B, P)
    assert inside.mode == "track"
    assert abs(omega_of(inside)) < abs(omega_of(cmd))  # on-track: barely any intervention


def test_heading_gain_inversely_proportional_to_distance():
    err = math.radians(5)
    far = piloting_command(0.0, 0.0, err, (0.0, 0.0), (4.0, 0.0), P)
    near = piloting_command(0.0, 0.0, err, (0.0, 0.0), (1.0, 0.0), P)
    assert far.mode == near.mode == "track"
    assert omega_of(near) / omega_of(far) == pytest.approx(4.0, rel=0.05)


def test_near_the_waypoint_it_slows_down_for_precise_matching():
    cmd = piloting_command(3.85, 0.0, 0.0, A, B, P)
    assert cmd.mode == "match"
    assert (cmd.left + cmd.right) / 2 < P.vmax * 0.8


def test_rotation_command_converges_and_stops_at_tolerance():
    left, right, err = rotation_command(0.0, 1.0, P)
    assert err == pytest.approx(1.0) and right > 0 > left
    yaw, steps = 0.0, 0
    while abs(wrap_angle(1.0 - yaw)) > P.heading_tolerance_rad and steps < 500:
        left, right, _ = rotation_command(yaw, 1.0, P)
        yaw += (right - left) / P.track_separation_m * 1.0
        steps += 1
    assert steps < 500 and abs(wrap_angle(1.0 - yaw)) < 0.2


def test_arrival_radius_leaves_room_for_the_fix_error():
    from nkauto.api import arrival_radius

    assert arrival_radius(0.04, None) == pytest.approx(0.03)    # three quarters of the tolerance at most
    assert arrival_radius(0.04, 0.002) == pytest.approx(0.03)
    assert arrival_radius(0.04, 0.01) == pytest.approx(0.04 - 2.4477 * 0.01, abs=1e-5)
    assert arrival_radius(0.04, 0.05) == pytest.approx(0.01)    # too uncertain: aim near the centre
    # an error the fix shares with those before it (the head's calibration) counts as much as its own
    assert arrival_radius(0.04, 0.002, 0.006) == pytest.approx(0.04 - 2.4477 * math.hypot(0.002, 0.006), abs=1e-5)
    assert arrival_radius(0.04, None, 0.03) == pytest.approx(0.01)
    assert arrival_radius(0.04, 0.002, 0.0) == arrival_radius(0.04, 0.002)


def test_reached_means_reached_in_truth(nk_mission, nk_run):
    from pathlib import Path

    demo = Path(__file__).resolve().parent.parent / "missions" / "demo.yaml"
    arrivals = [a for seed in (0, 1) for a in nk_run(nk_mission(demo), seed=seed).summary["arrivals"]]
    assert len(arrivals) == 6
    # the rover stops where the estimate is inside the tolerance by what the fix may be off:
    # every true final error is inside the tolerance (stopping at the tolerance's edge left
    # most of them 1-5 mm outside)
    assert all(a["true_error_m"] <= a["tolerance_m"] for a in arrivals), arrivals


def test_odometry_integrates_the_commanded_arc_exactly():
    from nkauto.api import Odometry

    sep = 0.1
    spun = Odometry().advanced(-0.005, 0.005, 30.0, sep)        # on the spot: 0.1 rad/s for 30 s
    assert (spun.x, spun.y) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert spun.yaw == pytest.approx(3.0) and spun.turn_rad == pytest.approx(3.0) and spun.distance_m == 0.0
    # a quarter circle of radius 0.5 m (left track slower): ends at (0.5, 0.5), heading +90 deg
    r, v = 0.5, 0.004
    w = v / r
    left, right = v - w * sep / 2, v + w * sep / 2
    quarter = Odometry().advanced(left, right, (math.pi / 2) / w, sep)
    assert (quarter.x, quarter.y, quarter.yaw) == pytest.approx((0.5, 0.5, math.pi / 2), abs=1e-9)
    # the change since an earlier reading, turned into the frame of a fix's heading
    dx, dy, dyaw = quarter.moved_since(Odometry(), heading_rad=math.pi / 2)
    assert (dx, dy, dyaw) == pytest.approx((-0.5, 0.5, math.pi / 2), abs=1e-9)
