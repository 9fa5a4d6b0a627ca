"""PSL segmentation and simulation validation, site ordering and the `nkauto plan` CLI."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from nkauto.cli import main
from nkauto.mission.model import RockModel
from nkauto.sim.validation import simulate_segment
from nkauto.sim.world.testworld import box, make_test_world_model, soil
from nkauto.terrain.dem import DEM, dem_from_world, save_dem
from nkauto_planning.bench import segments_through_forbidden
from nkauto_planning.ordering import Site, order_sites
from nkauto_planning.planner import GroundPlanner, PlannerOptions
from nkauto_planning.tcm import TCMConfig


@pytest.fixture(scope="module")
def rocky():
    """A 12 m world with 60 rocks, a loose-sand patch and the lander; planner with validation."""
    wm = make_test_world_model(rocks=60, seed=4, size_m=12, resolution_m=0.05, rock_height_m=(0.05, 0.25),
                               tether_budget_m=40,
                               soils=[soil("sand", box(2.0, -1.0, 3.0, 1.0), traction=0.3, slip=0.3,
                                           sinkage_rate=0.25, max_sinkage_m=0.06)])
    return wm, GroundPlanner.from_world(wm, 0.05)


def test_psl_segments_never_cross_red_or_unseen(rocky):
    wm, p = rocky
    checked = 0
    for goal in [(5.0, 4.0), (-4.5, 3.5), (4.0, -4.5), (-5.0, -5.0)]:
        r = p.plan((1.0, 0.0, 0.0), goal, validate=False)
        if not r.ok:
            continue
        checked += 1
        assert segments_through_forbidden(p, r.waypoints) == 0
        assert all(s["zone"] in ("green", "orange") for s in r.segments)
        assert all(s["length_m"] <= p.options.max_segment_m + 1e-6 for s in r.segments)
        assert r.waypoints[0][:2] == (1.0, 0.0) and r.waypoints[-1][:2] == pytest.approx(goal)
    assert checked >= 3


def test_every_segment_is_validated_in_simulation(rocky):
    wm, p = rocky
    r = p.plan((1.0, 0.0, 0.0), (4.5, 2.5))
    assert r.ok, r.status
    assert r.validated == len(r.segments) > 0
    assert all(s["validated"] and s["simulation"]["ok"] for s in r.segments)
    # the sand patch lies on the straight line: the plan goes round it
    sand = p.tcm.terms["stuck"] > 0.5
    for x, y in r.path_xy:
        assert not sand[p.cell(x, y)]


def test_validation_rejects_loose_soil_and_tall_rock():
    free = make_test_world_model(rocks=0, size_m=8)
    assert simulate_segment(free, (1.0, 0.0, 0.0), (2.5, 0.0)).ok
    mud = make_test_world_model(rocks=0, size_m=8, soils=[soil("mud", box(1.6, -0.5, 2.6, 0.5), traction=0.15,
                                                                slip=0.5, sinkage_rate=0.5, max_sinkage_m=0.1)])
    chk = simulate_segment(mud, (1.0, 0.0, 0.0), (3.0, 0.0))
    assert not chk.ok and chk.stuck
    rock = make_test_world_model(rocks=0, size_m=8)
    rock.rocks.append(RockModel(box(1.8, -0.3, 2.0, 0.3), 0.2))
    chk = simulate_segment(rock, (1.0, 0.0, 0.0), (3.0, 0.0))
    assert not chk.ok and chk.where[0] < 1.8
    short = make_test_world_model(rocks=0, size_m=8, tether_budget_m=2.0)
    assert "tether" in simulate_segment(short, (1.0, 0.0, 0.0), (3.0, 0.0), tether_used_m=1.0).reason


@pytest.mark.slow
def test_failed_segment_is_replanned_around():
    # the map does not know the mud (no soil layer) but the simulation does: validation must
    # reject the straight segment and the re-plan must go round
    wm = make_test_world_model(rocks=0, size_m=8, resolution_m=0.05, tether_budget_m=30)
    dem = dem_from_world(wm, 0.05)
    wm.soils.append(soil("mud", box(2.3, -0.4, 2.9, 0.4), traction=0.15, slip=0.5, sinkage_rate=0.5,
                         max_sinkage_m=0.1))
    p = GroundPlanner(dem, TCMConfig.from_rover(wm.rover), PlannerOptions(max_replans=4), wm)
    r = p.plan((1.0, 0.0, 0.0), (3.8, 0.0))
    assert r.ok, r.status
    assert r.replans >= 1 and r.validated == len(r.segments)
    assert max(abs(y) for _, y in r.path_xy) > 0.3


def test_ordering_keeps_the_tether_budget():
    ring = [Site(f"S{k:02d}", 8 * math.cos(a), 8 * math.sin(a), priority=1 if k % 4 == 0 else 3)
            for k, a in enumerate(np.linspace(0.2, 2 * math.pi - 0.2, 20))]
    full = order_sites(ring, (1.0, 0.0), (0.0, 0.0), budget_m=200.0)
    assert full.ok and len(full.order) == 20 and not full.skipped
    angles = [math.atan2(s.y, s.x) % (2 * math.pi) for s in (next(x for x in ring if x.name == n) for n in full.order)]
    assert angles == sorted(angles)  # counter-clockwise around the lander
    tight = order_sites(ring, (1.0, 0.0), (0.0, 0.0), budget_m=55.0)
    must = {s.name for s in ring if s.priority == 1}
    assert tight.ok and must <= set(tight.order) and tight.skipped
    assert tight.used_m <= 55.0 and all(leg.left_m >= 0 for leg in tight.legs)
    assert tight.legs[-1].used_m == pytest.approx(sum(leg.tether_m for leg in tight.legs))
    cw = order_sites(ring, (1.0, 0.0), (0.0, 0.0), 200.0, pors=[(8, 0), (0, -8), (-8, 0)])
    assert cw.order[0] == "S19"  # points of reference clockwise: the sweep turns that way
    hopeless = order_sites(ring, (1.0, 0.0), (0.0, 0.0), budget_m=10.0)
    assert not hopeless.ok and hopeless.unreachable


# -- CLI ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dem_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("dem")
    n, res = 160, 0.05
    h = np.zeros((n, n))
    h[60:64, 20:140] = 0.3  # a wall at y = 3.0..3.15 m
    h[110:130, 110:130] = np.nan  # unseen
    h[20:40, 120] = 0.3  # a closed box around (6.5, 1.5)
    h[20:40, 140] = 0.3
    h[20, 120:141] = 0.3
    h[40, 120:141] = 0.3
    dem = DEM(h, res, (0.0, 0.0), imaging_head=(0.5, 0.5, 1.5), tether_anchor=(0.5, 0.5), tether_budget_m=9.0)
    return save_dem(dem, d / "DEM.yaml")


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_cli_prints_psl_json(dem_file, capsys):
    code, out, err = run_cli(capsys, "plan", "--dem", str(dem_file), "--start", "1,1,0", "--goal", "2,5,90", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["status"] == "ok" and doc["segments"] and doc["validated_segments"] == len(doc["segments"])
    assert doc["waypoints"][0] == [1.0, 1.0, 0.0] and doc["waypoints"][-1][2] == 90.0
    assert doc["length_m"] > 4.0 and doc["tether_m"] > 0 and doc["plan_ms"] > 0
    assert min(w[0] for w in doc["waypoints"]) < 1.0  # round the west end of the wall (x from 1 m)


@pytest.mark.parametrize("start,goal,message", [
    ("2,3.05,0", "2,5,0", "start (2.00, 3.05) is in a red"),
    ("1,1,0", "6,6,0", "goal (6.00, 6.00) is in an unseen cell"),
    ("1,1,0", "7.5,7.5", "beyond the tether range"),
    ("1,1,0", "6.5,1.5", "no path"),
    ("1,1", "2,5", "--start: expected X,Y,HEADING_DEG"),
])
def test_plan_cli_bad_input_exits_2_with_one_line(dem_file, capsys, start, goal, message):
    code, out, err = run_cli(capsys, "plan", "--dem", str(dem_file), "--start", start, "--goal", goal,
                             "--no-validate")
    assert code == 2 and message in err and err.count("\n") == 1 and out == ""


def test_plan_cli_malformed_dem(tmp_path, capsys):
    bad = tmp_path / "DEM.yaml"
    bad.write_text("heights: [1, 2]\nresolution: 0.05\norigin: [0, 0]\n")
    code, _, err = run_cli(capsys, "plan", "--dem", str(bad), "--start", "0,0,0", "--goal", "1,1,0")
    assert code == 2 and "DEM.yaml:1:10: heights: expected text; got a list" in err and err.count("\n") == 1
    bad.write_text("resolution: [0.05\n")
    code, _, err = run_cli(capsys, "plan", "--dem", str(bad), "--start", "0,0,0", "--goal", "1,1,0")
    assert code == 2 and "DEM.yaml:2:1: expected ',' or ']'" in err
    code, _, err = run_cli(capsys, "plan", "--dem", str(tmp_path / "nope.yaml"), "--start", "0,0,0", "--goal", "1,1,0")
    assert code == 2 and "no such DEM file" in err


def test_plan_cli_takes_a_mission_file_and_its_site_names(capsys):
    """--dem MISSION plans on what the mission's ground plans on (its ground.dem), from the
    rover's start (moved to the nearest start the DEM accepts, as the dry run does) to a site."""
    demo = str(Path(__file__).resolve().parent.parent / "missions" / "demo.yaml")
    code, out, err = run_cli(capsys, "plan", "--dem", demo, "--goal", "A", "--no-validate", "--json")
    assert code == 0, err
    assert "planned on the ground's DEM demo_ground.yaml" in err and "hierarchical_astar options from demo" in err
    doc = json.loads(out)
    assert doc["status"] == "ok" and doc["waypoints"][-1][:2] == [2.0, 0.9]   # site A of demo.yaml
    code, out, err = run_cli(capsys, "plan", "--dem", demo, "--goal", "Q")
    assert code == 2 and "'Q' is no site of demo (sites: A, B, C)" in err
    code, out, err = run_cli(capsys, "plan", "--dem", demo, "--goal", "AA")
    assert code == 2 and err.endswith("did you mean 'A'?\n"), err


