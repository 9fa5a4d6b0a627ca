"""Atomic outputs: what a killed writer leaves behind is swept by the next one, what a running
writer stages is not."""
from __future__ import annotations

import subprocess
import sys
import textwrap

from nkauto.files import OWNER_FILE, StagingDir, replace_dir


def _killed_writer(target) -> None:
    """A process that stages a report for ``target`` and is SIGKILLed before it commits."""
    code = textwrap.dedent(f"""
        import os, signal
        from nkauto.files import StagingDir
        stage = StagingDir({str(target)!r})
        stage.path("summary.json").write_text("{{}}")
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", code], timeout=60)
    assert proc.returncode == -9


def test_a_killed_runs_staging_folder_is_swept_by_the_next_run(tmp_path):
    target = tmp_path / "report"
    _killed_writer(target)
    left = list(tmp_path.glob(".report.*"))
    assert len(left) == 1 and (left[0] / "summary.json").exists()   # what SIGKILL leaves
    with StagingDir(target) as stage:
        stage.path("summary.json").write_text("{}")
    assert list(tmp_path.glob(".report.*")) == []
    assert sorted(p.name for p in target.iterdir()) == ["summary.json"]   # no owner file published


def test_a_running_writers_staging_folder_is_kept(tmp_path):
    target = tmp_path / "report"
    first = StagingDir(target)        # this process: still writing
    with StagingDir(target) as second:
        second.path("a.txt").write_text("a")
    assert first.tmp.is_dir() and (first.tmp / OWNER_FILE).exists()
    first.abort()


def test_replace_dir_sweeps_a_killed_writers_folder_too(tmp_path):
    target = tmp_path / "pano"
    _killed_writer(target)
    with replace_dir(target) as tmp:
        (tmp / "panorama.yaml").write_text("x")
    assert list(tmp_path.glob(".pano.*")) == []
    assert sorted(p.name for p in target.iterdir()) == ["panorama.yaml"]
