"""The motion an actuation or action routine commands, where it can be read off its tree.

A routine that is a plain sequence of the built-in motion primitives ``translate`` (straight
ahead along the current heading) and ``rotate_to`` (an absolute heading), with literal arguments,
(a ``timeout`` round them is fine), plus any leaves that do not move the rover, commands a motion
that qualification can check against the ground truth: "commanded motion achieved within
tolerance". Anything else that moves the rover (trajectory control, track speeds, a selector or a
loop) makes the expectation unknown, and only the generic criteria apply.
"""
from __future__ import annotations

import math
from typing import Any

from nkauto.tree.builder import COMPOSITES, DECORATORS

#: leaves that move the rover in a way this module does not predict
UNPREDICTED = {"set_tracks", "face_segment_end", "track_segment", "back_off", "wiggle"}


class _Unknown(Exception):
    pass


def expected_motion(routine: Any, mission: Any, leaves: Any) -> tuple[float, float, float] | None:
    """(dx, dy, final heading) the routine commands from the rover's start pose (world frame),
    or None when it commands no predictable motion (or none at all)."""
    state = {"x": 0.0, "y": 0.0, "yaw": mission.world.rover.start_heading_rad, "moves": 0}

    def leaf(name: str, value: Any) -> None:
        if name in UNPREDICTED:
            raise _Unknown
        if name not in ("translate", "rotate_to"):
            return
        params = leaves.entries[name].params
        key = "distance_m" if name == "translate" else "heading_deg"
        raw = (value or {}).get(key)
        if raw is None or (isinstance(raw, str) and raw.startswith("$")):
            raise _Unknown
        v = params[key].check(raw, None)
        state["moves"] += 1
        if name == "translate":
            state["x"] += v * math.cos(state["yaw"])
            state["y"] += v * math.sin(state["yaw"])
        else:
            state["yaw"] = v

    def walk(node: Any, depth: int) -> None:
        if depth > 20:
            raise _Unknown
        if isinstance(node, str):
            node = {node: None}
        (key, value), = node.items()
        if key == "sequence":
            for child in (value["children"] if isinstance(value, dict) else value):  # a checked tree
                walk(child, depth + 1)
        elif key == "timeout" and isinstance(value, dict):
            walk(value["child"], depth + 1)  # succeeds only if the child does
        elif key in COMPOSITES or key in DECORATORS:
            raise _Unknown  # selectors, loops, inverters: which children ran is not fixed
        elif key in mission.routines:
            if value:
                raise _Unknown  # arguments may feed the motion
            walk(mission.routines[key].tree, depth + 1)
        else:
            leaf(key, value)

    try:
        walk(routine.tree, 0)
    except _Unknown:
        return None
    if not state["moves"]:
        return None
    return state["x"], state["y"], state["yaw"]
