"""Compiled twin of the matcher's dynamic programme (:mod:`.stereo_match`, steps 2 and 3).

The numpy DP (``_dp_costs`` then ``_dp_inplace``) is a Python loop over columns of a dozen numpy
passes each, over buffers it first fills with the costs: most of a seed terrain build's time. Here
one compiled function reads the costs straight from the NCC volume (the left scan lines, and the
right-referenced ones mirrored, as ``_dp_costs`` gathers them), accumulates them column by column
in float32 with the same transitions, padding and ties, and backtracks: the disparity indices are
the numpy code's, exactly (the tests check it). numba compiles it (:mod:`nkauto.api.jit`);
without numba :data:`DP_BOTH` is None and the numpy code runs.
"""
from __future__ import annotations

import numpy as np

from nkauto.api import jit

_PAD = np.float32(1e9)  # an impossible accumulated cost (stereo_match._INF)
_ONE = np.float32(1.0)


def dp_both(volT, d0, p1, p2, acc):
    """The NCC volume transposed, ``volT[k, x, y] = vol[k, y, x]`` (D, W, H), per-row first
    disparity ``d0`` (H,) -> (2H, W) int16 disparity indices: the left scan lines, then the
    right-referenced ones mirrored (column ``x`` of right row ``y`` is right pixel ``W - 1 - x``),
    as ``_dp_inplace(_dp_costs(vol, d0), p1, p2)``. Every loop runs over the scan lines innermost
    (contiguous memory). ``acc``: a (W, D + 2, 2H) float32 buffer for the accumulated costs (its
    contents do not matter: every cell is written before it is read)."""
    D, W, H = volT.shape
    H2 = 2 * H
    p1f = np.float32(p1)
    p2f = np.float32(p2)
    # accumulated costs (acc), column first; rows 0 and D + 1 a padding (disparity index k is row k + 1)
    gmin = np.empty((W, H2), np.float32)     # the least accumulated cost of each column
    suf = np.empty((D + 1, H2), np.float32)  # suffix minima of the previous column
    for x in range(W):
        xr = W - 1 - x
        for h in range(H2):
            acc[x, 0, h] = _PAD
            acc[x, D + 1, h] = _PAD
        for k in range(D):
            for h in range(H):
                acc[x, k + 1, h] = _ONE - volT[k, x, h]
            for h in range(H):
                xl = xr + d0[h] + k
                g = volT[k, xl, h] if 0 <= xl < W else np.float32(-1.0)
                acc[x, k + 1, H + h] = _ONE - g
        if x == 0:
            continue
        prev = acc[x - 1]
        cur = acc[x]
        # suffix minima of column x - 1 (suf[D] the padding)
        for h in range(H2):
            suf[D, h] = _PAD
        for k in range(D - 1, -1, -1):
            for h in range(H2):
                a = prev[k + 1, h]
                b = suf[k + 1, h]
                suf[k, h] = a if a < b else b
        for h in range(H2):
            gmin[x - 1, h] = suf[0, h]
        for k in range(D):
            jump = k < D - 2                                   # a fall by two or more is possible
            for h in range(H2):
                lo = prev[k, h]
                hi = prev[k + 2, h]
                m = (lo if lo < hi else hi) + p1f              # change by one
                stay = prev[k + 1, h]
                m = stay if stay < m else m                    # ... or stay (free)
                if jump:
                    j = suf[k + 2, h] + p2f                    # ... or fall (+ p2)
                    m = j if j < m else m
                cur[k + 1, h] += m
    for h in range(H2):
        m = acc[W - 1, 1, h]
        for k in range(2, D + 1):
            v = acc[W - 1, k, h]
            m = v if v < m else m
        gmin[W - 1, h] = m
    # backtracking, all scan lines column by column: the predecessor of k is the cheapest of k
    # (stay), k - 1, k + 1 (+ p1), ties in that order, or the best k' >= k + 2 (+ p2) when that is
    # strictly cheaper
    out = np.empty((H2, W), np.int16)
    ks = np.empty(H2, np.int64)
    for h in range(H2):
        k = 0
        m = acc[W - 1, 1, h]
        for kk in range(1, D):
            if acc[W - 1, kk + 1, h] < m:
                m = acc[W - 1, kk + 1, h]
                k = kk
        ks[h] = k
        out[h, W - 1] = k
    for x in range(W - 1, 0, -1):
        prev = acc[x - 1]
        for h in range(H2):
            k = ks[h]
            bst = prev[k + 1, h]
            kn = k
            c = prev[k, h] + p1f
            if c < bst:
                bst = c
                kn = k - 1
            c = prev[k + 2, h] + p1f
            if c < bst:
                bst = c
                kn = k + 1
            if gmin[x - 1, h] + p2f < bst and k + 2 < D:
                jm = prev[k + 3, h]
                ja = k + 2
                for kk in range(k + 3, D):
                    if prev[kk + 1, h] < jm:
                        jm = prev[kk + 1, h]
                        ja = kk
                if jm + p2f < bst:
                    kn = ja
            ks[h] = kn
            out[h, x - 1] = kn
    return out


DP_BOTH = jit.kernel(dp_both)
