"""Ground software (OGCS): calibration of the Imaging Head from terrain images
(:mod:`.calibration`), the terrain front end (a DEM from the panorama with a terrain-model plugin,
:mod:`.terrain`) and the planning front end (tours planned on the ground's DEM with a planner
plugin, :mod:`.planning`). It never imports lander or tree code, and reaches the simulator only to
validate plans by simulation (through the planner plugin)."""
