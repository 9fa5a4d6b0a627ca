"""Compiled twin of the vertical-line DEM's line sampling (:mod:`.models`, ``_LineSampler``).

The numpy sampler evaluates the shadow-minus-line functions ``f_L``, ``f_R`` of every cell at
every height sample in every near view, as arrays of (cells x samples), and only then looks for
the first crossing: most of a DEM's time is those temporaries and samples below the crossing.
Here one compiled loop walks each cell's line from the top, takes each sample from the best view
that has it (views in order of their score) and stops at the first crossing, for the coarse pass
and then the fine one. The arithmetic is the numpy code's, operation for operation in float32
(projection, disparity of the line), and the bilinear samples are cv2.remap's (OpenCV 5: the
fractional offset ``u - floor(u)``, two lerps along x and one along y, each a fused multiply-add;
NaN when any of the four pixels is missing or off the image), so the heights are the numpy
path's (the tests compare them). numba compiles it (:mod:`nkauto.api.jit`); without numba
:data:`LINE_HEIGHTS` is None and the numpy code runs.
"""
from __future__ import annotations

import numpy as np

from nkauto.api import jit

_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_BEHIND = np.float32(0.05)  # a sample this close to the camera plane, or behind it, is not seen
_OFF = np.float32(-1e4)     # ... and is sampled here (off every image)


def line_heights(base, order, n_near, R2, cam, disp, zs, dzc, nf, jump):
    """Heights of each cell's first crossing of the left and right functions, ``(zL, zR)`` (n,)
    float64, NaN where none, as ``_LineSampler.heights`` computes them.

    base (V, n, 3) float32: ``(X, Y, 0) - C_left`` in each view's rectified frame; order (n, V) and
    n_near (n,): each cell's near views, best first; R2 (V, 3) float32: the rectified frame's
    components of the world's z axis; cam (V, 5) float32: f, cx, cy, f * baseline, doffs; disp
    (2V, H, W) float32: each view's left then right disparity map (NaN = none, padded with NaN to
    one size); zs (nz,) float64: the coarse heights, top first; dzc their step; nf the fine pass's
    samples (spanning one coarse step above the bracket to one below); jump: the largest leap of
    a crossing (an occluding silhouette otherwise)."""
    n = base.shape[1]
    Hp = disp.shape[1]
    Wp = disp.shape[2]
    nz = zs.shape[0]
    step = dzc * 3.0 / (nf - 1)
    zL = np.full(n, np.nan)
    zR = np.full(n, np.nan)
    zbuf = np.empty(max(nz, nf))
    nan32 = np.float32(np.nan)
    for c in range(n):
        nv = n_near[c]
        kL = -1
        kR = -1
        top = 0.0
        for phase in range(2):
            m = nz if phase == 0 else nf
            aL = nan32
            aR = nan32
            doneL = False
            doneR = False
            for j in range(m):
                zj = zs[j] if phase == 0 else top - j * step
                zbuf[j] = zj
                Z = np.float32(zj)
                fl = nan32
                fr = nan32
                gotL = False
                gotR = False
                for i in range(nv):
                    v = order[c, i]
                    xr = base[v, c, 0] + Z * R2[v, 0]
                    yr = base[v, c, 1] + Z * R2[v, 1]
                    zr = base[v, c, 2] + Z * R2[v, 2]
                    behind = zr <= _BEHIND
                    if behind:
                        zr = _F1
                    inv = _F1 / zr
                    u = xr * inv
                    u = u * cam[v, 0]
                    u = u + cam[v, 1]
                    vv = yr * inv
                    vv = vv * cam[v, 0]
                    vv = vv + cam[v, 2]
                    if behind:
                        u = _OFF
                    dl = inv * cam[v, 3]
                    dl = dl + cam[v, 4]
                    for side in range(2):
                        if (side == 0 and gotL) or (side == 1 and gotR):
                            continue
                        uu = u if side == 0 else u - dl
                        x0 = np.floor(uu)
                        y0 = np.floor(vv)
                        val = nan32
                        if x0 >= 0 and y0 >= 0 and x0 + 1 < Wp and y0 + 1 < Hp:
                            ix = int(x0)
                            iy = int(y0)
                            ax = np.float64(uu - x0)
                            ay = np.float64(vv - y0)
                            img = disp[2 * v + side]
                            p00 = img[iy, ix]
                            p01 = img[iy, ix + 1]
                            p10 = img[iy + 1, ix]
                            p11 = img[iy + 1, ix + 1]
                            # fused multiply-adds (exact in float64, one rounding to float32)
                            r0 = np.float32(ax * np.float64(p01 - p00) + np.float64(p00))
                            r1 = np.float32(ax * np.float64(p11 - p10) + np.float64(p10))
                            val = np.float32(ay * np.float64(r1 - r0) + np.float64(r0))
                        f = val - dl
                        if f == f:  # finite (dl is)
                            if side == 0:
                                fl = f
                                gotL = True
                            else:
                                fr = f
                                gotR = True
                    if gotL and gotR:
                        break
                if j > 0:
                    if phase == 0:
                        if kL < 0 and aL < _F0 and fl >= _F0:
                            kL = j - 1
                        if kR < 0 and aR < _F0 and fr >= _F0:
                            kR = j - 1
                    else:
                        for side in range(2):
                            a = aL if side == 0 else aR
                            b = fl if side == 0 else fr
                            if (doneL if side == 0 else doneR) or not (a < _F0 and b >= _F0) or abs(b - a) > jump:
                                continue
                            den = b - a
                            w = -a / (den if den != _F0 else _F1)
                            z = zbuf[j - 1] + (zbuf[j] - zbuf[j - 1]) * np.float64(w)
                            if side == 0:
                                zL[c] = z
                                doneL = True
                            else:
                                zR[c] = z
                                doneR = True
                aL = fl
                aR = fr
                if phase == 0 and kL >= 0:
                    break
                if phase == 1 and doneL and doneR:
                    break
            if phase == 0:
                k = kL if kL >= 0 else kR
                if k < 0:
                    break
                top = zs[k] + dzc
    return zL, zR


LINE_HEIGHTS = jit.kernel(line_heights)
