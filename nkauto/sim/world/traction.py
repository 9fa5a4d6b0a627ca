"""The world's per-step velocity update (the traction model), one source for two ways of running it.

:func:`velocity_update` is what pymunk calls once per step through the rover body's velocity
function (see :mod:`.world` for the step order). It reads and writes only plain floats: the
world's state vector ``S`` (a list in Python, a float64 array when compiled; the indices below)
and the body's position and velocity. What it cannot do with floats (re-sample the terrain and
the soil, lay or reel in the tether, sample the stuck monitor) it asks of the world through
``hook(H, event, a, b, c)``, a few times a second of driving at most.

It runs either way:

- **interpreted**, from a CFFI callback that reads the body through ``pymunk.cp`` (or from
  ``Body.velocity_func`` where pymunk has no ``cp``): the world's state is a Python list;
- **compiled** by numba into a C velocity function (:func:`compiled_velocity_func`) that reads
  the body's ``cpBody`` fields in place and finds the world's state through a registry of
  worlds (:data:`_REGISTRY`): no Python runs in a step but the hooks. Why: a Python velocity
  function costs at least 1.1 us a step against 0.71 us for the whole pymunk step, and the
  traction model's Python ~6 us more (``nkauto bench sim``, docs/world.md).

Both run the same operations in the same order on the same doubles, so they give the same
trajectory, bit for bit (the tests step both through rocks, sand and the tether budget).

**Sinkage** (:func:`next_sinkage`): in soil with ``sinkage_rate > 0`` the tracks dig in by
``sinkage_rate`` metres per metre of *slipped* track travel (track surface travel minus ground
travel), up to the soil's ``max_sinkage_m``. Elsewhere (or above that soil's maximum) the rover
climbs out slowly, losing ``decay_per_m`` of sinkage per metre of ground travel. The update turns
sinkage into motion resistance (bulldozing) and, beyond the cab clearance, into belly contact.
"""
from __future__ import annotations

import math
from typing import Any

# -- the state vector S: constants (set once), then state -------------------------------------
_names = (
    # geometry and parameters
    "HT", "CONTACT_LEN", "CAB_LEVER", "ALPHA", "TU2", "TURN_UPDATE", "STUCK_EVERY", "SINK_DECAY",
    "CAB_FRICTION", "CAB_LOAD_MAX", "CAB_HEIGHT_RAMP", "ROLLING", "LATERAL", "BULLDOZE", "SHEAR_K",
    "SLIP_FLOOR", "TETHER_STIFFNESS", "CLEARANCE", "MASS",
    # the track solver's constants (:func:`solve_tracks`)
    "SV_M", "SV_MI", "SV_II", "SV_KT", "SV_ITER", "SV_TOL", "SV_TOL2",
    # the tether's constants
    "T_BUDGET", "T_DEC2", "T_REEL_BACK", "T_REEL_LAT",
    # commands
    "CMD_L", "CMD_R", "FACTOR_L", "FACTOR_R", "CAB_LIFT",
    # state of the update
    "STEPS", "PX", "PY", "PTH", "SURF_L", "SURF_R", "RHO_L", "RHO_R", "LAST_RL", "LAST_RR",
    "SLIP_L", "SLIP_R", "SINK", "CAB_LOAD", "CAB_ROCK_F", "TENSION", "TIPPED", "ODO", "PATH",
    "ACHIEVED", "REST_CAND",
    # terrain and soil under the rover (written by the world's refresh hook)
    "CX", "CY", "CTH", "SOIL_DIRTY", "AX", "AY", "NORMAL", "TRACTION", "SLIP", "SINK_RATE", "SINK_MAX",
    # the solver's warm start (resistance, scrub, left, right) and whether it changed
    "LAM0", "LAM2", "LAM3", "LAM4", "UNCHANGED",
    # the tether as the update needs it (mirrored by the world's tether hook): P[-1], P[-2], the
    # last fixed segment's length, the number of points, the fixed length, the laid length, the rover
    "T_LX", "T_LY", "T_PX", "T_PY", "T_SEG", "T_N", "T_FIXED", "T_LAID", "T_RX", "T_RY",
)
SIZE = len(_names)
(HT, CONTACT_LEN, CAB_LEVER, ALPHA, TU2, TURN_UPDATE, STUCK_EVERY, SINK_DECAY,
 CAB_FRICTION, CAB_LOAD_MAX, CAB_HEIGHT_RAMP, ROLLING, LATERAL, BULLDOZE, SHEAR_K,
 SLIP_FLOOR, TETHER_STIFFNESS, CLEARANCE, MASS,
 SV_M, SV_MI, SV_II, SV_KT, SV_ITER, SV_TOL, SV_TOL2,
 T_BUDGET, T_DEC2, T_REEL_BACK, T_REEL_LAT,
 CMD_L, CMD_R, FACTOR_L, FACTOR_R, CAB_LIFT,
 STEPS, PX, PY, PTH, SURF_L, SURF_R, RHO_L, RHO_R, LAST_RL, LAST_RR,
 SLIP_L, SLIP_R, SINK, CAB_LOAD, CAB_ROCK_F, TENSION, TIPPED, ODO, PATH,
 ACHIEVED, REST_CAND,
 CX, CY, CTH, SOIL_DIRTY, AX, AY, NORMAL, TRACTION, SLIP, SINK_RATE, SINK_MAX,
 LAM0, LAM2, LAM3, LAM4, UNCHANGED,
 T_LX, T_LY, T_PX, T_PY, T_SEG, T_N, T_FIXED, T_LAID, T_RX, T_RY) = range(SIZE)