def test_plan_cli_plans_with_the_missions_own_planner_options(capsys, tmp_path):
    """--dem MISSION plans as the mission's dry run does: with its hierarchical_astar options
    (here a time weight of 20, which changes the cost), overridden only by what --weights names;
    an error leaves no 'planned on' line before it."""
    import shutil

    root = Path(__file__).resolve().parent.parent / "missions"
    shutil.copytree(root, tmp_path / "m", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    mine = tmp_path / "m" / "demo.yaml"
    text = mine.read_text()
    assert "    stereo_pose: {calibration: calibration/demo.yaml}\n" in text
    mine.write_text(text.replace("    stereo_pose: {calibration: calibration/demo.yaml}\n",
                                 "    stereo_pose: {calibration: calibration/demo.yaml}\n"
                                 "    hierarchical_astar: {weights: {time: 20}}\n"))
    costs = {}
    for name, path, extra in (("shipped", root / "demo.yaml", []), ("mine", mine, []),
                              ("overridden", mine, ["--weights", "time=0.5"])):
        code, out, err = run_cli(capsys, "plan", "--dem", str(path), "--goal", "B", "--no-validate", "--json", *extra)
        assert code == 0, err
        costs[name] = json.loads(out)["cost"]
    assert costs["mine"] > costs["shipped"] * 1.5
    assert costs["overridden"] == pytest.approx(costs["shipped"], rel=1e-9)
    code, _, err = run_cli(capsys, "plan", "--dem", str(mine), "--start=2,0.9,0", "--goal=99,0")
    assert code == 2 and err.count("\n") == 1 and "lies outside the DEM" in err, err
