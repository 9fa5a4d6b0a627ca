"""Everything that exists only in simulation: the pymunk world (:mod:`.world`), the image
renderer (:mod:`.render`, :mod:`.raycast`), panorama acquisition (:mod:`.panorama`), synthetic
scenes (:mod:`.scene`) and validation of path segments by simulation (:mod:`.validation`).

Flight (lander) and ground code reach it only through named seams: the rover-interface and sensor
hooks (the ``nkauto_sim`` plugin), and validation by simulation. Plugins reach it through
:mod:`nkauto.api.sim`. The world knows nothing of behaviour trees.
"""