#: what the update asks of the world (``hook``'s ``event``)
HOOK_REFRESH = 1   # (x, y, yaw): re-sample terrain attitude and soil under the rover
HOOK_TETHER = 2    # (x, y): the tether pays out or reels in here
HOOK_STUCK = 3     # (): one sample of the stuck monitor

REST_V = 1e-12  # m/s, rad/s: below this a parked rover counts as at rest (1e-7 m a day)
REST_D = 1e-13  # m, rad per step


def hook(H: Any, event: int, a: float, b: float, c: float) -> None:
    """Ask the world (``H[0]``, a Python callable here; a C function pointer when compiled)."""
    H[0](event, a, b, c)


def next_sinkage(z: float, rate: float, max_sinkage_m: float, slipped_m: float, travelled_m: float,
                 decay_per_m: float) -> float:
    """Sinkage after one step with ``slipped_m`` of slip and ``travelled_m`` of ground travel in
    a soil of ``rate`` and ``max_sinkage_m`` (the module docstring)."""
    zmax = max_sinkage_m if rate > 0.0 else 0.0
    if z < zmax:
        z += rate * slipped_m
        return zmax if z > zmax else z
    if z > zmax:
        z -= decay_per_m * travelled_m
        return zmax if z < zmax else z
    return z


def reel_in_due(lx: float, ly: float, px: float, py: float, seg: float, reel_back: float,
                reel_lateral: float, x: float, y: float) -> bool:
    """Whether a rover at (x, y) is back on the tether's last fixed segment P[-2] -> P[-1]
    (``seg`` long), behind its end: the reel takes P[-1] in."""
    ux, uy = (lx - px) / seg, (ly - py) / seg
    rx, ry = x - px, y - py
    along = rx * ux + ry * uy
    return along <= seg - reel_back and abs(rx * uy - ry * ux) <= reel_lateral and along >= -reel_lateral


def tether_due(S: Any, x: float, y: float) -> bool:
    """Whether the tether (as mirrored in ``S``) reels in or pays out for a rover at (x, y)."""
    if S[T_N] >= 2.0 and S[T_SEG] > 0.0 and reel_in_due(S[T_LX], S[T_LY], S[T_PX], S[T_PY], S[T_SEG],
                                                         S[T_REEL_BACK], S[T_REEL_LAT], x, y):
        return True
    dx = x - S[T_LX]
    dy = y - S[T_LY]
    return dx * dx + dy * dy >= S[T_DEC2]


