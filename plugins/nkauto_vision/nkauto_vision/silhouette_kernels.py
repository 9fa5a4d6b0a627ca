"""Compiled twins of the silhouette model's pixel passes (:meth:`.silhouette.StereoModel.evaluate`).

A passive fix evaluates the model some 15 times, each over ~2 000 pixels of two cameras with 12
edge ramps; in numpy that is a few dozen small array passes per evaluation, and numpy's per-call
overhead, not the arithmetic, sets the time. Here one loop per pixel does the same arithmetic in
the same precision as the numpy code (float32 ramps, coverage and composite; float64 design,
weights and derivatives), compiled by numba (:mod:`nkauto.api.jit`). The numpy code stays the
reference: it runs where numba is absent or off, and the tests hold the two to agree to rounding
(sums of the derivatives are added in another order than numpy's matrix products).

The three functions are plain Python that numba compiles; :data:`GEOMETRY`, :data:`PIXELS` and
:data:`BOUNDARY` are the compiled kernels, or None without numba. The cost, residuals and
intensities come out bit-identical to the numpy code's; the derivatives to ~1e-12 relative.
"""
from __future__ import annotations

import numpy as np

from nkauto.api import jit

_F0 = np.float32(0.0)
_F1 = np.float32(1.0)


def geometry(TH, A, T, P, Rc, tc, K, dist, off, scale, ci, cn, fmask, steps, omega, delta):
    """The edge lines of every view's faces at ``TH[0]`` scaled for the ramps (``L32`` (nv, 4 nf,
    3) float32, as ``StereoModel.evaluate``), and their forward-difference derivatives by the free
    parameters from ``TH[1:]`` (``dl`` (nv, 4 nf, 3, npar); npar = len(TH) - 1, 0 without).

    The pose ``R = A Rz(yaw) Ry(ey) Rx(ex) T`` (:class:`.silhouette.Attitude`), the model points
    ``P`` (n, 3) OCS, the cameras' SCS->camera ``Rc``, ``tc``, intrinsics ``K``, distortion
    ``dist`` (k1, k2, p1, p2, k3), the level's ``off`` and ``scale``; ``ci``/``cn`` (nv, nf, 4)
    each face's corner ids and next corner ids, ``fmask`` (nv, nf) the real (not padding) faces."""
    m = TH.shape[0]
    npt = P.shape[0]
    nv = Rc.shape[0]
    nf = ci.shape[1]
    E = 4 * nf
    lines = np.empty((m, nv, E, 3))
    uv = np.empty((npt, 2))
    Rz = np.zeros((3, 3))
    Ry = np.zeros((3, 3))
    Rx = np.zeros((3, 3))
    for i in range(m):
        cz, sz = np.cos(TH[i, 0]), np.sin(TH[i, 0])
        cx, sx = np.cos(TH[i, 1]), np.sin(TH[i, 1])
        cy, sy = np.cos(TH[i, 2]), np.sin(TH[i, 2])
        Rz[0, 0], Rz[0, 1], Rz[1, 0], Rz[1, 1], Rz[2, 2] = cz, -sz, sz, cz, 1.0
        Rx[0, 0], Rx[1, 1], Rx[1, 2], Rx[2, 1], Rx[2, 2] = 1.0, cx, -sx, sx, cx
        Ry[0, 0], Ry[0, 2], Ry[1, 1], Ry[2, 0], Ry[2, 2] = cy, sy, 1.0, -sy, cy
        R = A.copy()  # A Rz Ry Rx T, multiplied left to right (as numpy's chain of @)
        for B in (Rz, Ry, Rx, T):
            C = np.empty((3, 3))
            for r0 in range(3):
                for c0 in range(3):
                    C[r0, c0] = R[r0, 0] * B[0, c0] + R[r0, 1] * B[1, c0] + R[r0, 2] * B[2, c0]
            R = C
        for v in range(nv):
            k1, k2, p1, p2, k3 = dist[v, 0], dist[v, 1], dist[v, 2], dist[v, 3], dist[v, 4]
            for n in range(npt):
                X0 = R[0, 0] * P[n, 0] + R[0, 1] * P[n, 1] + R[0, 2] * P[n, 2] + TH[i, 3]
                X1 = R[1, 0] * P[n, 0] + R[1, 1] * P[n, 1] + R[1, 2] * P[n, 2] + TH[i, 4]
                X2 = R[2, 0] * P[n, 0] + R[2, 1] * P[n, 1] + R[2, 2] * P[n, 2] + TH[i, 5]
                xc = Rc[v, 0, 0] * X0 + Rc[v, 0, 1] * X1 + Rc[v, 0, 2] * X2 + tc[v, 0]
                yc = Rc[v, 1, 0] * X0 + Rc[v, 1, 1] * X1 + Rc[v, 1, 2] * X2 + tc[v, 1]
                zc = Rc[v, 2, 0] * X0 + Rc[v, 2, 1] * X1 + Rc[v, 2, 2] * X2 + tc[v, 2]
                x = xc / zc
                y = yc / zc
                r2 = x * x + y * y
                rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                xy = x * y
                xd = x * rad + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
                yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
                u = K[v, 0, 0] * xd + K[v, 0, 1] * yd + K[v, 0, 2]
                w = K[v, 1, 1] * yd + K[v, 1, 2]
                uv[n, 0] = (u - off[v, 0]) / scale[v]
                uv[n, 1] = (w - off[v, 1]) / scale[v]
            for f in range(nf):
                if not fmask[v, f]:
                    for j in range(4):
                        e = 4 * f + j
                        lines[i, v, e, 0] = 0.0
                        lines[i, v, e, 1] = 0.0
                        lines[i, v, e, 2] = -1e6
                    continue
                area2 = 0.0  # twice the signed area: the winding picks the inward normal
                for j in range(4):
                    a, b = ci[v, f, j], cn[v, f, j]
                    area2 += uv[a, 0] * uv[b, 1] - uv[b, 0] * uv[a, 1]
                sgn = -1.0 if area2 < 0.0 else 1.0
                for j in range(4):
                    a, b = ci[v, f, j], cn[v, f, j]
                    dx = uv[b, 0] - uv[a, 0]
                    dy = uv[b, 1] - uv[a, 1]
                    ln = max(np.hypot(dx, dy), 1e-9)
                    kk = sgn / ln
                    nx = -dy * kk
                    ny = dx * kk
                    e = 4 * f + j
                    lines[i, v, e, 0] = nx
                    lines[i, v, e, 1] = ny
                    lines[i, v, e, 2] = -(nx * uv[a, 0] + ny * uv[a, 1])
    L32 = np.empty((nv, E, 3), np.float32)
    inv_omega = 1.0 / omega
    for v in range(nv):
        lift = delta[v] / omega + 0.5
        for e in range(E):
            L32[v, e, 0] = np.float32(lines[0, v, e, 0] * inv_omega)
            L32[v, e, 1] = np.float32(lines[0, v, e, 1] * inv_omega)
            L32[v, e, 2] = np.float32(lines[0, v, e, 2] * inv_omega + lift)
    npar = m - 1
    dl = np.empty((nv, E, 3, npar))
    for q in range(npar):
        for v in range(nv):
            for e in range(E):
                for c in range(3):
                    dl[v, e, c, q] = (lines[q + 1, v, e, c] - lines[0, v, e, c]) / steps[q]
    return L32, dl


