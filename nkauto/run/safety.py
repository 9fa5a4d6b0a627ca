"""Safety rules watched on the ground truth during a dry run (the rover itself never sees them).

- tether overrun: more tether laid than the budget;
- tip-over: roll or pitch beyond the rover's limit;
- outside the map: the rover beyond the edge of the mission's terrain;
- off-track margin breached without stopping: the rover still driving for 3 ticks while
  more than 1.2 x the off-track margin away from the segment it is tracking
  (``ctx.isc.segment``, which a segment-tracking leaf such as ``track_segment`` sets while it
  runs); a strategy's own short moves (backing off, wiggling) follow no segment and are bounded
  by their distance and time limits instead.
"""
from __future__ import annotations

from typing import Any

from nkauto.control.trajectory import segment_errors

#: ticks of driving beyond the margin that count as "not stopped"
OFF_TRACK_TICKS = 3
#: slack over the off-track margin before the truth counts as beyond it (localisation noise)
OFF_TRACK_SLACK = 1.2


class SafetyMonitor:
    """Collects violations, each at most once (off-track: once per breach)."""

    def __init__(self, off_track_margin_m: float, bounds: tuple[float, float, float, float] | None = None):
        self.limit = OFF_TRACK_SLACK * off_track_margin_m
        self.bounds = bounds  # (x0, y0, x1, y1) of the map
        self.violations: list[dict[str, Any]] = []
        self._flagged: set[str] = set()
        self._off_track_ticks = 0

    def _once(self, key: str, t_s: float, detail: str) -> None:
        if key not in self._flagged:
            self._flagged.add(key)
            self.violations.append({"t_s": t_s, "kind": key, "detail": detail})

    def observe(self, t_s: float, truth: Any, status: dict[str, Any], segment: Any) -> None:
        """One control tick: rover ``status`` (as the rover interface reports it) and the
        segment being driven (``((ax, ay), (bx, by))`` or None)."""
        if status.get("tether_budget_exceeded"):
            self._once("tether_overrun", t_s, f"{status.get('tether_m', 0.0):.2f} m laid")
        if status.get("tipped"):
            self._once("tip_over", t_s, "roll or pitch beyond the limit")
        if truth is not None and self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            if not (x0 <= truth.x <= x1 and y0 <= truth.y <= y1):
                self._once("outside_map", t_s, f"at ({truth.x:.2f}, {truth.y:.2f}) m, the map is "
                                               f"[{x0:.2f}, {x1:.2f}] x [{y0:.2f}, {y1:.2f}] m")
        moving = abs(status.get("cmd_left", 0.0)) + abs(status.get("cmd_right", 0.0)) > 1e-9
        if truth is None or segment is None or not moving:
            self._off_track_ticks = 0
            return
        _, cross, _ = segment_errors(truth.x, truth.y, *segment)
        self._off_track_ticks = self._off_track_ticks + 1 if abs(cross) > self.limit else 0
        if self._off_track_ticks == OFF_TRACK_TICKS:
            self.violations.append({"t_s": t_s, "kind": "off_track_not_stopped",
                                    "detail": f"cross-track {cross:+.3f} m while still driving"})
