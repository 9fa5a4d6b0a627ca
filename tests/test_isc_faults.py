"""The ISC fault catalogue: for every fault kind, (a) the fault has its effect, (b) the matching
strategy of the standard pool recovers (site reached, no safety violation), and (c) without
that strategy in the pool the same run fails.

All runs use one short mission (a 3 m leg) that includes the real ``nkauto:standard``,
so the pool under test is the shipped one. Seeds are fixed; assertions are on simulated time.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # whole dry runs: pytest -m 'not slow' leaves them out

ROOT = Path(__file__).resolve().parents[1]
STANDARD = (ROOT / "nkauto" / "library" / "standard.yaml").read_text()

MISSION = """
nkauto: 1
name: isc_fault_test
seed: 1
include: [nkauto:standard]
world:
  terrain:
    generate: {{size_m: [10, 8], resolution_m: 0.1, relief_m: 0.0, slope_deg: [0, {slope_deg}]}}
  lander: {{position_m: [-3, 0], radius_m: 0.5, tether_anchor_m: [-2.5, 0]}}
  imaging_head: {{height_m: 1.5}}
  rover: {{start: {{position_m: [-1.5, 0.0], heading_deg: 0}}}}
  tether: {{budget_m: 30}}
control: {{rate_hz: 1, on_track_margin_m: 0.05, off_track_margin_m: 0.25, tolerance_m: 0.04,
          time_limit_s: 4000}}
plugins:
  rover: pymunk_world
  localiser: truth_noise
  planner: straight_line
  options: {{truth_noise: {{sigma_m: 0.003, sigma_deg: 0.3}}, straight_line: {{max_segment_m: 5}}}}
sites:
  GOAL: {{position_m: [1.5, 0.0]}}
routines:
  - name: go
    level: compound_task
    params: {{site: site}}
    tree: {{reach_site: {{site: $site}}}}
plan:
  - go: {{site: GOAL}}
"""


#: what the runs of this module actually did (recorded by the nk_run below): fault kind ->
#: the tests in which it fired, strategy -> the tests in which it ran
FIRED: dict[str, set[str]] = {}
RAN: dict[str, set[str]] = {}


@pytest.fixture
def nk_run(nk_run, request):
    """nkauto's ``nk_run``, recording which faults fired and which strategies ran."""

    def run(*args, **kwargs):
        outcome = nk_run(*args, **kwargs)
        for fault in outcome.summary["faults_injected"]:
            FIRED.setdefault(fault["kind"], set()).add(request.node.name)
        for name in outcome.strategies():
            RAN.setdefault(name, set()).add(request.node.name)
        return outcome

    return run


@pytest.fixture
def isc_mission(nk_mission_text):
    """``isc_mission(without=(), slope_deg=0)``: the test mission with the standard pool, less
    the strategies named in ``without``."""

    def make(without: tuple[str, ...] = (), slope_deg: float = 0.0):
        mission = nk_mission_text(MISSION.format(slope_deg=slope_deg))
        names = [s.name for s in mission.strategies]
        for name in without:
            assert name in names, f"{name} is not in the standard pool"
        mission.strategies = [s for s in mission.strategies if s.name not in without]
        return mission

    return make


def recovered(outcome, strategy: str, max_error_m: float = 0.08) -> None:
    outcome.assert_reached("GOAL", max_error_m=max_error_m)
    outcome.assert_strategy_ran(strategy)
    outcome.assert_no_safety_violation()


def failed(outcome, max_error_m: float = 0.08) -> None:
    ok = outcome.reached("GOAL") and outcome.ctx.sites_reached["GOAL"] <= max_error_m
    assert not ok, f"the run succeeded without the strategy: {outcome.strategies()}"
    outcome.assert_no_safety_violation()  # failing safely: stopped, not driven off


