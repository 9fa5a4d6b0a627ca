"""Compiled twins of the passive search's pixel selection (:func:`.passive_search.band_view`,
:func:`.passive_search._inside_any`): which pixels of a window lie near an edge of the model, which
lie inside a known rock's outline.

Each is a few passes over every pixel of the window against every edge line or polygon side, in
numpy a (lines x pixels) array per pass, built for every stage of every fit. Here one loop per pixel
does the same float64 operations in the same order (numba does not fuse a multiply and an add), so
the selection is the numpy code's exactly (the tests check it). numba compiles them
(:mod:`nkauto.api.jit`); without numba :data:`NEAR_EDGES` and :data:`INSIDE` are None and the
numpy code runs (:data:`INSIDE_ANY` likewise: every polygon's box test and inside test in one loop).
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


def inside_any(uv, verts, starts):
    """``out[j]``: point ``uv[j]`` (N, 2) lies inside (or on) any of the convex polygons whose
    vertices are ``verts[starts[p]:starts[p + 1]]``, tested (as :func:`inside`) only against those
    whose bounding box holds it; a polygon with a NaN vertex holds none."""
    n = uv.shape[0]
    out = np.zeros(n, np.bool_)
    for p in range(starts.shape[0] - 1):
        s0 = starts[p]
        s1 = starts[p + 1]
        if s1 <= s0:
            continue
        lox = hix = verts[s0, 0]
        loy = hiy = verts[s0, 1]
        bad = False
        for v in range(s0, s1):
            x = verts[v, 0]
            y = verts[v, 1]
            if x != x or y != y:
                bad = True
                break
            lox = min(lox, x)
            hix = max(hix, x)
            loy = min(loy, y)
            hiy = max(hiy, y)
        if bad:
            continue
        for j in range(n):
            if out[j]:
                continue
            qx = uv[j, 0]
            qy = uv[j, 1]
            if not (qx >= lox and qx <= hix and qy >= loy and qy <= hiy):
                continue
            pos = True
            neg = True
            for v in range(s0, s1):
                w = v + 1 if v + 1 < s1 else s0   # the next vertex
                c = ((verts[w, 0] - verts[v, 0]) * (qy - verts[v, 1])
                     - (verts[w, 1] - verts[v, 1]) * (qx - verts[v, 0]))
                if not c >= 0.0:
                    pos = False
                if not c <= 0.0:
                    neg = False
            out[j] = pos or neg
    return out


NEAR_EDGES = jit.kernel(near_edges)
INSIDE = jit.kernel(inside)
INSIDE_ANY = jit.kernel(inside_any)
