"""The tracked rover: its pymunk body and shapes, and the velocity-level track-traction solver.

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


class TrackSolver:
    """Bounded-impulse solve of the track, resistance, skid and scrub constraints (see module doc)."""

    def __init__(self, mass: float, moment: float, half_track: float, p: WorldParams):
        self.m = mass
        self.inertia = moment
        self.ht = half_track
        self._m_inv = 1.0 / mass
        self._i_inv = 1.0 / moment
        # effective mass of a track constraint (J = (1, 0, -/+ b/2))
        self._kt = 1.0 / (self._m_inv + half_track * half_track * self._i_inv)
        self.iterations = int(p.solver_iterations)
        # impulse change below which every velocity changes by less than solver_tol_m_s
        self._tol = p.solver_tol_m_s / max(self._m_inv, half_track * self._i_inv)
        self._tol_scrub = p.solver_tol_m_s * moment / half_track
        self._lam = (0.0, 0.0, 0.0, 0.0)  # warm start: resistance, scrub, left, right
        self.unchanged = False

    def solve(self, u, w, om, tl, tr, bl, br, bu, bw, bom, gw=0.0, gom=0.0):
        """New (u, w, om) and the traction ratios (rho_left, rho_right) used.

        ``tl``/``tr``: target track speeds (m/s); ``bl``/``br``: track impulse bounds; ``bu``,
        ``bw``, ``bom``: bounds of the resistance, lateral and scrub impulses (all N*s for one step).
        ``gw``/``gom``: compliance of the lateral and scrub rows (velocity per unit impulse; 0 =
        rigid Coulomb). A sliding track has kinetic friction whose direction follows its sliding
        velocity, so below saturation its sideways resistance grows with the sideways velocity
        like a damper instead of sticking; the world sets the compliance from the slip velocity.
        """
        m = self.m
        mi = self._m_inv
        ii = self._i_inv
        ht = self.ht
        kt = self._kt
        # lateral skid is decoupled from the rest (contacts at x = 0): solve it exactly
        lw = -m * w / (1.0 + m * gw)
        if lw > bw:
            lw = bw
        elif lw < -bw:
            lw = -bw
        w += lw * mi
        # warm start with last step's impulses, clamped to this step's bounds
        l0, l2, l3, l4 = self._lam
        l0 = bu if l0 > bu else (-bu if l0 < -bu else l0)
        l2 = bom if l2 > bom else (-bom if l2 < -bom else l2)
        l3 = bl if l3 > bl else (-bl if l3 < -bl else l3)
        l4 = br if l4 > br else (-br if l4 < -br else l4)
        u += (l0 + l3 + l4) * mi
        om += (l2 + ht * (l4 - l3)) * ii
        tol = self._tol
        tol2 = self._tol_scrub
        k2 = 1.0 / (ii + gom)
        for _ in range(self.iterations):
            # resistance: u -> 0
            n = l0 - m * u
            n = bu if n > bu else (-bu if n < -bu else n)
            d0 = n - l0
            l0 = n
            u += d0 * mi
            # scrub: om -> 0
            n = l2 - k2 * (om + gom * l2)
            n = bom if n > bom else (-bom if n < -bom else n)
            d2 = n - l2
            l2 = n
            om += d2 * ii
            # both tracks from the same state (Jacobi pair: mirror-symmetric, no left/right bias)
            n = l3 - kt * (u - ht * om - tl)
            n = bl if n > bl else (-bl if n < -bl else n)
            d3 = n - l3
            l3 = n
            n = l4 - kt * (u + ht * om - tr)
            n = br if n > br else (-br if n < -br else n)
            d4 = n - l4
            l4 = n
            u += (d3 + d4) * mi
            om += (d4 - d3) * ht * ii
            if abs(d0) < tol and abs(d2) < tol2 and abs(d3) < tol and abs(d4) < tol:
                break
        lam = (l0, l2, l3, l4)
        self.unchanged = lam == self._lam  # same impulses as last step: a fixed point
        self._lam = lam
        rl = abs(l3) / bl if bl > 0.0 else 1.0
        rr = abs(l4) / br if br > 0.0 else 1.0
        return u, w, om, rl, rr
