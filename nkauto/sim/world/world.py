"""The simulated world: a top-down pymunk space with the rover, rocks, lander, soil, terrain and tether.

:class:`World` is what the rover interface drives: set track speeds, step, read ground truth.

Step order (pymunk integrates positions first, then velocities): each ``space.step`` moves the
body with last step's velocity, detects contacts (the cab-on-rock callback records how much load a
rock under the cab takes), then calls this module's velocity function, which

1. books the motion just made: path length, achieved track travel, slip -> sinkage, tether;
2. re-samples soil and terrain attitude when the rover moved > 1 cm or turned > 0.02 rad;
3. adds the slope impulse and solves the track traction (:class:`.rover.TrackSolver`);
4. applies the tether tension when the budget is used up;

and pymunk's contact solver then resolves collisions with obstacles on top.
"""
from __future__ import annotations

import atexit
import math
import weakref

import numpy as np
import pymunk

from nkauto.mission.model import RockModel, SoilPatchModel, WorldModel
from nkauto.sim.world.attitude import Pose3D, footprint_attitude
from nkauto.sim.world.heightmap import Heightmap
from nkauto.sim.world.params import WorldParams
from nkauto.sim.world.rocks import add_lander, add_rocks
from nkauto.sim.world.rover import COLL_CAB, TrackSolver, build_rover
from nkauto.sim.world.sinkage import next_sinkage
from nkauto.sim.world.soil import SoilMap
from nkauto.sim.world.stuck import StuckMonitor
from nkauto.sim.world.tether import Tether

_TWO_PI = 2.0 * math.pi
_REST_V = 1e-12  # m/s, rad/s: below this a parked rover counts as at rest (1e-7 m a day)
_REST_D = 1e-13  # m, rad per step


