"""Compiled twin of the blend in :meth:`nkauto.sim.render.SceneRenderer._fill`: an anti-aliased
coverage mask (uint8, 0-255) laid over a float32 image with a flat value, in one pass.

The numpy code makes six passes over the polygon's box (the mask to float32, ``/ 255``,
``1 - m``, ``sub *= ...``, ``m *= value``, ``sub += m``), each a new array; a driving rover is
redrawn for every exposure of every camera, three or four faces each, so at 2 m those passes
were a sixth of one AM fix's synthesis. Here one loop does the same float32 arithmetic in the
same order: ``m = float32(mask) / 255``, ``sub = sub * (1 - m) + m * value``, the product
``m * value`` formed in float32 (``wide`` False: ``value`` a Python float, which numpy casts to
the image's float32) or in float64 and rounded once (``wide`` True: a numpy float64, with which
numpy multiplies in float64). The image is the same, bit for bit (the tests check it against
the numpy code). numba compiles it (:mod:`nkauto.jit`); without numba :data:`BLEND` is None.
"""
from __future__ import annotations

import numpy as np

from nkauto import jit


def blend_mask(sub, mask, value, wide):
    """``sub`` (2-D float32, written) blended towards ``value`` by ``mask`` (2-D uint8, 255 =
    covered), as ``sub *= 1 - m; sub += m * value`` with ``m = mask / 255`` in float32."""
    one = np.float32(1.0)
    full = np.float32(255.0)
    v32 = np.float32(value)
    v64 = np.float64(value)
    h, w = sub.shape
    if wide:
        for r in range(h):
            for c in range(w):
                m = np.float32(mask[r, c]) / full
                sub[r, c] = sub[r, c] * (one - m) + np.float32(np.float64(m) * v64)
    else:   # the same, the product in float32 (a loop of its own, so that it vectorises)
        for r in range(h):
            for c in range(w):
                m = np.float32(mask[r, c]) / full
                sub[r, c] = sub[r, c] * (one - m) + m * v32
    return sub


BLEND = jit.kernel(blend_mask)