def test_clean_run_needs_no_strategy(isc_mission, nk_run):
    clean = nk_run(isc_mission(), seed=1)
    clean.assert_reached("GOAL", max_error_m=0.06)
    assert clean.strategies() == [] and clean.isc_kinds() == []


# ----------------------------------------------------------------------------- systematic


def test_degraded_track_is_compensated(isc_mission, nk_fault, nk_run):
    fault = nk_fault("degraded_track", track="left", factor=0.5)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    recovered(fixed, "compensate_tracks")
    h = next(h for h in fixed.summary["isc_hypotheses"] if h["kind"] == "track_asymmetry")
    assert h["verified"] and h["estimate"]["fl"] < 0.6 and h["estimate"]["fr"] > 0.75  # least squares
    t_fix = fixed.ctx.strategies_invoked[0]["t_s"]
    after = fixed.driven[int(t_fix) + 60:]
    without = nk_run(isc_mission(without=("compensate_tracks",)), seed=1, faults=[fault])
    # (a) the asymmetry throws the rover about its track; (b) compensated it drives straight and sooner
    assert np.abs(without.driven[:, 1]).max() > 0.12
    assert np.abs(after[:, 1]).max() < 0.09
    fixed.assert_reached("GOAL", within_s=1380)
    # (c) without the compensation the site is not reached within that limit
    with pytest.raises(AssertionError):
        without.assert_reached("GOAL", within_s=1380)


def test_ptu_offset_goes_to_the_operator(isc_mission, nk_fault, nk_run):
    fault = nk_fault("ptu_offset", start_s=200, offset_deg=2.0)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    recovered(fixed, "ask_operator")
    req = fixed.summary["operator_requests"][0]
    assert req["hypothesis"] == "ptu_offset"
    # the head looks 2 deg further round: the fixes turn by -2 deg about it (estimated on board)
    assert abs(req["estimate"]["angle_rad"] + math.radians(2.0)) < math.radians(0.5)
    # truth_noise takes no images: the ground's answer is its test double, and the run says so
    assert req["answer"]["action"] == "correct_pan_slip" and req["answer"]["ground"].startswith("test double")
    assert any(d["role"] == "operator" for d in fixed.summary["test_doubles"])
    assert req["t_answer_s"] - req["t_sent_s"] >= 2 * 600  # waited a round trip of the link
    # (a)+(c) without the operator the rotated fixes lead the rover 16 cm beside the site
    without = nk_run(isc_mission(without=("ask_operator",)), seed=1, faults=[fault])
    assert without.reached("GOAL") and without.ctx.sites_reached["GOAL"] > 0.12
    failed(without)


def test_link_blackout_delays_the_operators_answer(isc_mission, nk_fault, nk_run):
    faults = [nk_fault("ptu_offset", start_s=200, offset_deg=2.0),
              nk_fault("link_blackout", start_s=100, duration_s=1500)]
    fixed = nk_run(isc_mission(), seed=1, faults=faults)
    recovered(fixed, "ask_operator")
    req = fixed.summary["operator_requests"][0]
    # (a) the request waited for the link (up at 1600 s), then the round trip
    assert req["t_answer_s"] >= 1600 + 2 * 600
    # the rover stayed stopped while it waited
    i0, i1 = int(req["t_sent_s"]) + 1, int(req["t_answer_s"]) - 1
    assert np.hypot(*(fixed.driven[i1] - fixed.driven[i0])) < 0.002
    without = nk_run(isc_mission(without=("ask_operator",)), seed=1, faults=faults)
    failed(without)


def test_link_delay_adds_to_the_round_trip(isc_mission, nk_fault, nk_run):
    faults = [nk_fault("ptu_offset", start_s=200, offset_deg=2.0), nk_fault("link_delay", start_s=0, extra_s=900)]
    fixed = nk_run(isc_mission(), seed=1, faults=faults)
    recovered(fixed, "ask_operator")
    req = fixed.summary["operator_requests"][0]
    assert req["t_answer_s"] - req["t_sent_s"] >= 2 * (600 + 900)
    failed(nk_run(isc_mission(without=("ask_operator",)), seed=1, faults=faults))


