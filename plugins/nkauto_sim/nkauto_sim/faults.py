"""Fault types acting on the simulated physics: soil patches, a rock under the cab, track degradation.

**Placement by place.** Soil patches and the rock take either fixed coordinates (``center_m``)
or ``ahead_m``: the fault waits (from ``start_s``) until the rover is driving a path segment
with room left, then appears on that segment ``ahead_m`` ahead of the rover. It thus hits the
rover's path in every run of a campaign, whatever the planner and the start-time jitter.
"""
from __future__ import annotations

import math

import numpy as np

from nkauto.api import Fault, Registrar, RockModel, SoilPatchModel, spec
from nkauto.api.sim import sim_world


def _circle(center, radius: float, n: int = 16) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)])


class _Placed(Fault):
    """A fault that appears at ``center_m`` or ``ahead_m`` ahead of the driving rover."""

    def start(self, ctx) -> None:
        self._placed = None
        self._stopped = False
        if self.params.get("center_m") is not None:
            self._place(ctx, tuple(self.params["center_m"]))
            return
        ctx.tick_hooks.append(self._watch)

    def _watch(self, ctx) -> None:
        if self._placed is not None or self._stopped:
            if self._watch in ctx.tick_hooks:
                ctx.tick_hooks.remove(self._watch)
            return
        seg = ctx.isc.segment
        truth = ctx.rover.ground_truth()
        if seg is None or truth is None:
            return
        (ax, ay), (bx, by) = seg
        length = math.hypot(bx - ax, by - ay)
        if length < 1e-6:
            return
        ux, uy = (bx - ax) / length, (by - ay) / length
        along = (truth.x - ax) * ux + (truth.y - ay) * uy
        ahead = self.params["ahead_m"]
        if length - along < ahead + self.params["radius_m"] + 0.1:
            return  # not enough of this segment left: wait for the next one
        self._place(ctx, (truth.x + ahead * ux, truth.y + ahead * uy))
        ctx.tick_hooks.remove(self._watch)

    def _place(self, ctx, center) -> None:
        self._placed = center
        self.params["placed_at_m"] = [round(center[0], 3), round(center[1], 3)]
        ctx.record("fault", f"{self.kind} placed at ({center[0]:.2f}, {center[1]:.2f})")
        self.place(ctx, center)

    def place(self, ctx, center) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def stop(self, ctx) -> None:
        self._stopped = True
        if self._placed is not None:
            self.remove(ctx)

    def remove(self, ctx) -> None:
        pass


class SoilPatchFault(_Placed):
    """A circular patch of bad soil (loose soil: sinkage; slip: low traction and high slip).
    ``severity`` 0..1 scales how bad it is."""

    #: kind -> (traction at severity 1, slip at severity 1, sinkage rate, max sinkage m)
    PROFILES = {"loose_soil": (0.25, 0.35, 0.6, 0.06), "slip_patch": (0.15, 0.6, 0.0, 0.0)}

    def place(self, ctx, center) -> None:
        traction, slip, rate, sink = self.PROFILES[self.kind]
        s = self.params["severity"]
        base = ctx.mission.world.default_soil
        patch = SoilPatchModel(
            name=self.kind, polygon_m=_circle(center, self.params["radius_m"]),
            traction=base.traction + s * (traction - base.traction), slip=base.slip + s * (slip - base.slip),
            sinkage_rate=s * rate, max_sinkage_m=s * sink)
        self._handle = sim_world(ctx).add_soil_patch(patch)

    def remove(self, ctx) -> None:
        sim_world(ctx).remove_soil_patch(self._handle)


class CabOnRock(_Placed):
    """A rock low enough for the tracks to climb but high enough to catch the payload cab
    (between clearance and obstacle height): the cab runs onto it and the rover sticks."""

    def place(self, ctx, center) -> None:
        world = sim_world(ctx)
        rover = ctx.mission.world.rover
        height = self.params["height_m"]
        if height is None:
            height = 0.5 * (rover.clearance_m + rover.obstacle_height_m)
        world.add_rock(RockModel(polygon_m=_circle(center, self.params["radius_m"], 12), height_m=height))


class DegradedTrack(Fault):
    """One track delivers only ``factor`` of its commanded speed (worn gear, motor fault)."""

    def start(self, ctx) -> None:
        sim_world(ctx).set_track_factor(self.params["track"], self.params["factor"])

    def stop(self, ctx) -> None:
        sim_world(ctx).set_track_factor(self.params["track"], 1.0)


def register(registry: Registrar) -> None:
    place = {"center_m": spec.Vec2(unit="m", default=None, doc="fixed centre (default: ahead_m on the rover's path)"),
             "ahead_m": spec.Num(unit="m", min=0, default=0.5,
                                 doc="without center_m: appear this far ahead of the driving rover")}
    patch = {**place, "radius_m": spec.Num(unit="m", min=0.05, default=0.5),
             "severity": spec.Num(min=0, max=1, default=1.0)}
    registry.add("loose_soil", SoilPatchFault, params=patch,
                 doc="loose soil patch: sinkage grows with slip until the rover is stuck")
    registry.add("slip_patch", SoilPatchFault, params=patch, doc="low-traction patch: high slip and skid")
    registry.add("cab_on_rock", CabOnRock,
                 params={**place, "radius_m": spec.Num(unit="m", min=0.01, default=0.05),
                         "height_m": spec.Num(unit="m", min=0, default=None,
                                              doc="default: half-way between cab clearance and obstacle height")},
                 doc="a rock under the payload cab: the rover sticks on it")
    registry.add("degraded_track", DegradedTrack,
                 params={"track": spec.Enum(["left", "right"]),
                         "factor": spec.Num(min=0, max=1, default=0.7)},
                 doc="one track delivers only part of its commanded speed")