def outward(rx: float, ry: float, lx: float, ly: float, px: float, py: float, n: float,
            seg: float) -> tuple[float, float]:
    """Unit vector from the tether's last fixed point (lx, ly) towards the rover (rx, ry), the
    pay-out direction; along the last fixed segment (from P[-2] = (px, py), ``seg`` long) when
    the rover stands on that point."""
    dx = rx - lx
    dy = ry - ly
    d = math.sqrt(dx * dx + dy * dy)   # (not math.hypot: CPython's rounds differently from the C library's)
    if d > 1e-9:
        return dx / d, dy / d
    if n >= 2 and seg > 0.0:
        return (lx - px) / seg, (ly - py) / seg
    return 0.0, 0.0


def solve_tracks(S: Any, u: float, w: float, om: float, tl: float, tr: float, bl: float, br: float,
                 bu: float, bw: float, bom: float, gw: float, gom: float) -> tuple[float, float, float, float, float]:
    """Bounded-impulse solve of the track, resistance, skid and scrub constraints: the new
    (u, w, om) and the traction ratios (rho_left, rho_right) used.

    ``tl``/``tr``: target track speeds (m/s); ``bl``/``br``: track impulse bounds; ``bu``,
    ``bw``, ``bom``: bounds of the resistance, lateral and scrub impulses (all N*s for one step).
    ``gw``/``gom``: compliance of the lateral and scrub rows (velocity per unit impulse; 0 =
    rigid Coulomb). A sliding track has kinetic friction whose direction follows its sliding
    velocity, so below saturation its sideways resistance grows with the sideways velocity
    like a damper instead of sticking; the update sets the compliance from the slip velocity.
    Warm-started from last step's impulses (``S[LAM*]``); ``S[UNCHANGED]`` says whether they
    are the same as last step's (a fixed point)."""
    m = S[SV_M]
    mi = S[SV_MI]
    ii = S[SV_II]
    ht = S[HT]
    kt = S[SV_KT]
    # lateral skid is decoupled from the rest (contacts at x = 0): solve it exactly
    lw = -m * w / (1.0 + m * gw)
    if lw > bw:
        lw = bw
    elif lw < -bw:
        lw = -bw
    w += lw * mi
    # warm start with last step's impulses, clamped to this step's bounds
    p0, p2, p3, p4 = S[LAM0], S[LAM2], S[LAM3], S[LAM4]
    l0 = bu if p0 > bu else (-bu if p0 < -bu else p0)
    l2 = bom if p2 > bom else (-bom if p2 < -bom else p2)
    l3 = bl if p3 > bl else (-bl if p3 < -bl else p3)
    l4 = br if p4 > br else (-br if p4 < -br else p4)
    u += (l0 + l3 + l4) * mi
    om += (l2 + ht * (l4 - l3)) * ii
    tol = S[SV_TOL]
    tol2 = S[SV_TOL2]
    k2 = 1.0 / (ii + gom)
    for _ in range(int(S[SV_ITER])):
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
    S[UNCHANGED] = 1.0 if (l0 == p0 and l2 == p2 and l3 == p3 and l4 == p4) else 0.0
    S[LAM0], S[LAM2], S[LAM3], S[LAM4] = l0, l2, l3, l4
    rl = abs(l3) / bl if bl > 0.0 else 1.0
    rr = abs(l4) / br if br > 0.0 else 1.0
    return u, w, om, rl, rr


