"""Compiled twin of :meth:`nkauto.camera.pinhole.Camera.project_camera`: camera-frame points to
distorted pixels in one pass.

The numpy code is some twenty array operations (the divisions by depth, OpenCV's distortion
polynomial, the intrinsics, the stack), each a call and a new array; it is called on a few
points at a time (a rover's eight box corners per exposure and camera, a rock's outline), where
numpy's per-call cost and not the arithmetic sets the time: ~40 us for eight points, a tenth of
a driving AM fix's synthesis. Here one loop does the same float64 operations in the same order,
so the pixels are the same, bit for bit (the tests check them against the numpy code). A point at
depth 0 makes it return False (numpy's code gives it inf or nan, with a warning), and the caller
runs the numpy code. numba compiles it (:mod:`nkauto.jit`); without numba :data:`PROJECT` is None.
"""
from __future__ import annotations

from nkauto import jit


def project_points(Xc, dist, K, out):
    """``out[i] = (u, v)`` of camera-frame ``Xc[i]`` (``(n, 3)`` float64) through OpenCV's
    radial + tangential model ``dist`` (5) and the intrinsics ``K`` (3x3); False (``out`` partly
    written) when a point has depth 0."""
    k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
    fx, s, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
    for i in range(Xc.shape[0]):
        z = Xc[i, 2]
        if z == 0.0:
            return False
        xn = Xc[i, 0] / z
        yn = Xc[i, 1] / z
        r2 = xn * xn + yn * yn
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy = xn * yn
        xd = xn * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xn * xn)
        yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xy
        out[i, 0] = fx * xd + s * yd + cx
        out[i, 1] = fy * yd + cy
    return True


PROJECT = jit.kernel(project_points)
