"""The examples in docs/ run: the mission-format example validates and dry-runs."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

from nkauto.host.host import create_host
from nkauto.mission import load_mission
from nkauto.run.dry_run import DryRun
from nkauto.run.prepare import prepare

ROOT = Path(__file__).resolve().parent.parent


def yaml_blocks(doc: str) -> list[str]:
    return re.findall(r"```yaml\n(.*?)```", (ROOT / "docs" / doc).read_text(), flags=re.S)


def test_mission_format_example_validates_and_runs(tmp_path):
    shutil.copytree(ROOT / "missions" / "lib", tmp_path / "lib")
    (tmp_path / "example.yaml").write_text(yaml_blocks("mission-format.md")[0])
    mission = load_mission(tmp_path / "example.yaml")
    mission.control.time_limit_s = 300
    prepared = prepare(mission, create_host())
    assert [f[0].kind for f in prepared.faults] == ["loose_soil"]
    result = DryRun(prepared).run()
    assert result.summary["ticks"] > 100  # it really drove, towards site A


def test_testing_guide_fault_file_is_valid(tmp_path):
    from nkauto.mission import load_faults

    block = next(b for b in yaml_blocks("testing.md") if b.lstrip().startswith("# faults.yaml"))
    (tmp_path / "faults.yaml").write_text(block)
    faults = load_faults(tmp_path / "faults.yaml")
    prepared = prepare(load_mission(ROOT / "missions" / "demo.yaml"), create_host(), faults)
    assert [f[0].kind for f in prepared.faults] == ["degraded_track", "localisation_dropout"]