def velocity_update(S: Any, H: Any, x: float, y: float, th: float, vx: float, vy: float, om: float,
                    dt: float) -> tuple[float, float, float]:
    """One step's velocity update from the body's state: the new (vx, vy, omega), world frame."""
    c = math.cos(th)
    s = math.sin(th)
    ht = S[HT]
    k = S[STEPS]

    # 1. book the motion pymunk just integrated
    dx = x - S[PX]
    dy = y - S[PY]
    dth = th - S[PTH]
    S[PX], S[PY], S[PTH] = x, y, th
    if dx != 0.0 or dy != 0.0 or dth != 0.0:
        fwd = dx * c + dy * s
        trav_l = fwd - ht * dth
        trav_r = fwd + ht * dth
        S[PATH] += math.sqrt(dx * dx + dy * dy)
        if tether_due(S, x, y):
            hook(H, HOOK_TETHER, x, y, 0.0)
        else:   # only the live segment changes (Tether.update, without a point laid or taken in)
            S[T_RX], S[T_RY] = x, y
            ex = x - S[T_LX]
            ey = y - S[T_LY]
            S[T_LAID] = S[T_FIXED] + math.sqrt(ex * ex + ey * ey)
    else:
        trav_l = trav_r = 0.0
    slipped = 0.5 * (abs(S[SURF_L] * dt - trav_l) + abs(S[SURF_R] * dt - trav_r))
    achieved = 0.5 * (abs(trav_l) + abs(trav_r))
    S[ACHIEVED] += achieved
    z = S[SINK]
    if z != 0.0 or S[SINK_RATE] != 0.0:
        z = next_sinkage(z, S[SINK_RATE], S[SINK_MAX], slipped, achieved, S[SINK_DECAY])
        S[SINK] = z

    # 2. terrain and soil under the rover
    ddx = x - S[CX]
    ddy = y - S[CY]
    if ddx * ddx + ddy * ddy > S[TU2] or abs(th - S[CTH]) > S[TURN_UPDATE] or S[SOIL_DIRTY] != 0.0:
        hook(H, HOOK_REFRESH, x, y, th)

    # 3. loads, bounds, targets; solve
    normal = S[NORMAL]
    f_cab = S[CAB_ROCK_F]
    S[CAB_ROCK_F] = 0.0
    mu_cab = S[CAB_FRICTION]
    clearance = S[CLEARANCE] + S[CAB_LIFT]
    mu = S[TRACTION]
    if z > clearance:  # sunk past the clearance: the belly rests on the soil
        fb = S[CAB_LOAD_MAX] * min(1.0, (z - clearance) / S[CAB_HEIGHT_RAMP])
        if fb > f_cab:
            f_cab = fb
            mu_cab = mu
    S[CAB_LOAD] = f_cab
    n_cab = f_cab * normal
    n_tr = normal - n_cab
    mu_lat = mu * S[LATERAL]
    k_sink = S[BULLDOZE] * z
    contact_len = S[CONTACT_LEN]
    if S[TIPPED] != 0.0:  # on its side: no drive, the body just rubs on the ground
        bl = br = 0.0
        bu = bw = mu * normal * dt
        bom = bu * contact_len * 0.25
    else:
        bl = br = 0.5 * mu * n_tr * dt
        cab = mu_cab * n_cab
        bu = ((S[ROLLING] + k_sink) * n_tr + cab) * dt
        bw = ((mu_lat + k_sink) * n_tr + cab) * dt
        bom = ((mu_lat + k_sink) * n_tr * contact_len * 0.25 + cab * S[CAB_LEVER]) * dt

    surf_l = S[CMD_L] * S[FACTOR_L]
    surf_r = S[CMD_R] * S[FACTOR_R]
    s0 = S[SLIP]
    kk = S[SHEAR_K]
    rho = S[RHO_L]
    sl = kk * rho / max(1.0 - rho, kk)
    slip_l = 1.0 - (1.0 - s0) * (1.0 - (sl if sl < 1.0 else 1.0))
    rho = S[RHO_R]
    sl = kk * rho / max(1.0 - rho, kk)
    slip_r = 1.0 - (1.0 - s0) * (1.0 - (sl if sl < 1.0 else 1.0))
    S[SLIP_L], S[SLIP_R] = slip_l, slip_r

    # Kinetic friction of sliding tracks: sideways and scrub resistance act like dampers up to
    # their Coulomb bounds, with the slope of g(k) ~ 2k/3 (k = sideways / sliding velocity).
    v_s = 0.5 * (abs(surf_l) * slip_l + abs(surf_r) * slip_r)
    if v_s > 0.0:
        v_s = max(v_s, S[SLIP_FLOOR])
        gw = v_s / bw if bw > 0.0 else 0.0
        gom = 3.0 * v_s / (bom * contact_len) if bom > 0.0 else 0.0
    else:
        gw = gom = 0.0

    ax = S[AX] * dt
    ay = S[AY] * dt
    u = vx * c + vy * s + ax * c + ay * s
    w = -vx * s + vy * c - ax * s + ay * c
    u, w, om, rl, rr = solve_tracks(S, u, w, om, surf_l * (1.0 - slip_l), surf_r * (1.0 - slip_r),
                                    bl, br, bu, bw, bom, gw, gom)
    a = S[ALPHA]
    S[RHO_L] += a * (rl - S[RHO_L])
    S[RHO_R] += a * (rr - S[RHO_R])
    S[LAST_RL], S[LAST_RR] = rl, rr
    S[SURF_L], S[SURF_R] = surf_l, surf_r

    # 4. tether tension once the budget is used up: no velocity away from the last laid point
    excess = S[T_LAID] - S[T_BUDGET]
    if excess >= 0.0:
        ex, ey = outward(S[T_RX], S[T_RY], S[T_LX], S[T_LY], S[T_PX], S[T_PY], S[T_N], S[T_SEG])
        eu = ex * c + ey * s
        ew = -ex * s + ey * c
        allowed = -S[TETHER_STIFFNESS] * excess / dt
        v_out = u * eu + w * ew
        if v_out > allowed:
            d = v_out - allowed
            u -= d * eu
            w -= d * ew
            S[TENSION] = S[MASS] * d / dt
        else:
            S[TENSION] = 0.0
    else:
        S[TENSION] = 0.0

    # parked: nothing commanded, nothing moved, nothing will (World.step may skip ahead)
    rest = (S[CMD_L] == 0.0 and S[CMD_R] == 0.0 and S[UNCHANGED] != 0.0
            and abs(u) < REST_V and abs(w) < REST_V and abs(om) < REST_V
            and abs(dx) < REST_D and abs(dy) < REST_D and abs(dth) < REST_D)
    S[REST_CAND] = 1.0 if rest else 0.0

    # bookkeeping of the command
    S[ODO] += 0.5 * (abs(S[CMD_L]) + abs(S[CMD_R])) * dt
    if (k + 1.0) % S[STUCK_EVERY] == 0.0:
        hook(H, HOOK_STUCK, 0.0, 0.0, 0.0)
    S[STEPS] = k + 1.0
    return u * c - w * s, u * s + w * c, om