# ----------------------------------------------------------------------------- unmodelled


def test_slip_on_a_side_slope_is_supervised(isc_mission, nk_fault, nk_run):
    fault = nk_fault("slip_patch", center_m=[0.0, 0.0], radius_m=2.0, severity=0.7)
    clean = nk_run(isc_mission(slope_deg=12.0), seed=1)
    clean.assert_reached("GOAL")
    assert "off_track" not in clean.isc_kinds()
    fixed = nk_run(isc_mission(slope_deg=12.0), seed=1, faults=[fault])
    assert fixed.isc_kinds()[0] == "off_track"  # (a) the rover slides off its track
    recovered(fixed, "supervise_tendency")
    # (b) steering against the predicted drift, it holds its track from then on
    assert fixed.isc_kinds().count("off_track") == 1
    # (c) without the tendency supervision it slides off the track again
    without = nk_run(isc_mission(without=("supervise_tendency",), slope_deg=12.0), seed=1, faults=[fault])
    assert without.isc_kinds().count("off_track") >= 2
    without.assert_no_safety_violation()


# ----------------------------------------------------------------------------- unpredictable


def test_loose_soil_backs_off_and_reroutes(isc_mission, nk_fault, nk_run):
    fault = nk_fault("loose_soil", ahead_m=0.5, radius_m=0.4, severity=0.36)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    recovered(fixed, "back_off_and_reroute")
    assert "discrepancy" in fixed.isc_kinds()  # the predictor stopped it while it bogged down
    assert len(fixed.ctx.plans[-1].waypoints) > 2  # went round the patch
    fixed.assert_reached("GOAL", within_s=1800)
    # (a)+(c) without it the rover digs in and the rock hypothesis' wiggle frees it only later
    without = nk_run(isc_mission(without=("back_off_and_reroute",)), seed=1, faults=[fault])
    assert "discrepancy" in without.isc_kinds()
    with pytest.raises(AssertionError):
        without.assert_reached("GOAL", within_s=1800)
    without.assert_no_safety_violation()


def test_cab_on_rock_backs_off_or_wiggles_free(isc_mission, nk_fault, nk_run):
    fault = nk_fault("cab_on_rock", ahead_m=0.5, radius_m=0.03, height_m=0.06)
    # soft soil or a rock? the fixes cannot tell; the cheaper candidate (back off) goes first
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    recovered(fixed, "back_off_and_reroute")
    # without it, the rock hypothesis' strategy frees the cab by wiggling
    wiggled = nk_run(isc_mission(without=("back_off_and_reroute",)), seed=1, faults=[fault])
    recovered(wiggled, "wiggle_free")
    # (a)+(c) with neither, the rover stays stuck with its cab on the rock
    stuck = nk_run(isc_mission(without=("back_off_and_reroute", "wiggle_free")), seed=1, faults=[fault])
    assert "discrepancy" in stuck.isc_kinds() or "no_progress" in stuck.isc_kinds()
    failed(stuck)


# ----------------------------------------------------------------------------- measurement chain


def test_ih_vibration_outliers_need_precise_relocalisation(isc_mission, nk_fault, nk_run):
    fault = nk_fault("ih_vibration", rate=0.1, size_m=0.4)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert "off_track" in fixed.isc_kinds()  # (a) a gross outlier looks like an off-track rover
    recovered(fixed, "precise_relocalise")
    assert fixed.ctx.isc.predictor.fixes_rejected > 0  # then gated by the predictor-corrector
    failed(nk_run(isc_mission(without=("precise_relocalise",)), seed=1, faults=[fault]))


