"""The plugin host: discovery, a third-party plugin end to end, containment, boundaries."""
from __future__ import annotations

import ast
import math
import types
from pathlib import Path

import pytest

from nkauto.api import Leaf, PathPlan, Status, hookimpl, spec
from nkauto.plugin_host import create_host

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "missions" / "demo.yaml"


class Spin(Leaf):
    """Turn on the spot for ``seconds``."""

    level = "action"

    def initialise(self):
        self.until = self.ctx.t_s + self.args["seconds"]

    def step(self):
        if self.ctx.t_s >= self.until:
            self.ctx.rover.stop()
            return Status.SUCCESS
        v = self.ctx.rover.max_speed_m_s
        self.ctx.rover.set_track_speeds(-v, v)
        return Status.RUNNING


class DoglegPlanner:
    def plan(self, start, goal, mission):
        mid = (goal[0], start[1])
        h1 = math.atan2(mid[1] - start[1], mid[0] - start[0])
        h2 = math.atan2(goal[1] - mid[1], goal[0] - mid[0])
        return PathPlan([(start[0], start[1], h1), (*mid, h2), (*goal, h2)], planner="dogleg")


def third_party_plugin() -> types.SimpleNamespace:
    @hookimpl
    def nkauto_register_leaves(registry):
        registry.add("spin", Spin, level="action", params={"seconds": spec.Num(unit="s", min=0)})

    @hookimpl
    def nkauto_register_planners(registry):
        registry.add("dogleg", lambda mission, options, rng: DoglegPlanner())

    return types.SimpleNamespace(nkauto_register_leaves=nkauto_register_leaves,
                                 nkauto_register_planners=nkauto_register_planners)


def test_builtin_plugins_are_discovered_through_entry_points():
    host = create_host()
    names = {row["name"] for row in host.describe()}
    assert {"builtin", "sim", "standins"} <= names
    assert host.registry("leaf type").get("track_segment").plugin == "builtin"
    assert host.registry("rover interface").get("pymunk_world").plugin == "sim"
    assert not host.load_errors


def test_a_third_party_plugin_adds_a_leaf_and_swaps_the_planner(nk_mission, nk_run):
    host = create_host([("my_rover_plugin", third_party_plugin())])
    mission = nk_mission(DEMO)
    mission.plugins["planner"] = "dogleg"
    mission.plugin_options.pop("straight_line", None)
    excursion = mission.routines["excursion"]
    excursion.tree = {"sequence": [{"spin": {"seconds": 30}}, excursion.tree]}
    from nkauto.testing import run_mission

    outcome = run_mission(mission, host=host, seed=7)
    assert outcome.summary["outcome"] == "SUCCESS"
    assert {p.planner for p in outcome.ctx.plans} == {"dogleg"}
    assert all(len(p.waypoints) == 3 for p in outcome.ctx.plans)
    assert abs(outcome.driven[30][0] - outcome.driven[0][0]) < 0.01  # spun in place for 30 s first


def test_plugin_exceptions_become_failure_and_are_recorded(nk_mission):
    class Exploding:
        def plan(self, start, goal, mission):
            raise ZeroDivisionError("boom")

    @hookimpl
    def nkauto_register_planners(registry):
        registry.add("exploding", lambda mission, options, rng: Exploding())

    host = create_host([("explosive", types.SimpleNamespace(nkauto_register_planners=nkauto_register_planners))])
    mission = nk_mission(DEMO)
    mission.plugins["planner"] = "exploding"
    mission.plugin_options.pop("straight_line", None)
    from nkauto.testing import run_mission

    outcome = run_mission(mission, host=host, seed=7)
    assert outcome.summary["outcome"] == "FAILURE"  # the run ended normally, no exception
    errors = outcome.summary["plugin_errors"]
    assert errors and all(e["plugin"] == "explosive" for e in errors)
    assert "ZeroDivisionError: boom" in errors[0]["error"]
    assert errors[0]["behaviour"].startswith("plan_path")
    assert "relocalise_and_retry" in outcome.strategies()  # the ISC pool got its chance


def test_a_plugin_that_raises_while_registering_does_not_stop_the_others():
    @hookimpl
    def nkauto_register_leaves(registry):
        raise RuntimeError("bad plugin")

    host = create_host([("bad", types.SimpleNamespace(nkauto_register_leaves=nkauto_register_leaves))])
    assert any("bad" in e and "bad plugin" in e for e in host.load_errors)
    assert "track_segment" in host.registry("leaf type")


def test_duplicate_names_keep_the_first_and_warn():
    @hookimpl
    def nkauto_register_leaves(registry):
        registry.add("localise", Spin, level="action")

    host = create_host([("copycat", types.SimpleNamespace(nkauto_register_leaves=nkauto_register_leaves))])
    assert host.registry("leaf type").get("localise").plugin == "builtin"
    assert any("copycat" in c for c in host.conflicts())


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize("plugin", sorted(p.name for p in (ROOT / "plugins").iterdir() if p.is_dir()))
def test_plugins_import_only_the_public_api(plugin):
    for path in (ROOT / "plugins" / plugin).rglob("*.py"):
        nk = {m for m in _imports(path) if m.split(".")[0] == "nkauto"}
        assert nk <= {"nkauto.api"}, f"{path} imports {nk}"


def test_core_never_imports_a_plugin_and_the_world_knows_no_trees():
    plugin_packages = {p.name for p in (ROOT / "plugins").iterdir() if p.is_dir()}
    for path in (ROOT / "nkauto").rglob("*.py"):
        tops = {m.split(".")[0] for m in _imports(path)}
        assert not tops & plugin_packages, f"{path} imports a plugin"
    for path in (ROOT / "nkauto" / "world").rglob("*.py"):
        text = path.read_text()
        assert "py_trees" not in _imports(path) and "from ..tree" not in text and "from ..runner" not in text, path
