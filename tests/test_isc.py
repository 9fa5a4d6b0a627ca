"""Unit tests of the pure ISC algorithms (nkauto.isc): no world, no tree, no plugins."""
from __future__ import annotations

import math

import numpy as np
import pytest

from nkauto.control.detour import detour
from nkauto.isc import (
    Evidence,
    HypothesisTracker,
    Link,
    Predictor,
    TrackFactorEstimator,
    cross_track_growth,
    fit_track_factors,
    predict_pose,
    severity,
)
from nkauto.isc.model import body_motion

B, V = 0.115, 0.005


def simulate(fl, fr, commands, dt=1.0, noise_m=0.0, noise_rad=0.0, lateral=0.0, seed=0):
    """True poses of a rover with track factors (fl, fr) under ``commands``, and noisy fixes."""
    rng = np.random.default_rng(seed)
    pose = (0.0, 0.0, 0.0)
    poses, fixes = [pose], [pose]
    for left, right in commands:
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = predict_pose(*pose, left, right, dt, B, fl, fr, drift=(-s * lateral, c * lateral))
        poses.append(pose)
        n = rng.normal(size=3)
        fixes.append((pose[0] + noise_m * n[0], pose[1] + noise_m * n[1], pose[2] + noise_rad * n[2]))
    return poses, fixes


def steering_commands(n=200, seed=1):
    rng = np.random.default_rng(seed)
    return [(V * (1 - 0.3 * u), V * (1 - 0.3 * w)) for u, w in rng.uniform(0, 1, size=(n, 2))]


def test_predict_pose_straight_and_on_the_spot():
    x, y, yaw = predict_pose(0, 0, 0, V, V, 10, B)
    assert (x, y, yaw) == pytest.approx((0.05, 0.0, 0.0))
    x, y, yaw = predict_pose(1, 2, 0, -V, V, 10, B)
    assert (x, y) == pytest.approx((1, 2)) and yaw == pytest.approx(2 * V * 10 / B)
    # a degraded left track turns the rover left
    assert predict_pose(0, 0, 0, V, V, 10, B, fl=0.5)[1] > 0


@pytest.mark.parametrize("fl, fr", [(1.0, 1.0), (0.6, 1.0), (0.95, 0.4), (0.7, 0.7)])
def test_least_squares_recovers_the_true_track_factors(fl, fr):
    commands = steering_commands()
    _, fixes = simulate(fl, fr, commands, noise_m=0.001, noise_rad=math.radians(0.1))
    motion = np.array([body_motion(a, b) for a, b in zip(fixes[:-1], fixes[1:])])[:, [0, 2]]
    est = fit_track_factors(np.array(commands), motion, 1.0, B, sigma_along=0.0014, sigma_yaw=0.0025)
    assert est == pytest.approx([fl, fr], abs=0.05)
    rls = TrackFactorEstimator(B, 0.0014, 0.0025, lam=1.0)
    for (l, r), (along, dyaw) in zip(commands, motion):
        rls.update(l, r, 1.0, along, dyaw)
    assert rls.factors() == pytest.approx((fl, fr), abs=0.05)


def test_slip_estimate_from_the_predictor():
    pred = Predictor(B, V, sigma_m=0.001, sigma_rad=math.radians(0.1))
    commands = steering_commands(120)
    _, fixes = simulate(0.6, 0.6, commands, noise_m=0.001, noise_rad=math.radians(0.1))
    pred.observe(0.0, fixes[0])
    for t, ((l, r), fix) in enumerate(zip(commands, fixes[1:]), start=1):
        pred.command(t - 1, l, r)
        pred.observe(float(t), fix)
    w = pred.close_window(120.0)
    assert w.slip == pytest.approx(0.4, abs=0.05) and w.asymmetry < 0.1
    assert w.ratio_history[-1] == pytest.approx(0.6 / 0.6 * 0.6, abs=0.1)  # 10-step progress ratio


