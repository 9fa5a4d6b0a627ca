"""How deep the tracks have dug in.

In soil with ``sinkage_rate > 0`` the tracks dig in by ``sinkage_rate`` metres per metre of
*slipped* track travel (track surface travel minus ground travel), up to the soil's
``max_sinkage_m``. Elsewhere (or above that soil's maximum) the rover climbs out slowly, losing
``decay_per_m`` of sinkage per metre of ground travel. The world turns sinkage into motion
resistance (bulldozing) and, beyond the cab clearance, into belly contact.
"""
from __future__ import annotations

from nkauto.mission.model import SoilPatchModel


def next_sinkage(
    z: float, soil: SoilPatchModel, slipped_m: float, travelled_m: float, decay_per_m: float
) -> float:
    """Sinkage after one step with ``slipped_m`` of slip and ``travelled_m`` of ground travel."""
    rate = soil.sinkage_rate
    zmax = soil.max_sinkage_m if rate > 0.0 else 0.0
    if z < zmax:
        z += rate * slipped_m
        return zmax if z > zmax else z
    if z > zmax:
        z -= decay_per_m * travelled_m
        return zmax if z < zmax else z
    return z
