"""The hierarchical_astar planner plugin on the demo mission."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from nkauto.api import Build
from nkauto.host.host import create_host
from nkauto.mission import load_mission
from nkauto.run.prepare import prepare

ROOT = Path(__file__).resolve().parents[1]


def test_hierarchical_astar_plans_and_validates_demo_legs():
    prepared = prepare(load_mission(ROOT / "missions" / "demo.yaml"), create_host())
    mission = prepared.mission
    assert mission.plugins["planner"] == "hierarchical_astar"
    options = prepared.options["hierarchical_astar"]
    planner = prepared.host.registry("planner").make("hierarchical_astar",
                                                     Build("hierarchical_astar", options, mission))
    start = (*mission.world.rover.start_position_m, mission.world.rover.start_heading_rad)
    plan = planner.plan(start, mission.sites["A"].position_m, mission)
    assert plan.status == "ok" and plan.planner == "hierarchical_astar"
    assert plan.waypoints[0][:2] == start[:2]
    assert np.allclose(plan.waypoints[-1][:2], mission.sites["A"].position_m)
    info = plan.info
    assert len(info["actions"]) == plan.n_segments == len(info["segments"])
    assert info["validated_segments"] == plan.n_segments
    assert {"rotate_deg", "translate_m"} <= set(info["actions"][0])
    gp = planner.ground_planner(mission)
    assert planner.ground_planner(mission) is gp  # the TCM is built once per mission
    second = planner.plan((*plan.waypoints[-1][:2], 0.0), mission.sites["B"].position_m, mission)
    assert second.status == "ok"
    assert second.info["tether_used_m"] > info["tether_used_m"]
