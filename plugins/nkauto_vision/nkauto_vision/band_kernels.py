"""Compiled twins of the passive search's pixel selection (:func:`.passive_search.band_view`,
:func:`.passive_search._inside_any`): which pixels of a window lie near an edge of the model, which
lie inside a known rock's outline.

Each is a few passes over every pixel of the window against every edge line or polygon side, in
numpy a (lines x pixels) array per pass, built for every stage of every fit. Here one loop per pixel
does the same float64 operations in the same order (numba does not fuse a multiply and an add), so
the selection is the numpy code's exactly (the tests check it). numba compiles them
(:mod:`nkauto.api.jit`); without numba :data:`NEAR_EDGES` and :data:`INSIDE` are None and the
numpy code runs.
"""
from __future__ import annotations

import numpy as np

from nkauto.api import jit


def near_edges(X, lines, margin):
    """``near[i]``: pixel ``X[i]`` (N, 2) lies within ``margin`` of a face, the distance to a face
    being its nearest of four signed edge lines (``lines`` (nf, 4, 3): a x + b y + c)."""
    n = X.shape[0]
    nf = lines.shape[0]
    near = np.zeros(n, np.bool_)
    for i in range(n):
        x = X[i, 0]
        y = X[i, 1]
        for f in range(nf):
            d = x * lines[f, 0, 0] + y * lines[f, 0, 1] + lines[f, 0, 2]
            for k in range(1, 4):
                e = x * lines[f, k, 0] + y * lines[f, k, 1] + lines[f, k, 2]
                if e < d or e != e:   # (a NaN wins, as in numpy's min)
                    d = e
            if abs(d) < margin:
                near[i] = True
                break
    return near


def inside(q, a, b):
    """``out[j]``: point ``q[j]`` lies inside (or on) the convex polygon with vertices ``a`` (K, 2),
    ``b`` the next vertices: the cross products of every side with the point have one sign."""
    m = q.shape[0]
    k = a.shape[0]
    out = np.zeros(m, np.bool_)
    for j in range(m):
        pos = True
        neg = True
        for s in range(k):
            c = ((b[s, 0] - a[s, 0]) * (q[j, 1] - a[s, 1])
                 - (b[s, 1] - a[s, 1]) * (q[j, 0] - a[s, 0]))
            if not c >= 0.0:   # (a NaN is neither, as in numpy's comparisons)
                pos = False
            if not c <= 0.0:
                neg = False
        out[j] = pos or neg
    return out


NEAR_EDGES = jit.kernel(near_edges)
INSIDE = jit.kernel(inside)
