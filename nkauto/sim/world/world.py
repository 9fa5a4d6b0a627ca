"""The simulated world: a top-down pymunk space with the rover, rocks, lander, soil, terrain and tether.

:class:`World` is what the rover interface drives: set track speeds, step, read ground truth.

Step order (pymunk integrates positions first, then velocities): each ``space.step`` moves the
body with last step's velocity, detects contacts (the cab-on-rock callback records how much load a
rock under the cab takes), then calls the velocity function (:mod:`.traction`: compiled by numba
where it can be, else interpreted, the same physics either way), which

1. books the motion just made: path length, achieved track travel, slip -> sinkage, tether;
2. re-samples soil and terrain attitude when the rover moved > 1 cm or turned > 0.02 rad;
3. adds the slope impulse and solves the track traction (:func:`.traction.solve_tracks`);
4. applies the tether tension when the budget is used up;

and pymunk's contact solver then resolves collisions with obstacles on top.
"""
from __future__ import annotations

import atexit
import math
import weakref
from typing import Any

import numpy as np
import pymunk

from nkauto import jit
from nkauto.mission.model import RockModel, SoilPatchModel, WorldModel
from nkauto.sim.world import traction as tr
from nkauto.sim.world.attitude import Pose3D, footprint_attitude
from nkauto.sim.world.heightmap import Heightmap
from nkauto.sim.world.params import WorldParams
from nkauto.sim.world.rocks import add_lander, add_rocks
from nkauto.sim.world.rover import COLL_CAB, build_rover, solver_constants
from nkauto.sim.world.soil import SoilMap
from nkauto.sim.world.stuck import StuckMonitor
from nkauto.sim.world.tether import Tether