def pixels(L32, X32, start, xc, s_in2, t2, k):
    """Ramp arguments ``S`` and ramps ``r`` (4 nf, N), coverage (nf, N), suffix products ``after``
    and composite columns ``D`` (nf + 1, N) as :func:`.silhouette.composite`, the per-pixel
    ``sig2`` and weight ``w`` (N,), and the weighted design ``Bw`` (nv k, N).

    ``L32`` (nv, 4 nf, 3) float32: every view's edge lines, scaled as in ``StereoModel.evaluate``
    (the ramp is ``x L0 + y L1 + L2``); ``X32`` (2, N) float32 pixels, ``start`` the views' first
    pixels (nv + 1,); ``xc`` (2, N) centred coordinates; ``k`` columns per view."""
    nv = L32.shape[0]
    E = L32.shape[1]
    nf = E // 4
    N = X32.shape[1]
    S = np.empty((E, N), np.float32)
    r = np.empty((E, N), np.float32)
    cov = np.empty((nf, N), np.float32)
    after = np.empty((nf + 1, N), np.float32)
    D = np.empty((nf + 1, N), np.float32)
    sig2 = np.empty(N)
    w = np.empty(N)
    Bw = np.zeros((nv * k, N))
    # loops with the pixels innermost, over contiguous rows: the compiler vectorises them
    for v in range(nv):
        n0, n1 = start[v], start[v + 1]
        for e in range(E):
            l0, l1, l2 = L32[v, e, 0], L32[v, e, 1], L32[v, e, 2]
            for n in range(n0, n1):
                s = X32[0, n] * l0 + X32[1, n] * l1 + l2
                S[e, n] = s
                r[e, n] = _F0 if s < _F0 else (_F1 if s > _F1 else s)
    for f in range(nf):
        for n in range(N):
            cov[f, n] = r[4 * f, n] * r[4 * f + 1, n] * r[4 * f + 2, n] * r[4 * f + 3, n]
    for n in range(N):
        after[nf, n] = _F1
    for f in range(nf - 1, -1, -1):
        for n in range(N):
            after[f, n] = after[f + 1, n] * (_F1 - cov[f, n])
    for n in range(N):
        D[0, n] = after[0, n]
    for f in range(nf):
        for n in range(N):
            D[f + 1, n] = cov[f, n] * after[f + 1, n]
    for n in range(N):
        d0 = D[0, n]
        s2 = s_in2[n] + (d0 * d0) * (t2[n] - s_in2[n])
        sig2[n] = s2
        w[n] = 1.0 / np.sqrt(s2)
    for v in range(nv):
        c = v * k
        for n in range(start[v], start[v + 1]):
            d = np.float64(D[0, n])
            Bw[c, n] = d * w[n]
            Bw[c + 1, n] = (d * xc[0, n]) * w[n]
            Bw[c + 2, n] = (d * xc[1, n]) * w[n]
        for f in range(nf):
            for n in range(start[v], start[v + 1]):
                Bw[c + 3 + f, n] = np.float64(D[f + 1, n]) * w[n]
    return S, r, cov, after, D, sig2, w, Bw


