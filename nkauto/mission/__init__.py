"""Mission files: the format (:mod:`.format`), the loader (:mod:`.loader`), the model (:mod:`.model`)."""
from __future__ import annotations

from nkauto.mission.format import (
    FORMAT_VERSION,
    LEVELS,
    LIBRARY_SPEC,
    MISSION_SPEC,
    PARAM_TYPES,
    faults_json_schema,
    library_json_schema,
    mission_json_schema,
)
from nkauto.mission.loader import load_faults, load_mission
from nkauto.mission.model import (
    ControlModel,
    FaultDef,
    HeadPerturbation,
    LanderModel,
    Mission,
    PlanStep,
    RockModel,
    RoutineDef,
    RoverModel,
    SiteModel,
    SoilPatchModel,
    StrategyDef,
    TerrainModel,
    WorldModel,
)

__all__ = [
    "load_mission", "load_faults", "mission_json_schema", "library_json_schema",
    "faults_json_schema", "MISSION_SPEC", "LIBRARY_SPEC", "FORMAT_VERSION", "LEVELS",
    "PARAM_TYPES", "Mission", "WorldModel", "TerrainModel", "SoilPatchModel", "RockModel",
    "LanderModel", "RoverModel", "ControlModel", "SiteModel", "RoutineDef", "StrategyDef",
    "FaultDef", "PlanStep", "HeadPerturbation",
]