def test_no_progress_ratio_from_fixes_noisier_than_the_travel():
    """Far out (passive fixes of ~2 cm) and slowing down at 1.5 mm/s, ten steps travel less
    than the fixes' noise: the predictor takes no progress ratio (it would read the noise as a
    fading rover, the sinkage test's evidence) - with fixes of 1 mm it does."""
    commands = [(0.3 * V, 0.3 * V)] * 60
    counts = {}
    for label, sigma in (("far", 0.02), ("near", None)):
        _, fixes = simulate(1.0, 1.0, commands, noise_m=sigma or 0.001, seed=3)
        pred = Predictor(B, V, sigma_m=0.001, sigma_rad=math.radians(0.1))
        pred.observe(0.0, fixes[0], sigma_m=sigma)
        for t, ((l, r), fix) in enumerate(zip(commands, fixes[1:]), start=1):
            pred.command(t - 1, l, r)
            pred.observe(float(t), fix, sigma_m=sigma)
        counts[label] = len(pred.close_window(60.0).ratio_history)
    assert counts["far"] == 0 and counts["near"] > 40


def test_lateral_drift_is_filtered():
    pred = Predictor(B, V, sigma_m=0.001, sigma_rad=math.radians(0.1))
    commands = [(V, V)] * 150
    _, fixes = simulate(1.0, 1.0, commands, noise_m=0.0005, lateral=-0.001)
    pred.observe(0.0, fixes[0])
    for t, ((l, r), fix) in enumerate(zip(commands, fixes[1:]), start=1):
        pred.command(t - 1, l, r)
        pred.observe(float(t), fix)
    assert pred.lateral == pytest.approx(-0.001, abs=0.0002)


def test_a_long_stand_still_is_still_predicted_but_a_long_drive_is_not():
    still = Predictor(B, V, sigma_m=0.001, sigma_rad=math.radians(0.1))
    still.observe(0.0, (1.0, 0.0, 0.0))
    still.command(0.0, 0.0, 0.0)
    # 60 s standing (a precise relocalisation, say): a gross fix is judged against the prediction
    assert still.observe(60.0, (1.4, 0.0, 0.0))[0] == "suspect"
    drove = Predictor(B, V, sigma_m=0.001, sigma_rad=math.radians(0.1))
    drove.observe(0.0, (1.0, 0.0, 0.0))
    drove.command(0.0, V, V)
    # 60 s of driving without a fix: too long a prediction to judge by, the fix starts afresh
    assert drove.observe(60.0, (1.4, 0.0, 0.0))[0] == "first"


def test_outlier_and_jump_are_told_apart():
    pred = Predictor(B, V, sigma_m=0.002, sigma_rad=0.005, ih_xy=(-3.0, 0.0))
    pose = (0.0, 0.0, 0.0)
    pred.observe(0.0, pose)
    assert pred.observe(1.0, (0.3, 0.2, 0.0))[0] == "suspect"
    assert pred.observe(2.0, (0.0, 0.0, 0.0))[0] == "ok"  # back on the prediction: it was an outlier
    assert pred._win.outliers == 1
    # a rotation of the fixes by 2 deg about the Imaging Head, yaw included: a jump
    a = math.radians(2.0)
    rot = (-3.0 + 3.0 * math.cos(a), 3.0 * math.sin(a), a)
    assert pred.observe(3.0, rot)[0] == "suspect"
    pred.observe(4.0, rot)
    jump, = pred._win.jumps
    assert jump["angle_rad"] == pytest.approx(a, abs=1e-6) and jump["dyaw_rad"] == pytest.approx(a, abs=1e-6)
    # with gating on, an outlier is replaced by the prediction
    pred.gate = True
    verdict, used = pred.observe(5.0, (rot[0] + 0.5, rot[1], rot[2]))
    assert verdict == "outlier" and used[0] == pytest.approx(rot[0], abs=1e-6)


def test_propagation_law():
    # a heading-rate error grows the cross-track error with the square of the distance
    e1 = cross_track_growth(0.3, V, omega_err=0.01)
    e2 = cross_track_growth(0.6, V, omega_err=0.01)
    assert e1 == pytest.approx(0.5 * 0.01 * (0.3 / V) ** 2 * V)
    assert e2 == pytest.approx(4 * e1)
    # a lateral drift grows it linearly
    assert cross_track_growth(0.5, V, v_lat=0.001) == pytest.approx(0.1)
    assert severity(0.5, V, 0.25, v_lat=0.001) == pytest.approx(0.4)
    assert cross_track_growth(0.0, V, omega_err=1.0) == 0.0