def boundary(dl, X, cov, S, r, after, inv_omega, start, coef, xc, w, d0, s_in2, t2, sig2, weighted):
    """The pixels where some edge ramp is partial (``rows``) and there the derivatives by theta of
    the weighted model ``Jb`` and of ``log sigma`` ``dls`` (npar, nb), as ``StereoModel.evaluate``
    builds them from :func:`.silhouette.design_jacobian`; ``dls`` is zeros unless ``weighted``.

    ``dl`` (nv, 4 nf, 3, npar): the edge lines' derivatives; ``coef`` (nv, k): each view's
    intensities (terrain plane, then faces)."""
    E = S.shape[0]
    nf = E // 4
    N = S.shape[1]
    npar = dl.shape[3]
    nv = dl.shape[0]
    # the rows: a partial ramp of a face whose coverage is not 0
    mark = np.zeros(N, np.bool_)
    nb = 0
    for n in range(N):
        for e in range(E):
            s = S[e, n]
            if s > _F0 and s < _F1 and cov[e // 4, n] > _F0:
                mark[n] = True
                nb += 1
                break
    rows = np.empty(nb, np.int64)
    Jb = np.zeros((npar, nb))
    dls = np.zeros((npar, nb))
    dcov = np.zeros((nf, npar))
    dD = np.zeros((nf + 1, npar))
    om = np.empty(nf, np.float32)
    b = 0
    for v in range(nv):
        for n in range(start[v], start[v + 1]):
            if not mark[n]:
                continue
            rows[b] = n
            x = X[0, n]
            y = X[1, n]
            for f in range(nf):
                om[f] = _F1 - cov[f, n]
                for q in range(npar):
                    dcov[f, q] = 0.0
                c = cov[f, n]
                for j in range(4):
                    e = 4 * f + j
                    s = S[e, n]
                    if not (s > _F0 and s < _F1 and c > _F0):
                        continue
                    loo = np.float64(c / r[e, n]) * inv_omega  # the product of the face's other ramps
                    for q in range(npar):
                        dcov[f, q] += loo * x * dl[v, e, 0, q] + loo * y * dl[v, e, 1, q] + loo * dl[v, e, 2, q]
            for h in range(nf + 1):
                for q in range(npar):
                    dD[h, q] = 0.0
            for h in range(nf):
                not_h = 1.0
                for g in range(nf):
                    if g != h:
                        not_h = not_h * om[g]
                ah = np.float64(after[h + 1, n])
                for q in range(npar):
                    dh = dcov[h, q]
                    dD[0, q] -= not_h * dh
                    dD[h + 1, q] += ah * dh
                for f in range(h):
                    qf = cov[f, n]
                    for g in range(f + 1, nf):
                        if g != h:
                            qf = qf * om[g]
                    qd = np.float64(qf)
                    for q in range(npar):
                        dD[f + 1, q] -= qd * dcov[h, q]
            base = coef[v, 0] + coef[v, 1] * xc[0, n] + coef[v, 2] * xc[1, n]
            sl = np.float64(d0[n]) * (t2[n] - s_in2[n]) / sig2[n]
            for q in range(npar):
                m = 0.0  # the faces' share first, then the terrain's (numpy's order of the sums)
                for f in range(nf):
                    m += dD[f + 1, q] * coef[v, 3 + f]
                Jb[q, b] = -w[n] * (dD[0, q] * base + m)
                if weighted:
                    dls[q, b] = sl * dD[0, q]
            b += 1
    return rows, Jb, dls


def outside(X, lines):
    """``out[i]``: pixel ``X[i]`` (N, 2) is left to the terrain by the faces whose edge lines are
    ``lines`` (nf, 4, 3): their coverage (sharp ramps, no offset) sums below 0.01, in float64 as
    ``silhouette.coverage`` forms it (``x a + y b + (c + 0.5)`` clipped to [0, 1], the product over a
    face's four edges, the sum over the faces in their order; NaN covers nothing)."""
    n = X.shape[0]
    nf = lines.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        x = X[i, 0]
        y = X[i, 1]
        total = 0.0
        for f in range(nf):
            c = 1.0
            for k in range(4):
                s = x * lines[f, k, 0] + y * lines[f, k, 1] + (lines[f, k, 2] + 0.5)
                if s < 0.0:
                    s = 0.0
                elif s > 1.0:
                    s = 1.0
                c = s if k == 0 else c * s
            total = c if f == 0 else total + c
        out[i] = total < 0.01
    return out


GEOMETRY = jit.kernel(geometry)
PIXELS = jit.kernel(pixels)
BOUNDARY = jit.kernel(boundary)
OUTSIDE = jit.kernel(outside)
