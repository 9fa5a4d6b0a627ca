"""Fault types acting on the simulated physics: soil patches and track degradation."""
from __future__ import annotations

import math

import numpy as np

from nkauto.api import Fault, SoilPatchModel, sim_world, spec


def _circle(center, radius: float, n: int = 16) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)])


class SoilPatchFault(Fault):
    """A circular patch of bad soil appears at ``center_m`` (loose soil: sinkage; slip: low
    traction and high slip). ``severity`` 0..1 scales how bad it is."""

    #: kind -> (traction at severity 1, slip at severity 1, sinkage rate, max sinkage m)
    PROFILES = {"loose_soil": (0.25, 0.35, 0.6, 0.06), "slip_patch": (0.15, 0.6, 0.0, 0.0)}

    def start(self, ctx) -> None:
        traction, slip, rate, sink = self.PROFILES[self.kind]
        s = self.params["severity"]
        base = ctx.mission.world.default_soil
        patch = SoilPatchModel(
            name=self.kind, polygon_m=_circle(self.params["center_m"], self.params["radius_m"]),
            traction=base.traction + s * (traction - base.traction), slip=base.slip + s * (slip - base.slip),
            sinkage_rate=s * rate, max_sinkage_m=s * sink)
        self._handle = sim_world(ctx).add_soil_patch(patch)

    def stop(self, ctx) -> None:
        sim_world(ctx).remove_soil_patch(self._handle)


class DegradedTrack(Fault):
    """One track delivers only ``factor`` of its commanded speed (worn gear, motor fault)."""

    def start(self, ctx) -> None:
        sim_world(ctx).set_track_factor(self.params["track"], self.params["factor"])

    def stop(self, ctx) -> None:
        sim_world(ctx).set_track_factor(self.params["track"], 1.0)


def register(registry) -> None:
    patch = {"center_m": spec.Vec2(unit="m"), "radius_m": spec.Num(unit="m", min=0.05, default=0.5),
             "severity": spec.Num(min=0, max=1, default=1.0)}
    registry.add("loose_soil", SoilPatchFault, params=patch,
                 doc="loose soil patch: sinkage grows with slip until the rover is stuck")
    registry.add("slip_patch", SoilPatchFault, params=patch, doc="low-traction patch: high slip and skid")
    registry.add("degraded_track", DegradedTrack,
                 params={"track": spec.Enum(["left", "right"]),
                         "factor": spec.Num(min=0, max=1, default=0.7)},
                 doc="one track delivers only part of its commanded speed")
