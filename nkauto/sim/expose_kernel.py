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


def quantise_spot(image, patch, ya, xa, noise, noise_dn, high, frame):
    """The pixels of ``frame`` (2-D uint16) under a spot ``patch`` (float32, its corner at row
    ``ya``, column ``xa``) again, from ``image + patch`` as :func:`quantise` forms a pixel (the
    image plus the spot in float32, as numpy adds them); ``noise`` the frame's flat noise."""
    a = np.float64(noise_dn)
    half = np.float32(0.5)
    zero = np.float32(0.0)
    w = image.shape[1]
    for r in range(patch.shape[0]):
        for c in range(patch.shape[1]):
            y = ya + r
            x = xa + c
            px = image[y, x] + patch[r, c]
            v = np.float32(np.float64(noise[y * w + x]) * a + np.float64(px)) + half
            if v < zero:
                v = zero
            elif v > high:
                v = high
            frame[y, x] = np.uint16(v)
    return frame


SPOT = jit.kernel(quantise_spot)
