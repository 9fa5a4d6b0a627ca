"""Which soil lies under a point: a default soil plus polygon patches, the later patch winning.

Patches can be added and removed while the world runs (fault injection: a loose-sand patch
appears under the rover). Each patch gets an integer handle; ``version`` changes on every edit so
that a cached lookup knows when to look again.
"""
from __future__ import annotations

import numpy as np

from nkauto.mission.model import SoilPatchModel


def check_soil(soil: SoilPatchModel) -> None:
    """Raise ValueError for a soil whose numbers the physics cannot use."""
    if not soil.traction >= 0.0:
        raise ValueError(f"soil {soil.name!r}: traction must be >= 0, got {soil.traction}")
    if not 0.0 <= soil.slip < 1.0:
        raise ValueError(f"soil {soil.name!r}: slip must be in [0, 1), got {soil.slip}")
    if not soil.sinkage_rate >= 0.0:
        raise ValueError(f"soil {soil.name!r}: sinkage_rate must be >= 0, got {soil.sinkage_rate}")
    if not soil.max_sinkage_m >= 0.0:
        raise ValueError(f"soil {soil.name!r}: max_sinkage_m must be >= 0, got {soil.max_sinkage_m}")


class _Patch:
    __slots__ = ("soil", "xmin", "xmax", "ymin", "ymax", "xs", "ys")

    def __init__(self, soil: SoilPatchModel):
        poly = np.asarray(soil.polygon_m, dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
            raise ValueError(f"soil patch {soil.name!r}: polygon_m must be (N>=3, 2), got {poly.shape}")
        self.soil = soil
        self.xs = [float(v) for v in poly[:, 0]]
        self.ys = [float(v) for v in poly[:, 1]]
        self.xmin, self.xmax = min(self.xs), max(self.xs)
        self.ymin, self.ymax = min(self.ys), max(self.ys)

    def contains(self, x: float, y: float) -> bool:
        """Even-odd ray casting (plain floats: a patch has few vertices)."""
        if x < self.xmin or x > self.xmax or y < self.ymin or y > self.ymax:
            return False
        xs, ys = self.xs, self.ys
        inside = False
        xj, yj = xs[-1], ys[-1]
        for xi, yi in zip(xs, ys):
            if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
                inside = not inside
            xj, yj = xi, yi
        return inside


class SoilMap:
    """Default soil everywhere, overridden inside patches; later patches win."""

    def __init__(self, default: SoilPatchModel, patches=()):
        check_soil(default)
        self.default = default
        self._patches: dict[int, _Patch] = {}  # insertion order = precedence order
        self._next = 1
        self.version = 0
        for p in patches:
            self.add(p)

    def add(self, soil: SoilPatchModel) -> int:
        """Add a patch on top of the others; returns its handle."""
        check_soil(soil)
        patch = _Patch(soil)
        handle = self._next
        self._next += 1
        self._patches[handle] = patch
        self.version += 1
        return handle

    def remove(self, handle: int) -> None:
        """Remove a patch by the handle ``add`` returned (KeyError if unknown)."""
        if handle not in self._patches:
            raise KeyError(f"no soil patch with handle {handle!r}")
        del self._patches[handle]
        self.version += 1

    def at(self, x: float, y: float) -> SoilPatchModel:
        for patch in reversed(self._patches.values()):
            if patch.contains(x, y):
                return patch.soil
        return self.default

    def patches(self) -> list[tuple[int, SoilPatchModel]]:
        """(handle, soil) in precedence order, lowest first."""
        return [(h, p.soil) for h, p in self._patches.items()]
