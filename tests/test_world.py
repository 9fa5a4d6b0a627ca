"""Tests of nkauto.sim.world: traction, slip, skid, slopes, sinkage, rocks, tether, pose, determinism."""
from __future__ import annotations

import math

import numpy as np
import pytest

from nkauto.bench.physics import physics_steps_per_s
from nkauto.mission.model import RockModel
from nkauto.sim.world import Heightmap, Pose3D, World, WorldParams
from nkauto.sim.world.testworld import box, make_test_world_model, soil

V = 0.005  # rover max speed (m/s)
DT = 0.05
B = 0.16 - 0.045  # distance between track centre lines


def make_world(rocks=(), **kw) -> World:
    m = make_test_world_model(rocks=0, **kw)
    m.rocks = list(rocks)
    return World(m)


def drive(w: World, left: float, right: float, seconds: float) -> None:
    w.set_track_speeds(left, right)
    w.step(int(round(seconds / DT)))


def turn_to(w: World, heading: float, tol: float = 0.01) -> None:
    """Turn on the spot to a world heading (closed loop on ground truth)."""
    for _ in range(20000):
        err = (heading - w.pose()[2] + math.pi) % (2 * math.pi) - math.pi
        if abs(err) < tol:
            break
        v = V if err > 0 else -V
        v *= min(1.0, abs(err) / 0.1)
        w.set_track_speeds(-v, v)
        w.step(1)
    w.set_track_speeds(0, 0)
    w.step(5)


def drive_distance(w: World, dist: float, speed: float = V) -> None:
    x0, y0, _ = w.pose()
    for _ in range(200000):
        x, y, _ = w.pose()
        if math.hypot(x - x0, y - y0) >= dist:
            break
        w.set_track_speeds(speed, speed)
        w.step(1)
    w.set_track_speeds(0, 0)
    w.step(5)


# -- heightmap -----------------------------------------------------------------------------------
def test_heightmap_bilinear_plane_clamp_and_vectorised():
    res = 0.1
    xs = np.arange(11) * res
    h = 0.3 * xs[None, :] - 0.2 * xs[:, None]  # h = 0.3x - 0.2y on [0, 1]^2
    hm = Heightmap(h, res, (0.0, 0.0))
    assert hm.height(0.37, 0.61) == pytest.approx(0.3 * 0.37 - 0.2 * 0.61, abs=1e-12)
    assert hm.gradient(0.37, 0.61) == pytest.approx((0.3, -0.2), abs=1e-12)
    # outside: clamped to the edge, zero gradient across it
    assert hm.height(5.0, 0.5) == pytest.approx(0.3 * 1.0 - 0.2 * 0.5)
    assert hm.gradient(5.0, 0.5) == pytest.approx((0.0, -0.2))
    assert hm.height(-3.0, -3.0) == pytest.approx(0.0)
    pts = np.random.default_rng(1).uniform(-0.5, 1.5, size=(50, 2))
    vec = hm.heights_at(pts[:, 0], pts[:, 1])
    gx, gy = hm.gradients_at(pts[:, 0], pts[:, 1])
    for k, (x, y) in enumerate(pts):
        assert vec[k] == pytest.approx(hm.height(x, y), abs=1e-12)
        assert (gx[k], gy[k]) == pytest.approx(hm.gradient(x, y), abs=1e-12)


def test_heightmap_bilinear_interpolates_a_bump():
    h = np.zeros((3, 3))
    h[1, 1] = 1.0
    hm = Heightmap(h, 1.0, (0.0, 0.0))
    assert hm.height(0.5, 0.5) == pytest.approx(0.25)
    assert hm.height(1.0, 0.5) == pytest.approx(0.5)


