"""Stage 1 of the hierarchical planner: the corridor, by a fast 4-connected A* on a coarse TCM.

Pure functions on numpy arrays:

- :func:`coarsen` — block the fine per-metre cost into cells somewhat larger than the rover
  (mean of the passable fine cells, raised by the forbidden share; blocked above a share);
- :func:`astar4` — 4-connected A* (moves forward, backward, left, right) with an admissible
  Manhattan heuristic; flat Python lists and a binary heap keep it fast;
- :func:`corridor_mask` — the restrain grid: path cells dilated by ``margin`` cells, plus any
  cells the user marks;
- :func:`cost_to_go` — a 16-connected Dijkstra (scipy.sparse.csgraph) on a lower-bound cost grid
  restricted to a mask, used by stage 2 as its heuristic.
"""
from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np

INF = math.inf


def block_view(a: np.ndarray, f: int, fill) -> np.ndarray:
    """(ny/f, f, nx/f, f) view of ``a`` padded with ``fill`` to multiples of ``f``."""
    ny, nx = a.shape
    py, px = -(-ny // f) * f, -(-nx // f) * f
    if (py, px) != (ny, nx):
        b = np.full((py, px), fill, dtype=a.dtype)
        b[:ny, :nx] = a
        a = b
    return a.reshape(py // f, f, px // f, f)


def coarsen(cost: np.ndarray, f: int, max_blocked: float = 0.8) -> np.ndarray:
    """Coarse per-metre cost of ``f`` x ``f`` blocks; inf when more than ``max_blocked`` of the
    block is forbidden."""
    v = block_view(cost, f, np.inf)
    finite = np.isfinite(v)
    n_ok = finite.sum(axis=(1, 3))
    total = np.where(finite, v, 0.0).sum(axis=(1, 3))
    share = 1.0 - n_ok / float(f * f)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / n_ok
    out = mean * (1.0 + 2.0 * share)
    out[(share > max_blocked) | (n_ok == 0)] = np.inf
    return out


def astar4(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int], cell_m: float = 1.0,
           allowed: np.ndarray | None = None) -> tuple[list[tuple[int, int]], float]:
    """Shortest 4-connected path on a per-metre cost grid: moving between neighbours a and b
    costs ``cell_m * (cost[a] + cost[b]) / 2``. Returns ([(j, i), ...], total cost), or ([], inf)
    when the goal cannot be reached. ``allowed`` (bool grid) restricts the search."""
    ny, nx = cost.shape
    W = nx + 2
    c = np.full((ny + 2, W), np.inf)
    c[1:-1, 1:-1] = cost
    if allowed is not None:
        c[1:-1, 1:-1][~allowed] = np.inf
    half = (0.5 * cell_m) * c
    hc = half.ravel().tolist()
    s = (start[0] + 1) * W + start[1] + 1
    g_ = (goal[0] + 1) * W + goal[1] + 1
    if not (hc[s] < INF and hc[g_] < INF):
        return [], INF
    cmin = float(np.min(c[np.isfinite(c)])) * cell_m
    gj, gi = divmod(g_, W)
    sj, si = divmod(s, W)
    # ties between the many equal-cost staircases go to the one closest to the straight line
    # start-goal (cross-product tie-breaker), so that the corridor around it holds that line
    tj, ti = sj - gj, si - gi
    tie = 1e-3 * cmin / max(1.0, math.hypot(tj, ti))
    gscore = {s: 0.0}
    parent = {s: -1}
    heap = [(cmin * (abs(tj) + abs(ti)), 0.0, s)]
    push, pop = heapq.heappush, heapq.heappop
    offs = (1, -1, W, -W)
    closed = set()
    while heap:
        f, g, u = pop(heap)
        if u == g_:
            break
        if u in closed:
            continue
        closed.add(u)
        hu = hc[u]
        for o in offs:
            v = u + o
            hv = hc[v]
            if hv == INF:
                continue
            ng = g + hu + hv
            if ng < gscore.get(v, INF):
                gscore[v] = ng
                parent[v] = u
                vj, vi = divmod(v, W)
                dj, di = vj - gj, vi - gi
                push(heap, (ng + cmin * (abs(dj) + abs(di)) + tie * abs(dj * ti - di * tj), ng, v))
    else:
        return [], INF
    path = []
    u = g_
    while u != -1:
        j, i = divmod(u, W)
        path.append((j - 1, i - 1))
        u = parent[u]
    return path[::-1], gscore[g_]


def _line(a, b) -> tuple[np.ndarray, np.ndarray]:
    n = max(2, int(math.ceil(2 * max(abs(b[0] - a[0]), abs(b[1] - a[1])))) + 1)
    t = np.linspace(0.0, 1.0, n)
    return (np.rint(a[0] + t * (b[0] - a[0])).astype(np.int64), np.rint(a[1] + t * (b[1] - a[1])).astype(np.int64))


def shortcut(path: list[tuple[int, int]], cost: np.ndarray, cell_m: float, stride: int = 3) -> list[tuple[int, int]]:
    """Any-angle version of a 4-connected ``path``: greedily replace runs of it by straight lines
    through passable cells that cost no more (length x mean cost) than the run. A 4-connected
    path is a staircase with many equal-cost shapes; its straightened form is where the
    full-resolution optimum usually lies, so the corridor holds both."""
    if len(path) < 3:
        return list(path)
    c = np.array([cost[j, i] for j, i in path])
    g = np.concatenate([[0.0], np.cumsum(0.5 * cell_m * (c[1:] + c[:-1]))])
    out = [path[0]]
    i = 0
    n = len(path)
    while i < n - 1:
        best = i + 1
        for j in list(range(i + stride, n, stride)) + [n - 1]:
            if j <= best:
                continue
            jj, ii = _line(path[i], path[j])
            v = cost[jj, ii]
            if not np.isfinite(v).all():
                continue
            length = math.hypot(path[j][0] - path[i][0], path[j][1] - path[i][1]) * cell_m
            if length * float(v.mean()) <= g[j] - g[i] + 1e-9:
                best = j
        out.append(path[best])
        i = best
    return out


def corridor_mask(shape: tuple[int, int], path: list[tuple[int, int]], margin: int = 2,
                  extra: np.ndarray | None = None, polyline: list[tuple[int, int]] | None = None) -> np.ndarray:
    """The restrain grid: ``path`` cells (and the cells under ``polyline``) dilated by ``margin``
    cells (a square), OR ``extra`` (cells a user marks to enlarge the search)."""
    from scipy import ndimage

    m = np.zeros(shape, dtype=bool)
    if path:
        p = np.asarray(path)
        m[p[:, 0], p[:, 1]] = True
    if polyline:
        for a, b in zip(polyline[:-1], polyline[1:]):
            jj, ii = _line(a, b)
            m[jj, ii] = True
    if margin > 0:
        m = ndimage.binary_dilation(m, structure=np.ones((3, 3), bool), iterations=margin)
    if extra is not None:
        m |= extra
    return m


#: one half of the 16-neighbourhood (8 kings' moves and 8 knights' moves): 2.7% over Euclidean at worst
_HALF16 = [(0, 1), (1, -1), (1, 0), (1, 1), (1, 2), (2, 1), (1, -2), (2, -1)]


def cost_to_go(lb: np.ndarray, goal: tuple[int, int], cell_m: float, mask: np.ndarray | None = None) -> np.ndarray:
    """16-connected Dijkstra from ``goal`` over the per-metre cost grid ``lb`` (an edge costs its
    length times the mean cost of the cells it crosses), restricted to ``mask``; inf where
    unreached."""
    from scipy.sparse.csgraph import dijkstra

    ny, nx = lb.shape
    ok = np.isfinite(lb)
    if mask is not None:
        ok &= mask
    out = np.full((ny, nx), np.inf)
    if not ok[goal]:
        return out
    W = nx + 4
    okp = np.zeros((ny + 4, W), dtype=bool)
    okp[2:-2, 2:-2] = ok
    lbp = np.full((ny + 4, W), np.inf)
    lbp[2:-2, 2:-2] = lb
    flat_ok = okp.ravel()
    flat_lb = lbp.ravel()
    nodes = np.flatnonzero(flat_ok)
    ids = np.full(flat_ok.size, -1, dtype=np.int64)
    ids[nodes] = np.arange(nodes.size)
    graph = _compiled_graph(flat_ok, flat_lb, nodes, ids, W, cell_m)
    if graph is None:
        graph = _graph(flat_ok, flat_lb, nodes, ids, W, cell_m)
    src = ids[(goal[0] + 2) * W + goal[1] + 2]
    d = dijkstra(graph, directed=False, indices=int(src))
    full = np.full(flat_ok.size, np.inf)
    full[nodes] = d
    return full.reshape(ny + 4, W)[2:-2, 2:-2]


def _graph(flat_ok: np.ndarray, flat_lb: np.ndarray, nodes: np.ndarray, ids: np.ndarray, W: int,
           cell_m: float) -> Any:
    """:func:`cost_to_go`'s graph (CSR) over the passable cells ``nodes`` of the padded grid."""
    from scipy.sparse import csr_matrix

    rows, cols, wts = [], [], []
    for dj, di in _HALF16:  # half the neighbours; the graph is undirected
        o = dj * W + di
        nb = nodes + o
        valid = flat_ok[nb]
        a, b = nodes[valid], nb[valid]
        if abs(dj) + abs(di) == 3:  # a knight's move crosses the two cells beside its line too
            o1, o2 = _beside(dj, di, W)
            m1, m2 = a + o1, a + o2
            mid = np.maximum(flat_lb[m1], flat_lb[m2])
            keep = np.isfinite(mid)
            a, b, mid = a[keep], b[keep], mid[keep]
            w_ab = (flat_lb[a] + flat_lb[b] + 2 * mid) / 4
        else:
            w_ab = 0.5 * (flat_lb[a] + flat_lb[b])
        rows.append(ids[a])
        cols.append(ids[b])
        wts.append(w_ab * (cell_m * math.hypot(dj, di)))
    r = np.concatenate(rows)
    cc = np.concatenate(cols)
    wt = np.concatenate(wts)
    wt = np.maximum(wt, 1e-12)
    return csr_matrix((wt, (r, cc)), shape=(nodes.size, nodes.size))


def _beside(dj: int, di: int, W: int) -> tuple[int, int]:
    """The flat offsets of the two cells a knight's move (dj, di) crosses beside its line."""
    return ((dj if abs(dj) == 1 else dj // 2) * W + (di if abs(di) == 1 else di // 2),
            (0 if abs(dj) == 1 else dj // 2) * W + (0 if abs(di) == 1 else di // 2))


def _compiled_graph(flat_ok: np.ndarray, flat_lb: np.ndarray, nodes: np.ndarray, ids: np.ndarray, W: int,
                    cell_m: float) -> Any:
    """:func:`_graph` by :mod:`.graph_kernel` (the same matrix), or None where it does not run."""
    from scipy.sparse import csr_matrix

    from nkauto.api import jit
    from nkauto_planning import graph_kernel

    if graph_kernel.HALF16_CSR is None or not jit.enabled():
        return None
    # the moves by increasing flat offset, so each row's columns come out sorted (as scipy's
    # conversion from COO sorts them)
    order = sorted(_HALF16, key=lambda m: m[0] * W + m[1])
    offsets = np.array([dj * W + di for dj, di in order], np.int64)
    mids = np.array([_beside(dj, di, W) if abs(dj) + abs(di) == 3 else (-1, -1) for dj, di in order], np.int64)
    knight = np.array([abs(dj) + abs(di) == 3 for dj, di in order])
    scales = np.array([cell_m * math.hypot(dj, di) for dj, di in order], np.float64)
    try:
        indptr, indices, data = graph_kernel.HALF16_CSR(flat_ok, flat_lb, nodes, ids, offsets, mids, knight, scales)
    except jit.KernelError:
        return None
    n = nodes.size
    idx = np.int32 if n < 2 ** 31 - 1 and len(data) < 2 ** 31 - 1 else np.int64
    return csr_matrix((data, indices.astype(idx), indptr.astype(idx)), shape=(n, n))
