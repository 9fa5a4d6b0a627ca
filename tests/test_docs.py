"""The examples in docs/ run: the mission-format example validates and dry-runs."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from nkauto.host.host import create_host
from nkauto.mission import load_mission
from nkauto.run.dry_run import DryRun
from nkauto.run.prepare import prepare

ROOT = Path(__file__).resolve().parent.parent


def yaml_blocks(doc: str) -> list[str]:
    return re.findall(r"```yaml\n(.*?)```", (ROOT / "docs" / doc).read_text(), flags=re.S)


def test_mission_format_example_validates_and_runs(tmp_path, monkeypatch, capsys):
    """From an empty folder outside the repository: the example includes ``nkauto:standard``."""
    from nkauto.cli import main

    assert not tmp_path.resolve().is_relative_to(ROOT)
    (tmp_path / "example.yaml").write_text(yaml_blocks("mission-format.md")[0])
    monkeypatch.chdir(tmp_path)
    assert main(["validate", "example.yaml"]) == 0
    assert "example.yaml: ok" in capsys.readouterr().out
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


@pytest.mark.slow
def test_the_plugin_guides_example_plugin_works_as_written(tmp_path, capsys):
    """docs/plugins.md's example, executed as a module and loaded as a plugin: its leaf, planner
    (with its option), fault type and command all do what the guide says."""
    import types

    import numpy as np

    from nkauto.cli import main
    from nkauto.testing import make_fault, on_test_double, run_mission

    guide = (ROOT / "docs" / "plugins.md").read_text()
    code = re.findall(r"```python\n(# my_rover_plugin/__init__.py\n.*?)```", guide, flags=re.S)[0]
    module = types.ModuleType("my_rover_plugin")
    exec(compile(code, "docs/plugins.md", "exec"), module.__dict__)  # noqa: S102 - the doc's own example
    host = create_host([("my_rover_plugin", module)])
    assert not [e for e in host.load_errors if "my_rover_plugin" in e]
    assert host.api_versions["my_rover_plugin"] == "1.0"
    # on the truth_noise test double: the fault's 2 cm must stand out of a known 4 mm noise
    mission = on_test_double(load_mission(ROOT / "missions" / "demo.yaml"))
    mission.plugins["planner"] = "dogleg"
    mission.plugin_options["dogleg"] = {"corner_first": "y"}
    excursion = mission.routines["excursion"]
    excursion.tree = {"sequence": [{"spin": {"seconds": 30}}, excursion.tree]}
    outcome = run_mission(mission, host=host, seed=7,
                          faults=[make_fault("shift_north", start_s=100, duration_s=200, shift_m="2 cm")])
    plans = outcome.ctx.plans
    assert plans and all(p.planner == "dogleg" for p in plans)
    first = plans[0].waypoints   # (a later plan may carry an ISC detour's extra waypoints)
    assert len(first) == 3
    assert first[1][0] == first[0][0]  # corner_first: y - the first leg keeps x
    assert np.hypot(*(outcome.driven[30] - outcome.driven[0])) < 0.01  # spun in place for 30 s
    shift = (outcome.estimated - outcome.driven)[120:280, 1]
    assert abs(np.nanmedian(shift) - 0.02) < 0.004
    assert main(["hello", "doc"], host=host) == 0 and capsys.readouterr().out == "hello doc\n"


def test_the_plugin_guides_kernel_example_agrees_with_its_numpy_twin():
    """docs/plugins.md's compiled-kernel example, executed as written (no source file to cache
    next to): the kernel's row sums equal the numpy twin's."""
    import types

    import numpy as np

    from nkauto import jit

    guide = (ROOT / "docs" / "plugins.md").read_text()
    code = re.findall(r"```python\n(import numpy as np\nfrom nkauto.api import jit\n.*?)```", guide, flags=re.S)[0]
    module = types.ModuleType("kernel_example")
    exec(compile(code, "<docs/plugins.md>", "exec"), module.__dict__)  # noqa: S102 - the doc's own example
    a = np.random.default_rng(3).normal(size=(5, 7))
    fast = module.row_sums(a)
    with jit.use_compiled(False):
        ref = module.row_sums(a)
    assert np.allclose(fast, ref, rtol=1e-12) and np.allclose(ref, a.sum(axis=1))
    assert (module.ROW_SUMS is None) == (not jit.AVAILABLE)
