"""Hostile plugins: each case is a small plugin that breaks one entry point of one role (raises,
hangs, returns the wrong type or NaN, raises SystemExit or KeyboardInterrupt). Every case must
leave a run that finishes, a summary.json that blames the right plugin and entry point, and a
written report. The budgets of the test mission are small (``watchdog:``) so hangs end fast.
"""
from __future__ import annotations

import json
import math
import os
import signal
import time
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nkauto.api import Evidence, Fault, Fix, Leaf, PartWrapper, PathPlan, Status, hookimpl
from nkauto.host.host import create_host
from nkauto.run.dry_run import DryRun
from nkauto.run.outputs import ReportDir, write_run_report
from nkauto.run.prepare import prepare
from nkauto.testing import make_fault

MISSION = """
nkauto: 1
name: hostile
seed: 1
world:
  terrain: {{generate: {{size_m: [6, 6], resolution_m: 0.1, relief_m: 0.0}}}}
  lander: {{position_m: [-2, 0], radius_m: 0.5, tether_anchor_m: [-1.5, 0]}}
  imaging_head: {{height_m: 1.5}}
  rover: {{start: {{position_m: [-1.0, 0.0], heading_deg: 0}}}}
  tether: {{budget_m: 30}}
control: {{time_limit_s: 300}}
watchdog: {{localiser_s: 0.3, planner_s: 0.3, perception_s: 0.3, leaf_s: 0.6, hypothesis_s: 0.1, fault_s: 0.3}}
plugins:
  rover: pymunk_world
  localiser: {localiser}
  planner: {planner}
  options: {options}
sites:
  GOAL: {{position_m: [-0.7, 0.0]}}
routines:
  - {{name: follow_segment, level: piloting,
     tree: {{sequence: [face_segment_end, {{track_segment: {{stall_s: 60}}}}]}}}}
  - name: reach_site
    level: task
    params: {{site: site}}
    tree:
      with_recovery:
        attempts: 1
        child:
          sequence: [{extra}localise, {{plan_path: {{site: $site}}}}, {{for_each_segment: follow_segment}},
                     {{check_at_site: {{site: $site}}}}]
  - name: go
    level: compound_task
    params: {{site: site}}
    tree: {{reach_site: {{site: $site}}}}
isc:
  strategies:
    - name: relocalise_and_retry
      events: [off_track, lost, failed]
      max_attempts: 1
      tree: {{sequence: [stop_rover, {strategy}]}}
plan:
  - go: {{site: GOAL}}
"""

HANG_S = 30.0  # far beyond every budget of the mission: only the watchdog ends these calls


def hang() -> None:
    time.sleep(HANG_S)


def spin() -> None:
    """A pure-Python loop that never ends by itself."""
    n = 0
    while True:
        n += 1


def misbehave(what: str, where: str) -> None:
    """Break the way ``what`` says: raise, hang, spin (a busy loop), systemexit,
    keyboardinterrupt; anything else: nothing."""
    if what == "raise":
        raise RuntimeError(f"{where} broke")
    if what == "systemexit":
        raise SystemExit(f"{where} exits")
    if what == "keyboardinterrupt":
        raise KeyboardInterrupt
    if what in ("hang", "spin"):
        (hang if what == "hang" else spin)()


def truth_fix(rover: Any, t_s: float, dx: float = 0.0) -> Fix:
    truth = rover.ground_truth()
    return Fix(t_s, truth.x + dx, truth.y, truth.yaw, covariance=np.diag([1e-6, 1e-6, 1e-6]), source="hostile")


# ---------------------------------------------------------------------------- hostile parts

