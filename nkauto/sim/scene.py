"""Synthetic planning scenes (deterministic per seed) for the benchmark and the tests.

:func:`make_scene`: a square terrain centred on the lander with smooth hills (slopes to ~30 deg),
loose-sand patches and a few hundred convex rocks, as a :class:`WorldModel` (so the same scene
drives the planner, through :func:`~nkauto.terrain.dem.dem_from_world`, and the pymunk validation).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from nkauto.mission.model import (
    LanderModel,
    RockModel,
    RoverModel,
    SoilPatchModel,
    TerrainModel,
    WorldModel,
)


def _circle(cx: float, cy: float, r: float, n: int = 24) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def make_scene(seed: int = 0, size_m: float = 40.0, resolution_m: float = 0.02, rocks: int = 300,
               hills: int = 14, sand_patches: int = 6, keep_clear: Sequence[tuple[float, float]] = (),
               tether_budget_m: float = 100.0) -> WorldModel:
    rng = np.random.default_rng(seed)
    n = int(round(size_m / resolution_m)) + 1
    half = (n - 1) * resolution_m / 2
    xs = -half + resolution_m * np.arange(n)
    heights = np.zeros((n, n))
    X = xs[None, :]
    Y = xs[:, None]
    for _ in range(hills):
        cx, cy = rng.uniform(-half, half, size=2)
        if math.hypot(cx, cy) < 3.0:
            continue
        s = rng.uniform(1.2, 3.5)
        a = rng.uniform(0.15, 0.6) * s * rng.choice([-1.0, 1.0])  # peak slope ~ 0.5 a / s
        gx = np.exp(-((X - cx) ** 2) / (2 * s * s))
        gy = np.exp(-((Y - cy) ** 2) / (2 * s * s))
        heights += a * gy * gx
    soils: list[SoilPatchModel] = []
    while len(soils) < sand_patches:
        cx, cy = rng.uniform(-half + 2, half - 2, size=2)
        r = rng.uniform(0.8, 2.0)
        if math.hypot(cx, cy) < 2.0 or any(math.hypot(cx - px, cy - py) < r + 0.6 for px, py in keep_clear):
            continue
        soils.append(SoilPatchModel(f"loose_sand{len(soils)}", _circle(cx, cy, r), traction=0.3, slip=0.3,
                                    sinkage_rate=0.25, max_sinkage_m=0.06))
    rock_models: list[RockModel] = []
    while len(rock_models) < rocks:
        cx, cy = rng.uniform(-half + 0.5, half - 0.5, size=2)
        r = float(rng.uniform(0.03, 0.18))
        if math.hypot(cx, cy) < 1.5 or any(math.hypot(cx - px, cy - py) < r + 0.6 for px, py in keep_clear):
            continue
        k = int(rng.integers(5, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, size=k))
        aspect = rng.uniform(0.6, 1.0)
        rot = rng.uniform(0, np.pi)
        px, py = r * np.cos(ang), aspect * r * np.sin(ang)
        poly = np.column_stack([cx + px * np.cos(rot) - py * np.sin(rot), cy + px * np.sin(rot) + py * np.cos(rot)])
        rock_models.append(RockModel(poly, float(rng.choice([0.02, 0.05, 0.12, 0.2]))))
    default = SoilPatchModel("firm", np.zeros((0, 2)), 0.7, 0.03, 0.0, 0.0)
    return WorldModel(
        terrain=TerrainModel(heights, resolution_m, (-half, -half)), default_soil=default, soils=soils,
        rocks=rock_models, lander=LanderModel((0.0, 0.0), 0.5, (0.5, 0.0)), imaging_head_height_m=1.5,
        rover=RoverModel(start_position_m=(0.8, 0.0), start_heading_rad=0.0, max_speed_m_s=0.005),
        tether_budget_m=tether_budget_m, dt_s=0.05)
