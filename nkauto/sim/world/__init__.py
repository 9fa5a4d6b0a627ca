"""nkauto.sim.world: the pymunk top-down world (slip, skid, sinkage, stuck, tether, 3-D pose).

Knows nothing of behaviour trees, plugins or YAML: it takes a
:class:`~nkauto.mission.model.WorldModel` and is driven through :class:`World`.
"""
from nkauto.sim.world.attitude import Pose3D, footprint_attitude
from nkauto.sim.world.heightmap import Heightmap
from nkauto.sim.world.params import WorldParams
from nkauto.sim.world.soil import SoilMap
from nkauto.sim.world.tether import Tether
from nkauto.sim.world.world import World

__all__ = ["World", "WorldParams", "Pose3D", "Heightmap", "SoilMap", "Tether", "footprint_attitude"]