# -- driving ---------------------------------------------------------------------------------------
def test_straight_drive_speed_distance_and_odometry():
    w = make_world(default_soil=soil(traction=0.6, slip=0.1))
    drive(w, V, V, 200.0)
    x, y, yaw = w.pose()
    speed = math.hypot(*w.velocity()[:2])
    # commanded speed x (1 - soil slip), less a little load slip from rolling resistance
    assert 0.97 * V * 0.9 < speed < V * 0.9
    assert abs(y) < 1e-9 and abs(yaw) < 1e-9
    assert w.odometry_m == pytest.approx(V * 200.0)
    assert w.path_length_m == pytest.approx(x - 1.0, rel=1e-9)
    assert w.path_length_m == pytest.approx(speed * 200.0, rel=0.01)
    assert w.path_length_m / w.odometry_m == pytest.approx(1 - w.track_slip[0], rel=0.01)
    assert not w.stuck


def test_track_speed_is_clamped_to_max_speed():
    w = make_world()
    drive(w, 1.0, 1.0, 10.0)
    assert w.track_speeds == (V, V)
    assert w.odometry_m == pytest.approx(10 * V)


@pytest.mark.parametrize("side, sign", [("left", +1), ("right", -1)])
def test_degraded_track_curves_towards_its_side(side, sign):
    w = make_world()
    w.set_track_factor(side, 0.5)
    drive(w, V, V, 60.0)
    x, y, yaw = w.pose()
    assert sign * y > 0.05  # left track slow -> curve to the left (+y)
    assert sign * yaw > 0.3


def test_turn_on_spot_skids_more_in_poor_soil():
    def yaw_rate(sl):
        w = make_world(default_soil=sl)
        drive(w, -V, V, 20.0)
        x, y, _ = w.pose()
        assert math.hypot(x - 1.0, y) < 1e-3  # turned in place
        return w.velocity()[2]

    ideal = 2 * V / B
    good = yaw_rate(soil(traction=0.8, slip=0.02))
    poor = yaw_rate(soil(traction=0.3, slip=0.3))
    assert 0 < poor < 0.85 * good
    assert good < 0.95 * ideal  # lateral scrubbing: slower than the 2v/b kinematics


def test_gentle_differential_turns_gently():
    w = make_world()
    drive(w, 0.9 * V, V, 100.0)
    om = w.velocity()[2]
    ideal = 0.1 * V / B
    assert 0.5 * ideal < om < ideal


# -- slopes ------------------------------------------------------------------------------------------
def test_gentle_slope_holds_with_zero_command():
    w = make_world(gradient=(0.15, 0.05), default_soil=soil(traction=0.5))
    drive(w, 0, 0, 300.0)
    x, y, _ = w.pose()
    assert math.hypot(x - 1.0, y) < 1e-6


def test_slope_steeper_than_traction_slides_downhill():
    # tan(angle) = 0.6 > traction 0.4: gravity along the slope beats the tracks' grip
    w = make_world(gradient=(0.6, 0.0), default_soil=soil(traction=0.4), start=(5.0, 5.0))
    drive(w, 0, 0, 2.0)
    x, _, _ = w.pose()
    assert x < 5.0 - 0.1
    assert w.velocity()[0] < 0


def test_slide_threshold_is_tan_angle_equals_traction():
    # grip = traction + rolling resistance 0.02. tan = 0.45 > 0.42 > sin = 0.41: slides only if
    # the normal load is m g cos(angle)
    w = make_world(gradient=(0.45, 0.0), default_soil=soil(traction=0.40), start=(5.0, 5.0))
    drive(w, 0, 0, 4.0)
    assert w.pose()[0] < 5.0 - 0.1
    w = make_world(gradient=(0.45, 0.0), default_soil=soil(traction=0.44), start=(5.0, 5.0))
    drive(w, 0, 0, 4.0)
    assert w.pose()[0] == pytest.approx(5.0, abs=1e-9)


def test_side_slope_slides_sideways_when_lateral_grip_is_exceeded():
    # heading +x on a slope rising in +y: lateral friction 0.7*0.6 = 0.42 < 0.5
    w = make_world(gradient=(0.0, 0.5), default_soil=soil(traction=0.6), start=(5.0, 5.0))
    drive(w, 0, 0, 2.0)
    assert w.pose()[1] < 5.0 - 0.05
    w2 = make_world(gradient=(0.0, 0.3), default_soil=soil(traction=0.6))
    drive(w2, 0, 0, 50.0)
    assert abs(w2.pose()[1]) < 1e-6


