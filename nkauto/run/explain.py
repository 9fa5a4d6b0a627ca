"""Why a run did not succeed, in one line and a few facts: what a person reads first.

The decisive event is the last thing that stopped the mission: a truth safety violation (an
UNSAFE run), the time limit, or the last ISC event (a ``no_path``, a rover ``lost``, a safety
stop...). The node is the deepest one that failed (the tree's tip at the end), with its py_trees
feedback message; the strategies are those the ISC pool tried in the last recovery episode.
"""
from __future__ import annotations

from typing import Any


def explain_failure(summary: dict[str, Any], events: list[tuple[float, str, str]], node: str | None,
                    feedback: str | None) -> dict[str, Any] | None:
    """The ``failure`` record of ``summary.json`` (None for a SUCCESS): ``reason`` (one line),
    ``event``, ``node``, ``feedback``, ``strategies`` and the sites not reached."""
    outcome = summary["outcome"]
    if outcome == "SUCCESS":
        return None
    event: dict[str, Any] | None = None
    if outcome == "UNSAFE" and summary["safety_violations"]:
        v = summary["safety_violations"][0]
        event = {"t_s": v["t_s"], "kind": f"safety violation {v['kind']}", "detail": v["detail"]}
    elif outcome == "TIMEOUT":
        timeouts = [e for e in events if e[1] == "timeout"]
        if timeouts:
            event = {"t_s": timeouts[-1][0], "kind": "timeout", "detail": timeouts[-1][2]}
    if event is None and summary["isc_events"]:
        last = summary["isc_events"][-1]
        event = {"t_s": last["t_s"], "kind": last["kind"], "detail": last["detail"]}
    strategies = []
    if summary["strategies_invoked"]:
        episode = summary["strategies_invoked"][-1].get("episode")
        strategies = [s["strategy"] for s in summary["strategies_invoked"] if s.get("episode") == episode]
    missed = [s for s in summary["sites_planned"] if s not in summary["sites_reached"]]
    parts = [outcome]
    if event is not None:
        parts.append(f"at {event['t_s']:.0f} s, {event['kind']}: {event['detail']}")
    if node:
        parts.append(f"in {node}" + (f" ({feedback})" if feedback else ""))
    counted = {name: strategies.count(name) for name in strategies}   # in the order first tried
    tried = ", ".join(name + (f" x{n}" if n > 1 else "") for name, n in counted.items())
    parts.append(f"strategies tried: {tried}" if strategies else "no ISC strategy ran")
    if missed:
        parts.append(f"not reached: {', '.join(missed)}")
    # what the localiser warned of itself (a stereo_pose without its calibration) may be the cause
    warned = [n for n in (summary.get("localisation") or {}).get("notes", []) if str(n).startswith("warning:")]
    if warned:
        parts.append(f"the localiser warned: {str(warned[0]).removeprefix('warning:').strip()}")
    return {"reason": "; ".join(parts), "event": event, "node": node, "feedback": feedback or None,
            "strategies": strategies, "sites_not_reached": missed}