# -- compiled: numba's C velocity function ------------------------------------------------------
#: rows of the registry of worlds that the compiled velocity function finds its state in: row 0
#: holds the cpBody's field offsets (in doubles: position, velocity, angle, angular velocity),
#: each other row a world's (cpBody address, S address, H address, 1), all zero when free
REGISTRY_ROWS = 1024
_REGISTRY_SYMBOL = "nkauto_world_registry"
_built: dict[str, Any] = {}   # "func": the C velocity function, or "error": why there is none
# what the compiled functions below call: numba's carray and dtypes, and the intrinsics (_build sets them)
_carray: Any = None
_int64: Any = None
_float64: Any = None
_registry_address: Any = None
_address_of: Any = None
_pointer_at: Any = None


def compiled_velocity_func() -> Any:
    """numba's C velocity function, built (or loaded from numba's cache) on first use; None where
    it cannot be had (no numba, no ``pymunk.cp``, an unknown ABI: then :func:`why_not_compiled`)."""
    if "func" not in _built and "error" not in _built:
        try:
            _built["func"] = _build()
        except Exception as exc:  # any failure leaves the interpreted update, which is the same physics
            _built["error"] = f"{type(exc).__name__}: {exc}"
    return _built.get("func")


def why_not_compiled() -> str | None:
    """Why :func:`compiled_velocity_func` gave None (None when it has not, or did not)."""
    return _built.get("error")