class Localiser:
    def __init__(self, how: str):
        self.how = how

    def localisation_model(self) -> None:   # asked for once, when the run makes the localiser
        if self.how.startswith("model_"):
            misbehave(self.how.removeprefix("model_"), "localisation model")

    def fix(self, rover: Any, t_s: float) -> Any:
        how = self.how
        misbehave(how, "localiser")
        if how == "swallows_timeouts":   # the timeout comes again until the call gives up
            for _ in range(3):
                try:
                    hang()
                except BaseException:  # noqa: BLE001 - hostile on purpose
                    pass
            hang()
        if how == "wrong_type":
            return {"x": 0.0, "y": 0.0}
        if how == "none":
            return None
        fix = truth_fix(rover, t_s, dx=0.5 if how == "biased" else 0.0)
        if how == "nan_position":
            fix.x = math.nan
        if how == "nan_covariance":
            fix.covariance = np.full((3, 3), math.nan)
        if how == "bad_covariance_shape":
            fix.covariance = np.eye(2)
        return fix


class Planner:
    def __init__(self, how: str):
        self.how = how

    def plan(self, start: Any, goal: Any, mission: Any) -> Any:
        how = self.how
        misbehave(how, "planner")
        if how == "wrong_type":
            return [start, goal]
        points = [(start[0], start[1], 0.0), (goal[0], goal[1], 0.0)]
        if how == "nan_waypoint":
            points[1] = (math.nan, goal[1], 0.0)
        if how == "inf_waypoint":
            points[1] = (goal[0], math.inf, 0.0)
        if how == "bad_shape":
            return PathPlan([(start[0], start[1]), (goal[0], goal[1])], planner="hostile")
        return PathPlan(points, planner="hostile")


class HostileLeaf(Leaf):
    """Breaks in the entry point its ``how`` names: ``<entry>_<what>``."""

    level = "task"
    how = ""

    def initialise(self) -> None:
        self._misbehave("initialise")

    def step(self) -> Any:
        if self.how == "update_none":
            return None
        if self.how == "update_string":
            return "SUCCESS"
        self._misbehave("update")
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        self._misbehave("terminate")

    def _misbehave(self, entry: str) -> None:
        how = self.how
        if not how.startswith(entry + "_"):
            return None
        what = how[len(entry) + 1:]
        misbehave(what, f"leaf's {entry}")
        if what == "calls_localiser":
            self.ctx.localiser.fix(self.ctx.rover, self.ctx.t_s)
        if what == "calls_perception":
            self.ctx.perception.measure()
        if what == "hangs_after_fix":
            self.ctx.take_fix()
            hang()


class Hypothesis:
    category = "measurement"
    alarm = None

    def __init__(self, how: str):
        self.how = how
        if how == "bad_alarm":
            self.alarm = "high"

    def evaluate(self, window: Any, ctx: Any) -> Any:
        how = self.how
        misbehave(how, "hypothesis")
        if how == "wrong_type":
            return True
        if how == "nan_severity":
            return Evidence(True, math.nan)
        return None


class Perception:
    name = "hostile"
    kind = "markers"

    def measure(self, *args: Any) -> Any:
        raise RuntimeError("perception broke")


class StrategyStep(Leaf):
    level = "action"
    how = ""

    def step(self) -> Status:
        misbehave(self.how, "strategy step")
        return Status.SUCCESS


class AlwaysFail(Leaf):
    """Fails at once (valid): it sends the run into the ISC pool."""

    level = "task"

    def step(self) -> Status:
        return Status.FAILURE


class _Wrapped(PartWrapper):
    def fix(self, rover: Any, t_s: float) -> Fix:
        raise RuntimeError("the fault's wrapper broke")


class HostileFault(Fault):
    how = ""

    def wrap(self, role: str, part: Any, mission: Any) -> Any:
        if role != "localiser":
            return part
        if self.how == "wrap_raise":
            raise RuntimeError("wrap broke")
        if self.how == "wrap_none":
            return None
        if self.how == "wrapper_raises":
            return _Wrapped(part)
        return part

    def start(self, ctx: Any) -> None:
        misbehave(self.how.removeprefix("start_"), "fault start")

    def stop(self, ctx: Any) -> None:
        misbehave(self.how.removeprefix("stop_"), "fault stop")

    def describe(self) -> Any:
        return 42 if self.how == "describe_wrong_type" else "hostile"


# ---------------------------------------------------------------------------- the cases

