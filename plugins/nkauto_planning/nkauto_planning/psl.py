"""Path segment lists (PSL): the high-resolution path approximated by straight segments.

:func:`approximate` walks the path and extends each segment as far as the straight line stays
traversable (no forbidden cell under its centreline, sampled at half a cell), no longer than
``max_segment_m`` and no dearer than ``1 + cost_tol`` times the path it replaces.
:func:`validate` then simulates every candidate; a failed candidate is split at its middle path
pose and both halves are tried again; a failure of one lattice step is returned for re-planning.
Each segment carries its rover action: a rotation on the spot, then a translation.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from nkauto_planning.refine import line_cost
from nkauto_planning.tcm import ROG_NAMES, UNSEEN

if TYPE_CHECKING:  # the simulator is imported only when a plan is validated
    from nkauto.api.sim import SegmentCheck

#: ``simulate(start_pose, end_xy, tether_used_m)``
Simulate = Callable[[tuple[float, float, float], tuple[float, float], float], "SegmentCheck"]


def approximate(cells: list[tuple[float, float]], g: list[float], cost: np.ndarray, res: float,
                max_segment_m: float = 2.0, cost_tol: float = 0.1) -> list[int]:
    """Indices into ``cells`` ((j, i) grid coordinates, may be fractional) of the segment ends."""
    n = len(cells)
    idx = [0]
    i = 0
    while i < n - 1:
        best = i + 1
        for j in range(i + 2, n):
            dj = cells[j][0] - cells[i][0]
            di = cells[j][1] - cells[i][1]
            if math.hypot(dj, di) * res > max_segment_m:
                break
            lc, _ = line_cost(cost, res, cells[i], cells[j])
            if not math.isfinite(lc):
                break
            if lc <= (1.0 + cost_tol) * (g[j] - g[i]) + 1e-9:
                best = j
        idx.append(best)
        i = best
    return idx


def worst_zone(rog: np.ndarray, res: float, a: tuple[float, float], b: tuple[float, float]) -> int:
    """Worst ROG class under the centreline from cell a to cell b (fractional (j, i))."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    n = max(2, int(math.ceil(2 * length)) + 1)
    t = np.linspace(0.0, 1.0, n)
    j = np.rint(a[0] + t * (b[0] - a[0])).astype(int)
    i = np.rint(a[1] + t * (b[1] - a[1])).astype(int)
    ny, nx = rog.shape
    if j.min() < 0 or i.min() < 0 or j.max() >= ny or i.max() >= nx:
        return UNSEEN
    return int(rog[j, i].max())


def segments_from(points: list[tuple[float, float]], idx: list[int], start_heading: float) -> list[dict]:
    """Segment dicts (from, to, heading, rotate-then-translate action) for ends ``idx``."""
    segs = []
    heading = start_heading
    for a, b in zip(idx[:-1], idx[1:]):
        (x0, y0), (x1, y1) = points[a], points[b]
        hd = math.atan2(y1 - y0, x1 - x0)
        rot = (hd - heading + math.pi) % (2 * math.pi) - math.pi
        length = math.hypot(x1 - x0, y1 - y0)
        segs.append({"from": [round(x0, 4), round(y0, 4)], "to": [round(x1, 4), round(y1, 4)],
                     "heading_deg": round(math.degrees(hd), 2), "length_m": round(length, 4),
                     "action": {"rotate_deg": round(math.degrees(rot), 2), "translate_m": round(length, 4)},
                     "path_index": [a, b]})
        heading = hd
    return segs


def validate(points: list[tuple[float, float]], idx: list[int], start_heading: float, tether_used_m: float,
             simulate: Simulate) -> tuple[list[int], list[SegmentCheck], SegmentCheck | None]:
    """Simulate each segment (``simulate(start_pose, end_xy, tether_used_m)`` -> SegmentCheck);
    split failures. Returns (final end indices, checks, failed check or None)."""
    todo = list(zip(idx[:-1], idx[1:]))
    out = [idx[0]]
    checks: list[SegmentCheck] = []
    heading = start_heading
    tether = tether_used_m
    while todo:
        a, b = todo.pop(0)
        (x0, y0), (x1, y1) = points[a], points[b]
        chk = simulate((x0, y0, heading), (x1, y1), tether)
        if chk.ok:
            out.append(b)
            checks.append(chk)
            tether = chk.tether_after_m
            heading = math.atan2(y1 - y0, x1 - x0)
        elif b - a >= 2:
            m = (a + b) // 2
            todo[:0] = [(a, m), (m, b)]
        else:
            chk.detail["segment"] = [a, b]
            return out, checks, chk
    return out, checks, None


def zone_name(k: int) -> str:
    return ROG_NAMES[k]