def test_climbing_is_slower_than_driving_downhill():
    up = make_world(gradient=(0.3, 0.0), default_soil=soil(traction=0.5))
    down = make_world(gradient=(-0.3, 0.0), default_soil=soil(traction=0.5))
    drive(up, V, V, 100.0)
    drive(down, V, V, 100.0)
    assert 1.0 < up.pose()[0] < down.pose()[0]


# -- sinkage -------------------------------------------------------------------------------------------
# max sinkage below the cab clearance (0.03): only bulldozing resistance (20/m * sinkage) can stop it
LOOSE = dict(traction=0.4, slip=0.3, sinkage_rate=0.5, max_sinkage_m=0.025)


def test_loose_soil_patch_sinks_and_stops_the_rover():
    patch = soil("loose", box(1.3, -1.0, 3.0, 1.0), **LOOSE)
    free = make_world()
    sunk = make_world(soils=[patch])
    drive(free, V, V, 300.0)
    drive(sunk, V, V, 250.0)
    x_250 = sunk.pose()[0]
    drive(sunk, V, V, 50.0)
    x_end = sunk.pose()[0]
    assert free.pose()[0] > 2.3  # the same drive without the patch goes on
    assert 1.3 < x_end < 1.6  # stopped inside the patch
    assert x_end - x_250 < 0.001  # no progress any more
    assert sunk.sinkage_m > 0.02
    assert sunk.stuck and not free.stuck
    assert not sunk.cab_contact  # stopped by bulldozing resistance, not by the belly
    assert sunk.soil_at(1.5, 0.0).name == "loose"


def test_shallow_sinking_patch_slows_but_lets_the_rover_through():
    shallow = dict(LOOSE, max_sinkage_m=0.008)  # resistance 0.02 + 20*0.008 = 0.18 < traction 0.4
    w = make_world(soils=[soil("sand", box(1.3, -1.0, 1.6, 1.0), **shallow)])
    drive(w, V, V, 100.0)
    assert 1.3 < w.pose()[0] < 1.6
    assert w.sinkage_m == pytest.approx(0.008)
    assert not w.stuck
    drive(w, V, V, 200.0)
    assert w.pose()[0] > 1.6 + 0.1  # through and out
    assert 0.0 <= w.sinkage_m < 0.008  # climbing out slowly on firm soil


def test_belly_rests_on_soil_when_sunk_past_the_clearance():
    deep = dict(LOOSE, max_sinkage_m=0.06)
    w = make_world(soils=[soil("bog", box(1.3, -1.0, 3.0, 1.0), **deep)])
    drive(w, V, V, 400.0)
    assert w.sinkage_m > 0.03 and w.cab_contact and w.stuck


def test_firm_soil_does_not_sink():
    w = make_world(default_soil=soil(traction=0.6, slip=0.2))
    drive(w, V, V, 100.0)
    assert w.sinkage_m == 0.0


def test_soil_patch_added_and_removed_at_run_time():
    w = make_world(default_soil=soil(slip=0.05))
    drive(w, V, V, 20.0)
    h = w.add_soil_patch(soil("slippery", box(-5, -5, 5, 5), traction=0.6, slip=0.5))
    drive(w, V, V, 20.0)
    slow = w.velocity()[0]
    w.remove_soil_patch(h)
    drive(w, V, V, 20.0)
    fast = w.velocity()[0]
    assert slow < 0.55 * V < 0.9 * V < fast
    with pytest.raises(KeyError):
        w.remove_soil_patch(h)


def test_patch_injected_under_a_parked_rover_takes_effect():
    w = make_world(gradient=(0.15, 0.0), default_soil=soil(traction=0.5), start=(5.0, 5.0))
    drive(w, 0, 0, 20.0)
    assert w.pose()[0] == pytest.approx(5.0, abs=1e-9)
    w.add_soil_patch(soil("ice", box(4, 4, 6, 6), traction=0.1))
    drive(w, 0, 0, 5.0)
    assert w.pose()[0] < 5.0 - 0.01


