"""nkauto.world: the pymunk top-down world (slip, skid, sinkage, stuck, tether, 3-D pose).

Knows nothing of behaviour trees, plugins or YAML: it takes a
:class:`~nkauto.mission.model.WorldModel` and is driven through :class:`World`.
"""
from .attitude import Pose3D, footprint_attitude
from .heightmap import Heightmap
from .params import WorldParams
from .soil import SoilMap
from .tether import Tether
from .world import World

__all__ = ["World", "WorldParams", "Pose3D", "Heightmap", "SoilMap", "Tether", "footprint_attitude"]
