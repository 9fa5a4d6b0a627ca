"""Stage 2 of the hierarchical planner: refinement at full TCM resolution.

The rover is a directed point (x, y, heading); headings come in ``n_headings`` bins. An
:class:`Operator` is a rotation (a multiple of the bin) followed by a translation. Each operator's
cost is the weighted sum of the per-metre cost at **evaluation points** placed from the rover's
dimensions, the move and the TCM resolution:

- centreline points along the translation, spaced at most ``2 * resolution`` (weight 1 each);
- the front and back of the footprint at the end pose, ``length/2 - width/2 + safety margin``
  ahead and behind (weight 0.5 each; the TCM's red zone already holds half the width);
- the footprint's ends at the intermediate headings of the rotation (feasibility only) and the
  start cell weighted by the rotation angle beyond ``free_turn_deg`` times ``turn_m_per_rad``
  (the time and scrub of a turn on the spot; a change of one heading bin is a steering
  correction and costs nothing, which keeps the lattice from paying for zig-zags that the PSL
  straightens anyway).

Any evaluation point in a forbidden cell makes the move invalid. The offsets of every point are
precomputed per (heading, operator) as flat indices into a padded cost grid, so one expansion is
one gather and one multiply-add for all operators at once.

:func:`lattice_astar` searches this lattice; the heuristic is a cost-to-go grid (see
:func:`nkauto.ground.astar.cost_to_go`), infinite outside the restrain grid, which therefore
prunes the search to the corridor. With a heuristic over the whole grid it is the flat search.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

INF = math.inf


@dataclass(frozen=True)
class Operator:
    rotate_deg: float
    translate_m: float


def default_operators(step_m: float) -> list[Operator]:
    """Rotations of 0, +-22.5, +-45, +-90 degrees then one step; a straight double step."""
    ops = [Operator(a, step_m) for a in (0.0, 22.5, -22.5, 45.0, -45.0, 90.0, -90.0)]
    ops.append(Operator(0.0, 2.0 * step_m))
    return ops


class Lattice:
    """Precomputed evaluation-point offsets for every (heading bin, operator) on a grid."""

    def __init__(self, shape: tuple[int, int], res: float, operators: list[Operator], length_m: float,
                 width_m: float, margin_m: float, n_headings: int = 16, turn_m_per_rad: float = 0.1,
                 free_turn_deg: float = 22.5):
        self.shape = shape
        self.res = res
        self.H = H = n_headings
        self.ops = list(operators)
        binw = 2 * math.pi / H
        free_bins = int(round(math.radians(free_turn_deg) / binw))
        fb = max(0.0, 0.5 * length_m - 0.5 * width_m) + margin_m
        spacing = min(2.0 * res, 0.04) if res <= 0.04 else res
        per: list[list[tuple[list[tuple[int, int]], list[float], int, int, int]]] = []
        maxoff = 1
        for h in range(H):
            th = h * binw
            row = []
            for op in self.ops:
                d = int(round(math.radians(op.rotate_deg) / binw))
                h2 = (h + d) % H
                th2 = h2 * binw
                dx = int(round(op.translate_m * math.cos(th2) / res))
                dy = int(round(op.translate_m * math.sin(th2) / res))
                length = math.hypot(dx, dy) * res
                pts: list[tuple[int, int]] = []
                wts: list[float] = []
                ns = max(1, int(math.ceil(length / spacing)))
                for k in range(1, ns + 1):
                    t = k / ns
                    pts.append((int(round(t * dy)), int(round(t * dx))))
                    wts.append(1.0)
                ex, ey = dx * res, dy * res
                for sgn in (1.0, -1.0):
                    px = ex + sgn * fb * math.cos(th2)
                    py = ey + sgn * fb * math.sin(th2)
                    pts.append((int(round(py / res)), int(round(px / res))))
                    wts.append(0.5)
                wsum = sum(wts)
                wts = [length * w / wsum for w in wts]
                if d != 0:
                    sgn_d = 1 if d > 0 else -1
                    for m in range(1, abs(d) + 1):
                        a = th + sgn_d * m * binw
                        for s2 in (1.0, -1.0):
                            pts.append((int(round(s2 * fb * math.sin(a) / res)),
                                        int(round(s2 * fb * math.cos(a) / res))))
                            wts.append(0.0)
                    if abs(d) > free_bins:
                        pts.append((0, 0))
                        wts.append((abs(d) - free_bins) * binw * turn_m_per_rad)
                for p in pts:
                    maxoff = max(maxoff, abs(p[0]), abs(p[1]))
                row.append((pts, wts, h2, dy, dx))
            per.append(row)
        self.P = P = maxoff + 2
        ny, nx = shape
        self.W = W = nx + 2 * P
        self.K = K = len(self.ops)
        npts = max(len(r[0]) for row in per for r in row)
        self.off = np.zeros((H, K, npts), dtype=np.int64)
        self.wt = np.zeros((H, K, npts))
        self.dcell = np.zeros((H, K), dtype=np.int64)
        self.h2 = np.zeros((H, K), dtype=np.int64)
        self.move = np.zeros((H, K, 2), dtype=np.int64)
        for h in range(H):
            for k, (pts, wts, h2, dy, dx) in enumerate(per[h]):
                fl = [pj * W + pi for pj, pi in pts]
                last = fl[len(fl) - 1]
                n = len(fl)
                self.off[h, k, :n] = fl
                self.off[h, k, n:] = last  # padding points repeat the last one with weight 0
                self.wt[h, k, :n] = wts
                self.dcell[h, k] = dy * W + dx
                self.h2[h, k] = h2
                self.move[h, k] = (dy, dx)
        self.dcell_l = self.dcell.tolist()
        self.h2_l = self.h2.tolist()

    def pad(self, cost: np.ndarray) -> np.ndarray:
        """The flat padded cost grid the search reads (inf in the border)."""
        P = self.P
        out = np.full((cost.shape[0] + 2 * P, self.W), np.inf)
        out[P:-P, P:-P] = cost
        return out.ravel()

    def flat(self, j: int, i: int) -> int:
        return (j + self.P) * self.W + (i + self.P)

    def cell(self, s: int) -> tuple[int, int]:
        j, i = divmod(s, self.W)
        return j - self.P, i - self.P


@dataclass
class LatticeResult:
    states: list[tuple[int, int, int]]  # (j, i, heading bin)
    g: list[float]  # cost-to-come of each state
    cost: float
    expansions: int
    status: str = "ok"


def lattice_astar(lat: Lattice, cost_flat: np.ndarray, start: tuple[int, int], start_h: int,
                  goal: tuple[int, int], heur: np.ndarray, heur_f: int, goal_tol_cells: float,
                  h_scale: float = 1.0, max_expansions: int = 3_000_000, bin_f: int = 1) -> LatticeResult:
    """A* over (cell, heading) states. ``heur`` is a per-metre cost-to-go grid whose cells are
    ``heur_f`` x ``heur_f`` fine cells (inf = outside the restrain grid); ``goal_tol_cells``: a
    state this close to ``goal`` ends the search. States are told apart by heading and by
    ``bin_f`` x ``bin_f`` bins of cells (each bin keeps its cheapest pose, as in hybrid A*); the
    pose itself and every evaluation point stay at full resolution."""
    H = lat.H
    W, P = lat.W, lat.P
    off, wt = lat.off, lat.wt
    dcell, h2 = lat.dcell_l, lat.h2_l
    hm = heur.ravel().tolist()
    hnx = heur.shape[1]
    hny = heur.shape[0]
    K = lat.K
    gj, gi = goal
    tol2 = goal_tol_cells * goal_tol_cells
    nbx = lat.shape[1] // bin_f + 2
    s0 = lat.flat(*start)

    def hval(s: int) -> float:
        j = s // W - P
        i = s % W - P
        mj = j // heur_f
        mi = i // heur_f
        if mj < 0 or mi < 0 or mj >= hny or mi >= hnx:
            return INF
        return hm[mj * hnx + mi]

    def key_of(s: int, h: int) -> int:
        return (((s // W - P) // bin_f) * nbx + (s % W - P) // bin_f) * H + h

    h0 = hval(s0)
    if h0 == INF:
        return LatticeResult([], [], INF, 0, "the goal cannot be reached from the start (no connected free space)")
    take = cost_flat.take
    k0 = key_of(s0, start_h)
    gscore = {k0: 0.0}
    parent = {k0: (-1, s0, start_h)}
    heap = [(h_scale * h0, 0.0, k0, s0, start_h)]  # ties: (f, -g) prefers the deeper state
    push, pop = heapq.heappush, heapq.heappop
    closed = set()
    expansions = 0
    found = -1
    rng_k = range(K)
    with np.errstate(invalid="ignore"):
        while heap:
            f, ng_, ku, s, h = pop(heap)
            g = -ng_
            if ku in closed or g > gscore[ku]:
                continue
            closed.add(ku)
            j = s // W - P
            i = s % W - P
            if (j - gj) * (j - gj) + (i - gi) * (i - gi) <= tol2:
                found = ku
                break
            expansions += 1
            if expansions > max_expansions:
                break
            costs = (take(off[h] + s) * wt[h]).sum(axis=1).tolist()
            dch = dcell[h]
            hh = h2[h]
            for k in rng_k:
                c = costs[k]
                if not c < INF:  # inf or nan: some evaluation point is forbidden
                    continue
                v = s + dch[k]
                hv_ = hh[k]
                kv = (((v // W - P) // bin_f) * nbx + (v % W - P) // bin_f) * H + hv_
                if kv in closed:
                    continue
                ng = g + c
                if ng < gscore.get(kv, INF):
                    hv = hval(v)
                    if hv == INF:
                        continue
                    gscore[kv] = ng
                    parent[kv] = (ku, v, hv_)
                    push(heap, (ng + h_scale * hv, -ng, kv, v, hv_))
    if found < 0:
        why = "no path" if expansions <= max_expansions else f"search limit of {max_expansions} expansions"
        return LatticeResult([], [], INF, expansions, why)
    states, gs = [], []
    ku = found
    while ku != -1:
        pk, s, h = parent[ku]
        j, i = lat.cell(s)
        states.append((j, i, h))
        gs.append(gscore[ku])
        ku = pk
    return LatticeResult(states[::-1], gs[::-1], gscore[found], expansions)


def line_cost(cost: np.ndarray, res: float, a: tuple[float, float], b: tuple[float, float],
              spacing: float | None = None) -> tuple[float, float]:
    """(length x mean cost, max cost) of the straight move a -> b in grid cells (j, i) of ``cost``
    (inf when it touches a forbidden or off-grid cell)."""
    dj, di = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dj, di) * res
    if length == 0:
        return 0.0, 0.0
    sp = spacing or 0.5 * res
    n = max(2, int(math.ceil(length / sp)) + 1)
    t = np.linspace(0.0, 1.0, n)
    j = np.rint(a[0] + t * dj).astype(np.int64)
    i = np.rint(a[1] + t * di).astype(np.int64)
    ny, nx = cost.shape
    if j.min() < 0 or i.min() < 0 or j.max() >= ny or i.max() >= nx:
        return INF, INF
    v = cost[j, i]
    mx = float(v.max())
    if not math.isfinite(mx):
        return INF, INF
    return length * float(v.mean()), mx