@dataclass
class Case:
    """One hostile plugin: its role, how it breaks, and the entry point it must be blamed for."""

    role: str
    how: str
    entry: str | None  # the entry point summary.json must blame (None: valid data, nothing to blame)
    plugin: str = "hostile"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.role}-{self.how}" + "".join(f"-{k}_{v}" for k, v in self.extra.items())


CASES = [
    *(Case("localiser", how, "localiser.fix") for how in (
        "raise", "hang", "spin", "swallows_timeouts", "systemexit", "keyboardinterrupt", "wrong_type", "none",
        "nan_position",
        "nan_covariance", "bad_covariance_shape")),
    Case("localiser", "model_systemexit", "localiser.localisation_model"),
    Case("localiser", "biased", None),
    *(Case("planner", how, "planner.plan") for how in (
        "raise", "hang", "systemexit", "wrong_type", "nan_waypoint", "inf_waypoint", "bad_shape")),
    *(Case("leaf", how, f"leaf.{how.split('_')[0]}") for how in (
        "initialise_raise", "initialise_hang", "initialise_systemexit", "initialise_keyboardinterrupt",
        "update_raise", "update_hang", "update_systemexit", "update_none", "update_string",
        "update_hangs_after_fix", "terminate_raise", "terminate_hang")),
    # a leaf calling a broken part: the part's plugin is blamed, not the leaf's
    Case("leaf", "update_calls_localiser", "localiser.fix", plugin="hostile_localiser",
         extra={"localiser": "raise"}),
    Case("leaf", "update_calls_localiser", "localiser.fix", plugin="hostile_localiser", extra={"localiser": "hang"}),
    Case("leaf", "update_calls_perception", "perception.measure", plugin="hostile_perception"),
    *(Case("hypothesis", how, "hypothesis.evaluate") for how in ("raise", "hang", "wrong_type", "nan_severity")),
    Case("hypothesis", "bad_alarm", "hypothesis.attributes"),
    Case("strategy", "raise", "strategy.update"),
    Case("strategy", "hang", "strategy.update"),
    *(Case("fault", how, f"fault hostile_fault: {entry}") for how, entry in (
        ("wrap_raise", "wrap"), ("wrap_none", "wrap"), ("wrapper_raises", "localiser.fix"),
        ("start_raise", "start"), ("start_hang", "start"), ("start_systemexit", "start"),
        ("stop_raise", "stop"), ("describe_wrong_type", "describe"))),
]


def _plugin(name: str, hook: str, register: Any) -> tuple[str, Any]:
    return name, types.SimpleNamespace(NKAUTO_API="1.0", **{hook: hookimpl(register)})


def _setup(case: Case) -> tuple[list[tuple[str, Any]], dict[str, str], list[Any]]:
    """The plugins of ``case``, the mission's text fields and the faults to inject."""
    fields = {"localiser": "truth_noise", "planner": "straight_line", "extra": "", "strategy": "relocalise",
              "options": "{truth_noise: {sigma_m: 0.002, sigma_deg: 0.2}}"}
    plugins: list[tuple[str, Any]] = []
    faults: list[Any] = []
    how = case.how
    if case.role == "localiser" or "localiser" in case.extra:
        name = "hostile" if case.role == "localiser" else "hostile_localiser"
        mode = case.extra.get("localiser", how)
        plugins.append(_plugin(name, "nkauto_register_localisers",
                               lambda registry: registry.add("hostile_loc", lambda build: Localiser(mode))))
        fields.update(localiser="hostile_loc", options="{}")
    if case.role == "planner":
        plugins.append(_plugin("hostile", "nkauto_register_planners",
                               lambda registry: registry.add("hostile_plan", lambda build: Planner(how))))
        fields["planner"] = "hostile_plan"
        fields["options"] = "{truth_noise: {sigma_m: 0.002, sigma_deg: 0.2}}"
    if case.role == "leaf":
        leaf = type("Hostile", (HostileLeaf,), {"how": how})
        plugins.append(_plugin("hostile", "nkauto_register_leaves",
                               lambda registry: registry.add("hostile_leaf", leaf, level="task")))
        fields["extra"] = "hostile_leaf, "
    if how == "update_calls_perception":
        plugins.append(_plugin("hostile_perception", "nkauto_register_perceptions",
                               lambda registry: registry.add("hostile_perc", lambda build: Perception())))
    if case.role == "hypothesis":
        plugins.append(_plugin("hostile", "nkauto_register_hypotheses",
                               lambda registry: registry.add("hostile_hyp", lambda build: Hypothesis(how))))
    if case.role == "strategy":
        step = type("Step", (StrategyStep,), {"how": how})

        def register(registry: Any) -> None:
            registry.add("hostile_step", step, level="action")

        plugins.append(_plugin("hostile", "nkauto_register_strategies", register))
        plugins.append(_plugin("hostile_fail", "nkauto_register_leaves",
                               lambda registry: registry.add("always_fail", AlwaysFail, level="task")))
        fields.update(strategy="hostile_step", extra="always_fail, ")
    if case.role == "fault":
        fault = type("Fault", (HostileFault,), {"how": how})
        plugins.append(_plugin("hostile", "nkauto_register_fault_types",
                               lambda registry: registry.add("hostile_fault", fault, params={})))
        faults.append(make_fault("hostile_fault", start_s=5, duration_s=10))
    return plugins, fields, faults


