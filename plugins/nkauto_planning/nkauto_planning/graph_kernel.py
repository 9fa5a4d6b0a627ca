"""Compiled twin of :func:`.astar.cost_to_go`'s graph: the 16-connected cost grid as a CSR matrix.

The numpy code builds the graph direction by direction (a dozen array passes each, then a COO
matrix that scipy converts to CSR, sorting each row): most of a heuristic's time, for a Dijkstra
that takes less. Here one compiled loop walks the passable cells in order and writes each one's
edges straight into CSR arrays, its neighbours in increasing cell order, with the numpy code's
arithmetic: the same matrix, entry for entry (the tests compare them), so the same distances.
numba compiles it (:mod:`nkauto.api.jit`); without numba :data:`HALF16_CSR` is None and the numpy
code runs.
"""
from __future__ import annotations

import numpy as np

from nkauto.api import jit


def half16_csr(flat_ok, flat_lb, nodes, ids, offsets, mids, knight, scales):
    """(indptr, indices, data) of the graph over ``nodes`` (flat indices of the passable cells of a
    grid padded by two cells, ``ids`` their node numbers, -1 elsewhere): per node, an edge to the
    cell at each of ``offsets`` (flat, increasing) that is passable, of weight ``scales[k]`` times
    the mean cost of the two cells, or, for a knight's move (``knight[k]``; ``mids[k]`` the flat
    offsets of the two cells beside its line), of ``(a + b + 2 max(beside)) / 4`` where both beside
    are finite; at least 1e-12."""
    n = nodes.shape[0]
    nk = offsets.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    indices = np.empty(n * nk, np.int64)
    data = np.empty(n * nk, np.float64)
    e = 0
    for i in range(n):
        a = nodes[i]
        la = flat_lb[a]
        for k in range(nk):
            b = a + offsets[k]
            if not flat_ok[b]:
                continue
            lb_b = flat_lb[b]
            if knight[k]:
                m1 = flat_lb[a + mids[k, 0]]
                m2 = flat_lb[a + mids[k, 1]]
                if m1 != m1 or m2 != m2:     # np.maximum: NaN wins
                    continue
                mid = m1 if m1 > m2 else m2
                if not np.isfinite(mid):
                    continue
                w = (la + lb_b + 2 * mid) / 4
            else:
                w = 0.5 * (la + lb_b)
            w = w * scales[k]
            indices[e] = ids[b]
            data[e] = w if w > 1e-12 else 1e-12
            e += 1
        indptr[i + 1] = e
    return indptr, indices[:e], data[:e]


HALF16_CSR = jit.kernel(half16_csr)