def _wrap(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


class World:
    """Top-down rover world. See ``docs/world.md`` for the model and its limits."""

    def __init__(self, model: WorldModel, params: WorldParams | None = None):
        if not model.dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {model.dt_s}")
        if not model.gravity_m_s2 >= 0:
            raise ValueError(f"gravity_m_s2 must be >= 0, got {model.gravity_m_s2}")
        self.model = model
        self.params = p = params or WorldParams()
        self.dt = float(model.dt_s)
        r = self._rover = model.rover
        self.heightmap = Heightmap.from_model(model.terrain)
        self._soil = SoilMap(model.default_soil, model.soils)

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)  # gravity is vertical here: it enters as normal load and slope force
        space.collision_slop = 0.002
        self.space = space
        self.body, self._tracks, self._cab = build_rover(space, r, p)
        self._step_rocks, self.rock_counts = add_rocks(space, model.rocks, r, p.contact_friction)
        add_lander(space, model.lander, p.contact_friction)
        for ctype, height in self._step_rocks.items():
            # data: [height, x, y, angle, load share] - the share is reused while the rover stands still
            space.on_collision(COLL_CAB, ctype, pre_solve=self._on_cab_rock, data=[height, None, 0.0, 0.0, 0.0, 0.0])

        # constants of the hot loop
        self._ht = (r.width_m - r.track_width_m) / 2  # half the distance between track centre lines
        self._contact_len = r.length_m * p.contact_length_ratio
        self._hl = self._contact_len / 2
        self._cab_lever = r.length_m * p.cab_length_ratio / 4  # mean lever of cab friction in yaw
        self._solver = TrackSolver(r.mass_kg, self.body.moment, self._ht, p)
        self._mass = r.mass_kg
        self._g = float(model.gravity_m_s2)
        self._alpha = min(1.0, self.dt / p.load_filter_tau_s) if p.load_filter_tau_s > 0 else 1.0
        self._tu2 = p.terrain_update_m**2
        self._stuck_every = max(1, round(1.0 / self.dt))  # sample once per simulated second
        self._stuck = StuckMonitor(round(p.stuck_window_s), p.stuck_min_command_m, p.stuck_progress_ratio)

        self._tether = Tether(
            model.lander.tether_anchor_m,
            r.start_position_m,
            model.tether_budget_m,
            p.tether_decimation_m,
            p.tether_reel_back_m,
            p.tether_reel_lateral_m,
        )

        # state
        self._steps = 0
        self._cmd_l = self._cmd_r = 0.0  # commanded, clamped (m/s)
        self._factor_l = self._factor_r = 1.0
        self._surf_l = self._surf_r = 0.0  # track surface speeds used in the last solve
        self._rho_l = self._rho_r = 0.0  # filtered traction ratios
        self.track_slip = (0.0, 0.0)  # slip fractions of the last solve (telemetry)
        self.sinkage_m = 0.0
        self.cab_load_fraction = 0.0  # share of the weight on the cab (rock or belly)
        self.tether_tension_n = 0.0
        self.tipped = False
        self.odometry_m = 0.0
        self.path_length_m = 0.0
        self._achieved_m = 0.0  # achieved track travel (mean |left|, |right|)
        self._cab_rock_f = 0.0
        self._cab_lift_m = 0.0  # payload cab raised on its levers (adds to the clearance)
        self._last_rl = self._last_rr = 0.0  # traction ratios of the last solve
        self._rest_candidate = False
        self._at_rest = False
        self._fast_rest = bool(p.rest_fast_path)
        self._error: BaseException | None = None
        x, y = self.body.position
        self._px, self._py, self._pth = x, y, self.body.angle
        self._refresh(x, y, self.body.angle)
        self._callback = _c_velocity_func(self)
        if self._callback is None:
            self.body.velocity_func = self._velocity_update
        _LIVE.add(self)

    # -- commands -------------------------------------------------------------------------------
    def set_track_speeds(self, left_m_s: float, right_m_s: float) -> None:
        """Command both track speeds (m/s, + forward), clamped to +-max_speed."""
        vmax = self._rover.max_speed_m_s
        out = []
        for v in (left_m_s, right_m_s):
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"track speed must be finite, got {v}")
            out.append(max(-vmax, min(vmax, v)))
        self._cmd_l, self._cmd_r = out
        if out[0] or out[1]:
            self._at_rest = False

    def set_cab_levers(self, angle_rad: float) -> None:
        """Raise (angle > 0) or lower the payload-cab levers: the cab rises by
        ``cab_lever_m * sin(angle)`` above its clearance, which can free it from a rock."""
        self._cab_lift_m = max(0.0, self.params.cab_lever_m * math.sin(angle_rad))
        self._at_rest = False

    @property
    def cab_clearance_m(self) -> float:
        """The cab's height above the ground now (clearance plus the lever lift)."""
        return self._rover.clearance_m + self._cab_lift_m

    def set_track_factor(self, side: str, factor: float) -> None:
        """Degrade one track: ``factor`` (0..1) multiplies its effective speed (fault injection)."""
        factor = float(factor)
        if not 0.0 <= factor <= 1.0:
            raise ValueError(f"track factor must be in [0, 1], got {factor}")
        self._at_rest = False
        if side == "left":
            self._factor_l = factor
        elif side == "right":
            self._factor_r = factor
        else:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")

    def add_soil_patch(self, soil: SoilPatchModel) -> int:
        """Lay a soil patch over the others (fault injection); returns a handle for removal."""
        self._at_rest = False
        return self._soil.add(soil)

    def remove_soil_patch(self, handle: int) -> None:
        self._at_rest = False
        self._soil.remove(handle)

    def add_rock(self, rock: RockModel) -> str:
        """Add a rock at run time (fault injection, e.g. a rock under the payload cab); returns
        what it is to the rover: "obstacle", "step" (the cab can sit on it) or "low" (ignored)."""
        from nkauto.sim.world.rocks import LOW, OBSTACLE, classify
        from nkauto.sim.world.rover import (
            CAT_CAB,
            CAT_OBSTACLE,
            CAT_STEP,
            CAT_TRACK,
            COLL_STEP_ROCK,
        )

        kind = classify(rock.height_m, self._rover)
        self.rock_counts[kind] = self.rock_counts.get(kind, 0) + 1
        if kind == LOW:
            return kind
        poly = np.asarray(rock.polygon_m, dtype=np.float64)
        shape = pymunk.Poly(self.space.static_body, [(float(x), float(y)) for x, y in poly])
        shape.friction = self.params.contact_friction
        shape.elasticity = 0.0
        if kind == OBSTACLE:
            shape.filter = pymunk.ShapeFilter(categories=CAT_OBSTACLE, mask=CAT_TRACK | CAT_CAB)
        else:
            shape.filter = pymunk.ShapeFilter(categories=CAT_STEP, mask=CAT_CAB)
            ctype = max(self._step_rocks, default=COLL_STEP_ROCK - 1) + 1
            shape.collision_type = ctype
            self._step_rocks[ctype] = float(rock.height_m)
            self.space.on_collision(COLL_CAB, ctype, pre_solve=self._on_cab_rock,
                                    data=[float(rock.height_m), None, 0.0, 0.0, 0.0, 0.0])
        self.space.add(shape)
        self._at_rest = False
        return kind

    def soil_at(self, x: float, y: float) -> SoilPatchModel:
        return self._soil.at(x, y)

    # -- stepping -------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps of ``dt_s``.

        A parked rover (zero command, and the last step left it exactly at rest) is a fixed
        point of the physics: those steps only advance the clock (see ``_rest``).
        """
        space_step = self.space.step
        body = self.body
        dt = self.dt
        k = 0
        while k < n:
            if self._at_rest:
                self._rest(n - k)
                return
            space_step(dt)
            self._steps += 1
            k += 1
            if self._error is not None:
                err, self._error = self._error, None
                raise err
            if self._rest_candidate and self._fast_rest:  # ... and pymunk's contacts left it at rest too
                vx, vy = body.velocity
                self._at_rest = abs(vx) < _REST_V and abs(vy) < _REST_V and abs(body.angular_velocity) < _REST_V

    def _rest(self, n: int) -> None:
        """Advance ``n`` steps of a rover at rest: the clock, the stuck window, the load filter."""
        first = self._steps + 1
        self._steps += n
        every = self._stuck_every
        samples = self._steps // every - (first - 1) // every
        for _ in range(min(samples, self._stuck.window_len)):
            self._stuck.sample(self.odometry_m, self._achieved_m)
        decay = (1.0 - self._alpha) ** n
        self._rho_l = self._last_rl + (self._rho_l - self._last_rl) * decay
        self._rho_r = self._last_rr + (self._rho_r - self._last_rr) * decay

    @property
    def time_s(self) -> float:
        return self._steps * self.dt

    @property
    def steps(self) -> int:
        return self._steps

    # -- ground truth ---------------------------------------------------------------------------
    def pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) in the world frame; yaw wrapped to [-pi, pi)."""
        x, y = self.body.position
        return x, y, _wrap(self.body.angle)

    def pose3d(self) -> Pose3D:
        """3-D pose: x, y, yaw from pymunk; z (ground under the tracks minus sinkage), roll, pitch."""
        x, y = self.body.position
        th = self.body.angle
        a = footprint_attitude(self.heightmap, x, y, th, self._hl, self._ht)
        return Pose3D(x, y, a.z - self.sinkage_m, a.roll, a.pitch, _wrap(th))

    def velocity(self) -> tuple[float, float, float]:
        """(vx, vy, omega) in the world frame."""
        vx, vy = self.body.velocity
        return vx, vy, self.body.angular_velocity

    @property
    def track_speeds(self) -> tuple[float, float]:
        """The commanded (clamped) track speeds."""
        return self._cmd_l, self._cmd_r

    @property
    def stuck(self) -> bool:
        """Telemetry: commanded motion but almost no track progress over the last few seconds."""
        return self._stuck.stuck

    @property
    def cab_contact(self) -> bool:
        """The payload cab rests on a rock (or, sunk past its clearance, on the soil)."""
        return self.cab_load_fraction > 0.0

    @property
    def tether_laid_m(self) -> float:
        return self._tether.laid_m

    def tether_polyline(self) -> np.ndarray:
        return self._tether.polyline()

    @property
    def tether_crossings(self) -> int:
        return self._tether.crossings

    @property
    def tether_budget_exceeded(self) -> bool:
        return self._tether.budget_exceeded

    # -- physics --------------------------------------------------------------------------------
    def _on_cab_rock(self, arb: pymunk.Arbiter, space: pymunk.Space, rec: list) -> None:
        """Cab over a step rock: no rigid contact; record the share of load the rock takes."""
        arb.process_collision = False
        x, y = self.body.position
        th = self.body.angle
        lift = self._cab_lift_m
        if x == rec[1] and y == rec[2] and th == rec[3] and lift == rec[5]:
            f = rec[4]  # the rover has not moved: same overlap as last step
        else:
            p = self.params
            depth = -min(pt.distance for pt in arb.contact_point_set.points)
            fh = (rec[0] - self._rover.clearance_m - lift) / p.cab_height_ramp_m
            fd = depth / p.cab_depth_ramp_m
            f = p.cab_load_max * max(0.0, min(1.0, fh)) * max(0.0, min(1.0, fd))
            rec[1:] = x, y, th, f, lift
        if f > self._cab_rock_f:
            self._cab_rock_f = f

    def _refresh(self, x: float, y: float, th: float) -> None:
        """Re-sample terrain attitude (slope force, normal load, tip-over) and soil."""
        a = footprint_attitude(self.heightmap, x, y, th, self._hl, self._ht)
        gx, gy = a.grad_x, a.grad_y
        inv = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)  # cos of the slope angle
        g = self._g
        self._ax = -g * gx * inv  # slope acceleration g*sin(angle) downhill
        self._ay = -g * gy * inv
        self._normal = self._mass * g * inv
        lim = self._rover.tip_limit_rad
        if abs(a.roll) > lim or abs(a.pitch) > lim:
            self.tipped = True  # latched: a tipped rover stays on its side
        self._soil_now = self._soil.at(x, y)
        self._soil_version = self._soil.version
        self._cx, self._cy, self._cth = x, y, th

    def _velocity_update(self, body: pymunk.Body, gravity, damping, dt: float) -> None:
        """The velocity function through pymunk's Python API (where ``pymunk.cp`` is not there)."""
        try:
            x, y = body.position
            vx, vy = body.velocity
            body.velocity, body.angular_velocity = self._update(x, y, body.angle, vx, vy, body.angular_velocity, dt)
        except BaseException as exc:  # pymunk swallows callback errors; World.step re-raises it
            self._error = exc

    def _update(self, x: float, y: float, th: float, vx: float, vy: float, om: float,
                dt: float) -> tuple[tuple[float, float], float]:
        """One step's velocity update from the body's state: the new (vx, vy) and angular velocity."""
        p = self.params
        c = math.cos(th)
        s = math.sin(th)
        ht = self._ht

        # 1. book the motion pymunk just integrated
        dx = x - self._px
        dy = y - self._py
        dth = th - self._pth
        self._px, self._py, self._pth = x, y, th
        if dx or dy or dth:
            fwd = dx * c + dy * s
            trav_l = fwd - ht * dth
            trav_r = fwd + ht * dth
            self.path_length_m += math.sqrt(dx * dx + dy * dy)
            self._tether.update(x, y)
        else:
            trav_l = trav_r = 0.0
        slipped = 0.5 * (abs(self._surf_l * dt - trav_l) + abs(self._surf_r * dt - trav_r))
        achieved = 0.5 * (abs(trav_l) + abs(trav_r))
        self._achieved_m += achieved
        soil = self._soil_now
        z = self.sinkage_m
        if z or soil.sinkage_rate:
            z = self.sinkage_m = next_sinkage(z, soil, slipped, achieved, p.sinkage_decay_per_m)

        # 2. terrain and soil under the rover
        ddx = x - self._cx
        ddy = y - self._cy
        if (
            ddx * ddx + ddy * ddy > self._tu2
            or abs(th - self._cth) > p.terrain_update_rad
            or self._soil_version != self._soil.version
        ):
            self._refresh(x, y, th)
            soil = self._soil_now

        # 3. loads, bounds, targets; solve
        normal = self._normal
        f_cab = self._cab_rock_f
        self._cab_rock_f = 0.0
        mu_cab = p.cab_friction
        clearance = self.cab_clearance_m
        if z > clearance:  # sunk past the clearance: the belly rests on the soil
            fb = p.cab_load_max * min(1.0, (z - clearance) / p.cab_height_ramp_m)
            if fb > f_cab:
                f_cab = fb
                mu_cab = soil.traction
        self.cab_load_fraction = f_cab
        n_cab = f_cab * normal
        n_tr = normal - n_cab
        mu = soil.traction
        mu_lat = mu * p.lateral_friction_ratio
        k_sink = p.bulldoze_per_m * z
        if self.tipped:  # on its side: no drive, the body just rubs on the ground
            bl = br = 0.0
            bu = bw = mu * normal * dt
            bom = bu * self._contact_len * 0.25
        else:
            bl = br = 0.5 * mu * n_tr * dt
            cab = mu_cab * n_cab
            bu = ((p.rolling_resistance + k_sink) * n_tr + cab) * dt
            bw = ((mu_lat + k_sink) * n_tr + cab) * dt
            bom = ((mu_lat + k_sink) * n_tr * self._contact_len * 0.25 + cab * self._cab_lever) * dt

        surf_l = self._cmd_l * self._factor_l
        surf_r = self._cmd_r * self._factor_r
        s0 = soil.slip
        k = p.shear_slip_k
        rho = self._rho_l
        sl = k * rho / max(1.0 - rho, k)
        slip_l = 1.0 - (1.0 - s0) * (1.0 - (sl if sl < 1.0 else 1.0))
        rho = self._rho_r
        sl = k * rho / max(1.0 - rho, k)
        slip_r = 1.0 - (1.0 - s0) * (1.0 - (sl if sl < 1.0 else 1.0))
        self.track_slip = (slip_l, slip_r)

        # Kinetic friction of sliding tracks: sideways and scrub resistance act like dampers up to
        # their Coulomb bounds, with the slope of g(k) ~ 2k/3 (k = sideways / sliding velocity).
        v_s = 0.5 * (abs(surf_l) * slip_l + abs(surf_r) * slip_r)
        if v_s > 0.0:
            v_s = max(v_s, p.slip_velocity_floor_m_s)
            gw = v_s / bw if bw > 0.0 else 0.0
            gom = 3.0 * v_s / (bom * self._contact_len) if bom > 0.0 else 0.0
        else:
            gw = gom = 0.0

        ax = self._ax * dt
        ay = self._ay * dt
        u = vx * c + vy * s + ax * c + ay * s
        w = -vx * s + vy * c - ax * s + ay * c
        u, w, om, rl, rr = self._solver.solve(
            u, w, om, surf_l * (1.0 - slip_l), surf_r * (1.0 - slip_r), bl, br, bu, bw, bom, gw, gom
        )
        a = self._alpha
        self._rho_l += a * (rl - self._rho_l)
        self._rho_r += a * (rr - self._rho_r)
        self._last_rl = rl
        self._last_rr = rr
        self._surf_l = surf_l
        self._surf_r = surf_r

        # 4. tether tension once the budget is used up: no velocity away from the last laid point
        tether = self._tether
        excess = tether.laid_m - tether.budget_m
        if excess >= 0.0:
            ex, ey = tether.outward()
            eu = ex * c + ey * s
            ew = -ex * s + ey * c
            allowed = -p.tether_stiffness * excess / dt
            v_out = u * eu + w * ew
            if v_out > allowed:
                d = v_out - allowed
                u -= d * eu
                w -= d * ew
                self.tether_tension_n = self._mass * d / dt
            else:
                self.tether_tension_n = 0.0
        else:
            self.tether_tension_n = 0.0

        # parked: nothing commanded, nothing moved, nothing will (World.step may skip ahead)
        self._rest_candidate = (
            self._cmd_l == 0.0 and self._cmd_r == 0.0 and self._solver.unchanged
            and abs(u) < _REST_V and abs(w) < _REST_V and abs(om) < _REST_V
            and abs(dx) < _REST_D and abs(dy) < _REST_D and abs(dth) < _REST_D
        )

        # bookkeeping of the command
        self.odometry_m += 0.5 * (abs(self._cmd_l) + abs(self._cmd_r)) * dt
        if (self._steps + 1) % self._stuck_every == 0:
            self._stuck.sample(self.odometry_m, self._achieved_m)
        return (u * c - w * s, u * s + w * c), om