def register(body_address: int, S: Any, H: Any) -> int | None:
    """Give a world's body its row of the registry (its state ``S`` and hooks ``H``, numpy arrays
    kept alive by the world); None when the registry is full (then the world runs interpreted)."""
    reg = _built["registry"]
    free = next((k for k in range(1, REGISTRY_ROWS) if reg[k, 0] == 0), None)
    if free is not None:
        reg[free] = (body_address, S.ctypes.data, H.ctypes.data, 1)
    return free


def release(row: int) -> None:
    """Free a world's row (its body is gone, or runs interpreted from now on)."""
    _built["registry"][row] = 0


def _c_velocity(body, gx, gy, damping, dt):   # pragma: no cover - compiled by numba, run from C
    """The C velocity function: the world's row of the registry, the body's fields in place."""
    reg = _carray(_registry_address(), (REGISTRY_ROWS, 4), _int64)
    b = _address_of(body)
    for k in range(1, REGISTRY_ROWS):
        if reg[k, 0] == b:
            S = _carray(_pointer_at(reg[k, 1]), (SIZE,), _float64)
            H = _carray(_pointer_at(reg[k, 2]), (1,), _int64)
            p, v, a, w = reg[0, 0], reg[0, 1], reg[0, 2], reg[0, 3]
            B = _carray(body, (max(p + 2, v + 2, a + 1, w + 1),), _float64)
            vx, vy, om = velocity_update(S, H, B[p], B[p + 1], B[a], B[v], B[v + 1], B[w], dt)
            B[v] = vx
            B[v + 1] = vy
            B[w] = om
            return


def _c_probe(body, gx, gy, damping, dt):   # pragma: no cover - compiled by numba, run from C
    """Checks the calling convention and the offsets: velocity (gx + dt, gy + damping), omega dt."""
    reg = _carray(_registry_address(), (REGISTRY_ROWS, 4), _int64)
    v, w = reg[0, 1], reg[0, 3]
    B = _carray(body, (max(v + 2, w + 1),), _float64)
    B[v] = gx + dt
    B[v + 1] = gy + damping
    B[w] = dt


def _body_offsets(cp: Any, ffi: Any) -> tuple[int, int, int, int]:
    """Where a cpBody keeps its position, velocity, angle and angular velocity (index in doubles),
    found by setting distinct values through Chipmunk's own setters and reading them back."""
    import pymunk

    body = pymunk.Body(1.0, 1.0)
    c = body._body
    marks = {"p": (1234.5678125, -8765.4321875), "v": (0.123456789012, -0.98765432101),
             "a": (0.4242424242421,), "w": (-0.3141592653521,)}
    cp.cpBodySetPosition(c, marks["p"])
    cp.cpBodySetVelocity(c, marks["v"])
    cp.cpBodySetAngle(c, marks["a"][0])
    cp.cpBodySetAngularVelocity(c, marks["w"][0])
    mem = ffi.cast("double *", c)
    words = [mem[i] for i in range(24)]
    found = {}
    for name, values in marks.items():
        found[name] = [i for i in range(len(words) - len(values) + 1) if tuple(words[i:i + len(values)]) == values]
    # the position is in the body's transform too: the one just before the velocity (Chipmunk's p, v)
    p = [i for i in found["p"] if found["v"] == [i + 2]]
    if len(p) != 1 or len(found["a"]) != 1 or len(found["w"]) != 1:
        raise RuntimeError("cpBody's fields not found where expected")
    return p[0], found["v"][0], found["a"][0], found["w"][0]