#: a 1 x 1 PNG: the trajectory plot is a second of matplotlib per case (tests/test_cli.py checks
#: the real one); everything else of the report is written as a dry run writes it
TINY_PNG = bytes.fromhex("89504e470d0a1a0a0000000d49484452000000010000000108060000001f15c4890000000d49444154"
                         "789c6360000002000154a24f5d0000000049454e44ae426082")


@pytest.fixture
def quick_plot(monkeypatch):
    import nkauto.run.outputs

    def plot(result: Any, mission: Any, png: Any) -> str:
        png.write_bytes(TINY_PNG)
        return str(png)

    monkeypatch.setattr(nkauto.run.outputs, "plot_run", plot)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_a_hostile_plugin_is_contained_blamed_and_reported(case, nk_mission_text, tmp_path, quick_plot):
    plugins, fields, faults = _setup(case)
    host = create_host(plugins)
    assert not host.load_errors, host.load_errors
    mission = nk_mission_text(MISSION.format(**fields))
    if case.how == "update_calls_perception":
        mission.plugins["perception"] = "hostile_perc"
    t0 = time.monotonic()
    result = DryRun(prepare(mission, host, faults), seed=1).run()   # (1) the run finishes
    assert time.monotonic() - t0 < HANG_S / 2, "a hang was not cut short by the watchdog"
    out = ReportDir(tmp_path / "report")
    write_run_report(result, mission, out)
    out.commit()
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())   # (3) the report is written
    assert (tmp_path / "report" / "report.html").is_file()
    errors = summary["plugin_errors"]
    if case.entry is None:   # valid data (a biased fix): nothing to blame, the run went on
        assert not [e for e in errors if e["plugin"].startswith("hostile")], errors
        assert summary["outcome"] in ("SUCCESS", "FAILURE", "TIMEOUT")
        return
    blamed = {(e["plugin"], e["entry_point"]) for e in errors}   # (2) the right plugin and entry point
    assert (case.plugin, case.entry) in blamed, errors
    wrong = {b for b in blamed if b[0] != case.plugin}
    assert not wrong, f"blamed on other plugins too: {wrong}"
    assert all(e["count"] >= 1 and e["error"] for e in errors)


def test_plugin_errors_are_counted_per_plugin_and_entry_point(nk_mission_text):
    """A hypothesis that raises every window: one row with its count, not one row per window, and
    the count is every failure the telemetry events show."""
    plugins, fields, faults = _setup(Case("hypothesis", "raise", "hypothesis.evaluate"))
    mission = nk_mission_text(MISSION.format(**fields))
    result = DryRun(prepare(mission, create_host(plugins), faults), seed=1).run()
    rows = [e for e in result.summary["plugin_errors"] if e["plugin"] == "hostile"]
    events = [e for e in result.events if e[1] == "plugin_error" and "hostile" in e[2]]
    assert len(rows) == 1 and rows[0]["count"] == len(events) > 3
    assert rows[0]["t_s"] < rows[0]["last_t_s"]


