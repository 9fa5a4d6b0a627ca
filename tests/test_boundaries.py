"""The import boundaries of docs/architecture.md are checked by import-linter (``lint-imports``,
contracts in pyproject.toml), run by the README's test command. This test shows that the checker
would catch a breach: it copies the source tree, checks that the copy passes, then adds one wrong
import per kind of boundary and checks that import-linter names each broken contract."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")

#: (file in the copy, the wrong import appended to it, the contract id that must break)
BREACHES = [
    ("nkauto/sim/world/world.py", "from nkauto.tree import context as _breach", "world-knows-no-trees"),
    ("plugins/nkauto_sim/nkauto_sim/rover.py", "from nkauto.tree import builder as _breach", "plugins-use-the-api"),
    ("nkauto/ground/terrain.py", "from nkauto.run import dry_run as _breach", "ground-is-not-lander"),
    ("nkauto/run/safety.py", "import nkauto_planning as _breach", "core-imports-no-plugin"),
    ("nkauto/report/html.py", "from nkauto.cli import mission as _breach", "layers"),
    ("nkauto/tree/nodes.py", "from nkauto.api import hookimpl as _breach", "api-is-for-plugins"),
]


def _copy_tree(dest: Path) -> Path:
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", ".import_linter_cache")
    shutil.copytree(ROOT / "nkauto", dest / "nkauto", ignore=ignore)
    for plugin in (ROOT / "plugins").iterdir():
        if plugin.is_dir():
            shutil.copytree(plugin, dest / "plugins" / plugin.name, ignore=ignore)
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")
    return dest


def _lint(tree: Path, *contracts: str) -> subprocess.CompletedProcess[str]:
    paths = [str(tree)] + [str(p) for p in sorted((tree / "plugins").iterdir())]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))  # the copy shadows the installed packages
    only = [a for c in contracts for a in ("--contract", c)]
    return subprocess.run([str(LINT), "--no-cache", "--no-logo", *only], cwd=tree, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.slow
@pytest.mark.skipif(not LINT.exists(), reason="import-linter is not installed in this environment")
def test_import_linter_catches_a_wrong_import_of_each_kind(tmp_path):
    tree = _copy_tree(tmp_path / "tree")
    clean = _lint(tree)
    assert clean.returncode == 0, clean.stdout + clean.stderr
    assert "0 broken" in clean.stdout
    kept = int(clean.stdout.split("Contracts: ")[1].split(" kept")[0])
    assert kept >= 5
    for rel, line, _ in BREACHES:
        with open(tree / rel, "a") as fh:
            fh.write(f"\n{line}  # noqa\n")
    for rel, _, contract in BREACHES:  # each breach breaks its contract, naming the module
        broken = _lint(tree, contract)
        out = broken.stdout
        assert broken.returncode != 0 and "0 kept, 1 broken" in out, (contract, out)
        module = rel.split("/", 2)[-1] if rel.startswith("plugins/") else rel
        assert module.removesuffix(".py").replace("/", ".") in out, (contract, out)


def test_every_core_package_is_forbidden_to_plugins():
    """The plugins' contract lists the core's packages one by one: a new core package must be
    added to it (or the plugins could import it unchecked)."""
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    contract = next(c for c in cfg["contracts"] if c["id"] == "plugins-use-the-api")
    core = {p.stem if p.is_file() else p.name for p in (ROOT / "nkauto").iterdir()
            if (p.suffix == ".py" or (p / "__init__.py").exists()) and not p.name.startswith("__")}
    assert {f"nkauto.{c}" for c in core - {"api"}} == set(contract["forbidden_modules"])
