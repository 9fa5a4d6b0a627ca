"""Helpers shared by the built-in leaves."""
from __future__ import annotations

import math

from nkauto.api import FIX_KEY, Fix, PilotingParams, RunContext


def piloting_params(ctx: RunContext) -> PilotingParams:
    """The mission's trajectory-control settings for this rover."""
    c = ctx.control
    return PilotingParams(on_track_m=c.on_track_margin_m, off_track_m=c.off_track_margin_m,
                          tolerance_m=c.tolerance_m, heading_tolerance_rad=c.heading_tolerance_rad,
                          vmax=ctx.rover.max_speed_m_s, track_separation_m=ctx.rover.track_separation_m)


def fresh_fix(leaf) -> Fix:
    """Take a fix now and publish it on ``/nav/fix`` (the leaf must declare that write)."""
    fix = leaf.ctx.take_fix()
    if fix.ok:
        leaf.bb.set(FIX_KEY, fix)
    return fix


def distance(ax: float, ay: float, bx: float, by: float) -> float:
    return math.hypot(bx - ax, by - ay)