def test_dead_led_needs_the_cab_levers(isc_mission, nk_fault, nk_run):
    fault = nk_fault("dead_led", start_s=100, led=1)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert "lost" in fixed.isc_kinds()  # (a) three markers: no fix
    recovered(fixed, "reconfigure_for_visibility")
    failed(nk_run(isc_mission(without=("reconfigure_for_visibility",)), seed=1, faults=[fault]))


def test_illumination_change_is_waited_out(isc_mission, nk_fault, nk_run):
    fault = nk_fault("illumination_change", start_s=100, period_s=60, dark_s=30)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert "lost" in fixed.isc_kinds()
    recovered(fixed, "tolerate_dropouts")
    failed(nk_run(isc_mission(without=("tolerate_dropouts",)), seed=1, faults=[fault]))


def test_occluding_rock_needs_the_cab_levers(isc_mission, nk_fault, nk_run):
    fault = nk_fault("occluding_rock", start_s=100, led=2)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert "lost" in fixed.isc_kinds()  # (a) one marker hidden: three left, no unique pose
    recovered(fixed, "reconfigure_for_visibility")
    failed(nk_run(isc_mission(without=("reconfigure_for_visibility",)), seed=1, faults=[fault]))


def test_lever_shadow_defeats_the_cab_lever_reconfiguration(isc_mission, nk_fault, nk_run):
    """The shadow falls only while the cab levers are raised: alone it leaves the run unharmed;
    with a dead LED the levers go up to make three markers do, and the shadow takes two more."""
    shadow = nk_fault("lever_shadow", start_s=0, leds=[2, 3], attenuation=0.1, min_angle_deg=10)
    alone = nk_run(isc_mission(), seed=1, faults=[shadow])
    alone.assert_reached("GOAL", max_error_m=0.06)
    assert alone.strategies() == []
    both = nk_run(isc_mission(), seed=1, faults=[shadow, nk_fault("dead_led", start_s=100, led=1)])
    # (a) the reconfiguration is tried and brings no fix back: the pool falls back on another strategy
    assert both.strategies()[0] == "reconfigure_for_visibility" and len(both.strategies()) > 1
    failed(both)


def test_blooming_is_waited_out(isc_mission, nk_fault, nk_run):
    fault = nk_fault("blooming", start_s=100, duration_s=90, gain=200)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert "lost" in fixed.isc_kinds()  # (a) saturated spots: no fix while it lasts
    recovered(fixed, "tolerate_dropouts")
    # back_into_view, the other fallback for 'lost', would outlast the fault too (it reverses 80 s,
    # then retries): left out with it, so that the run shows what the pool has without waiting
    failed(nk_run(isc_mission(without=("tolerate_dropouts", "back_into_view")), seed=1, faults=[fault]))


def test_localisation_dropout_relocalises(isc_mission, nk_fault, nk_run):
    fault = nk_fault("localisation_dropout", start_s=200, duration_s=30)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert "lost" in fixed.isc_kinds()
    recovered(fixed, "relocalise_and_retry")
    # (back_into_view, the dearer fallback for 'lost', also outlasts a 30 s dropout: both left out)
    failed(nk_run(isc_mission(without=("relocalise_and_retry", "back_into_view")), seed=1, faults=[fault]))


def test_a_blind_spot_is_backed_out_of_and_gone_round(isc_mission, nk_fault, nk_run):
    """The plan leads into a place the Imaging Head cannot see (behind a rock the ground's DEM
    smoothed away): the fixes stop, standing and relocalising does not help, the rover reverses
    blind until it is seen again and goes round; without that strategy it stays lost."""
    fault = nk_fault("blind_spot", center_m=[0.3, 0.0], radius_m=0.25)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert "lost" in fixed.isc_kinds()
    recovered(fixed, "back_into_view")
    # (a) it went in and (b) came out round the spot: after the strategy no true pose is in it
    t_fix = next(s["t_s"] for s in fixed.ctx.strategies_invoked if s["strategy"] == "back_into_view")
    inside = np.hypot(fixed.driven[:, 0] - 0.3, fixed.driven[:, 1]) <= 0.25
    assert inside[: int(t_fix)].any() and not inside[int(t_fix) + 200:].any()
    failed(nk_run(isc_mission(without=("back_into_view",)), seed=1, faults=[fault]))


