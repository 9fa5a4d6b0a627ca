"""Physics-step throughput of :class:`World` against bare ``pymunk.Space.step`` on the same space.

``python -m nkauto.bench.physics [n_steps] [rocks]`` prints the figures (the test world of seed 0).
The drive is a constant command with some turning (left track at 95% of the right), so the rover
sweeps a ~3 m radius arc into the rocks (with seed 0 it ends pressed against one after 1.3 m; with
seed 1 it drives its 4.5 m clear of them). The baseline takes a fresh world, removes this
package's per-step code (the velocity function) and steps the very same space with the rover
coasting at the same speed and turn rate.
"""
from __future__ import annotations

import json
import statistics
import sys
import time

import pymunk

from nkauto.mission.model import WorldModel
from nkauto.sim.world.world import World


def _time_world(world_model: WorldModel, n_steps: int, turn: float) -> tuple[float, World]:
    vmax = world_model.rover.max_speed_m_s
    w = World(world_model)
    w.set_track_speeds(turn * vmax, vmax)
    w.step(10)  # warm up (first contacts, caches)
    t0 = time.perf_counter()
    w.step(n_steps)
    return n_steps / (time.perf_counter() - t0), w


def _time_bare(world_model: WorldModel, n_steps: int, turn: float) -> float:
    vmax = world_model.rover.max_speed_m_s
    w = World(world_model)
    w.set_track_speeds(turn * vmax, vmax)
    w.step(10)  # the rover is moving and turning; from here on it coasts
    w.body.velocity_func = pymunk.Body.update_velocity  # pymunk's own update: no track model
    space_step = w.space.step
    dt = w.dt
    t0 = time.perf_counter()
    for _ in range(n_steps):
        space_step(dt)
    return n_steps / (time.perf_counter() - t0)


def physics_steps_per_s(
    world_model: WorldModel, n_steps: int = 20000, repeats: int = 1, turn: float = 0.95
) -> dict:
    """Median steps/s of ``World.step`` and of the bare space over ``repeats`` fresh worlds.

    ``turn``: left track command as a fraction of the right one (0.95: a ~3 m radius arc).
    """
    world_rates, bare_rates = [], []
    for _ in range(max(1, repeats)):  # at least once: w is set
        rate, w = _time_world(world_model, n_steps, turn)
        world_rates.append(rate)
        bare_rates.append(_time_bare(world_model, n_steps, turn))
    world_rate = statistics.median(world_rates)
    bare_rate = statistics.median(bare_rates)
    dt = w.dt
    return {
        "n_steps": n_steps,
        "repeats": len(world_rates),
        "dt_s": dt,
        "rocks": dict(w.rock_counts),
        "world_steps_per_s": world_rate,
        "world_steps_per_s_all": world_rates,
        "bare_steps_per_s": bare_rate,
        "bare_over_world": bare_rate / world_rate,
        "world_us_per_step": 1e6 / world_rate,
        "bare_us_per_step": 1e6 / bare_rate,
        "real_time_factor": world_rate * dt,
        "distance_m": w.path_length_m,
        "cab_contact_at_end": w.cab_contact,
        "compiled": w.compiled,
    }


def main(argv: list[str] | None = None) -> None:
    from nkauto.sim.world.testworld import make_test_world_model

    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__)
        return
    try:
        n = int(argv[0]) if argv else 20000
        rocks = int(argv[1]) if len(argv) > 1 else 200
    except ValueError:
        print(f"usage: python -m nkauto.bench.physics [n_steps] [rocks] (integers), not {' '.join(argv)}",
              file=sys.stderr)
        sys.exit(2)
    out = physics_steps_per_s(make_test_world_model(rocks=rocks), n, repeats=3)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
