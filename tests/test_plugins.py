"""The plugin host: discovery, a third-party plugin end to end, containment, boundaries."""
from __future__ import annotations

import math
import types
from pathlib import Path

import pytest

from nkauto.api import Leaf, PathPlan, Status, hookimpl, spec
from nkauto.host.host import create_host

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
        registry.add("dogleg", lambda build: DoglegPlanner())

    return types.SimpleNamespace(nkauto_register_leaves=nkauto_register_leaves,
                                 nkauto_register_planners=nkauto_register_planners)


def test_builtin_plugins_are_discovered_through_entry_points():
    host = create_host()
    names = {row["name"] for row in host.describe()}
    assert {"builtin", "sim", "standins"} <= names
    assert host.registry("leaf type").get("track_segment").plugin == "builtin"
    assert host.registry("rover interface").get("pymunk_world").plugin == "sim"
    assert not host.load_errors


@pytest.mark.slow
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
        registry.add("exploding", lambda build: Exploding())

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
    why = outcome.summary["failure"]   # what the console and the report say first
    assert why["node"].endswith("/plan_path(site=A)") and "ZeroDivisionError: boom" in why["feedback"]
    assert "relocalise_and_retry" in why["strategies"] and why["sites_not_reached"][0] == "A"
    assert why["reason"].startswith("FAILURE; at ") and "plan_path(site=A)" in why["reason"]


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


# ---------------------------------------------------------------------------- the contract


def test_a_misspelled_hook_refuses_the_plugin_with_one_line_naming_it():
    @hookimpl
    def nkauto_register_leafs(registry):  # noqa: ARG001 - the typo is the point
        raise AssertionError("never called")

    def nkauto_register_planner(registry):  # no @hookimpl: still a hook name, still caught
        raise AssertionError("never called")

    host = create_host([("typo", types.SimpleNamespace(nkauto_register_leafs=nkauto_register_leafs)),
                        ("typo2", types.SimpleNamespace(nkauto_register_planner=nkauto_register_planner))])
    errors = [e for e in host.load_errors if "typo" in e]
    assert errors == [
        "plugin 'typo' refused: it implements 'nkauto_register_leafs', which is no nkauto hook "
        "(did you mean 'nkauto_register_leaves'?); hooks: docs/plugins.md",
        "plugin 'typo2' refused: it implements 'nkauto_register_planner', which is no nkauto hook "
        "(did you mean 'nkauto_register_planners'?); hooks: docs/plugins.md"]
    assert not host.pm.has_plugin("typo") and "track_segment" in host.registry("leaf type")


def test_a_hook_with_the_wrong_arguments_is_refused_naming_the_plugin():
    @hookimpl
    def nkauto_register_leaves(reg):  # the spec's argument is 'registry'
        raise AssertionError("never called")

    host = create_host([("badargs", types.SimpleNamespace(nkauto_register_leaves=nkauto_register_leaves))])
    (err,) = [e for e in host.load_errors if "badargs" in e]
    assert err.startswith("plugin 'badargs' refused:") and "reg" in err
    assert not host.pm.has_plugin("badargs")


@pytest.mark.parametrize("declared, why", [
    ("2.0", "needs nkauto API 2.0, this nkauto provides API 1.0 (another major version)"),
    ("1.9", "needs nkauto API 1.9, this nkauto provides only API 1.0"),
    ("one", "declares NKAUTO_API = 'one', which is not a version like \"1.0\""),
])
def test_a_plugin_needing_another_api_version_is_refused_with_its_name(declared, why):
    from nkauto.api import API_VERSION

    assert API_VERSION == "1.0"
    plugin = types.SimpleNamespace(NKAUTO_API=declared, nkauto_register_leaves=hookimpl(
        lambda registry: registry.add("spin", Spin, level="action")))
    host = create_host([("future", plugin)])
    assert f"plugin 'future' refused: it {why}" in host.load_errors
    assert "spin" not in host.registry("leaf type")


def test_api_declarations_are_recorded_and_a_missing_one_is_a_warning():
    ok = types.SimpleNamespace(NKAUTO_API="1.0", nkauto_register_leaves=hookimpl(
        lambda registry: registry.add("spin", Spin, level="action")))
    silent = types.SimpleNamespace(nkauto_register_strategies=hookimpl(lambda registry: None))
    host = create_host([("current", ok), ("silent", silent)])
    assert host.api_versions["current"] == "1.0" and host.api_versions["builtin"] == "1.0"
    assert host.registry("leaf type").get("spin").plugin == "current"
    assert any(w.startswith("plugin 'silent' declares no NKAUTO_API") for w in host.warnings)


def test_hooks_go_through_pluggys_hook_caller_so_wrappers_see_every_plugin():
    seen = {}

    @hookimpl(wrapper=True)
    def nkauto_register_leaves(registry):
        result = yield  # every other plugin's implementation runs inside
        seen["leaves"] = set(registry.names())
        return result

    create_host([("observer", types.SimpleNamespace(nkauto_register_leaves=nkauto_register_leaves))])
    assert {"track_segment", "rotate_to", "plan_path"} <= seen["leaves"]