def test_the_users_ctrl_c_is_not_contained(nk_mission_text):
    """SIGINT (the user's Ctrl-C) arriving inside a plugin's call ends the run; a plugin raising
    KeyboardInterrupt itself is contained (the cases above)."""

    class CtrlC(HostileLeaf):
        def step(self) -> Status:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
            return Status.SUCCESS

    plugins = [_plugin("hostile", "nkauto_register_leaves",
                       lambda registry: registry.add("hostile_leaf", CtrlC, level="task"))]
    fields = {"localiser": "truth_noise", "planner": "straight_line", "extra": "hostile_leaf, ",
              "strategy": "relocalise", "options": "{truth_noise: {sigma_m: 0.002, sigma_deg: 0.2}}"}
    mission = nk_mission_text(MISSION.format(**fields))
    run = DryRun(prepare(mission, create_host(plugins)), seed=1)
    # Python's own Ctrl-C handler, whatever an earlier test in this process left installed
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            run.run()
        assert run.error_result(run.error).summary["outcome"] == "INTERRUPTED"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler   # put back
    finally:
        signal.signal(signal.SIGINT, before)


def test_a_run_that_breaks_still_writes_its_report_and_exits_non_zero(tmp_path, monkeypatch, capsys):
    """An error the containment does not catch (here the core's own safety monitor breaks):
    summary.json still says what happened, and the exit status is not 0 (nor a mission's 1)."""
    import nkauto.run.safety
    from nkauto.cli import main

    def broken(self: Any, *args: Any) -> None:
        raise RuntimeError("the core broke")

    monkeypatch.setattr(nkauto.run.safety.SafetyMonitor, "observe", broken)
    mission = Path(__file__).resolve().parent / "data" / "semantic_base.yaml"
    code = main(["dry-run", str(mission), "-q", "--seed", "5", "--report", str(tmp_path / "r")])
    assert code == 3
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["outcome"] == "ERROR" and summary["success"] is False
    assert summary["error"] == "RuntimeError: the core broke"
    assert summary["ticks"] == 1 and summary["mission"]
    assert (tmp_path / "r" / "telemetry.sqlite").is_file() and (tmp_path / "r" / "report.html").is_file()
    assert "the core broke" in capsys.readouterr().err


def test_nested_budgets_blame_the_call_whose_budget_ran_out():
    """A leaf's step calling a localiser: a hang in the localiser is the localiser's (its own
    budget is the shorter); slow localiser calls that together overrun the leaf's budget are the
    leaf's, and the localiser is not blamed for them."""
    from nkauto.host.watchdog import PluginFault, Watchdog

    faults: list[PluginFault] = []
    watchdog = Watchdog({"leaf": 0.5, "localiser": 0.3}, on_fault=lambda fault, behaviour: faults.append(fault))

    def localiser(seconds: float) -> None:
        time.sleep(seconds)

    def step(seconds: float, calls: int) -> None:
        for _ in range(calls):
            watchdog.call("loc", "localiser", "localiser.fix", localiser, (seconds,))

    with watchdog.installed():
        with pytest.raises(PluginFault):
            watchdog.call("leafs", "leaf", "leaf.update", step, (HANG_S, 1), label="node")
        with pytest.raises(PluginFault):
            watchdog.call("leafs", "leaf", "leaf.update", step, (0.2, 5), label="node")
        assert watchdog.call("leafs", "leaf", "leaf.update", step, (0.01, 2)) is None   # within both
    assert [(f.plugin, f.call) for f in faults] == [("loc", "localiser.fix"), ("leafs", "leaf.update")]
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)   # nothing left armed


