"""The tracked rover: its pymunk body and shapes, and the constants of the track-traction solver
(:func:`.traction.solve_tracks`).

Body frame: x forward, y left, origin at the footprint centre (also the centre of mass). The body
carries three shapes: the left and right track strips and the payload cab between them (the cab
collides with rocks that the tracks climb over; see :mod:`.rocks`).

Traction model. Each step the solver works on the body-frame velocity ``(u, w, om)`` (forward,
lateral, yaw rate) with impulses that are each bounded by a Coulomb limit for this step:

* left / right track: track contact velocity ``u -/+ om*b/2`` driven to its target speed,
  ``|impulse| <= traction * N_track * dt``;
* motion resistance: ``u`` driven to 0 with ``|impulse| <= R * dt`` (rolling, bulldozing, cab
  friction);
* lateral skid: ``w`` driven to 0 with ``|impulse| <= mu_lat * N * dt`` (+ resistances);
* turning scrub: ``om`` driven to 0 with ``|impulse| <= mu_lat * N * Lc / 4 * dt`` - the moment of
  lateral friction along two tracks of contact length ``Lc`` turning about their centres.

A projected Gauss-Seidel loop (the two track rows updated together, so left and right are treated
alike; warm-started from the last step; early exit) finds the impulses. It is
stable for any dt because every impulse is bounded and drives a velocity towards a target; with a
2.5 kg rover the traction impulse per step dwarfs its momentum, so the result is quasi-static:
the tracks reach their target unless the resistances exceed traction, and then they slip.
"""
from __future__ import annotations

import pymunk

from nkauto.mission.model import RoverModel
from nkauto.sim.world.params import WorldParams

# Collision categories (bit masks) shared with rocks.py
CAT_TRACK = 1
CAT_CAB = 2
CAT_OBSTACLE = 4  # tall rocks, lander: block everything
CAT_STEP = 8  # rocks the tracks climb but the cab may rest on
COLL_CAB = 1  # collision_type of the cab shape
COLL_STEP_ROCK = 2  # collision_type of the first step rock; each gets its own (k + 2)


def check_rover(r: RoverModel) -> None:
    for name in ("length_m", "width_m", "track_width_m", "mass_kg", "max_speed_m_s"):
        if not getattr(r, name) > 0:
            raise ValueError(f"rover.{name} must be > 0, got {getattr(r, name)}")
    if not 2 * r.track_width_m < r.width_m:
        raise ValueError("rover: two tracks must be narrower than the rover (room for the cab)")
    if not 0 <= r.clearance_m <= r.obstacle_height_m:
        raise ValueError("rover: need 0 <= clearance_m <= obstacle_height_m")
    if not r.tip_limit_rad > 0:
        raise ValueError(f"rover.tip_limit_rad must be > 0, got {r.tip_limit_rad}")


def build_rover(space: pymunk.Space, r: RoverModel, p: WorldParams):
    """Add the rover body at its start pose; returns (body, [left, right] track shapes, cab shape)."""
    check_rover(r)
    body = pymunk.Body(r.mass_kg, pymunk.moment_for_box(r.mass_kg, (r.length_m, r.width_m)))
    body.position = r.start_position_m
    body.angle = r.start_heading_rad
    hl = r.length_m / 2
    yc = r.width_m / 2 - r.track_width_m / 2
    hw = r.track_width_m / 2
    tracks = []
    for side in (1.0, -1.0):
        y0 = side * yc
        t = pymunk.Poly(body, [(-hl, y0 - hw), (hl, y0 - hw), (hl, y0 + hw), (-hl, y0 + hw)])
        t.filter = pymunk.ShapeFilter(categories=CAT_TRACK, mask=CAT_OBSTACLE)
        tracks.append(t)
    cl = hl * p.cab_length_ratio
    cw = r.width_m / 2 - r.track_width_m - 0.002  # 2 mm gap to each track
    cab = pymunk.Poly(body, [(-cl, -cw), (cl, -cw), (cl, cw), (-cl, cw)])
    cab.filter = pymunk.ShapeFilter(categories=CAT_CAB, mask=CAT_OBSTACLE | CAT_STEP)
    cab.collision_type = COLL_CAB
    for sh in (*tracks, cab):
        sh.friction = p.contact_friction
        sh.elasticity = 0.0
    space.add(body, *tracks, cab)
    return body, tracks, cab


def solver_constants(mass: float, moment: float, half_track: float,
                     p: WorldParams) -> tuple[float, float, float, float, float, float, float]:
    """The track solver's constants (:func:`.traction.solve_tracks`): mass, inverse mass, inverse
    moment, the effective mass of a track row (J = (1, 0, -/+ b/2)), the iterations, and the
    impulse changes below which every velocity changes by less than ``solver_tol_m_s`` (track and
    resistance rows, scrub row)."""
    m_inv, i_inv = 1.0 / mass, 1.0 / moment
    kt = 1.0 / (m_inv + half_track * half_track * i_inv)
    tol = p.solver_tol_m_s / max(m_inv, half_track * i_inv)
    tol_scrub = p.solver_tol_m_s * moment / half_track
    return mass, m_inv, i_inv, kt, float(int(p.solver_iterations)), tol, tol_scrub
