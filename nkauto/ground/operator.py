"""The ground's answer to an ISC operator request (seed §6.3), computed from what came down.

A request names the most severe hypothesis on board. For a suspected PTU offset the lander
sends a new left image taken at the reference pointing (:class:`~nkauto.types.PointingImages`);
the ground re-estimates the head's pan from it (:func:`.calibration.pointing.estimate_pan_slip`)
and answers ``correct_pan_slip`` with the slip it measured, which the rover then takes out of
its fixes. Any other request is answered ``resume``.

Without images (a localiser that works through no head model, e.g. the ``truth_noise`` test
double, or a rover that keeps no pointing reference) there is nothing to compute on; the
answer is then the **test double** of the ground - the slip injected by the run's faults - and
says so in ``ground``, so that the run's summary shows which answer came from data.

Used by the dry run (``ctx.operator``) and by ``nkauto sol-ops``'s ground station alike.
"""
from __future__ import annotations

import math
import time
from typing import Any

from nkauto.ground.calibration.pointing import estimate_pan_slip
from nkauto.types import PointingImages

#: what an answer made without images says of itself
ORACLE = "test double: the slip the run injected (no images to compute on)"
#: slips smaller than this are not worth a correction (rad)
MIN_SLIP_RAD = math.radians(0.05)


def injected_pan_slip_rad(ctx: Any) -> float:
    """The test double's knowledge: the PTU offset the run's faults have injected now."""
    faults = getattr(ctx, "faults", None)
    if faults is None:
        return 0.0
    return float(sum(getattr(f, "offset_rad", 0.0) for f in faults.active_faults("ptu_offset")))


def answer_request(request: dict[str, Any], images: PointingImages | None, ctx: Any = None) -> dict[str, Any]:
    """The ground's answer to ``request`` from ``images`` (see the module doc). The answer
    carries the computation's wall time (``ground_computation_wall_s``) and, for a pointing
    check, what the images gave (``pointing_check``)."""
    if request.get("hypothesis") != "ptu_offset":
        return {"action": "resume"}
    onboard = (request.get("estimate") or {}).get("angle_rad")
    if images is None:
        slip = injected_pan_slip_rad(ctx)
        if abs(slip) < MIN_SLIP_RAD:
            return {"action": "resume", "ground": ORACLE}
        return {"action": "correct_pan_slip", "slip_rad": slip, "ground": ORACLE, "onboard_estimate_rad": onboard}
    t0 = time.perf_counter()
    head = images.head
    est = estimate_pan_slip(head.rig, head.ptu, head.position_m, images.reference, images.now_left,
                            images.ground_z_m)
    wall = time.perf_counter() - t0
    out: dict[str, Any] = {"ground": "pointing check on the downlinked image", "pointing_check": est.as_json(),
                           "ground_computation_wall_s": round(wall, 3), "onboard_estimate_rad": onboard}
    if not est.ok:
        return {"action": "resume", **out}
    return {"action": "correct_pan_slip", "slip_rad": est.angle_rad, **out}
