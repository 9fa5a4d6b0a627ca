"""Stage 1 (4-connected A*, corridor) and stage 2 (lattice refinement) of the ground planner."""
from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from nkauto import jit
from nkauto.terrain.dem import DEM
from nkauto_planning import astar
from nkauto_planning.planner import GroundPlanner, PlannerOptions
from nkauto_planning.tcm import TCMConfig


def dijkstra4(cost, start, goal, cell_m=1.0):
    """Brute force: plain Dijkstra over every cell, no heuristic."""
    ny, nx = cost.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        if u == goal:
            return d
        j, i = u
        for v in ((j + 1, i), (j - 1, i), (j, i + 1), (j, i - 1)):
            if 0 <= v[0] < ny and 0 <= v[1] < nx and math.isfinite(cost[v]):
                nd = d + 0.5 * cell_m * (cost[u] + cost[v])
                if nd < dist.get(v, math.inf):
                    dist[v] = nd
                    heapq.heappush(heap, (nd, v))
    return math.inf


@pytest.mark.parametrize("seed", range(12))
def test_astar4_is_optimal_against_brute_force_dijkstra(seed):
    rng = np.random.default_rng(seed)
    ny, nx = rng.integers(8, 25, size=2)
    cost = rng.uniform(1.0, 6.0, size=(ny, nx))
    cost[rng.random((ny, nx)) < 0.25] = np.inf
    start = (int(rng.integers(ny)), int(rng.integers(nx)))
    goal = (int(rng.integers(ny)), int(rng.integers(nx)))
    cost[start] = cost[goal] = 1.0
    path, c = astar.astar4(cost, start, goal, cell_m=0.25)
    ref = dijkstra4(cost, start, goal, 0.25)
    assert c == pytest.approx(ref) if math.isfinite(ref) else c == math.inf
    if path:
        assert path[0] == start and path[-1] == goal
        steps = np.abs(np.diff(np.array(path), axis=0)).sum(axis=1)
        assert (steps == 1).all()  # 4-connected moves only
        again = sum(0.5 * 0.25 * (cost[a] + cost[b]) for a, b in zip(path[:-1], path[1:]))
        assert again == pytest.approx(c)


def test_astar4_reports_no_path_through_a_wall():
    cost = np.ones((10, 10))
    cost[:, 5] = np.inf
    assert astar.astar4(cost, (0, 0), (9, 9)) == ([], math.inf)


def test_corridor_mask_dilates_path_and_user_cells():
    path = [(5, 1), (5, 2), (5, 3)]
    extra = np.zeros((12, 12), bool)
    extra[0, 11] = True
    m = astar.corridor_mask((12, 12), path, margin=2, extra=extra)
    assert m[3:8, 0:6].all() and m[0, 11]
    assert not m[8, 2] and not m[5, 6]


def test_cost_to_go_matches_euclid_on_uniform_grid():
    lb = np.full((40, 40), 2.0)
    h = astar.cost_to_go(lb, (0, 0), 0.1)
    # 16-connected: within 2.7 % of the straight-line cost, never below it
    jj, ii = np.mgrid[0:40, 0:40]
    exact = 2.0 * 0.1 * np.hypot(jj, ii)
    assert (h >= exact - 1e-9).all() and (h <= 1.028 * exact + 1e-9).all()