def test_hypothesis_verified_after_n_consistent_windows_and_dropped_when_evidence_vanishes():
    tracker = HypothesisTracker({"slip": "unmodelled"}, verify_after=3, drop_after=2)
    for t in (10, 20):
        tracker.update(t, {"slip": Evidence(True, 0.5)})
    h = tracker.get("slip")
    assert h is not None and not h.verified and h.category == "unmodelled"
    tracker.update(30, {"slip": None})  # an uninformative window changes nothing
    tracker.update(40, {"slip": Evidence(True, 0.7)})
    assert h.verified and h.severity == 0.7
    tracker.update(50, {"slip": Evidence(False)})
    assert tracker.get("slip") is not None  # one miss is not enough
    tracker.update(60, {"slip": Evidence(False)})
    assert tracker.get("slip") is None and h.dropped
    assert [c["change"] for c in tracker.history] == ["verified", "dropped"]
    # inconsistent evidence restarts the count
    for t, present in ((70, True), (80, True), (90, False), (100, True)):
        tracker.update(t, {"slip": Evidence(present)})
    assert not tracker.get("slip").verified


def test_link_delay_arithmetic_with_blackouts():
    link = Link(one_way_s=600.0)
    assert link.arrival(100.0) == 700.0
    assert link.round_trip(100.0, think_s=60.0) == 100 + 600 + 60 + 600
    link.add_blackout(50.0, 400.0)  # the request waits for the link
    assert link.arrival(100.0) == 1000.0
    link.add_blackout(1000.0, 1300.0)  # the answer waits too
    assert link.round_trip(100.0, think_s=0.0) == 400 + 600 + 300 + 600  # leaves at 400, back at 1900
    link.add_extra_delay(0.0, 5000.0, 120.0)
    assert link.arrival(2000.0) == 2000 + 600 + 120
    open_ended = Link(600.0)
    open_ended.add_blackout(0.0)
    assert math.isinf(open_ended.round_trip(10.0))


def test_detour_goes_round_an_avoid_zone_and_keeps_the_ends():
    waypoints = [(0.0, 0.0, 0.0), (4.0, 0.0, 0.0)]
    out = detour(waypoints, [(2.0, 0.05, 0.5)], margin_m=0.2)
    assert out[0] == waypoints[0] and out[-1][:2] == (4.0, 0.0)
    assert len(out) > 2
    for x, y, _ in out[1:-1]:
        assert math.hypot(x - 2.0, y - 0.05) >= 0.5  # every detour point is outside the zone
    assert all(y < 0.05 for _, y, _ in out[1:-1])  # the shorter way round
    assert detour(waypoints, [(2.0, 3.0, 0.5)]) == waypoints  # a zone off the path changes nothing


def test_the_track_asymmetry_test_reads_sparse_windows_too():
    """The real chain takes a fix every few seconds and dead-reckons between, so a 5-step window
    holds one fix: the asymmetry test must still rate it (before it needed 4 moving fixes a
    window, never got them on the real chain, and a degraded track went unrecognised)."""
    from types import SimpleNamespace

    from nkauto.isc.predictor import WindowFeatures
    from nkauto_builtin.hypotheses import Slip, TrackAsymmetry

    isc = SimpleNamespace(adapt=SimpleNamespace(track_factors=None, tendency_horizon_s=0.0),
                          tracker=SimpleNamespace(get=lambda kind: None))
    ctx = SimpleNamespace(isc=isc, control=SimpleNamespace(off_track_margin_m=0.05),
                          rover=SimpleNamespace(track_separation_m=0.2))
    sparse = WindowFeatures(100.0, steps=5, fixes=1, moving=1, fl=0.7, fr=1.0, information=5.0, speed_m_s=0.005)
    assert sparse.sparse
    ev = TrackAsymmetry().evaluate(sparse, ctx)
    assert ev is not None and ev.present and ev.estimate["asymmetry"] == pytest.approx(0.3)
    # a window of fixes at every step still needs 4 of them moving
    dense = WindowFeatures(100.0, steps=5, fixes=5, moving=3, fl=0.7, fr=1.0, information=5.0, speed_m_s=0.005)
    assert not dense.sparse and TrackAsymmetry().evaluate(dense, ctx) is None
    # and a sparse window without motion between its fixes tells nothing
    still = WindowFeatures(100.0, steps=5, fixes=1, moving=0, fl=0.7, fr=1.0, information=5.0, speed_m_s=0.005)
    assert TrackAsymmetry().evaluate(still, ctx) is None and Slip().evaluate(still, ctx) is None
