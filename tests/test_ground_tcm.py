"""Travel cost map and ROG classes from known terrain."""
from __future__ import annotations

import math

import numpy as np
import pytest

from nkauto.errors import UserError
from nkauto.mission.model import RockModel
from nkauto.sim.world.testworld import box, make_test_world_model, soil
from nkauto.terrain.dem import DEM, dem_from_world, load_dem, save_dem
from nkauto_planning.tcm import (
    GREEN,
    ORANGE,
    RED,
    UNSEEN,
    TCMConfig,
    build_tcm,
    parse_weights,
    viewshed,
)


def plane(slope_deg, n=80, res=0.05):
    x = np.arange(n) * res
    return DEM(np.tan(math.radians(slope_deg)) * np.broadcast_to(x, (n, n)).copy(), res, (0.0, 0.0))


@pytest.mark.parametrize("slope,zone", [(5, GREEN), (20, ORANGE), (32, RED)])
def test_rog_class_of_a_plane(slope, zone):
    t = build_tcm(plane(slope), TCMConfig(max_slope_deg=25, risky_slope_deg=15))
    assert abs(t.slope_deg[40, 40] - slope) < 0.5
    assert t.rog[40, 40] == zone
    assert math.isfinite(t.cost[40, 40]) == (zone != RED)


@pytest.mark.parametrize("height,zone", [(0.02, GREEN), (0.05, ORANGE), (0.2, RED)])
def test_rog_class_next_to_a_step(height, zone):
    d = plane(0)
    d.heights[:, 40:] += height  # a step along x = 2 m
    t = build_tcm(d, TCMConfig(clearance_m=0.03, obstacle_height_m=0.08))
    assert t.step_m[40, 40] == pytest.approx(height, abs=0.025)
    assert t.rog[40, 39] == zone
    if zone == RED:  # inflated by half the width plus the margin: 0.1 m = 2 cells
        assert t.rog[40, 38] == RED and t.rog[40, 36] == ORANGE
        assert t.rog[40, 30] == GREEN


def test_a_mound_higher_than_the_cab_clearance_is_red_though_no_step_or_slope_forbids_it():
    """A 10 cm rock that stereo smeared into a smooth mound (no jump between cells above 2 cm, no
    slope over the limit) would put the cab on it: the relief over the local ground makes it red."""
    d = plane(0)
    x = np.arange(80) * 0.05
    d.heights += 0.10 * np.exp(-((x[None, :] - 2.0) ** 2 + (x[:, None] - 2.0) ** 2) / (2 * 0.15 ** 2))
    t = build_tcm(d, TCMConfig(clearance_m=0.03, obstacle_height_m=0.08, max_slope_deg=25))
    assert t.step_m[40, 40] < 0.03 and t.slope_deg.max() < 25
    assert t.rog[40, 40] == RED and not math.isfinite(t.cost[40, 40])
    assert t.rog[40, 5] == GREEN
    low = plane(0)   # a 2 cm mound the cab clears: not red
    low.heights += 0.02 * np.exp(-((x[None, :] - 2.0) ** 2 + (x[:, None] - 2.0) ** 2) / (2 * 0.15 ** 2))
    assert build_tcm(low, TCMConfig(clearance_m=0.03)).rog[40, 40] != RED


def test_unseen_cells_are_forbidden_with_a_band():
    d = plane(0)
    d.heights[30:50, 30:50] = np.nan
    t = build_tcm(d)
    assert t.rog[40, 40] == UNSEEN and not math.isfinite(t.cost[40, 40])
    assert t.rog[40, 29] == RED  # within half a width of unseen ground
    assert t.rog[40, 10] == GREEN


def test_localisation_error_inflates_far_obstacles_more():
    n, res = 400, 0.05
    d = DEM(np.zeros((n, n)), res, (0.0, 0.0), imaging_head=(0.0, 10.0, 1.5))
    for j in (200,):
        for i in (40, 360):  # a tall rock 2 m and 18 m from the head
            d.heights[j - 2:j + 3, i - 2:i + 3] = 0.3
    t = build_tcm(d, TCMConfig(loc_err_k=4.5e-4))
    near = (t.rog[200, :120] == RED).sum()
    far = (t.rog[200, 280:] == RED).sum()
    assert far > near + 4  # 0.15 m more error at 18 m: at least 3 cells each side


def test_the_localisers_model_sets_the_margins_and_makes_the_no_fix_zone_red():
    from nkauto.ground.planning import with_localisation

    class Model:  # 1 cm everywhere out to 8 m from the head, no fix beyond
        def expected_error_m(self, r):
            return np.where(np.asarray(r) > 8.0, np.inf, 0.01)

        def mode_at(self, r):
            return "none" if r > 8.0 else "am"

    n, res = 400, 0.05
    d = DEM(np.zeros((n, n)), res, (0.0, 0.0), imaging_head=(0.0, 10.0, 1.5))
    d.heights[198:203, 358:363] = 0.3   # a tall rock 18 m from the head: inside the no-fix zone
    d.heights[198:203, 98:103] = 0.3    # and one 5 m out
    law = build_tcm(d, TCMConfig(loc_err_k=4.5e-4))
    model = build_tcm(with_localisation(d, Model()), TCMConfig(loc_err_k=4.5e-4))
    assert law.rog[200, 300] == GREEN and model.rog[200, 300] == RED     # 15 m out: no fix expected
    assert not math.isfinite(model.cost[200, 300])
    assert model.rog[220, 120] == GREEN and model.rog[200, 40] == GREEN   # inside 8 m, out of the shadow
    # 1 cm instead of the law's 11 mm at 5 m: the same red band round the near rock, give or take a cell
    assert abs(int((model.rog[200, 80:120] == RED).sum()) - int((law.rog[200, 80:120] == RED).sum())) <= 2