@pytest.mark.skipif(not jit.AVAILABLE, reason="numba is not installed (or NKAUTO_NUMBA=0)")
def test_the_compiled_graph_is_the_numpy_graph_entry_for_entry():
    """graph_kernel writes cost_to_go's CSR matrix itself: the same rows, columns and weights as
    scipy's conversion of the numpy code's COO matrix (knight's moves beside blocked and NaN cells,
    masks, every corner of the grid), so the same distances, bit for bit."""
    rng = np.random.default_rng(3)
    for trial in range(6):
        ny, nx = (int(v) for v in rng.integers(3, 50, 2))
        lb = rng.uniform(0.5, 5.0, (ny, nx))
        lb[rng.random((ny, nx)) < 0.15] = np.inf
        lb[rng.random((ny, nx)) < 0.03] = np.nan
        mask = rng.random((ny, nx)) < 0.9 if trial % 2 else None
        W = nx + 4
        ok = np.zeros((ny + 4, W), bool)
        ok[2:-2, 2:-2] = np.isfinite(lb) & (True if mask is None else mask)
        lbp = np.full((ny + 4, W), np.inf)
        lbp[2:-2, 2:-2] = lb
        flat_ok, flat_lb = ok.ravel(), lbp.ravel()
        nodes = np.flatnonzero(flat_ok)
        ids = np.full(flat_ok.size, -1, np.int64)
        ids[nodes] = np.arange(nodes.size)
        want = astar._graph(flat_ok, flat_lb, nodes, ids, W, 0.1)
        got = astar._compiled_graph(flat_ok, flat_lb, nodes, ids, W, 0.1)
        assert got is not None and want.nnz > 0
        for a, b in ((got.indptr, want.indptr), (got.indices, want.indices), (got.data, want.data)):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        goal = tuple(int(v) for v in np.argwhere(np.isfinite(lb) & (True if mask is None else mask))[0])
        with jit.use_compiled(False):
            ref = astar.cost_to_go(lb, goal, 0.1, mask)
        assert np.array_equal(astar.cost_to_go(lb, goal, 0.1, mask), ref) and np.isfinite(ref).sum() > 1


def _field_dem(n=200, res=0.05, blocks=()):
    h = np.zeros((n, n))
    dem = DEM(h, res, (0.0, 0.0))
    for (x0, y0, x1, y1) in blocks:
        j0, j1 = int(y0 / res), int(y1 / res)
        i0, i1 = int(x0 / res), int(x1 / res)
        h[j0:j1, i0:i1] = 0.3  # a wall far taller than the tracks climb
    return dem


@pytest.fixture(scope="module")
def wall_planner():
    dem = _field_dem(blocks=[(4.0, 0.0, 4.2, 7.0)])
    return GroundPlanner(dem, TCMConfig(loc_err_k=0.0), PlannerOptions(validate=False))


def test_refined_path_stays_in_corridor_and_avoids_the_wall(wall_planner):
    p = wall_planner
    r = p.plan((1.0, 2.0, 0.0), (8.0, 2.0))
    assert r.ok, r.status
    cf = p.cf
    for x, y in r.path_xy[:-1]:
        j, i = p.cell(x, y)
        assert r.corridor[j // cf, i // cf], (x, y)
        assert math.isfinite(p.tcm.cost[j, i])
    assert r.path_xy[:, 1].max() > 7.0  # it went round the top of the wall


def test_refined_cost_bounds(wall_planner):
    p = wall_planner
    start, goal = (1.0, 2.0, 0.0), (8.0, 2.0)
    hier = p.plan(start, goal, h_scale=1.0)
    flat = p.plan(start, goal, mode="flat", h_scale=1.0)
    assert hier.ok and flat.ok
    # the corridor only removes options: the flat optimum is a lower bound (heuristic tolerance 3 %)
    assert flat.cost <= hier.cost * 1.03
    # and the refined path is no dearer than driving the corridor's own path at that resolution
    assert hier.cost <= 1.1 * astar.astar4(p.tcm.cost, p.cell(*start[:2]), p.cell(*goal), p.res)[1]


def test_open_field_path_is_nearly_straight():
    dem = _field_dem()
    p = GroundPlanner(dem, TCMConfig(loc_err_k=0.0), PlannerOptions(validate=False))
    r = p.plan((1.0, 1.0, 0.0), (8.0, 6.0, math.radians(90)))
    assert r.ok
    straight = math.hypot(7.0, 5.0)
    assert straight <= r.length_m <= 1.03 * straight
    assert r.waypoints[-1][2] == pytest.approx(math.radians(90))
    c = p.tcm.cost[np.isfinite(p.tcm.cost)].min()
    assert r.cost <= 1.06 * straight * c + 0.2  # lattice, evaluation points and the final rotation