#: pymunk's CFFI layer (its C library and ffi), where this pymunk exposes it
_CP, _FFI = getattr(pymunk, "cp", None), getattr(pymunk, "ffi", None)

#: the worlds alive, emptied at the interpreter's exit (:func:`_release_spaces`)
_LIVE: weakref.WeakSet[World] = weakref.WeakSet()


@atexit.register
def _release_spaces() -> None:
    """Take the bodies and shapes out of every live world's space while pymunk still works.

    Why: a world still referenced at exit (a test's kept outcome) is freed in the interpreter's last
    collection, where pymunk's own iterator callbacks no longer run; if its space is freed before its
    body, the body's finaliser removes it from the freed space and the process crashes (SIGSEGV on
    exit). Emptied here, neither finaliser touches the other."""
    for world in list(_LIVE):
        space = world.space
        try:
            space.remove(*space.shapes, *[b for b in space.bodies if b is not space.static_body])
            static = space.static_body._body  # the space's own static body is in it too
            if _CP is not None and _FFI is not None and _CP.cpBodyGetSpace(static) != _FFI.NULL:
                _CP.cpSpaceRemoveBody(space._space, static)
        except Exception:  # at exit: nothing to report to, and nothing worse than before
            pass


def _c_velocity_func(world: World):
    """Install ``world``'s velocity update as a C callback through pymunk's CFFI layer
    (``pymunk.cp``, ``pymunk.ffi``) and return the callback (it must be kept alive), or None where
    pymunk does not expose that layer (then ``Body.velocity_func`` is used).

    Why: pymunk's own ``velocity_func`` finds the Python body from its C handle and builds
    ``Vec2d`` objects on every call, and each ``body.position``/``velocity`` read builds another;
    reading and writing the C body directly costs less than half of that per step (``nkauto bench
    sim``). The physics is the same: the same function at the same point of ``cpSpaceStep``."""
    cp, ffi = _CP, _FFI
    c_body = getattr(world.body, "_body", None)  # the body's cpBody pointer
    if cp is None or ffi is None or c_body is None:
        return None
    get_p, get_a = cp.cpBodyGetPosition, cp.cpBodyGetAngle
    get_v, get_w = cp.cpBodyGetVelocity, cp.cpBodyGetAngularVelocity
    set_v, set_w = cp.cpBodySetVelocity, cp.cpBodySetAngularVelocity
    # a weak reference: the callback (which the world holds) does not keep its world alive
    ref = weakref.ref(world)

    @ffi.callback("void(cpBody *, cpVect, cpFloat, cpFloat)")
    def velocity_func(body, gravity, damping, dt):
        w = ref()
        if w is None:
            return
        try:
            p = get_p(body)
            v = get_v(body)
            vel, om = w._update(p.x, p.y, get_a(body), v.x, v.y, get_w(body), dt)
            set_v(body, vel)
            set_w(body, om)
        except BaseException as exc:  # an exception must not cross the C frame; World.step re-raises it
            w._error = exc

    cp.cpBodySetVelocityUpdateFunc(c_body, velocity_func)
    return velocity_func