def test_stereo_pose_expects_the_stereo_law_by_mode_and_no_fix_beyond_its_reach():
    from nkauto_vision.accuracy import MAX_RANGE_M, StereoAccuracy

    acc = StereoAccuracy(f_px=2500.0, baseline_m=0.515, single_limit_m=3.8, marker_limit_m=8.8)
    assert [acc.mode_at(r) for r in (2.0, 6.0, 12.0, MAX_RANGE_M + 1)] == ["am", "am_stacked", "passive", "none"]
    e = acc.expected_error_m(np.array([2.0, 4.0, 12.0, 24.0, MAX_RANGE_M + 1]))
    assert e[1] == pytest.approx(4 * e[0])                # range squared within a mode
    assert 0.005 < e[2] < 0.05 and np.isinf(e[4])         # a passive fix at 12 m: centimetres
    passive = StereoAccuracy(2500.0, 0.515, 3.8, 8.8, passive_only=True)
    assert passive.mode_at(2.0) == "passive" and passive.expected_error_m(2.0) < e[0]


def test_rock_shadow_is_occluded_and_costs_more():
    n, res = 300, 0.05
    h = np.zeros((n, n))
    h[150, 100:103] = 0.5  # a 0.5 m rock 5 m east of the head
    d = DEM(h, res, (0.0, 0.0), imaging_head=(0.0, 7.5, 1.5))
    sh = viewshed(h, res, (0.0, 0.0), (0.0, 7.5, 1.5))
    assert sh[150, 110] and sh[150, 130]  # behind the rock (its shadow is ~2.5 m long)
    assert not sh[150, 90] and not sh[100, 130]
    t = build_tcm(d)
    assert t.occluded[150, 120] and t.rog[150, 120] == ORANGE
    assert t.terms["uncertainty"][150, 120] > t.terms["uncertainty"][140, 120] + 1.0


def test_loose_soil_raises_stuck_cost_and_rocks_become_red():
    wm = make_test_world_model(rocks=0, size_m=6, resolution_m=0.1,
                               soils=[soil("sand", box(1, 1, 2, 2), traction=0.3, slip=0.3, sinkage_rate=0.25,
                                           max_sinkage_m=0.05)])
    wm.rocks.append(RockModel(box(-2.1, -2.1, -1.9, -1.9), 0.2))
    d = dem_from_world(wm, 0.05)
    t = build_tcm(d, TCMConfig.from_rover(wm.rover))
    js, is_ = d.cell(1.5, 1.5)
    jf, if_ = d.cell(-1.0, 1.5)
    assert t.terms["stuck"][js, is_] > 1.0 and t.terms["stuck"][jf, if_] == 0.0
    assert t.cost[js, is_] > t.cost[jf, if_] + 2.0
    assert t.rog[js, is_] == ORANGE
    assert t.rog[d.cell(-2.0, -2.0)] == RED
    assert d.keepout[d.cell(0.0, 0.0)] and t.rog[d.cell(0.0, 0.0)] == RED  # the lander


def test_weights_parse_and_reject():
    w = parse_weights("tip=2,time=0")
    assert w["tip"] == 2.0 and w["time"] == 0.0 and w["stuck"] > 0
    with pytest.raises(UserError, match="unknown weight 'tipp'"):
        parse_weights("tipp=1")
    with pytest.raises(UserError, match=">= 0"):
        parse_weights("tip=-1")


def test_dem_yaml_round_trip_and_errors(tmp_path):
    d = plane(3)
    d.soil = np.zeros(d.shape, dtype=np.int16)
    d.soil[:10, :10] = 1
    d.soil_classes = [{"name": "firm", "traction": 0.7, "slip": 0.03, "sinkage_rate": 0.0, "max_sinkage_m": 0.0},
                      {"name": "sand", "traction": 0.3, "slip": 0.3, "sinkage_rate": 0.25, "max_sinkage_m": 0.05}]
    path = save_dem(d, tmp_path / "DEM.yaml")
    back = load_dem(path)
    assert np.allclose(back.heights, d.heights) and back.resolution == d.resolution
    assert back.soil_classes[1]["name"] == "sand" and back.soil[0, 0] == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("heights: missing.npy\nresolution: 0.05\norigin: [0, 0]\n")
    with pytest.raises(UserError, match="missing.npy: no such heights file"):
        load_dem(bad)
    bad.write_text("heights: DEM_heights.npy\nresolution: -1\norigin: [0, 0]\n")
    with pytest.raises(UserError, match="resolution"):
        load_dem(bad)
    bad.write_text("heights: DEM_heights.npy\nresolution: 0.05\norigin: [0]\n")
    with pytest.raises(UserError, match="origin"):
        load_dem(bad)
