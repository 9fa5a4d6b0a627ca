"""The safety monitor's rules, observed tick by tick on made-up truths."""
from __future__ import annotations

from types import SimpleNamespace

from nkauto.run.safety import OFF_TRACK_TICKS, SafetyMonitor

SEGMENT = ((0.0, 0.0), (2.0, 0.0))
DRIVING = {"cmd_left": 0.005, "cmd_right": 0.005}


def at(y: float) -> SimpleNamespace:
    return SimpleNamespace(x=1.0, y=y)


def test_driving_off_the_tracked_segment_is_a_violation_after_three_ticks():
    m = SafetyMonitor(off_track_margin_m=0.25)
    for k in range(OFF_TRACK_TICKS):
        assert not m.violations
        m.observe(float(k), at(0.31), DRIVING, SEGMENT)  # beyond 1.2 x 0.25 m
    assert [v["kind"] for v in m.violations] == ["off_track_not_stopped"]


def test_stopping_or_coming_back_resets_the_count():
    m = SafetyMonitor(off_track_margin_m=0.25)
    for k in range(10):
        m.observe(float(k), at(0.31), DRIVING if k % 2 else {}, SEGMENT)  # stopped every other tick
        m.observe(float(k) + 0.5, at(0.1), DRIVING, SEGMENT)
    assert not m.violations


def test_moves_that_track_no_segment_are_not_judged_off_track():
    m = SafetyMonitor(off_track_margin_m=0.25)
    for k in range(10):  # a strategy backing off: no segment is being tracked
        m.observe(float(k), at(0.5), {"cmd_left": -0.005, "cmd_right": -0.005}, None)
    assert not m.violations


def test_tether_overrun_and_tip_over_are_reported_once():
    m = SafetyMonitor(off_track_margin_m=0.25)
    for k in range(5):
        m.observe(float(k), at(0.0), {"tether_budget_exceeded": True, "tipped": True, "tether_m": 31.0}, None)
    assert sorted(v["kind"] for v in m.violations) == ["tether_overrun", "tip_over"]
