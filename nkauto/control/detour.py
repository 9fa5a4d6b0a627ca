"""A planner-agnostic detour: bend any planner's PSL round circular avoid zones.

Used by ISC re-routing: a strategy marks where the rover got stuck as an avoid zone, and
every later PSL that enters a zone goes round it instead: the waypoints from the start of the
first segment that enters the zone to the end of the last one are replaced by an arc of
radius ``radius + margin_m`` round the zone's centre, the shorter way round, with a waypoint
every 30 degrees. The start and the final waypoint are kept (even inside a zone). Pure
geometry on tuples.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


def _segment_distance(a, b, c) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 < 1e-18 else max(0.0, min(1.0, ((c[0] - a[0]) * dx + (c[1] - a[1]) * dy) / length2))
    return math.hypot(a[0] + t * dx - c[0], a[1] + t * dy - c[1])


def _round(points: list[tuple[float, float]], zone: tuple[float, float, float], margin: float,
           step_rad: float) -> list[tuple[float, float]]:
    cx, cy, r = zone
    hits = [i for i in range(len(points) - 1) if _segment_distance(points[i], points[i + 1], (cx, cy)) < r]
    if not hits:
        return points
    i0, i1 = hits[0], hits[-1]
    p, q = points[i0], points[i1 + 1]
    a0 = math.atan2(p[1] - cy, p[0] - cx)
    a1 = math.atan2(q[1] - cy, q[0] - cx)
    span = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi  # the shorter way round
    radius = r + margin
    n = max(1, math.ceil(abs(span) / step_rad))
    arc = [(cx + radius * math.cos(a0 + span * k / n), cy + radius * math.sin(a0 + span * k / n))
           for k in range(0, n + 1)]
    return points[:i0 + 1] + arc + points[i1 + 1:]


def detour(waypoints: Sequence[tuple[float, float, float]], zones: Iterable[tuple[float, float, float]],
           margin_m: float = 0.2, step_deg: float = 30.0) -> list[tuple[float, float, float]]:
    """Waypoints (x, y, heading) bent round every zone (x, y, radius) the path enters."""
    zones = list(zones)
    if not zones or len(waypoints) < 2:
        return list(waypoints)
    points = [(float(w[0]), float(w[1])) for w in waypoints]
    for zone in zones:
        points = _round(points, zone, margin_m, math.radians(step_deg))
    if points == [(float(w[0]), float(w[1])) for w in waypoints]:
        return list(waypoints)
    out = [points[0]]
    for p in points[1:]:
        if math.hypot(p[0] - out[-1][0], p[1] - out[-1][1]) > 0.03:
            out.append(p)
    if out[-1] != points[-1]:
        out[-1] = points[-1]
    headings = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(out, out[1:])]
    headings.append(headings[-1] if headings else float(waypoints[-1][2]))
    result = [(x, y, h) for (x, y), h in zip(out, headings)]
    x0, y0, h0 = waypoints[0]
    result[0] = (x0, y0, h0)
    return result
