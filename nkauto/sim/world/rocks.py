"""Rocks and the lander as static pymunk shapes, sorted by what they do to the rover.

A rock's effect depends on its height against the rover's payload-cab clearance and the height
its tracks can climb:

* ``height > obstacle_height_m``: an obstacle for the whole rover (ordinary pymunk collision);
* ``clearance_m < height <= obstacle_height_m``: a *step* - the tracks climb over it (their
  collision filter ignores it) but the cab, which hangs ``clearance_m`` above the ground, can come
  to rest on it; the world is told of that overlap through a pre-solve callback and moves load
  from the tracks to the rock (no rigid contact). Each step rock has its own collision type so
  the callback gets the rock's height as its ``data`` without looking the shapes up;
* ``height <= clearance_m``: passes under the cab; not added to the space at all.

The lander is a static circle obstacle.
"""
from __future__ import annotations

import numpy as np
import pymunk

from nkauto.mission.model import LanderModel, RockModel, RoverModel
from nkauto.sim.world.rover import (
    CAT_CAB,
    CAT_OBSTACLE,
    CAT_STEP,
    CAT_TRACK,
    COLL_STEP_ROCK,
)

OBSTACLE = "obstacle"
STEP = "step"
LOW = "low"


def classify(height_m: float, rover: RoverModel) -> str:
    if height_m > rover.obstacle_height_m:
        return OBSTACLE
    if height_m > rover.clearance_m:
        return STEP
    return LOW


def add_rocks(space: pymunk.Space, rocks: list[RockModel], rover: RoverModel, friction: float):
    """Add the rocks that matter; returns ({step collision type: height}, {kind: count})."""
    step_heights: dict[int, float] = {}
    counts = {OBSTACLE: 0, STEP: 0, LOW: 0}
    shapes = []
    for k, rock in enumerate(rocks):
        poly = np.asarray(rock.polygon_m, dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
            raise ValueError(f"rock {k}: polygon_m must be (N>=3, 2), got {poly.shape}")
        if not rock.height_m >= 0:
            raise ValueError(f"rock {k}: height_m must be >= 0, got {rock.height_m}")
        kind = classify(rock.height_m, rover)
        counts[kind] += 1
        if kind == LOW:
            continue
        shape = pymunk.Poly(space.static_body, [(float(x), float(y)) for x, y in poly])  # convex hull
        shape.friction = friction
        shape.elasticity = 0.0
        if kind == OBSTACLE:
            shape.filter = pymunk.ShapeFilter(categories=CAT_OBSTACLE, mask=CAT_TRACK | CAT_CAB)
        else:
            shape.filter = pymunk.ShapeFilter(categories=CAT_STEP, mask=CAT_CAB)
            shape.collision_type = COLL_STEP_ROCK + len(step_heights)
            step_heights[shape.collision_type] = float(rock.height_m)
        shapes.append(shape)
    space.add(*shapes)
    return step_heights, counts


def add_lander(space: pymunk.Space, lander: LanderModel, friction: float) -> pymunk.Shape:
    if not lander.radius_m > 0:
        raise ValueError(f"lander.radius_m must be > 0, got {lander.radius_m}")
    lx, ly = lander.position_m
    shape = pymunk.Circle(space.static_body, lander.radius_m, (float(lx), float(ly)))
    shape.friction = friction
    shape.elasticity = 0.0
    shape.filter = pymunk.ShapeFilter(categories=CAT_OBSTACLE, mask=CAT_TRACK | CAT_CAB)
    space.add(shape)
    return shape
