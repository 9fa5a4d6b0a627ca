"""nkauto's pytest plugin seen from a user's test suite: reports of failing runs kept and shown,
tests parametrised over a fault catalogue, the nk_run marker."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from nkauto.testing import catalogue_faults

ROOT = Path(__file__).resolve().parent.parent

USER_TESTS = '''
MISSION = """
nkauto: 1
name: tiny
include: [nkauto:standard]
world:
  terrain: {generate: {size_m: [6, 6], resolution_m: 0.1, relief_m: 0.0}}
  lander: {position_m: [-2, 0], radius_m: 0.5, tether_anchor_m: [-1.5, 0]}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [-1.0, 0.0], heading_deg: 0}}
  tether: {budget_m: 20}
control: {time_limit_s: 600}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: straight_line}
sites:
  A: {position_m: [0.0, 0.0]}
plan:
  - excursion: {sites: [A]}
"""


def test_reaches_a(nk_mission_text, nk_run):
    nk_run(nk_mission_text(MISSION)).assert_reached("A")


def test_reaches_a_far_too_precisely(nk_mission_text, nk_run):
    nk_run(nk_mission_text(MISSION)).assert_reached("A", max_error_m=1e-9)
'''


def test_a_failing_tests_runs_are_kept_as_reports_and_named_in_the_failure(tmp_path):
    (tmp_path / "test_user.py").write_text(USER_TESTS)
    keep = tmp_path / "kept"
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_user.py",
                           "--nk-keep-reports", str(keep), "-m", "nk_run"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1, proc.stdout + proc.stderr   # one passed, one failed
    assert "1 failed, 1 passed" in proc.stdout
    kept = sorted(p.relative_to(keep).as_posix() for p in keep.rglob("report.html"))
    assert kept == ["test_user.py__test_reaches_a_far_too_precisely/run-1/report.html"], kept
    assert "nkauto reports" in proc.stdout and str(keep / kept[0]) in proc.stdout
    for name in ("summary.json", "tree.svg", "trajectory.png"):   # what docs/testing.md promises
        assert (keep / kept[0]).parent.joinpath(name).is_file(), name


def test_catalogue_faults_parametrises_one_test_per_fault_kind():
    params = catalogue_faults()
    ids = [p.id for p in params]
    assert len(ids) == 15 and len(set(ids)) == 15 and "loose_soil" in ids
    assert all(p.values[0].kind == p.id for p in params)
