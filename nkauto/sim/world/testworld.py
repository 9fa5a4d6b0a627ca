"""Programmatic :class:`WorldModel` for tests and benchmarks (no mission file needed).

A square terrain centred on the lander at the origin, flat or a plane of given gradient, firm
default soil, and ``rocks`` random convex rocks kept clear of the lander and the rover's start.
Deterministic for a given ``seed``.
"""
from __future__ import annotations

import numpy as np

from nkauto.mission.model import (
    LanderModel,
    RockModel,
    RoverModel,
    SoilPatchModel,
    TerrainModel,
    WorldModel,
)


def soil(
    name: str = "firm",
    polygon=None,
    traction: float = 0.6,
    slip: float = 0.05,
    sinkage_rate: float = 0.0,
    max_sinkage_m: float = 0.0,
) -> SoilPatchModel:
    """A soil patch; without ``polygon`` (default soil) the polygon is empty."""
    poly = np.zeros((0, 2)) if polygon is None else np.asarray(polygon, dtype=np.float64)
    return SoilPatchModel(name, poly, traction, slip, sinkage_rate, max_sinkage_m)


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Axis-aligned rectangle polygon (counter-clockwise)."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def make_test_world_model(
    rocks: int = 200,
    seed: int = 0,
    size_m: float = 30.0,
    resolution_m: float = 0.1,
    gradient: tuple[float, float] = (0.0, 0.0),
    rock_radius_m: tuple[float, float] = (0.03, 0.2),
    rock_height_m: tuple[float, float] = (0.01, 0.15),
    start: tuple[float, float] = (1.0, 0.0),
    heading: float = 0.0,
    keepout_m: float = 1.0,
    default_soil: SoilPatchModel | None = None,
    soils: list[SoilPatchModel] | None = None,
    tether_budget_m: float = 25.0,
    dt_s: float = 0.05,
    rover: RoverModel | None = None,
) -> WorldModel:
    """Build a WorldModel; ``gradient`` (dh/dx, dh/dy) tilts the terrain plane through the origin."""
    rng = np.random.default_rng(seed)
    n = int(round(size_m / resolution_m)) + 1
    half = (n - 1) * resolution_m / 2
    xs = -half + resolution_m * np.arange(n)
    heights = gradient[0] * xs[None, :] + gradient[1] * xs[:, None]
    terrain = TerrainModel(heights, resolution_m, (-half, -half))
    lander = LanderModel((0.0, 0.0), 0.4, (0.4, 0.0))

    rock_models: list[RockModel] = []
    sx, sy = start
    while len(rock_models) < rocks:
        cx, cy = rng.uniform(-half + 0.5, half - 0.5, size=2)
        r = rng.uniform(*rock_radius_m)
        if np.hypot(cx, cy) < lander.radius_m + keepout_m + r or np.hypot(cx - sx, cy - sy) < keepout_m + r:
            continue
        k = int(rng.integers(5, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, size=k))
        aspect = rng.uniform(0.6, 1.0)
        rot = rng.uniform(0, np.pi)
        px, py = r * np.cos(ang), aspect * r * np.sin(ang)  # points on an ellipse: convex
        poly = np.column_stack(
            [cx + px * np.cos(rot) - py * np.sin(rot), cy + px * np.sin(rot) + py * np.cos(rot)]
        )
        rock_models.append(RockModel(poly, float(rng.uniform(*rock_height_m))))

    return WorldModel(
        terrain=terrain,
        default_soil=default_soil or soil(),
        soils=list(soils or []),
        rocks=rock_models,
        lander=lander,
        imaging_head_height_m=1.5,
        rover=rover or RoverModel(start_position_m=(sx, sy), start_heading_rad=heading),
        tether_budget_m=tether_budget_m,
        dt_s=dt_s,
    )
