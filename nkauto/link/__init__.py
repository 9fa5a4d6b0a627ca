"""nkauto.link: the simulated space link between ground (OGCS) and lander (OLCS).

CCSDS space packets and ECSS PUS TC/TM (``spacepackets``) for commands, telemetry and
operator requests; CFDP class 2 (``cfdp-py``) for files; one :class:`~nkauto.link.clock.SimClock`
for both ends. See docs/link.md.
"""
