"""The tree builder and the core composites: levels, expansion, recovery, segment iteration."""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import py_trees
import pytest
from py_trees.common import Status

from nkauto import levels
from nkauto.contract.keys import PSL_KEY, SEGMENT_KEY
from nkauto.host.host import create_host
from nkauto.report import node_list
from nkauto.tree.blackboard import RunBlackboard
from nkauto.tree.builder import TreeBuilder
from nkauto.tree.nodes import ForEachSegment, Recovery
from nkauto.types import PathPlan

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def host():
    return create_host()


def build(mission, host):
    return TreeBuilder(mission, host.registry("leaf type"), host.registry("strategy")).build()


def test_nested_routines_descend_strictly_in_level(nk_mission, host):
    root = build(nk_mission(ROOT / "missions" / "ring_survey.yaml"), host)

    def walk(node, ceiling):
        if getattr(node, "nk_kind", None) == "routine":
            assert levels.rank(node.nk_level) < ceiling, node.name
            ceiling = levels.rank(node.nk_level)
        elif getattr(node, "nk_kind", None) == "leaf":
            assert levels.rank(node.nk_level) <= ceiling, node.name
        for child in node.children:
            walk(child, ceiling)

    walk(root, len(levels.LEVELS))
    visits = [n for n in node_list(root) if n.name.startswith("visit_site(")]
    assert len(visits) == 20  # for_each expanded once per site of both excursions
    assert visits[0].name == "visit_site(site=S01)" and visits[-1].name == "visit_site(site=S20)"


def test_build_routine_builds_one_routine_with_checked_arguments(nk_mission, host):
    from nkauto.errors import MissionError

    mission = nk_mission(ROOT / "missions" / "demo.yaml")
    builder = TreeBuilder(mission, host.registry("leaf type"), host.registry("strategy"))
    node = builder.build_routine("reach_site", {"site": "B"})
    assert node.name == "reach_site(site=B)" and (node.nk_kind, node.nk_level) == ("routine", "task")
    leaves = [n.name for n in node.iterate() if getattr(n, "nk_kind", None) == "leaf"]
    assert "plan_path(site=B)" in leaves and any(n.startswith("track_segment") for n in leaves)
    with pytest.raises(MissionError, match="unknown site 'Z'"):
        builder.build_routine("reach_site", {"site": "Z"})
    with pytest.raises(MissionError, match="routine 'reach_site' needs parameter 'site'"):
        builder.build_routine("reach_site")
    with pytest.raises(MissionError, match="unknown routine 'reach_sites'.*did you mean 'reach_site'"):
        builder.build_routine("reach_sites", {"site": "B"})


def test_every_with_recovery_gets_its_own_pool(nk_mission, host):
    root = build(nk_mission(ROOT / "missions" / "demo.yaml"), host)
    recoveries = [n for n in node_list(root) if isinstance(n, Recovery)]
    assert len(recoveries) == 3
    pools = [r.children[1] for r in recoveries]
    assert len({id(p) for p in pools}) == 3
    demo = nk_mission(ROOT / "missions" / "demo.yaml")
    assert [b.name for b in pools[0].children] == [s.name for s in demo.strategies]
    assert "relocalise_and_retry" in [b.name for b in pools[0].children]


class Scripted(py_trees.behaviour.Behaviour):
    """Returns the statuses of a script, one per tick, then repeats the last."""

    def __init__(self, name, script):
        super().__init__(name)
        self.script, self.ticks = list(script), 0

    def update(self):
        status = self.script[min(self.ticks, len(self.script) - 1)]
        self.ticks += 1
        return status


def fake_ctx():
    events = []
    ctx = SimpleNamespace(isc_events=events, recovery_episode=0, t_s=0.0)
    ctx.post_isc_event = lambda kind, detail="": events.append(SimpleNamespace(kind=kind, detail=detail))
    return ctx


def tick_until_done(node, limit=50):
    for _ in range(limit):
        node.tick_once()
        if node.status != Status.RUNNING:
            return node.status
    raise AssertionError("never finished")


def test_recovery_retries_main_after_the_pool_succeeds():
    main = Scripted("main", [Status.FAILURE, Status.SUCCESS])
    pool = Scripted("pool", [Status.SUCCESS])
    node = Recovery("rec", main, pool, attempts=3, ctx=fake_ctx())
    assert tick_until_done(node) == Status.SUCCESS
    assert main.ticks == 2 and pool.ticks == 1


