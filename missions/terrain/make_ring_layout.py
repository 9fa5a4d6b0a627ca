"""Regenerate the sites and rocks of missions/ring_survey.yaml (seeded; prints YAML).

    python missions/terrain/make_ring_layout.py > /tmp/layout.yaml

Twenty sites in the annulus 5-15 m around the lander, in visiting order around the ring;
rocks scattered in the annulus but kept out of a corridor around each straight leg, so
the straight-line stand-in planner can drive it (the real planner avoids rocks itself).
"""
from __future__ import annotations

import math

import numpy as np

SEED = 5
START = (0.8, 0.0)


def sites(n: int = 20) -> list[tuple[float, float]]:
    rng = np.random.default_rng(SEED)
    out = []
    for i in range(n):
        theta = 2 * math.pi * i / n + rng.uniform(-0.06, 0.06)
        r = 9.0 + 3.5 * math.sin(2 * theta) + rng.uniform(-0.8, 0.8)
        out.append((round(r * math.cos(theta), 2), round(r * math.sin(theta), 2)))
    return out


def _dist_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def rocks(site_list, n: int = 120) -> list[tuple[float, float, float, float]]:
    rng = np.random.default_rng(SEED + 1)
    legs = [START] + site_list
    out = []
    while len(out) < n:
        r, th = rng.uniform(2.0, 16.0), rng.uniform(0, 2 * math.pi)
        p = np.array([r * math.cos(th), r * math.sin(th)])
        size = rng.uniform(0.03, 0.15)
        if any(_dist_to_segment(p, np.array(a), np.array(b)) < 0.45 + size for a, b in zip(legs, legs[1:])):
            continue
        height = float(rng.choice([0.02, 0.05, 0.12, 0.2]))
        out.append((round(float(p[0]), 2), round(float(p[1]), 2), round(size, 3), height))
    return out


if __name__ == "__main__":
    s = sites()
    print("sites:")
    for i, (x, y) in enumerate(s):
        print(f"  S{i + 1:02d}: {{position_m: [{x}, {y}], priority: {1 + i % 3}}}")
    print("  rocks:")
    for x, y, r, h in rocks(s):
        print(f"    - {{circle: {{center_m: [{x}, {y}], radius_m: {r}}}, height_m: {h}}}")