def test_later_soil_patch_wins():
    a = soil("a", box(0, 0, 2, 2))
    b = soil("b", box(1, 1, 3, 3))
    w = make_world(soils=[a, b])
    assert w.soil_at(1.5, 1.5).name == "b"
    assert w.soil_at(0.5, 0.5).name == "a"
    assert w.soil_at(5, 5).name == "firm"


# -- rocks and lander -------------------------------------------------------------------------------
def rock(x0, y0, x1, y1, h):
    return RockModel(box(x0, y0, x1, y1), h)


def test_medium_rock_under_the_cab_gets_the_rover_stuck():
    w = make_world([rock(1.4, -0.015, 1.45, 0.015, 0.05)])  # clearance 0.03 < 0.05 <= 0.08
    free = make_world()
    drive(w, V, V, 150.0)
    x_150 = w.pose()[0]
    drive(w, V, V, 50.0)
    drive(free, V, V, 200.0)
    assert w.cab_contact and w.cab_load_fraction > 0.5
    assert w.pose()[0] - x_150 < 0.001
    assert w.pose()[0] < 1.4 + 0.05  # the cab sits on the rock: the rover does not get past it
    assert w.stuck
    assert free.pose()[0] > 1.9


def test_raised_cab_levers_free_the_cab_from_the_rock():
    w = make_world([rock(1.4, -0.015, 1.45, 0.015, 0.05)])  # the same rock: 2 cm above the clearance
    drive(w, V, V, 200.0)
    assert w.stuck and w.cab_contact
    stuck_at = w.pose()[0]
    w.set_cab_levers(math.radians(5))  # 0.08 m x sin 5 deg = 0.7 cm: not enough
    drive(w, V, V, 60.0)
    assert w.cab_contact and w.pose()[0] - stuck_at < 0.002
    w.set_cab_levers(math.radians(30))  # 4 cm: the cab clears the rock and the tracks drive on
    drive(w, V, V, 100.0)
    assert not w.cab_contact and w.pose()[0] > 1.4 + 0.3


def test_tall_rock_blocks_before_it():
    w = make_world([rock(1.4, -0.1, 1.5, 0.1, 0.15)])
    drive(w, V, V, 200.0)
    front = w.pose()[0] + 0.25 / 2
    assert 1.38 < front <= 1.4 + 0.003
    assert not w.cab_contact


@pytest.mark.parametrize(
    "r",
    [
        rock(1.4, -0.015, 1.45, 0.015, 0.02),  # low: passes under the cab
        rock(1.4, 0.045, 1.45, 0.07, 0.06),  # medium but only under the left track: climbed
    ],
)
def test_low_rock_or_rock_under_a_track_has_no_effect(r):
    w = make_world([r])
    free = make_world()
    drive(w, V, V, 200.0)
    drive(free, V, V, 200.0)
    assert w.pose() == free.pose()
    assert not w.cab_contact


def test_lander_is_an_obstacle():
    w = make_world(heading=math.pi)  # start at (1, 0) facing the lander (radius 0.4 at origin)
    drive(w, V, V, 300.0)
    assert 0.4 + 0.12 < w.pose()[0] < 0.4 + 0.13


# -- tether --------------------------------------------------------------------------------------------
def test_tether_pays_out_along_the_path_and_reels_in_on_retrace():
    w = make_world()
    anchor_to_start = 0.6  # anchor (0.4, 0), start (1, 0)
    assert w.tether_laid_m == pytest.approx(anchor_to_start)
    drive(w, V, V, 80.0)
    assert w.tether_laid_m == pytest.approx(anchor_to_start + w.path_length_m, abs=1e-6)
    n_out = len(w.tether_polyline())
    laid_out = w.tether_laid_m
    drive(w, -V, -V, 50.0)
    back = 50.0 * w.velocity()[0]  # negative
    assert w.tether_laid_m == pytest.approx(laid_out + back, abs=0.02)
    assert len(w.tether_polyline()) < n_out
    assert w.odometry_m == pytest.approx(130.0 * V)  # commanded travel counts reversing too
    poly = w.tether_polyline()
    assert tuple(poly[0]) == (0.4, 0.0) and tuple(poly[-1]) == w.pose()[:2]


