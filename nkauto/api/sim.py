"""The simulator's seam for plugins: what a plugin may use of nkauto's simulation.

Flight parts should not need it. It is for the parts that exist only in simulation or check
themselves against it: the simulated rover interface (``nkauto_sim``), validation of path segments
by simulation (the ground planner), the synthetic scenes and panoramas of benchmarks, and the image
renderer that the simulated Imaging Head (``nkauto_sim``) draws its frames with (and benchmarks
theirs).
"""
from __future__ import annotations

from typing import Any

from nkauto.errors import UserError
from nkauto.sim.panorama import (
    PANO_F_PX,
    PANO_IMAGE_SIZE,
    acquire_panorama,
    panorama_terrain,
    perturbed_rig_and_ptu,
    true_head_of,
)
from nkauto.sim.raycast import cast_terrain
from nkauto.sim.render import (
    Exposure,
    ImageFaults,
    SceneRenderer,
    add_spot,
    clip_window,
    expose,
    render_exposures,
    render_sequence,
)
from nkauto.sim.scene import make_scene
from nkauto.sim.validation import SegmentCheck, simulate_segment
from nkauto.sim.world import Pose3D, World


def sim_world(ctx: Any) -> World:
    """The pymunk :class:`World` behind the run's rover interface, for faults that act on
    physics; a clear error when the rover is not simulated."""
    world = getattr(getattr(ctx.rover, "wrapped", ctx.rover), "world", None)
    if not isinstance(world, World):
        raise UserError("this fault acts on the simulated world; the mission's rover interface has none")
    return world


__all__ = ["Exposure", "ImageFaults", "PANO_F_PX", "PANO_IMAGE_SIZE", "Pose3D", "SceneRenderer", "SegmentCheck",
           "World",
           "acquire_panorama", "add_spot", "cast_terrain", "clip_window", "expose", "make_scene",
           "panorama_terrain", "perturbed_rig_and_ptu", "render_exposures", "render_sequence", "sim_world",
           "simulate_segment", "true_head_of"]