def test_a_part_that_does_not_fit_its_role_is_refused_naming_the_plugin():
    from nkauto.api import Build
    from nkauto.host import PartRefused

    class NotAPlanner:
        def route(self, start, goal):  # no plan(): not a nkauto.api.Planner
            return []

    plugin = types.SimpleNamespace(nkauto_register_planners=hookimpl(
        lambda registry: registry.add("odd", lambda build: NotAPlanner())))
    host = create_host([("oddplugin", plugin)])
    with pytest.raises(PartRefused, match=r"plugin 'oddplugin': planner 'odd' is a NotAPlanner without plan "
                                          r"of nkauto.api.Planner"):
        host.registry("planner").make("odd", Build("odd"))


def test_a_plugin_adds_a_subcommand_and_cannot_take_a_builtin_name(capsys):
    from nkauto.cli import build_parser, main

    def hello(args):
        print(f"hello {args.who}")
        return 0

    @hookimpl
    def nkauto_add_commands(commands):
        commands.add("hello", "greet", hello).add_argument("who")
        commands.add("validate", "a clash with the built-in command", hello)
        commands.add_bench("hello", "a benchmark of the plugin", hello).add_argument("who")

    host = create_host([("greeter", types.SimpleNamespace(nkauto_add_commands=nkauto_add_commands))])
    assert main(["hello", "world"], host=host) == 0
    assert capsys.readouterr().out == "hello world\n"
    assert main(["bench", "hello", "bench"], host=host) == 0
    assert capsys.readouterr().out == "hello bench\n"
    parser = build_parser(host)
    assert parser.parse_args(["validate", "m.yaml"]).func.__module__ == "nkauto.cli.mission"  # not replaced


@pytest.mark.slow
def test_a_third_party_fault_type_changes_what_the_localiser_returns(nk_mission):
    """A fault type written only against nkauto.api (no core edit): while active it shifts every
    fix 2 cm north, and the dry run's estimates show exactly that shift."""
    import numpy as np

    from nkauto.api import Fault, Fix, PartWrapper, spec
    from nkauto.testing import make_fault, run_mission

    class ShiftedFixes(PartWrapper):
        def __init__(self, part, fault):
            super().__init__(part)
            self.fault = fault

        def fix(self, rover, t_s):
            fix = self.wrapped_part.fix(rover, t_s)
            if not (self.fault.active and fix.ok):
                return fix
            return Fix(fix.t_s, fix.x, fix.y + self.fault.params["shift_m"], fix.yaw, covariance=fix.covariance,
                       source=fix.source + " (shifted)")

    class ShiftNorth(Fault):
        """Every fix shifted north by shift_m while active."""

        def wrap(self, role, part, mission):
            return ShiftedFixes(part, self) if role == "localiser" else part

    plugin = types.SimpleNamespace(NKAUTO_API="1.0", nkauto_register_fault_types=hookimpl(
        lambda registry: registry.add("shift_north", ShiftNorth, params={"shift_m": spec.Num(unit="m")})))
    host = create_host([("shifter", plugin)])
    mission = nk_mission(DEMO)
    outcome = run_mission(mission, host=host, seed=7,
                          faults=[make_fault("shift_north", start_s=100, duration_s=200, shift_m="2 cm")])
    error = outcome.estimated - outcome.driven  # estimate minus truth, per tick (1 Hz)
    during, before = error[110:290], error[10:90]
    assert abs(np.nanmedian(during[:, 1]) - 0.02) < 0.004
    assert abs(np.nanmedian(before[:, 1])) < 0.004
    assert [f["kind"] for f in outcome.summary["faults_injected"]] == ["shift_north"]


def test_the_node_manifest_gives_each_parts_role_level_parameters_and_ports(tmp_path, capsys):
    """`plugins --json` is a node palette (role, level, parameters with units and defaults,
    blackboard reads and writes, docs); `plugins --doc` writes a reference page per role."""
    import json

    from nkauto.cli import main

    assert main(["plugins", "--json"]) == 0
    nodes = {(n["role"], n["name"]): n for n in json.loads(capsys.readouterr().out)["nodes"]}
    track = nodes[("leaf type", "track_segment")]
    assert track["level"] == "piloting" and track["plugin"] == "builtin" and track["doc"]
    assert {"nav/psl", "nav/segment"} <= set(track["reads"]) and "nav/fix" in track["writes"]
    stall = next(p for p in track["parameters"] if p["name"] == "stall_s")
    assert (stall["unit"], stall["required"], stall["default"]) == ("s", False, 60.0)
    assert ("planner", "hierarchical_astar") in nodes and ("fault type", "loose_soil") in nodes
    assert main(["plugins", "--doc", str(tmp_path / "ref")]) == 0
    leaves = (tmp_path / "ref" / "leaves.md").read_text()
    assert "## `track_segment`" in leaves and "| `stall_s` | s | 60.0 |" in leaves
    assert "(leaves.md)" in (tmp_path / "ref" / "README.md").read_text()


def test_a_plugin_that_failed_to_load_is_named_where_its_part_is_missing():
    """'unknown planner two_leg' alone hid the cause (it needed -v): the error names the plugin
    that failed to load."""
    from nkauto.errors import MissionError

    @hookimpl
    def nkauto_register_planners(registry):
        raise ImportError("No module named 'shapely'")

    host = create_host([("two_leg_plugin", types.SimpleNamespace(nkauto_register_planners=nkauto_register_planners))])
    with pytest.raises(MissionError) as err:
        host.registry("planner").get("two_leg")
    assert "plugin 'two_leg_plugin' failed in nkauto_register_planners: ImportError" in str(err.value)