def test_tether_follows_a_curved_path():
    w = make_world()
    drive(w, 0.7 * V, V, 300.0)
    assert w.tether_laid_m == pytest.approx(0.6 + w.path_length_m, rel=0.01)
    assert w.tether_crossings == 0


def test_driving_a_loop_over_the_laid_tether_counts_a_crossing():
    w = make_world()
    drive_distance(w, 0.3)
    turn_to(w, math.pi / 2)
    drive_distance(w, 0.15)
    turn_to(w, math.pi)
    drive_distance(w, 0.15)
    assert w.tether_crossings == 0
    turn_to(w, -math.pi / 2)
    drive_distance(w, 0.3)  # crosses the first leg near x = 1.15
    assert w.tether_crossings == 1


def test_tether_budget_stops_the_rover_and_lets_it_back():
    w = make_world(tether_budget_m=0.8)  # 0.6 to the start + 0.2 of travel
    drive(w, V, V, 200.0)
    x = w.pose()[0]
    assert x == pytest.approx(1.2, abs=0.005)
    assert w.tether_budget_exceeded
    assert w.tether_laid_m == pytest.approx(0.8, abs=0.005)
    assert w.tether_tension_n > 0
    drive(w, -V, -V, 20.0)
    assert w.pose()[0] < x - 0.05
    assert not w.tether_budget_exceeded


