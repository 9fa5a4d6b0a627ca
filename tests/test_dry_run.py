"""Dry runs are deterministic for a seed, and the seed really matters."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "missions" / "demo.yaml"


def _without_wall(summary):
    return {k: v for k, v in summary.items() if k not in ("wall_s", "realtime_factor")}


@pytest.mark.slow
def test_same_seed_same_run_other_seed_other_noise(nk_mission, nk_run):
    a = nk_run(nk_mission(DEMO), seed=11)
    b = nk_run(nk_mission(DEMO), seed=11)
    c = nk_run(nk_mission(DEMO), seed=12)
    assert _without_wall(a.summary) == _without_wall(b.summary)
    assert np.array_equal(a.driven, b.driven) and np.array_equal(a.estimated, b.estimated, equal_nan=True)
    assert not np.array_equal(a.estimated, c.estimated, equal_nan=True)  # localiser noise follows the seed
    assert c.summary["sites_reached"] == ["A", "B", "C"]


def test_time_limit_ends_the_run_as_timeout(nk_mission, nk_run):
    outcome = nk_run(nk_mission(DEMO), seed=7, time_limit_s=200)
    assert outcome.summary["outcome"] == "TIMEOUT"
    # the run ends at the first tick at or after the limit (a capture in it takes its frames' time)
    assert 200 <= outcome.summary["sim_time_s"] < 201
    assert outcome.summary["sites_reached"] == []


def test_a_run_on_a_test_double_says_so_and_the_real_chain_does_not(nk_mission, nk_run):
    from nkauto.testing import on_test_double

    double = nk_run(on_test_double(nk_mission(DEMO)), seed=7, time_limit_s=20)
    assert {"role": "localiser", "plugin": "truth_noise"} in [
        {k: d[k] for k in ("role", "plugin")} for d in double.summary["test_doubles"]]
    real = nk_run(nk_mission(DEMO), seed=7, time_limit_s=20)
    assert real.summary["plugins"]["localiser"] == "stereo_pose"
    assert real.summary["test_doubles"] == []
