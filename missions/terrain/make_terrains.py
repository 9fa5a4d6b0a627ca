"""Regenerate the example missions' terrains (seeded, so the files are reproducible).

    python missions/terrain/make_terrains.py

Each terrain is a .npy grid of heights in metres, row j at y = origin_y + j * resolution.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

HERE = Path(__file__).resolve().parent


def relief(size_m: float, resolution_m: float, relief_m: float, wavelength_m: float,
           slope: tuple[float, float], seed: int) -> np.ndarray:
    """Smooth random relief (Gaussian-filtered noise scaled to ``relief_m`` RMS) plus a plane."""
    n = int(round(size_m / resolution_m))
    rng = np.random.default_rng(seed)
    noise = gaussian_filter(rng.normal(size=(n, n)), sigma=wavelength_m / resolution_m / 4, mode="wrap")
    noise *= relief_m / noise.std()
    coords = (np.arange(n) * resolution_m) - size_m / 2
    xx, yy = np.meshgrid(coords, coords)
    return (noise + slope[0] * xx + slope[1] * yy).astype(np.float32)


if __name__ == "__main__":
    np.save(HERE / "demo.npy", relief(12.0, 0.05, 0.02, 3.0, (0.02, -0.01), seed=11))
    np.save(HERE / "ring.npy", relief(36.0, 0.1, 0.05, 5.0, (0.015, 0.0), seed=23))
    print("wrote", sorted(p.name for p in HERE.glob("*.npy")))