# -- 3-D pose ------------------------------------------------------------------------------------------
def rotation(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


@pytest.mark.parametrize("heading", [0.0, 0.3, 2.0, -2.5])
def test_pose3d_on_a_tilted_plane_matches_the_plane(heading):
    a, b = 0.2, -0.1
    w = make_world(gradient=(a, b), heading=heading, start=(2.0, 1.0))
    p = w.pose3d()
    assert isinstance(p, Pose3D)
    assert (p.x, p.y) == pytest.approx((2.0, 1.0))
    assert p.z == pytest.approx(a * 2.0 + b * 1.0, abs=1e-9)
    assert p.yaw == pytest.approx(heading)
    r = rotation(p.roll, p.pitch, p.yaw)
    normal = np.array([-a, -b, 1.0]) / math.sqrt(1 + a * a + b * b)
    assert r[:, 2] == pytest.approx(normal, abs=1e-9)  # body z is the plane normal
    fwd = r[:, 0]
    assert math.atan2(fwd[1], fwd[0]) == pytest.approx(heading)  # body x points along the yaw
    # uphill along the heading -> nose up -> negative pitch (ROS convention)
    slope_along = a * math.cos(heading) + b * math.sin(heading)
    assert math.copysign(1, -p.pitch) == math.copysign(1, slope_along)


def test_tipped_on_a_too_steep_slope():
    w = make_world(gradient=(0.0, 0.8))  # ~38.7 deg roll > 35 deg
    assert w.tipped
    drive(w, V, V, 50.0)
    assert w.pose()[0] == pytest.approx(1.0, abs=1e-3)  # on its side the tracks do nothing
    assert not make_world(gradient=(0.0, 0.6)).tipped


# -- determinism and speed ---------------------------------------------------------------------------
def test_same_inputs_give_bit_identical_runs():
    def run():
        w = World(make_test_world_model(rocks=200, seed=3))
        w.set_track_factor("left", 0.9)
        out = []
        for k in range(30):
            w.set_track_speeds(V * math.cos(0.3 * k), V)
            w.step(100)
            out.append((*w.pose(), w.sinkage_m, w.tether_laid_m))
        return out

    assert run() == run()


def test_parked_fast_path_gives_the_same_results_as_stepping():
    def run(fast):
        m = make_test_world_model(rocks=0, gradient=(0.1, 0.05), start=(3.0, 3.0))
        m.rocks = [rock(3.4, 2.985, 3.45, 3.015, 0.05)]
        w = World(m, WorldParams(rest_fast_path=fast))
        out = []
        for left, right in [(V, V), (0.9 * V, V), (V, 0.9 * V), (-V, V), (V, -V)] * 3:
            drive(w, left, right, 20.0)
            drive(w, 0, 0, 30.0)  # park
            out.append((w.time_s, w.stuck, w.cab_contact, w.tether_laid_m, *w.pose()))
        return out

    fast, slow = run(True), run(False)
    for f, s in zip(fast, slow):
        assert f[:3] == s[:3]
        # the load filter is advanced in closed form while parked (last-bit differences, which
        # the stick-slip on the rock amplifies to ~1e-6)
        assert f[3:] == pytest.approx(s[3:], abs=1e-5)
    assert any(f[2] for f in fast)  # the cab met the rock on the way


def test_results_barely_depend_on_dt():
    def run(dt):
        out = []
        w = World(make_test_world_model(rocks=0, dt_s=dt))
        w.set_track_speeds(V, V)
        w.step(int(round(100 / dt)))
        out.append(w.pose()[0])
        w.set_track_speeds(-V, V)
        w.step(int(round(20 / dt)))
        out.append(w.velocity()[2])
        loose = soil("l", box(1.3, -1, 3, 1), **LOOSE)
        w = World(make_test_world_model(rocks=0, dt_s=dt, soils=[loose]))
        w.set_track_speeds(V, V)
        w.step(int(round(300 / dt)))
        out.append(w.pose()[0])
        return out

    fine, coarse = run(0.01), run(0.1)
    assert coarse[0] == pytest.approx(fine[0], abs=0.001)
    assert coarse[1] == pytest.approx(fine[1], rel=0.01)
    assert coarse[2] == pytest.approx(fine[2], abs=0.01)


def test_driving_across_a_side_slope_creeps_downhill_a_little():
    w = make_world(gradient=(0.0, 0.2), start=(5.0, 5.0))
    drive(w, V, V, 100.0)
    x, y, _ = w.pose()
    assert -0.1 * (x - 5.0) < y - 5.0 < -0.005 * (x - 5.0)


def _worlds(monkeypatch, model) -> dict[str, World]:
    """The same world stepped by each way of running the velocity update (nkauto.sim.world.traction):
    numba's C function (where numba is on), the interpreted update through pymunk.cp, and through
    Body.velocity_func (as without pymunk.cp); and each step through pymunk's Space.step instead of
    straight to Chipmunk's cpSpaceStep."""
    from nkauto import jit
    from nkauto.sim.world import world as world_module

    out = {}
    if jit.AVAILABLE:
        out["compiled"] = World(model())
        assert out["compiled"].compiled
    with jit.use_compiled(False):
        out["cp"] = World(model())
        with monkeypatch.context() as m:
            m.setattr(world_module, "_c_velocity_func", lambda world: None)
            out["velocity_func"] = World(model())
    assert not out["cp"].compiled and out["cp"]._callback is not None
    assert out["velocity_func"]._callback is None
    out["space_step"] = World(model())
    out["space_step"].direct_step = False
    return out


def test_step_errors_are_raised_not_swallowed(monkeypatch):
    """An error in what the velocity update asks of the world (here the soil lookup) comes out of
    World.step, whichever way the update runs; the world steps on afterwards."""
    def boom(x, y):
        raise ZeroDivisionError("soil lookup")

    for how, w in _worlds(monkeypatch, lambda: make_test_world_model(rocks=0)).items():
        w.set_track_speeds(V, V)
        w.step(5)
        w.add_soil_patch(soil("sand", box(0.0, -1.0, 3.0, 1.0), traction=0.3))  # the next step re-samples
        monkeypatch.setattr(w._soil, "at", boom)
        with pytest.raises(ZeroDivisionError):
            w.step(1)
        monkeypatch.undo()
        w.step(5)
        assert w.pose()[0] > 1.0, how


@pytest.mark.parametrize("cab_rock", [False, True])
def test_every_way_of_running_the_velocity_update_steps_alike(monkeypatch, cab_rock):
    """The compiled and the interpreted velocity updates move the rover exactly alike, bit for bit,
    through sinking sand and rocks, turning and reversing along its tether (reel-in) out to the end
    of a short budget (tension); or onto a step rock that the cab comes to rest on."""
    def model():
        m = make_test_world_model(rocks=120, seed=4, tether_budget_m=1.0,
                                  soils=[soil("sand", box(1.05, -0.3, 1.25, 0.3), traction=0.35, slip=0.2,
                                              sinkage_rate=0.05, max_sinkage_m=0.03)])
        if cab_rock:   # between the clearance and the obstacle height: the tracks pass, the cab sits on it
            m.rocks = list(m.rocks) + [RockModel(box(1.36, -0.012, 1.41, 0.012), 0.045)]
        return m

    def run(w: World) -> list[tuple[float, ...]]:
        out = []
        for left, right, n in ((0.9 * V, V, 1400), (V, -V, 60), (-V, -V, 400), (V, 0.95 * V, 3000)):
            w.set_track_speeds(left, right)
            for _ in range(n // 25):
                w.step(25)
                out.append((*w.pose(), w.sinkage_m, w.cab_load_fraction, w.tether_laid_m, w.tether_tension_n,
                            *w.track_slip, w.odometry_m, w.path_length_m, float(w.stuck), float(w.tipped)))
        return out

    from nkauto.sim.world import world as world_module

    worlds = _worlds(monkeypatch, model)
    runs = {how: run(w) for how, w in worlds.items()}
    assert world_module._direct_step(worlds["cp"].space) is not None   # the others stepped straight in C
    ref = runs["cp"]
    assert max(r[3] for r in ref) > 0.002, "the rover must sink"
    if cab_rock:
        assert max(r[4] for r in ref) > 0.3, "the cab must rest on the rock"
    else:
        laid = [r[5] for r in ref]
        assert any(b < a - 0.01 for a, b in zip(laid, laid[1:])), "the tether must reel in"
        assert max(r[6] for r in ref) > 0.1, "the tether must pull at the end of its budget"
    for how, r in runs.items():
        assert r == ref, how
    polylines = [w.tether_polyline() for w in worlds.values()]
    assert all(np.array_equal(p, polylines[0]) for p in polylines)
    assert len({w.tether_crossings for w in worlds.values()}) == 1


def test_bench_reports_world_and_bare_rates():
    """The physics bench times a world that drives and the bare space, and its ratios are of
    those rates. (Which is faster is not asserted: the world steps straight to Chipmunk, which
    can outrun pymunk's Space.step on a small space; timings belong to the benchmark.)"""
    r = physics_steps_per_s(make_test_world_model(rocks=20), 200)
    assert r["world_steps_per_s"] > 0 and r["bare_steps_per_s"] > 0
    assert r["bare_over_world"] == pytest.approx(r["bare_steps_per_s"] / r["world_steps_per_s"])
    assert r["world_us_per_step"] == pytest.approx(1e6 / r["world_steps_per_s"])
    assert r["distance_m"] > 0.01 and r["n_steps"] == 200
    assert r["rocks"]["obstacle"] + r["rocks"]["step"] + r["rocks"]["low"] == 20


def test_invalid_inputs_are_rejected():
    w = make_world()
    with pytest.raises(ValueError):
        w.set_track_speeds(float("nan"), 0)
    with pytest.raises(ValueError):
        w.set_track_factor("middle", 0.5)
    with pytest.raises(ValueError):
        w.set_track_factor("left", 1.5)
    with pytest.raises(ValueError):
        w.add_soil_patch(soil("bad", box(0, 0, 1, 1), slip=1.5))


def test_params_change_the_physics():
    stiff = make_world()
    m = make_test_world_model(rocks=0)
    loose_scrub = World(m, WorldParams(lateral_friction_ratio=0.3))
    drive(stiff, -V, V, 20.0)
    drive(loose_scrub, -V, V, 20.0)
    assert loose_scrub.velocity()[2] > stiff.velocity()[2]
