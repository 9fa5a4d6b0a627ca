"""``nkauto bench ...``: the core's benchmarks (simulation, calibration, campaigns, the link).

Benchmarks print tables, never pass or fail. This machine is shared and noisy: every figure is a
median over repeats, reported with a baseline measured in the same run. Plugins add the
benchmarks of their own algorithms (``bench planner``, ``bench terrain``, ``bench localisation``)
through the ``nkauto_add_commands`` hook.
"""
