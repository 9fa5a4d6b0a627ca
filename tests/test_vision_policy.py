"""The range policy of the stereo_pose localiser: which localisation mode for a range, handover
on failures, retry of the nearer mode, hysteresis."""
from __future__ import annotations

import pytest

from nkauto.api import camera as cm
from nkauto_vision.policy import RangePolicy


@pytest.fixture
def policy() -> RangePolicy:
    return RangePolicy(cm.stereo_rig(), min_snr=3.0, max_sequences=16)


def test_modes_follow_the_marker_snr_of_the_head(policy):
    single, stacked = policy.limits_m()
    rig = cm.stereo_rig()
    # the limits are where the marker SNR (one sequence, or 16 averaged) meets min_snr
    assert rig.marker_snr(single) == pytest.approx(3.0, rel=0.02)
    assert rig.marker_snr(stacked) * 4.0 == pytest.approx(3.0, rel=0.02)
    assert policy.choose(1.6).name == "am"
    mid = policy.choose(0.5 * (single + stacked))
    assert mid.name == "am_stacked" and 2 <= mid.sequences <= 16
    assert policy.choose(stacked + 2.0).name == "passive"


def test_more_sequences_farther_out(policy):
    single, stacked = policy.limits_m()
    near = policy.choose(single + 0.4).sequences
    policy.forget()
    far = policy.choose(stacked - 0.1).sequences
    assert near < far <= 16


def test_failures_hand_over_and_good_fixes_bring_the_nearer_mode_back(policy):
    assert policy.choose(2.0).name == "am"
    for _ in range(policy.escalate_after):
        policy.report(policy.choose(2.0), ok=False)
    mode = policy.choose(2.0)
    assert mode.name == "am_stacked" and "failed" in mode.why
    for _ in range(policy.retry_after - 1):
        policy.report(policy.choose(2.0), ok=True)
        assert policy.choose(2.0).name == "am_stacked"
    policy.report(policy.choose(2.0), ok=True)
    assert policy.choose(2.0).name == "am"


def test_hysteresis_keeps_a_mode_near_its_boundary(policy):
    single, _ = policy.limits_m()
    assert policy.choose(single + 0.1).name == "am_stacked"
    assert policy.choose(single - 0.1).name == "am_stacked"  # within the hysteresis: stays out
    assert policy.choose(single - policy.hysteresis_m - 0.05).name == "am"


def test_passive_only_never_uses_the_markers():
    p = RangePolicy(cm.stereo_rig(), passive_only=True)
    assert {p.choose(r).name for r in (1.0, 5.0, 20.0)} == {"passive"}


def test_limits_follow_a_change_of_settings_or_head(policy):
    import dataclasses
    single, stacked = policy.limits_m()
    policy.min_snr = 6.0   # a stricter SNR: both limits come in
    s2, k2 = policy.limits_m()
    assert s2 < single and k2 < stacked
    policy.rig.photometry = dataclasses.replace(policy.rig.photometry, noise_dn=16.0)  # a noisier head
    s3, _ = policy.limits_m()
    assert s3 < s2
    assert s3 == pytest.approx(RangePolicy(policy.rig, min_snr=6.0).limits_m()[0])
