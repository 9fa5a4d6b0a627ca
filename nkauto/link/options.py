"""Space-link settings from command-line options (``nkauto link send`` and ``nkauto bench link``).

Bad values raise :class:`~nkauto.errors.UserError` before any work is done.
"""
from __future__ import annotations

import math
import time
from typing import Any

from nkauto.errors import UserError


def link_params(args: Any):
    from nkauto.link.cfdp_transfer import CfdpParams

    for name in ("nak_timer_s", "ack_timer_s"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise UserError(f"--{name.replace('_', '-')}: must be a positive number of seconds, got {v}")
    return CfdpParams(nak_timer_s=args.nak_timer_s, ack_timer_s=args.ack_timer_s)


def parse_blackouts(text: str | None) -> tuple[tuple[float, float], ...]:
    if not text:
        return ()
    out = []
    for part in text.split(","):
        try:
            a, b = (float(x) for x in part.split(":"))
        except ValueError:
            raise UserError(f"--blackout: expected START:END[,START:END...] in seconds, got {text!r}") from None
        out.append((a, b))
    return tuple(out)


def check_link_args(args: Any) -> None:
    """Validate the link settings before any work (UserError on a bad value)."""
    from nkauto.link.model import LinkConfig

    LinkConfig(delay_s=args.delay_s, rate_bps=args.rate_bps, loss=args.loss, blackouts=parse_blackouts(args.blackout))
    link_params(args)


def run_one(data: bytes, args: Any, seed: int, params=None):
    from nkauto.link.cfdp_transfer import run_transfer

    t0 = time.perf_counter()
    res = run_transfer(data, delay_s=args.delay_s, rate_bps=args.rate_bps, loss=args.loss, seed=seed,
                       blackouts=parse_blackouts(args.blackout), params=params or link_params(args))
    return res, time.perf_counter() - t0


def format_sim_s(x: float | None) -> str:
    """A simulated time for the tables: ``never`` when it did not happen."""
    return "never" if x is None else f"{x:.0f} s"
