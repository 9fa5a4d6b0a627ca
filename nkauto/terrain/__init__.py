"""The terrain model the ground builds and every part shares: the regular-grid DEM (with unseen
cells), its DEM.yaml file format, conversions from and to a world model, the result type of the
``terrain model`` role and the textured mesh export."""
