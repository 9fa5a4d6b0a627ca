"""nkauto's plugin API: the one module (with :mod:`nkauto.api.sim`) that a plugin imports.

It holds the contract (:data:`API_VERSION`, the hook markers, one Protocol per role, the factory
argument :class:`Build`, the bases :class:`Leaf` and :class:`Fault`, the blackboard keys), the
declarative parameter specs (:mod:`spec`), the plain data types that cross the boundary (fixes,
plans, the DEM, the panorama, the world model) and the shared algorithms a plugin may build on
(the camera model, the piloting control law, the ISC evidence types). Nothing concrete that a
plugin provides lives here: no planner, terrain model or localiser.

A plugin declares the API version it was written against::

    NKAUTO_API = "1.0"

and is refused, with a message naming it, when this nkauto's :data:`API_VERSION` has another
major or a lower minor. See docs/plugins.md.
"""
from __future__ import annotations

import pluggy
from py_trees.common import Status

from nkauto import jit, spec  # jit: optional compiled kernels (numba), with their numpy twins
from nkauto.api import camera  # the Imaging Head camera model
from nkauto.camera.panorama import Panorama, View
from nkauto.contract.build import Build
from nkauto.contract.fault import Fault, PartWrapper
from nkauto.contract.keys import FIX_KEY, GOAL_KEY, IMAGE_KEY, PSL_KEY, SEGMENT_KEY
from nkauto.contract.roles import (
    XY,
    Commands,
    Factory,
    FaultType,
    Hypothesis,
    ImagingHead,
    KeepsPointingReference,
    KnowsHeadModel,
    LeafBehaviour,
    LegPlanner,
    LocalisationModel,
    Localiser,
    Perception,
    Planner,
    Pose2D,
    Registrar,
    RoverInterface,
    SequenceLocaliser,
    SimulatesImageFaults,
    TerrainModel,
    TerrainPlanner,
)
from nkauto.contract.version import API_VERSION
from nkauto.control.detour import detour
from nkauto.control.odometry import Odometry
from nkauto.control.trajectory import (
    PilotingCommand,
    PilotingParams,
    arrival_radius,
    piloting_command,
    rotation_command,
    segment_errors,
    track_speeds,
    wrap_angle,
)
from nkauto.errors import MissionError, UserError, did_you_mean
from nkauto.files import load_npy, read_checked, write_text_atomic
from nkauto.ground.planning import GroundModelPlanner, ground_model
from nkauto.isc import CATEGORIES as ISC_CATEGORIES
from nkauto.isc import Evidence, WindowFeatures
from nkauto.isc import severity as propagated_severity
from nkauto.isc.propagation import cross_track_growth
from nkauto.levels import LEVELS
from nkauto.mission.format import SITE, SITES
from nkauto.mission.loader import is_mission_file, load_mission
from nkauto.mission.model import (
    Mission,
    RockModel,
    RoverModel,
    SoilPatchModel,
    WorldModel,
)
from nkauto.run.prepare import Prepared, load_prepared
from nkauto.terrain.dem import (
    DEM,
    dem_from_world,
    fill_unseen,
    load_dem,
    save_dem,
    with_rover_start,
    world_model_from_dem,
)
from nkauto.terrain.result import TerrainResult
from nkauto.terrain.visibility import hidden_from_head
from nkauto.tree.context import Leaf, PluginFault, RunContext
from nkauto.tree.nodes import remaining_error
from nkauto.tree.supervision import DEFAULT_MAX_MISSED, position_sigma, rotate_fix
from nkauto.types import (
    FLASHING_SEQUENCE,
    ZONES,
    CapturedSequence,
    CaptureRequest,
    Fix,
    HeadModel,
    IscEvent,
    PathPlan,
    PointingImages,
    PointingReference,
    TourLeg,
    TourPlan,
    TourSite,
)

#: marks a plugin's hook implementations (``@hookimpl def nkauto_register_leaves(registry): ...``)
hookimpl = pluggy.HookimplMarker("nkauto")

__all__ = [
    # the contract
    "API_VERSION", "Build", "Commands", "Factory", "Fault", "FaultType", "Hypothesis", "ImagingHead",
    "KeepsPointingReference", "KnowsHeadModel", "Leaf", "LeafBehaviour",
    "LegPlanner", "LocalisationModel", "Localiser", "PartWrapper", "Perception", "Planner", "PluginFault", "Registrar",
    "RoverInterface", "RunContext", "SequenceLocaliser", "SimulatesImageFaults", "Status", "TerrainModel",
    "TerrainPlanner", "hookimpl",
    # blackboard keys and parameter specs
    "FIX_KEY", "GOAL_KEY", "IMAGE_KEY", "PSL_KEY", "SEGMENT_KEY", "LEVELS", "SITE", "SITES", "spec",
    # data types
    "CaptureRequest", "CapturedSequence", "DEM", "FLASHING_SEQUENCE", "Fix", "HeadModel", "IscEvent", "Mission",
    "Panorama", "PathPlan", "PointingImages", "PointingReference", "Pose2D", "RockModel", "RoverModel",
    "SoilPatchModel", "TerrainResult", "TourLeg", "TourPlan", "TourSite", "View", "WorldModel", "XY", "ZONES",
    "dem_from_world", "fill_unseen", "load_dem", "save_dem", "with_rover_start", "world_model_from_dem",
    # errors and side files (read one way: located YAML checked by a spec)
    "MissionError", "UserError", "load_npy", "read_checked", "write_text_atomic",
    # a mission file checked against the installed plugins (plugin commands that run parts of one)
    "Prepared", "load_prepared",
    # a mission file on its own, and the terrain model its ground plans on
    "did_you_mean", "GroundModelPlanner", "ground_model", "is_mission_file", "load_mission",
    # shared algorithms
    "camera", "jit", "Odometry", "PilotingCommand", "PilotingParams", "arrival_radius", "position_sigma",
    "piloting_command", "rotation_command", "segment_errors",
    "track_speeds", "wrap_angle", "detour", "remaining_error", "rotate_fix", "DEFAULT_MAX_MISSED",
    "ISC_CATEGORIES", "Evidence", "WindowFeatures", "propagated_severity", "cross_track_growth",
    "hidden_from_head",
]