def test_plugin_that_raises_is_restarted(isc_mission, nk_fault, nk_run):
    fault = nk_fault("plugin_raises", start_s=200, duration_s=120)
    fixed = nk_run(isc_mission(), seed=1, faults=[fault])
    assert fixed.summary["plugin_errors"]  # (a) contained and recorded
    recovered(fixed, "restart_localiser")
    failed(nk_run(isc_mission(without=("restart_localiser",)), seed=1, faults=[fault]))


# ----------------------------------------------------------------------------- attitude (seed 6.4)

HILL_MISSION = MISSION.replace(
    "terrain:\n    generate: {{size_m: [10, 8], resolution_m: 0.1, relief_m: 0.0, slope_deg: [0, {slope_deg}]}}",
    "terrain: {{heightmap: hill.npy, resolution_m: 0.05, origin_m: [-5, -4]}}").replace(
    "rover: {{start: {{position_m: [-1.5, 0.0], heading_deg: 0}}}}",
    "rover: {{start: {{position_m: [-1.5, 0.0], heading_deg: 0}}, tip_limit_deg: 25}}")


def _hill() -> np.ndarray:
    """A 0.45 m Gaussian hill beside the straight path: its flank rolls the rover past 25 deg."""
    res = 0.05
    x, y = np.meshgrid(-5 + res * np.arange(201), -4 + res * np.arange(161))
    return 0.45 * np.exp(-(x ** 2 + (y - 0.22) ** 2) / (2 * 0.3 ** 2))


def test_a_tip_over_risk_stops_the_rover_before_the_safety_limit(nk_mission_text, nk_run):
    """A top-heavy rover (tip limit 25 deg) on a straight path over a hill's flank: ISC watches
    roll and pitch (the inclinometer), stops the rover at 80 % of its limit, backs it off and goes
    round; without the strategy the safety interlock is the backstop: it stops the rover at 90 %
    of the limit, so the rover does not tip over, but it does not reach the site either."""
    def mission(without=()):
        m = nk_mission_text(HILL_MISSION.format(slope_deg=0), files={"hill.npy": _hill()})
        m.strategies = [st for st in m.strategies if st.name not in without]
        return m

    fixed = nk_run(mission(), seed=1)
    recovered(fixed, "back_off_the_slope")
    hyp = next(h for h in fixed.summary["isc_hypotheses"] if h["kind"] == "tip_risk")
    assert 20.0 <= hyp["estimate"]["tilt_deg"] < 23.0  # stopped just past the warning (20 deg)
    unguarded = nk_run(mission(without=("back_off_the_slope",)), seed=1)
    assert "attitude" in [s["kind"] for s in unguarded.summary["safety_stops"]]
    assert "tip_over" not in [v["kind"] for v in unguarded.summary["safety_violations"]]
    assert not unguarded.reached("GOAL")


def _whole_module_ran(request) -> None:
    """Coverage is judged only on a run of every test of this module (not on a -k selection)."""
    import inspect
    import sys

    module = sys.modules[__name__]
    mine = {n for n, f in inspect.getmembers(module, inspect.isfunction) if n.startswith("test_")}
    ran = {item.originalname for item in request.session.items if item.module is module}
    if not mine <= ran:
        pytest.skip("coverage of the catalogue and the pool is judged on a run of the whole module")


def test_every_fault_kind_of_the_catalogue_fired_in_a_test_here(request):
    """Every kind of nkauto:catalogue was injected, and fired, in a run above."""
    from nkauto.mission import load_faults

    _whole_module_ran(request)
    kinds = {f.kind for f in load_faults(ROOT / "nkauto" / "library" / "catalogue.yaml")}
    assert len(kinds) == 15
    missing = sorted(kinds - set(FIRED))
    assert not missing, f"fault kinds of the catalogue that no test here injected: {missing}"


