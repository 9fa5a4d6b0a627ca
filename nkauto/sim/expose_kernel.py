"""Compiled twin of the last step of :func:`nkauto.sim.render.expose`: read noise, rounding,
clipping and 12-bit quantisation of a frame in one pass.

The numpy code makes four passes over the frame (``cv2.scaleAdd`` of the noise, ``+ 0.5``,
``clip``, ``astype``), each writing a new float32 image; an image-based dry run exposes ~40
frames of a quarter megapixel per fix, so those passes were a tenth of its time. Here one loop
reads the image and the noise once and writes the uint16 frame. ``noise * noise_dn + image`` is
formed in float64 and rounded once to float32, as OpenCV's fused multiply-add rounds it, so the
frames are OpenCV's, bit for bit, where OpenCV fuses (the tests check them against it, allowing
1 DN where a build of OpenCV without FMA rounds the product first). numba compiles it
(:mod:`nkauto.jit`); without numba :data:`QUANTISE` is None and the numpy code runs.
"""
from __future__ import annotations

import numpy as np

from nkauto import jit


def quantise(image, noise, noise_dn, high, out):
    """``out = uint16(clip(float32(noise * noise_dn + image) + 0.5, 0, high))`` elementwise over
    the 1-D float32 ``image`` and ``noise`` (``noise_dn``, ``high``: float32 scalars)."""
    a = np.float64(noise_dn)
    half = np.float32(0.5)
    zero = np.float32(0.0)
    for i in range(image.size):
        v = np.float32(np.float64(noise[i]) * a + np.float64(image[i])) + half
        if v < zero:
            v = zero
        elif v > high:
            v = high
        out[i] = np.uint16(v)
    return out


QUANTISE = jit.kernel(quantise)
