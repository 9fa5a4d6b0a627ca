"""Ground (OGCS) algorithms: DEM, travel cost map, ROG, hierarchical A*, PSL, validation, ordering.

Never imports lander, tree, runner or CLI code (see docs/planning.md).
"""
