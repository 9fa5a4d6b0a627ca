"""One image of an active-marker flashing sequence, as the cameras deliver it (IPC pixels)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Frame:
    """One image of a sequence: which camera, which LEDs were lit, pixels (and the window's
    top-left corner when only a region of interest was read out)."""

    camera: str
    leds_on: tuple[int, ...]
    image: np.ndarray
    origin: tuple[int, int] = (0, 0)
    file: str = ""
    t_s: float = 0.0  # mid-exposure time (simulated or mission clock), 0 when unknown
