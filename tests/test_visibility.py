"""The Imaging Head's lines of sight over a height grid (nkauto.terrain.visibility)."""
from __future__ import annotations

import numpy as np

from nkauto.api import hidden_from_head

RES = 0.01


def _wall_world() -> tuple[np.ndarray, tuple[float, float], tuple[float, float, float]]:
    """Flat ground, a 12 cm wall 2 cm thick across the x axis at x = 5 m; the head 1.5 m up at
    the origin. The line over the wall's top comes down to 9 cm (the marker plane) at
    x = 5 * 1.41 / 1.38 = 5.109 m and to the ground at 5.435 m."""
    h = np.zeros((101, 701))
    h[:, 500:502] = 0.12
    return h, (0.0, -0.5), (0.0, 0.0, 1.5)


def _at(hidden: np.ndarray, x: float) -> bool:
    return bool(hidden[50, int(round(x / RES))])


def test_a_wall_hides_what_is_low_behind_it_for_as_far_as_its_line_of_sight_reaches():
    h, origin, head = _wall_world()
    ground = hidden_from_head(h, RES, origin, head, target_height_m=0.0)
    markers = hidden_from_head(h, RES, origin, head, target_height_m=0.09)
    assert not _at(ground, 4.9) and _at(ground, 5.3) and not _at(ground, 5.5)
    assert _at(markers, 5.06) and not _at(markers, 5.15)        # the marker plane's shadow is shorter
    assert markers.sum() < ground.sum()


def test_the_margin_raises_the_occluders_and_the_exclusion_leaves_out_the_terrain_under_the_target():
    h, origin, head = _wall_world()
    raised = hidden_from_head(h, RES, origin, head, target_height_m=0.09, margin_m=0.05)
    # a 17 cm wall: its line comes down to 9 cm at 5 * 1.41 / 1.33 = 5.30 m
    assert _at(raised, 5.2) and not _at(raised, 5.4)
    excluded = hidden_from_head(h, RES, origin, head, target_height_m=0.09, exclude_m=0.2)
    assert not _at(excluded, 5.06)      # the wall is within 20 cm of the target: not an occluder