def _build() -> Any:
    """Compile (or load) :func:`_c_velocity`, after checking the platform and pymunk's layer."""
    import platform
    import sys

    import numpy as np
    import pymunk

    from nkauto import jit

    if not jit.AVAILABLE:
        raise RuntimeError("numba is not installed or NKAUTO_NUMBA=0")
    cp, ffi = getattr(pymunk, "cp", None), getattr(pymunk, "ffi", None)
    if cp is None or ffi is None:
        raise RuntimeError("this pymunk does not expose its CFFI layer (pymunk.cp)")
    # a cpVect passed by value arrives as two doubles in registers on these ABIs (SysV x86-64, AAPCS64)
    if sys.platform == "win32" or platform.machine().lower() not in ("x86_64", "amd64", "aarch64", "arm64"):
        raise RuntimeError(f"no compiled velocity function on {sys.platform} {platform.machine()}")
    import llvmlite.binding as ll  # type: ignore[import-untyped]
    import numba
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic, overload, register_jitable

    reg = np.zeros((REGISTRY_ROWS, 4), np.int64)
    reg[0] = _body_offsets(cp, ffi)
    _built["registry"] = reg
    ll.add_symbol(_REGISTRY_SYMBOL, reg.ctypes.data)   # the compiled code finds the registry by name

    @intrinsic
    def registry_address(typingctx):
        def codegen(context, builder, signature, args):
            gv = cgutils.add_global_variable(builder.module, ir.IntType(8), _REGISTRY_SYMBOL)
            gv.linkage = "external"
            return builder.bitcast(gv, context.get_value_type(types.voidptr))
        return types.voidptr(), codegen

    @intrinsic
    def address_of(typingctx, ptr):
        def codegen(context, builder, signature, args):
            return builder.ptrtoint(args[0], ir.IntType(64))
        return types.int64(types.voidptr), codegen

    @intrinsic
    def pointer_at(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(types.voidptr))
        return types.voidptr(types.int64), codegen

    @intrinsic
    def call_hook(typingctx, fn, event, a, b, c):
        sig = types.void(types.int64, types.int64, types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(64), ir.DoubleType(), ir.DoubleType(),
                                                   ir.DoubleType()])
            target = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(target, list(args[1:]))
            return context.get_dummy_value()
        return sig, codegen

    globals().update(_registry_address=registry_address, _address_of=address_of, _pointer_at=pointer_at,
                     _carray=numba.carray, _int64=np.int64, _float64=np.float64)
    for fn in (next_sinkage, reel_in_due, tether_due, outward, solve_tracks, velocity_update):
        register_jitable(fn)

    @overload(hook)
    def _hook_compiled(H, event, a, b, c):
        def impl(H, event, a, b, c):
            call_hook(H[0], event, a, b, c)  # type: ignore[call-arg]
        return impl

    sig = types.void(types.voidptr, types.float64, types.float64, types.float64, types.float64)
    probe = numba.cfunc(sig, cache=True)(_c_probe)
    _check_abi(probe, cp, ffi)
    return numba.cfunc(sig, cache=True)(_c_velocity)


def _check_abi(probe: Any, cp: Any, ffi: Any) -> None:
    """Step a space with :func:`_c_probe` as the velocity function: it must see pymunk's gravity,
    damping and dt, and write the velocity where pymunk reads it."""
    import pymunk

    space = pymunk.Space()
    space.gravity, space.damping = (1.5, -2.5), 0.75
    body = pymunk.Body(1.0, 1.0)
    space.add(body)
    keep = ffi.cast("cpBodyVelocityFunc", probe.address)
    cp.cpBodySetVelocityUpdateFunc(body._body, keep)
    space.step(0.01)
    vx, vy = body.velocity
    want = (1.5 + 0.01, -2.5 + 0.75 ** 0.01)
    if abs(vx - want[0]) > 1e-12 or abs(vy - want[1]) > 1e-12 or body.angular_velocity != 0.01:
        raise RuntimeError("the compiled velocity function would not see pymunk's arguments")
    space.remove(body)
