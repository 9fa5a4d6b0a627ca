"""Operations: one sol end to end over the simulated space link (``nkauto sol-ops``).

The lander's panorama goes down by CFDP, the ground calibrates the head, builds the DEM, plans
the ring, qualifies and uplinks the compound task, the lander executes it autonomously while
telemetry comes down and the ISC's operator request crosses the link, and the run's telemetry
file goes down at the end of the sol. See docs/operations.md.
"""
from nkauto.ops.scenario import SolOps, SolResult, summary_lines

__all__ = ["SolOps", "SolResult", "summary_lines"]