_TWO_PI = 2.0 * math.pi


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
        #: steps go straight to Chipmunk's cpSpaceStep where pymunk's Space.step has no bookkeeping
        #: to do (:func:`_direct_step`); False: every step through Space.step (the same physics)
        self.direct_step = True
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
        self._mass = r.mass_kg
        self._g = float(model.gravity_m_s2)
        self._alpha = min(1.0, self.dt / p.load_filter_tau_s) if p.load_filter_tau_s > 0 else 1.0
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

        # the velocity update's state (nkauto.sim.world.traction): constants, then state
        S = [0.0] * tr.SIZE
        S[tr.HT], S[tr.CONTACT_LEN] = self._ht, self._contact_len
        S[tr.CAB_LEVER] = r.length_m * p.cab_length_ratio / 4  # mean lever of cab friction in yaw
        S[tr.ALPHA], S[tr.TU2], S[tr.TURN_UPDATE] = self._alpha, p.terrain_update_m ** 2, p.terrain_update_rad
        S[tr.STUCK_EVERY], S[tr.SINK_DECAY] = float(self._stuck_every), p.sinkage_decay_per_m
        S[tr.CAB_FRICTION], S[tr.CAB_LOAD_MAX], S[tr.CAB_HEIGHT_RAMP] = (p.cab_friction, p.cab_load_max,
                                                                           p.cab_height_ramp_m)
        S[tr.ROLLING], S[tr.LATERAL], S[tr.BULLDOZE] = (p.rolling_resistance, p.lateral_friction_ratio,
                                                         p.bulldoze_per_m)
        S[tr.SHEAR_K], S[tr.SLIP_FLOOR], S[tr.TETHER_STIFFNESS] = (p.shear_slip_k, p.slip_velocity_floor_m_s,
                                                                    p.tether_stiffness)
        S[tr.CLEARANCE], S[tr.MASS] = r.clearance_m, r.mass_kg
        (S[tr.SV_M], S[tr.SV_MI], S[tr.SV_II], S[tr.SV_KT], S[tr.SV_ITER], S[tr.SV_TOL],
         S[tr.SV_TOL2]) = solver_constants(r.mass_kg, self.body.moment, self._ht, p)
        S[tr.T_BUDGET] = float(model.tether_budget_m)
        S[tr.T_DEC2] = float(p.tether_decimation_m) ** 2
        S[tr.T_REEL_BACK], S[tr.T_REEL_LAT] = float(p.tether_reel_back_m), float(p.tether_reel_lateral_m)
        S[tr.FACTOR_L] = S[tr.FACTOR_R] = 1.0
        x, y = self.body.position
        S[tr.PX], S[tr.PY], S[tr.PTH] = x, y, self.body.angle
        self._S: list[float] | np.ndarray = S
        self._steps = 0
        self._pose3d = (-1, Pose3D(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # (at step, pose3d()): none yet
        self._at_rest = False
        self._fast_rest = bool(p.rest_fast_path)
        self._error: BaseException | None = None
        self._mirror_tether()
        self._refresh(x, y, self.body.angle)
        self._row: int | None = None
        self._H: Any = None   # the update's hooks (traction.hook): [callable], or a C pointer when compiled
        self._callback = self._install()
        _LIVE.add(self)

    def _install(self) -> Any:
        """Install the velocity update (:mod:`.traction`): numba's C function where the compiled
        kernels run (the state as float64 arrays, the world registered), else the interpreted
        update through pymunk's CFFI layer, else through ``Body.velocity_func``. Returns what must
        be kept alive."""
        hook = _hook_for(self)
        cp, ffi, c_body = _CP, _FFI, getattr(self.body, "_body", None)
        func = tr.compiled_velocity_func() if jit.enabled() and cp is not None and c_body is not None else None
        if func is not None and cp is not None and ffi is not None:
            c_hook = ffi.callback("void(int64_t, double, double, double)", hook)
            S = np.array(self._S, np.float64)
            H = np.array([int(ffi.cast("intptr_t", c_hook))], np.int64)
            row = tr.register(int(ffi.cast("uintptr_t", c_body)), S, H)
            if row is not None:
                self._S, self._H, self._row = S, H, row
                weakref.finalize(self, tr.release, row)
                cp.cpBodySetVelocityUpdateFunc(c_body, ffi.cast("cpBodyVelocityFunc", func.address))
                return (func, c_hook)
        self._H = [hook]
        callback = _c_velocity_func(self)
        if callback is None:
            self.body.velocity_func = self._velocity_update
        return callback

    @property
    def compiled(self) -> bool:
        """Whether numba's C velocity function steps this world (else the interpreted update)."""
        return self._row is not None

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
        self._S[tr.CMD_L], self._S[tr.CMD_R] = out
        if out[0] or out[1]:
            self._at_rest = False

    def set_cab_levers(self, angle_rad: float) -> None:
        """Raise (angle > 0) or lower the payload-cab levers: the cab rises by
        ``cab_lever_m * sin(angle)`` above its clearance, which can free it from a rock."""
        self._S[tr.CAB_LIFT] = max(0.0, self.params.cab_lever_m * math.sin(angle_rad))
        self._at_rest = False

    @property
    def cab_clearance_m(self) -> float:
        """The cab's height above the ground now (clearance plus the lever lift)."""
        return self._rover.clearance_m + float(self._S[tr.CAB_LIFT])

    def set_track_factor(self, side: str, factor: float) -> None:
        """Degrade one track: ``factor`` (0..1) multiplies its effective speed (fault injection)."""
        factor = float(factor)
        if not 0.0 <= factor <= 1.0:
            raise ValueError(f"track factor must be in [0, 1], got {factor}")
        self._at_rest = False
        if side == "left":
            self._S[tr.FACTOR_L] = factor
        elif side == "right":
            self._S[tr.FACTOR_R] = factor
        else:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")

    def add_soil_patch(self, soil: SoilPatchModel) -> int:
        """Lay a soil patch over the others (fault injection); returns a handle for removal."""
        self._at_rest = False
        self._S[tr.SOIL_DIRTY] = 1.0  # the next step re-samples the soil
        return self._soil.add(soil)

    def remove_soil_patch(self, handle: int) -> None:
        self._at_rest = False
        self._soil.remove(handle)
        self._S[tr.SOIL_DIRTY] = 1.0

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
        space = self.space
        direct = _direct_step(space) if self.direct_step else None
        if direct is None:
            self._step(type(space).step, space, n)
            return
        space._locked = True   # as in pymunk's Space.step: an add or remove now is deferred (and refused below)
        try:
            self._step(direct[0], direct[1], n)
        finally:
            space._locked = False
        if _pending(space):
            raise RuntimeError("World.step: the pymunk space was changed during a step (add or remove it between "
                               "steps)")

    def _step(self, step: Any, space: Any, n: int) -> None:
        """:meth:`step`'s loop, a step being ``step(space, dt)`` (pymunk's or Chipmunk's)."""
        body = self.body
        dt = self.dt
        k = 0
        while k < n:
            if self._at_rest:
                self._rest(n - k)
                return
            step(space, dt)
            self._steps += 1
            k += 1
            if self._error is not None:
                err, self._error = self._error, None
                raise err
            if self._S[tr.REST_CAND] and self._fast_rest:  # ... and pymunk's contacts left it at rest too
                vx, vy = body.velocity
                rest = tr.REST_V
                self._at_rest = abs(vx) < rest and abs(vy) < rest and abs(body.angular_velocity) < rest

    def _rest(self, n: int) -> None:
        """Advance ``n`` steps of a rover at rest: the clock, the stuck window, the load filter."""
        S = self._S
        first = self._steps + 1
        self._steps += n
        S[tr.STEPS] += n
        every = self._stuck_every
        samples = self._steps // every - (first - 1) // every
        for _ in range(min(samples, self._stuck.window_len)):
            self._stuck.sample(self.odometry_m, float(S[tr.ACHIEVED]))
        decay = (1.0 - self._alpha) ** n
        S[tr.RHO_L] = S[tr.LAST_RL] + (S[tr.RHO_L] - S[tr.LAST_RL]) * decay
        S[tr.RHO_R] = S[tr.LAST_RR] + (S[tr.RHO_R] - S[tr.LAST_RR]) * decay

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
        """3-D pose: x, y, yaw from pymunk; z (ground under the tracks minus sinkage), roll, pitch.
        Worked out once per step (the inclinometer, the interlock and the ground truth all ask)."""
        if self._pose3d[0] == self._steps:
            return self._pose3d[1]
        x, y = self.body.position
        th = self.body.angle
        a = footprint_attitude(self.heightmap, x, y, th, self._hl, self._ht)
        pose = Pose3D(x, y, a.z - self.sinkage_m, a.roll, a.pitch, _wrap(th))
        self._pose3d = (self._steps, pose)
        return pose

    def velocity(self) -> tuple[float, float, float]:
        """(vx, vy, omega) in the world frame."""
        vx, vy = self.body.velocity
        return vx, vy, self.body.angular_velocity

    @property
    def track_speeds(self) -> tuple[float, float]:
        """The commanded (clamped) track speeds."""
        return float(self._S[tr.CMD_L]), float(self._S[tr.CMD_R])

    # -- the velocity update's state, as telemetry ---------------------------------------------
    @property
    def track_slip(self) -> tuple[float, float]:
        """Slip fractions of the last solve."""
        return float(self._S[tr.SLIP_L]), float(self._S[tr.SLIP_R])

    @property
    def sinkage_m(self) -> float:
        return float(self._S[tr.SINK])

    @property
    def cab_load_fraction(self) -> float:
        """Share of the weight on the cab (rock or belly)."""
        return float(self._S[tr.CAB_LOAD])

    @property
    def tether_tension_n(self) -> float:
        return float(self._S[tr.TENSION])

    @property
    def tipped(self) -> bool:
        """The rover lies on its side (latched)."""
        return bool(self._S[tr.TIPPED])

    @property
    def odometry_m(self) -> float:
        """Commanded track travel (mean |left|, |right|), reversing included."""
        return float(self._S[tr.ODO])

    @property
    def path_length_m(self) -> float:
        """Ground path of the footprint centre."""
        return float(self._S[tr.PATH])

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
        return float(self._S[tr.T_LAID])

    def tether_polyline(self) -> np.ndarray:
        line = self._tether.polyline()
        line[-1] = (self._S[tr.T_RX], self._S[tr.T_RY])  # the rover (the update keeps it between hooks)
        return line

    @property
    def tether_crossings(self) -> int:
        return self._tether.crossings

    @property
    def tether_budget_exceeded(self) -> bool:
        return self.tether_laid_m >= self._tether.budget_m

    # -- physics --------------------------------------------------------------------------------
    def _on_cab_rock(self, arb: pymunk.Arbiter, space: pymunk.Space, rec: list) -> None:
        """Cab over a step rock: no rigid contact; record the share of load the rock takes."""
        arb.process_collision = False
        x, y = self.body.position
        th = self.body.angle
        S = self._S
        lift = float(S[tr.CAB_LIFT])
        if x == rec[1] and y == rec[2] and th == rec[3] and lift == rec[5]:
            f = rec[4]  # the rover has not moved: same overlap as last step
        else:
            p = self.params
            depth = -min(pt.distance for pt in arb.contact_point_set.points)
            fh = (rec[0] - self._rover.clearance_m - lift) / p.cab_height_ramp_m
            fd = depth / p.cab_depth_ramp_m
            f = p.cab_load_max * max(0.0, min(1.0, fh)) * max(0.0, min(1.0, fd))
            rec[1:] = x, y, th, f, lift
        if f > S[tr.CAB_ROCK_F]:
            S[tr.CAB_ROCK_F] = f

    def _refresh(self, x: float, y: float, th: float) -> None:
        """Re-sample terrain attitude (slope force, normal load, tip-over) and soil (the velocity
        update's ``HOOK_REFRESH``)."""
        S = self._S
        a = footprint_attitude(self.heightmap, x, y, th, self._hl, self._ht)
        gx, gy = a.grad_x, a.grad_y
        inv = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)  # cos of the slope angle
        g = self._g
        S[tr.AX] = -g * gx * inv  # slope acceleration g*sin(angle) downhill
        S[tr.AY] = -g * gy * inv
        S[tr.NORMAL] = self._mass * g * inv
        lim = self._rover.tip_limit_rad
        if abs(a.roll) > lim or abs(a.pitch) > lim:
            S[tr.TIPPED] = 1.0  # latched: a tipped rover stays on its side
        soil = self._soil.at(x, y)
        S[tr.TRACTION], S[tr.SLIP] = soil.traction, soil.slip
        S[tr.SINK_RATE], S[tr.SINK_MAX] = soil.sinkage_rate, soil.max_sinkage_m
        S[tr.SOIL_DIRTY] = 0.0
        S[tr.CX], S[tr.CY], S[tr.CTH] = x, y, th

    def _mirror_tether(self) -> None:
        """Copy what the velocity update keeps of the tether into its state."""
        S = self._S
        (S[tr.T_LX], S[tr.T_LY], S[tr.T_PX], S[tr.T_PY], S[tr.T_SEG], S[tr.T_N], S[tr.T_FIXED], S[tr.T_LAID],
         S[tr.T_RX], S[tr.T_RY]) = self._tether.mirror()

    def _on_hook(self, event: int, a: float, b: float, c: float) -> None:
        """What the velocity update asks of the world (:mod:`.traction`'s ``HOOK_*``)."""
        if event == tr.HOOK_REFRESH:
            self._refresh(a, b, c)
        elif event == tr.HOOK_TETHER:
            self._tether.update(a, b)
            self._mirror_tether()
        elif event == tr.HOOK_STUCK:
            self._stuck.sample(self.odometry_m, float(self._S[tr.ACHIEVED]))

    def _velocity_update(self, body: pymunk.Body, gravity, damping, dt: float) -> None:
        """The velocity function through pymunk's Python API (where ``pymunk.cp`` is not there)."""
        try:
            x, y = body.position
            vx, vy = body.velocity
            vx, vy, om = tr.velocity_update(self._S, self._H, x, y, body.angle, vx, vy, body.angular_velocity, dt)
            body.velocity, body.angular_velocity = (vx, vy), om
        except BaseException as exc:  # pymunk swallows callback errors; World.step re-raises it
            self._error = exc


def _pending(space: pymunk.Space) -> bool:
    """Whether pymunk's Space.step has bookkeeping to do around the C step: bodies added since the
    last step (their mass is checked), objects added or removed during a step, post-step callbacks."""
    return bool(getattr(space, "_bodies_to_check", True) or getattr(space, "_add_later", True)
                or getattr(space, "_remove_later", True) or getattr(space, "_post_step_callbacks", True))


def _direct_step(space: pymunk.Space) -> tuple[Any, Any] | None:
    """(Chipmunk's cpSpaceStep, the space's C pointer) when a step can go straight to C: pymunk's
    Space.step only wraps it in bookkeeping (:func:`_pending`), which costs more than the physics
    of our small space (2.6x the C call alone); the same physics either way. None where there is
    bookkeeping to do, the space is threaded, or this pymunk has no ``pymunk.cp`` (Space.step then)."""
    raw = getattr(space, "_space", None)
    if _CP is None or raw is None or space.threaded or _pending(space):
        return None
    return _CP.cpSpaceStep, raw


def _hook_for(world: World):
    """The velocity update's hook for ``world``: a weak reference (the world holds the hook), and
    no exception out (it may be called from C); World.step re-raises what it caught."""
    ref = weakref.ref(world)

    def hook(event: int, a: float, b: float, c: float) -> None:
        w = ref()
        if w is None:
            return
        try:
            w._on_hook(event, a, b, c)
        except BaseException as exc:
            w._error = exc

    return hook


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
    update = tr.velocity_update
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
            vx, vy, om = update(w._S, w._H, p.x, p.y, get_a(body), v.x, v.y, get_w(body), dt)
            set_v(body, (vx, vy))
            set_w(body, om)
        except BaseException as exc:  # an exception must not cross the C frame; World.step re-raises it
            w._error = exc

    cp.cpBodySetVelocityUpdateFunc(c_body, velocity_func)
    return velocity_func
