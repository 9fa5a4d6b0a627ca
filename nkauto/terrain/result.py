"""What a terrain model returns (the ``terrain model`` role, :class:`nkauto.api.TerrainModel`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .dem import DEM


@dataclass
class TerrainResult:
    """The DEM (NaN = unseen), its unseen mask, the stereo views the model used (its own type:
    rectified pairs and disparity maps, for plots and benchmarks), a per-cell grey texture
    (for the mesh), timings in seconds (``total_s``, ``match_s``, ``dem_s``), the method's name
    and notes."""

    dem: DEM
    unseen: np.ndarray
    views: list[Any]
    texture: np.ndarray | None  # None when the model was asked for no texture
    timings: dict[str, float]
    method: str
    info: dict[str, Any] = field(default_factory=dict)