def test_outside_the_main_thread_an_overrun_is_found_when_the_call_returns():
    """No signals in a worker thread: the slow call runs to its end, then counts as failed and
    its result is discarded."""
    import threading

    from nkauto.host.watchdog import PluginFault, Watchdog

    watchdog = Watchdog({"planner": 0.1})
    got: list[Any] = []

    def worker() -> None:
        with watchdog.installed():
            try:
                got.append(watchdog.call("slow", "planner", "planner.plan", time.sleep, (0.3,)))
            except PluginFault as fault:
                got.append(fault)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert isinstance(got[0], PluginFault) and got[0].plugin == "slow" and "found on return" in str(got[0])
    assert [f.call for f, _ in watchdog.pending] == ["planner.plan"]


# ---------------------------------------------------------------------------- the rover itself

class HostileRover:
    """The simulated rover, broken in the entry point ``how`` names (``<entry>_<what>``) from
    its fourth call on: the calls the dry run's own tick loop makes (advance, status,
    ground_truth) are contained like any other plugin call."""

    def __init__(self, rover: Any, how: str):
        self._rover, self._how, self._calls = rover, how, 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rover, name)

    def _entry(self, name: str) -> bool:
        if not self._how.startswith(name + "_"):
            return False
        self._calls += 1
        return self._calls > 3

    def advance(self, dt: float) -> None:
        if self._entry("advance"):
            misbehave(self._how.removeprefix("advance_"), "rover's advance")
        self._rover.advance(dt)

    def status(self) -> Any:
        if self._entry("status"):
            if self._how == "status_wrong_type":
                return ["stuck"]
            misbehave(self._how.removeprefix("status_"), "rover's status")
        return self._rover.status()

    def ground_truth(self) -> Any:
        truth = self._rover.ground_truth()
        if self._entry("ground_truth"):
            if self._how == "ground_truth_nan":
                return truth._replace(x=math.nan)
            misbehave(self._how.removeprefix("ground_truth_"), "rover's ground_truth")
        return truth


ROVER_CASES = ["advance_raise", "advance_hang", "advance_spin", "advance_systemexit", "status_raise",
               "status_wrong_type", "ground_truth_raise", "ground_truth_nan"]


@pytest.mark.parametrize("how", ROVER_CASES)
def test_a_broken_rover_in_the_tick_loop_is_contained_blamed_and_reported(how, nk_mission_text, tmp_path,
                                                                          quick_plot):
    """The tick loop's own calls into the rover plugin (advance, status, ground_truth) are under
    the watchdog: a hang is cut at the rover's budget, a bad return value is refused, the run
    ends ERROR blaming the rover's plugin and entry point, and its report is written."""
    from nkauto_sim import make_rover

    plugins, fields, faults = _setup(Case("localiser", "fine", None))
    fields.update(localiser="truth_noise", options="{truth_noise: {sigma_m: 0.002, sigma_deg: 0.2}}")
    plugins = [_plugin("hostile_rover", "nkauto_register_rover_interfaces",
                       lambda registry: registry.add("hostile_world",
                                                     lambda build: HostileRover(make_rover(build), how)))]
    text = MISSION.format(**fields).replace("rover: pymunk_world", "rover: hostile_world").replace(
        "fault_s: 0.3}", "fault_s: 0.3, rover_s: 0.5}")
    mission = nk_mission_text(text)
    dry = DryRun(prepare(mission, create_host(plugins), faults), seed=1)
    t0 = time.monotonic()
    with pytest.raises(BaseException) as raised:
        dry.run()
    assert time.monotonic() - t0 < HANG_S / 2, "a hang of the rover was not cut short by the watchdog"
    result = dry.error_result(raised.value)
    out = ReportDir(tmp_path / "report")
    write_run_report(result, mission, out)
    out.commit()
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert summary["outcome"] == "ERROR"
    entry = "rover." + next(e for e in ("advance", "status", "ground_truth") if how.startswith(e))
    blamed = {(e["plugin"], e["entry_point"]) for e in summary["plugin_errors"]}
    assert ("hostile_rover", entry) in blamed, summary["plugin_errors"]
    assert (tmp_path / "report" / "report.html").is_file()