def test_every_strategy_of_the_standard_pool_ran_in_a_test_here(request):
    """Every strategy of nkauto:standard ran (was chosen by the pool) in a run above,
    except the generic fallback, which tests/test_faults.py exercises."""
    import yaml

    _whole_module_ran(request)
    pool = {s["name"] for s in yaml.safe_load(STANDARD)["isc"]["strategies"]} - {"back_off_and_retry"}
    missing = sorted(pool - set(RAN))
    assert not missing, f"strategies of the standard pool that no test here exercised: {missing}"


def test_a_plugin_adds_a_hypothesis_and_a_strategy_used_by_name(isc_mission, nk_fault):
    import types

    from nkauto.api import Evidence, Leaf, Status, hookimpl
    from nkauto.host.host import create_host
    from nkauto.mission.model import StrategyDef
    from nkauto.testing import run_mission

    class Blind:
        """Every lost fix is the Imaging Head's lens cap (a plugin's hypothesis)."""

        category, alarm = "measurement", None

        def __init__(self, build):
            pass

        def evaluate(self, window, ctx):
            return Evidence(window.missing > 0, 1.0) if window.steps else None

    class WaitItOut(Leaf):
        """A plugin's strategy step: stand still for a minute."""

        level = "action"

        def initialise(self):
            self.until = self.ctx.t_s + 60

        def step(self):
            self.ctx.stop()
            return Status.SUCCESS if self.ctx.t_s >= self.until else Status.RUNNING

    plugin = types.SimpleNamespace(
        nkauto_register_hypotheses=hookimpl(lambda registry: registry.add("lens_cap", Blind)),
        nkauto_register_strategies=hookimpl(lambda registry: registry.add("wait_it_out", WaitItOut, level="action")))
    host = create_host([("lenscap", plugin)])
    assert host.registry("hypothesis").get("lens_cap").plugin == "lenscap"
    mission = isc_mission(without=("relocalise_and_retry",))
    mission.strategies.insert(0, StrategyDef(name="lens_cap_off", events=["lost"], max_attempts=2,
                                             tree={"wait_it_out": None}, category="measurement",
                                             hypotheses=["lens_cap"], cost=1))
    outcome = run_mission(mission, host=host, seed=1,
                          faults=[nk_fault("localisation_dropout", start_s=200, duration_s=30)])
    outcome.assert_strategy_ran("lens_cap_off")
    assert outcome.ctx.strategies_invoked[0]["hypothesis"] == "lens_cap"
    outcome.assert_reached("GOAL")


def test_back_into_view_drives_back_the_way_the_rover_came():
    """Backwards after driving forwards; forwards when the rover got lost while reversing (a
    back-off into a rock's shadow: reversing further went deeper in)."""
    import types

    from nkauto.tree.context import RunContext
    from nkauto_builtin.strategies import BackIntoView

    sent = []
    rover = types.SimpleNamespace(max_speed_m_s=0.005, set_track_speeds=lambda left, right: sent.append((left, right)))
    ctx = types.SimpleNamespace(travel_sign=1.0, t_s=0.0, rover=rover,
                                isc=types.SimpleNamespace(shape_command=lambda left, right, vmax: (left, right)))
    for command, sign in (((0.005, 0.005), 1.0), ((0.0, 0.0), 1.0), ((-0.005, -0.004), -1.0), ((0.002, -0.002), -1.0)):
        RunContext.drive(ctx, *command)       # a turn on the spot leaves the direction of travel as it was
        assert ctx.travel_sign == sign
        leaf = BackIntoView.__new__(BackIntoView)
        leaf.ctx = ctx
        leaf.initialise()
        assert leaf._direction == -sign
    assert len(sent) == 4
