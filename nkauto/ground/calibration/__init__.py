"""Calibration of the Imaging Head from terrain images only (seed §3): the relative orientation
of the two cameras (:mod:`.relative`) and the pan and tilt axes of the PTU (:mod:`.head`)."""
