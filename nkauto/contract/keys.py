"""Blackboard keys shared by the core nodes and the built-in leaves.

Keys are relative: each run's blackboard clients work in a namespace of their own
(``/run<N>/``), so that two runs in one process share no state. A leaf lists the keys it uses in
``reads`` / ``writes`` and reads them with :meth:`nkauto.api.Leaf.read`.
"""
from __future__ import annotations

#: the latest localisation fix (a :class:`nkauto.api.Fix`)
FIX_KEY = "nav/fix"
#: the site the current task is heading for (a site name)
GOAL_KEY = "nav/goal_site"
#: the path segment list being driven (a :class:`nkauto.api.PathPlan`)
PSL_KEY = "nav/psl"
#: index of the PSL segment being driven (an int)
SEGMENT_KEY = "nav/segment"
#: the latest captured image (what the rover interface's ``capture_image`` returned)
IMAGE_KEY = "sensors/image"

ALL_KEYS = (FIX_KEY, GOAL_KEY, PSL_KEY, SEGMENT_KEY, IMAGE_KEY)