def test_recovery_gives_up_after_its_attempts_and_when_the_pool_fails():
    ctx = fake_ctx()
    main = Scripted("main", [Status.FAILURE])
    node = Recovery("rec", main, Scripted("pool", [Status.SUCCESS]), attempts=2, ctx=ctx)
    assert tick_until_done(node) == Status.FAILURE
    assert main.ticks == 3  # first try + 2 recoveries
    assert [e.kind for e in ctx.isc_events] == ["failed", "failed"]  # explained failures
    node = Recovery("rec", Scripted("m", [Status.FAILURE]), Scripted("p", [Status.FAILURE]), 5, fake_ctx())
    assert tick_until_done(node) == Status.FAILURE


def test_for_each_segment_runs_the_child_once_per_segment():
    board = RunBlackboard()
    writer = py_trees.blackboard.Client(name="test", namespace=board.namespace)
    writer.register_key(PSL_KEY, access=py_trees.common.Access.WRITE)
    writer.set(PSL_KEY, PathPlan([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)]))
    seen = []

    class Record(py_trees.behaviour.Behaviour):
        def __init__(self):
            super().__init__("record")
            self.bb = board.client(self)
            self.bb.register_key(SEGMENT_KEY, access=py_trees.common.Access.READ)

        def update(self):
            seen.append(self.bb.get(SEGMENT_KEY))
            return Status.SUCCESS

    node = ForEachSegment("each", Record(), board)
    assert tick_until_done(node) == Status.SUCCESS
    assert seen == [0, 1, 2]


def test_each_run_has_its_own_blackboard():
    first, second = RunBlackboard(), RunBlackboard()
    a = py_trees.blackboard.Client(name="a", namespace=first.namespace)
    a.register_key(PSL_KEY, access=py_trees.common.Access.WRITE)
    a.set(PSL_KEY, "first run's plan")
    assert first.get(PSL_KEY) == "first run's plan"
    assert second.get(PSL_KEY) is None  # another run sees nothing of it
    b = py_trees.blackboard.Client(name="b", namespace=second.namespace)
    b.register_key(PSL_KEY, access=py_trees.common.Access.WRITE)
    b.set(PSL_KEY, "second run's plan")
    assert first.get(PSL_KEY) == "first run's plan"
    first.close()
    assert first.keys() == {} and second.get(PSL_KEY) == "second run's plan"


def test_the_pool_answers_the_hypothesis_whose_alarm_stopped_the_rover_first():
    """sol-ops on the real chain: a sinkage episode left cab_on_rock active when the fixes jumped
    like a PTU offset; the cheaper wiggle_free (for cab_on_rock) ran, not ask_operator, and the
    slip stayed in the fixes for the rest of the sol. A discrepancy names the hypothesis whose
    alarm raised it, and the pool now tries the strategies for that one first; without an alarm
    the order is the cost order as before."""
    from nkauto.tree.nodes import StrategyGuard, StrategyPool
    from nkauto.types import IscEvent

    hyps = {"cab_on_rock": SimpleNamespace(kind="cab_on_rock", category="unpredictable"),
            "ptu_offset": SimpleNamespace(kind="ptu_offset", category="systematic")}
    isc = SimpleNamespace(tracker=SimpleNamespace(get=hyps.get), predictor=SimpleNamespace(pose=None), goal_xy=None)
    ctx = SimpleNamespace(isc_events=[], control=SimpleNamespace(tolerance_m=0.04), isc=isc)

    def branch(name, cost, **guard):
        g = StrategyGuard(f"fits {name}?", name, ["discrepancy"], 1, ctx, cost=cost, **guard)
        return py_trees.composites.Sequence(name, memory=True, children=[g, py_trees.behaviours.Success("s")]), cost

    branches = [branch("ask_operator", 200, category="systematic", hypotheses=["ptu_offset"]),
                branch("wiggle_free", 3, hypotheses=["cab_on_rock"]),
                branch("stuck_generic", 1, category="unpredictable")]
    pool = StrategyPool("pool", [b for b, _ in branches], [c for _, c in branches], ctx)
    assert pool.order(ctx) == ["stuck_generic", "wiggle_free", "ask_operator"]
    ctx.isc_events.append(IscEvent("discrepancy", 10.0, 0.0, 0.0, hypothesis="ptu_offset"))
    assert pool.order(ctx) == ["ask_operator", "stuck_generic", "wiggle_free"]
    ctx.isc_events.append(IscEvent("discrepancy", 20.0, 0.0, 0.0, hypothesis="cab_on_rock"))
    # both cab_on_rock's own strategy and the category-wide one answer it, in cost order
    assert pool.order(ctx) == ["stuck_generic", "wiggle_free", "ask_operator"]
