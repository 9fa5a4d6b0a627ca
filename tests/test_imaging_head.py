"""The simulated Imaging Head behind the rover interface (``SimRover.capture_sequence``, the seam
:class:`nkauto.api.ImagingHead`): time, windows, the perturbed true head, seeds, and every image
fault's effect in the pixels.

The fault effects are measured against a clean capture of a twin rover with the same seed: the
noise of a frame does not depend on the faults (they draw from a generator of their own), so the
difference of the two is the fault's effect alone.
"""
from __future__ import annotations

import math
import statistics
import types
from pathlib import Path

import cv2
import numpy as np
import pytest

from nkauto.api import Build, CapturedSequence, CaptureRequest, ImagingHead
from nkauto.api import camera as cm
from nkauto.errors import MissionError
from nkauto.mission import load_mission, mission_json_schema
from nkauto_sim.rover import SimRover

ROOT = Path(__file__).resolve().parents[1]

#: the lander at (-1.5, 0), the rover 2.65 m from it: 3.0 m from the Imaging Head (1.5 m up)
MISSION = """
nkauto: 1
name: imaging_head_test
seed: {seed}
world:
  terrain:
    generate: {{size_m: [10, 8], resolution_m: 0.05, relief_m: 0.02}}
  rocks:
    - {{circle: {{center_m: [1.5, 1.5], radius_m: 0.1}}, height_m: 0.12}}
  lander: {{position_m: [-1.5, 0], radius_m: 0.5}}
  imaging_head: {head}
  rover: {{start: {{position_m: [1.15, 0.0], heading_deg: 30}}, max_speed_m_s: {speed}}}
  tether: {{budget_m: 30}}
plugins: {{rover: pymunk_world, localiser: truth_noise, planner: straight_line}}
sites: {{GOAL: {{position_m: [2.0, 0.0]}}}}
routines:
  - {{name: go, level: compound_task, tree: {{sequence: [stop_tracks]}}}}
plan:
  - go: {{}}
"""


def mission_text(seed: int = 3, head: str = "{height_m: 1.5}", speed: str = "5 mm/s") -> str:
    return MISSION.format(seed=seed, head=head, speed=speed)


@pytest.fixture
def mission(nk_mission_text):
    """``mission(seed=3, head=..., speed=...)``: the test mission, loaded."""

    def make(**kwargs):
        return nk_mission_text(mission_text(**kwargs))

    return make


def make_rover(mission, seed: int = 1) -> SimRover:
    """The rover interface as a run makes it (the registry's factory, ``build.rng``), pointed at
    the rover's true position."""
    rover = _host().registry("rover interface").make(
        "pymunk_world", Build("pymunk_world", {}, mission, np.random.default_rng(seed)))
    assert isinstance(rover, SimRover)
    aim(rover)
    return rover


_HOST = None


def _host():
    global _HOST
    if _HOST is None:
        from nkauto.host import create_host

        _HOST = create_host()
    return _HOST


def aim(rover: SimRover) -> None:
    """Point the PTU (nominal model) at the rover's marker plate."""
    head = rover._head
    body = head.body(rover.ground_truth())
    rover.set_ptu(*cm.PTU().point_at(head.position_m, body.ocs_origin_world))


def roi(rover: SimRover, margin_px: float = 40.0) -> dict[str, tuple[int, int, int, int]]:
    """Windows round the rover's markers as the nominal head predicts them (a localiser's ROI)."""
    head = rover._head
    rig = cm.stereo_rig()
    body = head.body(rover.ground_truth())
    R_ws = cm.PTU().R_world_scs(*rover.ptu)
    out = {}
    for cam in ("left", "right"):
        uv = rig.cameras[cam].project((body.markers_world() - head.position_m) @ R_ws)
        x0, y0 = np.floor(uv.min(axis=0) - margin_px).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0) + margin_px).astype(int)
        out[cam] = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
    return out


def true_spots(rover: SimRover, led: int, at_s: float | None = None) -> dict[str, tuple[float, float, float]]:
    """Where LED ``led``'s spot truly falls in each camera (u, v, energy), from the true head."""
    head = rover._head
    rig, ptu = rover.head_truth()
    R_ws = ptu.R_world_scs(*rover.ptu)
    body = head.body(rover.ground_truth())
    out = {}
    for cam in ("left", "right"):
        spots = head.scene.led_spots(rig, cam, R_ws, head.position_m, body, [led])
        out[cam] = (spots[0][1], spots[0][2], spots[0][3])
    return out


def frame(seq: CapturedSequence, cam: str, k: int):
    """Exposure ``k``'s frame of camera ``cam``."""
    return [f for f in seq.frames if f.camera == cam][k]


def window_sum(img: np.ndarray, f, u: float, v: float, r: int = 4) -> float:
    x, y = int(round(u)) - f.origin[0], int(round(v)) - f.origin[1]
    return float(img[y - r:y + r + 1, x - r:x + r + 1].sum())


def dia(seq: CapturedSequence, cam: str, k: int, ref: int = 0) -> np.ndarray:
    return frame(seq, cam, k).image.astype(np.float64) - frame(seq, cam, ref).image.astype(np.float64)


def twins(mission, faults: dict, seed: int = 1, request: CaptureRequest | None = None, levers_deg: float = 0.0):
    """A clean and a faulted capture of the same scene with the same seed."""
    out = []
    for f in ({}, faults):
        rover = make_rover(mission, seed)
        if levers_deg:
            rover.set_cab_levers(math.radians(levers_deg))
        rover.image_faults.update({k: dict(v, t_start_s=v.get("t_start_s", 0.0)) for k, v in f.items()})
        out.append((rover, rover.capture_sequence(request or CaptureRequest(windows=roi(rover)))))
    return out


# ------------------------------------------------------------------------------- the seam


def test_a_capture_of_a_standing_rover(mission):
    rover = make_rover(mission())
    assert isinstance(rover, ImagingHead)
    head = rover._head
    d = float(np.linalg.norm(head.body(rover.ground_truth()).ocs_origin_world - head.position_m))
    assert d == pytest.approx(3.0, abs=0.05)
    windows = roi(rover)
    request = CaptureRequest(windows=windows)
    t0, truth0 = rover.time_s, rover.ground_truth()
    seq = rover.capture_sequence(request)
    # both cameras, one frame each per exposure, in time order
    assert len(seq.frames) == 2 * len(request.leds) == 10
    assert [f.camera for f in seq.frames] == ["left", "right"] * 5
    assert [f.leds_on for f in seq.frames[::2]] == [(), (0,), (1,), (2,), (3,)]
    for f in seq.frames:  # the windows, read out
        x0, y0, w, h = windows[f.camera]
        assert f.origin == (x0, y0) and f.image.shape == (h, w) and f.image.dtype == np.uint16
    # time: mid-exposure stamps, exposure + readout apart; the clock ran through the capture
    period = request.exposure_s + request.readout_s
    stamps = [f.t_s for f in seq.frames[::2]]
    assert stamps[0] == pytest.approx(t0 + request.exposure_s / 2)
    assert np.diff(stamps) == pytest.approx([period] * 4)
    assert [f.t_s for f in seq.frames[1::2]] == stamps
    assert (seq.t_start_s, seq.t_end_s) == (pytest.approx(t0), pytest.approx(t0 + request.duration_s))
    assert rover.time_s == pytest.approx(t0 + request.duration_s) and request.duration_s == pytest.approx(0.35)
    assert seq.ptu_rad == rover.ptu
    assert tuple(rover.ground_truth()) == pytest.approx(tuple(truth0), abs=1e-9)  # it stood still
    # each LED lit where its marker truly is (the true head): seen with a quiet camera (1 DN)
    quiet = make_rover(mission(head="{height_m: 1.5, noise_dn: 1}"))
    lit = quiet.capture_sequence(request)
    for led in range(4):
        for cam, (u, v, energy) in true_spots(quiet, led).items():
            f = frame(lit, cam, led + 1)
            d = dia(lit, cam, led + 1)
            assert window_sum(d, f, u, v) == pytest.approx(energy, rel=0.1)
            y, x = np.unravel_index(np.argmax(d), d.shape)
            assert math.hypot(x + f.origin[0] - u, y + f.origin[1] - v) < 1.0
    # repeats: back-to-back sequences
    seq2 = rover.capture_sequence(CaptureRequest(windows=windows, repeats=3))
    assert len(seq2.frames) == 30 and seq2.t_start_s == pytest.approx(seq.t_end_s)
    assert seq2.t_end_s - seq2.t_start_s == pytest.approx(3 * 0.35)


def test_a_driving_rover_moves_through_the_capture(mission):
    """At 5 cm/s (a fast rover, so that the motion is many pixels) the LED lit in every exposure
    walks across the frames as the rover drives, by speed x time. A twin with the same seed
    driving the same way with every LED off gives the same frames but the spots."""
    m = mission(speed="50 mm/s", head="{height_m: 1.5, noise_dn: 1}")
    v = 0.05
    runs = []
    for leds in (((),) + ((0,),) * 6, ((),) * 7):
        rover = make_rover(m)
        rover.set_track_speeds(v, v)
        rover.advance(2.0)  # up to speed
        aim(rover)
        p0 = rover.ground_truth()
        request = CaptureRequest(leds=leds, windows=roi(rover, margin_px=60))
        runs.append((rover, p0, rover.capture_sequence(request), rover.ground_truth()))
    (rover, p0, seq, p1), (_, _, dark, _) = runs
    moved = math.hypot(p1.x - p0.x, p1.y - p0.y)
    assert moved == pytest.approx(v * request.duration_s, rel=0.1)  # truth: world.pose3d()
    assert rover.command == (v, v)  # the tracks kept their command
    rig, ptu = rover.head_truth()
    R_ws = ptu.R_world_scs(*rover.ptu)
    head = rover._head
    m0, m1 = head.body(p0).markers_world()[0], head.body(p1).markers_world()[0]
    for cam in ("left", "right"):
        walked, expected = [], []
        for k in (1, 6):
            f = frame(seq, cam, k)
            d = f.image.astype(float) - frame(dark, cam, k).image  # the spot alone
            ys, xs = np.nonzero(d > 0.2 * d.max())
            w = d[ys, xs]
            walked.append([(xs * w).sum() / w.sum() + f.origin[0], (ys * w).sum() / w.sum() + f.origin[1]])
            # where the true head sees marker 0 at this frame's mid-exposure (the truth, linear in time)
            mk = m0 + (f.t_s - seq.t_start_s) / (seq.t_end_s - seq.t_start_s) * (m1 - m0)
            expected.append(rig.cameras[cam].project((mk - head.position_m) @ R_ws))
        step = float(np.linalg.norm(np.subtract(walked[1], walked[0])))
        assert step > 5
        assert np.subtract(walked[1], walked[0]) == pytest.approx(np.subtract(expected[1], expected[0]), abs=0.2)
        assert walked[0] == pytest.approx(expected[0], abs=0.3)


def test_capture_image_is_one_full_frame(mission):
    rover = make_rover(mission())
    rover.set_led(2, True)
    t0 = rover.time_s
    f = rover.capture_image("right")
    assert f.camera == "right" and f.leds_on == (2,) and f.image.shape == (1024, 1024) and f.origin == (0, 0)
    assert f.t_s == pytest.approx(t0 + 0.01) and rover.time_s > t0
    assert rover.images_taken == 1


def test_a_request_is_checked(mission):
    rover = make_rover(mission())
    with pytest.raises(ValueError, match="unknown camera"):
        rover.capture_sequence(CaptureRequest(windows={"middle": (0, 0, 10, 10)}))
    with pytest.raises(ValueError, match="no LED 7"):
        rover.capture_sequence(CaptureRequest(leds=((), (7,))))
    # a window beyond the sensor is clipped to it
    seq = rover.capture_sequence(CaptureRequest(leds=((),), windows={"left": (1000, -10, 100, 50)}))
    left = frame(seq, "left", 0)
    assert left.origin == (1000, 0) and left.image.shape == (40, 24)


# ------------------------------------------------------------------------------- seeds and the true head


def test_the_same_seed_gives_the_same_frames_another_seed_other_noise(mission):
    m = mission()
    a, b, c = (make_rover(m, seed) for seed in (1, 1, 2))
    req = CaptureRequest(windows=roi(a))
    fa, fb, fc = (r.capture_sequence(req).frames for r in (a, b, c))
    assert all(np.array_equal(x.image, y.image) for x, y in zip(fa, fb, strict=True))
    diff = [x.image.astype(float) - y.image.astype(float) for x, y in zip(fa, fc, strict=True)]
    assert all(d.any() for d in diff)
    # only the noise differs: two 8 DN read noises
    assert statistics.median(float(d.std()) for d in diff) == pytest.approx(8 * math.sqrt(2), rel=0.1)


def test_the_true_head_is_perturbed_by_the_configured_size(mission):
    nominal = cm.stereo_rig()
    rig, ptu = make_rover(mission()).head_truth()
    assert rig.image_size == (1024, 1024) and rig.f_px == 2500.0 and rig.photometry == nominal.photometry
    for cam in ("left", "right"):
        a, b = rig.cameras[cam], nominal.cameras[cam]
        assert math.degrees(cm.rotation_angle(a.R, b.R)) == pytest.approx(0.5, abs=1e-9)
        assert 0.2e-3 < np.linalg.norm(a.centre_scs - b.centre_scs) < 10e-3
        assert np.array_equal(a.K, b.K) and np.array_equal(a.dist, b.dist)
    for angle in (ptu.tilt_offset_rad, ptu.axis_skew_rad):
        assert 0.8 * 0.4 <= abs(math.degrees(angle)) <= 1.5 * 0.4
    assert ptu.pan_offset_rad == 0.0
    # the mission seed by default; an explicit seed and size
    other, _ = make_rover(mission(seed=4)).head_truth()
    assert not np.allclose(other.left.R, rig.left.R)
    big, big_ptu = make_rover(mission(seed=4, head="{height_m: 1.5, perturbation: {seed: 3, rotation_deg: 2, "
                                                    "translation_mm: 3, axis_deg: 0.4}}")).head_truth()
    assert math.degrees(cm.rotation_angle(big.left.R, nominal.left.R)) == pytest.approx(2.0, abs=1e-9)
    assert (big_ptu.tilt_offset_rad, big_ptu.axis_skew_rad) == (ptu.tilt_offset_rad, ptu.axis_skew_rad)  # seed 3
    # none: the nominal head
    rig0, ptu0 = make_rover(mission(head="{height_m: 1.5, perturbation: none}")).head_truth()
    assert ptu0 == cm.PTU()
    for cam in ("left", "right"):
        assert np.array_equal(rig0.cameras[cam].R, nominal.cameras[cam].R)
        assert np.array_equal(rig0.cameras[cam].t, nominal.cameras[cam].t)


def test_noise_dn_sets_the_cameras_noise(mission):
    rig, _ = make_rover(mission(head="{height_m: 1.5, noise_dn: 2}")).head_truth()
    assert rig.photometry.noise_dn == 2.0


@pytest.mark.parametrize("head, line, col, message", [
    ("{height_m: 1.5, perturbation: nope}", 11, 47,
     "world.imaging_head.perturbation: expected 'none' or a mapping (seed, rotation_deg, translation_mm, "
     "axis_deg); got the text 'nope'"),
    ("{height_m: 1.5, perturbation: {rotation_deg: -1}}", 11, 62,
     "world.imaging_head.perturbation.rotation_deg: must be at least 0 deg; got -1 deg"),
    ("{height_m: 1.5, perturbation: {rotaton_deg: 1}}", 11, 48,
     "world.imaging_head.perturbation: unknown key 'rotaton_deg' (did you mean 'rotation_deg'?)"),
    ("{height_m: 1.5, perturbation: {translation_mm: 3 deg}}", 11, 64,
     "world.imaging_head.perturbation.translation_mm: expected a length"),
])
def test_perturbation_errors_are_located(tmp_path, head, line, col, message):
    path = tmp_path / "mission.yaml"
    path.write_text(mission_text(head=head))
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert str(err.value).startswith(f"{path}:{line}:{col}: {message}"), str(err.value)


def test_the_schema_has_the_perturbation():
    head = mission_json_schema()["properties"]["world"]["properties"]["imaging_head"]["properties"]
    alternatives = head["perturbation"]["anyOf"]
    assert {"const": "none"} in alternatives
    assert set(alternatives[1]["properties"]) == {"seed", "rotation_deg", "translation_mm", "axis_deg"}
    assert "noise_dn" in head


# ------------------------------------------------------------------------------- image faults in the pixels


def test_dead_led_never_lights(mission):
    (clean_rover, clean), (_, dead) = twins(mission(), {"dead_led": {"led": 1}})
    spot = true_spots(clean_rover, 1)
    for cam, (u, v, energy) in spot.items():
        f = frame(dead, cam, 2)
        lost = frame(clean, cam, 2).image.astype(float) - f.image.astype(float)
        assert window_sum(lost, f, u, v) == pytest.approx(energy, rel=0.05)  # the whole spot is missing
        assert np.abs(lost).sum() == pytest.approx(energy, rel=0.05)         # and nothing else changed
    for k in (0, 1, 3, 4):  # the other frames are the clean ones
        for cam in ("left", "right"):
            assert np.array_equal(frame(dead, cam, k).image, frame(clean, cam, k).image)


def _shift(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shift (dx, dy) of image b against image a (phase correlation)."""
    win = cv2.createHanningWindow(a.shape[::-1], cv2.CV_64F)
    (dx, dy), _ = cv2.phaseCorrelate(a.astype(np.float64), b.astype(np.float64), win)
    return np.array([dx, dy])


def test_ih_vibration_shifts_the_frames_of_a_sequence(mission):
    req = CaptureRequest(leds=((),) * 5, repeats=6)
    (_, clean), (_, shaken) = twins(mission(), {"ih_vibration": {"rate": 1.0, "vibration_px": 1.5, "size_m": 0.4}},
                                    request=req)
    shifts = []
    for k in range(30):
        left, right = (_shift(frame(clean, c, k).image, frame(shaken, c, k).image) for c in ("left", "right"))
        if k % 5 == 0:  # the first frame of each sequence is the datum
            assert np.array_equal(frame(clean, "left", k).image, frame(shaken, "left", k).image)
            continue
        assert np.abs(left - right).max() < 0.35  # one head: the same shift in both cameras (as measured)
        shifts.append(left)
    rms = math.sqrt(np.mean(np.sum(np.square(shifts), axis=1)))
    assert 0.9 < rms < 2.2  # about vibration_px
    assert min(np.linalg.norm(s) for s in shifts) > 0.0
    # rate: the share of the sequences it shakes
    (_, clean), (_, some) = twins(mission(), {"ih_vibration": {"rate": 0.5, "vibration_px": 1.5, "size_m": 0.4}},
                                  request=CaptureRequest(leds=((), ()), repeats=40))
    moved = [not np.array_equal(frame(clean, "left", 2 * r + 1).image, frame(some, "left", 2 * r + 1).image)
             for r in range(40)]
    assert 10 <= sum(moved) <= 30


def test_illumination_change_steps_the_background_between_frames(mission):
    light = {"period_s": 60.0, "dark_s": 30.0, "depth": 0.1}
    (_, clean), (_, dim) = twins(mission(), {"illumination_change": light})
    for cam in ("left", "right"):
        ratios = [float(np.median(frame(dim, cam, k).image.astype(float)) / np.median(frame(clean, cam, k).image))
                  for k in range(5)]
        assert ratios == pytest.approx([1.0, 0.9, 0.8, 0.7, 0.6], abs=0.01)
    # outside the dark part of the period, the light holds
    (_, clean), (_, lit) = twins(mission(), {"illumination_change": dict(light, t_start_s=-40.0)})
    assert all(np.array_equal(a.image, b.image) for a, b in zip(clean.frames, lit.frames, strict=True))


def test_blooming_saturates_the_spots_and_blooms_down_the_columns(mission):
    (_, clean), (rover, bloom) = twins(mission(), {"blooming": {"gain": 200.0}})
    sat = rover.head_truth()[0].photometry.saturation_dn
    assert not any((f.image >= sat).any() for f in clean.frames)
    for cam in ("left", "right"):
        for k in range(1, 5):
            img = frame(bloom, cam, k).image
            assert (img >= sat).sum() >= 3
            # the charge spills along the columns: a trail, taller than wide
            ys, xs = np.nonzero(img.astype(float) - frame(clean, cam, k).image > 100)
            assert np.ptp(ys) >= np.ptp(xs) + 6
        assert np.array_equal(frame(bloom, cam, 0).image, frame(clean, cam, 0).image)  # no LED lit


def test_an_occluding_rock_hides_one_marker(mission):
    (clean_rover, clean), (_, hidden) = twins(mission(), {"occluding_rock": {"led": 2}})
    for cam in ("left", "right"):
        for led in range(4):
            u, v, energy = true_spots(clean_rover, led)[cam]
            f = frame(hidden, cam, led + 1)
            lost = window_sum(dia(clean, cam, led + 1) - dia(hidden, cam, led + 1), f, u, v)
            if led == 2:
                assert lost == pytest.approx(energy, rel=0.05)
            else:
                assert abs(lost) < 0.05 * energy
        # the rock is in the picture (all frames), not in the physics
        assert not np.array_equal(frame(clean, cam, 0).image, frame(hidden, cam, 0).image)


def test_the_lever_shadow_dims_its_markers_only_while_the_levers_are_raised(mission):
    shadow = {"leds": [2, 3], "attenuation": 0.1, "min_angle_deg": math.radians(10.0)}
    (_, clean), (_, lowered) = twins(mission(), {"lever_shadow": shadow})
    assert all(np.array_equal(a.image, b.image) for a, b in zip(clean.frames, lowered.frames, strict=True))
    (clean_rover, clean), (_, raised) = twins(mission(), {"lever_shadow": shadow}, levers_deg=20.0)
    for cam in ("left", "right"):
        for led in range(4):
            u, v, energy = true_spots(clean_rover, led)[cam]
            f = frame(raised, cam, led + 1)
            seen = window_sum(dia(raised, cam, led + 1), f, u, v) - window_sum(dia(clean, cam, led + 1), f, u, v)
            assert seen == pytest.approx(-0.9 * energy if led in (2, 3) else 0.0, abs=0.05 * energy)


def test_a_fault_of_a_fault_file_acts_through_the_rover_interface(mission):
    """The registered fault type starts and stops the image fault on the simulated head."""
    m = mission()
    rover = make_rover(m)
    registry = _host().registry("fault type")
    entry = registry.get("dead_led")
    from nkauto.spec import check_args

    params = check_args("fault 'dead_led'", entry.params, {"led": 3}, None, lambda s, v, m: s.check(v, m))
    fault = registry.make("dead_led", Build("dead_led", params, m))
    ctx = types.SimpleNamespace(rover=rover, t_s=rover.time_s)
    fault.start(ctx)
    assert rover.image_faults["dead_led"]["led"] == 3
    seq = rover.capture_sequence(CaptureRequest(leds=((), (3,)), windows=roi(rover)))
    u, v, energy = true_spots(rover, 3)["left"]
    assert abs(window_sum(dia(seq, "left", 1), frame(seq, "left", 1), u, v)) < 0.5 * energy
    fault.stop(ctx)
    assert rover.image_faults == {}


def test_the_new_fault_kinds_are_registered_with_specs():
    registry = _host().registry("fault type")
    expect = {"blooming": {"gain"}, "occluding_rock": {"led"},
              "lever_shadow": {"leds", "attenuation", "min_angle_deg"},
              "ih_vibration": {"rate", "vibration_px", "size_m"},
              "illumination_change": {"period_s", "dark_s", "depth"}, "dead_led": {"led"}}
    for kind, params in expect.items():
        entry = registry.get(kind)
        assert entry.plugin == "builtin" and entry.doc and set(entry.params) == params
        assert all(spec.doc for spec in entry.params.values()), kind
    assert registry.get("lever_shadow").params["min_angle_deg"].unit == "deg"


def test_truth_noise_has_a_simple_model_of_the_new_kinds():
    from nkauto_standins import TruthNoiseLocaliser

    class Rover:
        def __init__(self, faults, levers_deg=0.0):
            self.image_faults = faults
            self.cab_levers_rad = math.radians(levers_deg)

        def ground_truth(self):
            return types.SimpleNamespace(x=1.0, y=2.0, yaw=0.0)

    loc = TruthNoiseLocaliser(0.003, 0.005, np.random.default_rng(0))
    shadow = {"leds": [2, 3], "attenuation": 0.1, "min_angle_deg": math.radians(10), "t_start_s": 0}
    assert loc.fix(Rover({"blooming": {"gain": 200, "t_start_s": 0}}), 1.0).status.startswith("saturated")
    assert loc.fix(Rover({"occluding_rock": {"led": 1, "t_start_s": 0}}), 1.0).status == "3 markers: ambiguous pose"
    assert loc.fix(Rover({"occluding_rock": {"led": 1, "t_start_s": 0}}, 20.0), 1.0).ok
    assert loc.fix(Rover({"lever_shadow": shadow}), 1.0).ok
    assert loc.fix(Rover({"lever_shadow": shadow}, 20.0), 1.0).status == "2 markers: no pose"
    # the shadow defeats the cab-lever reconfiguration for a dead LED
    both = {"lever_shadow": shadow, "dead_led": {"led": 0, "t_start_s": 0}}
    assert loc.fix(Rover(both, 20.0), 1.0).status == "1 markers: no pose"


def test_the_catalogue_has_one_entry_per_kind_with_valid_parameters():
    from nkauto.mission import load_faults
    from nkauto.spec import check_args

    faults = load_faults(ROOT / "nkauto" / "library" / "catalogue.yaml")
    kinds = [f.kind for f in faults]
    assert len(kinds) == len(set(kinds)) == 15
    assert {"blooming", "occluding_rock", "lever_shadow"} <= set(kinds)
    registry = _host().registry("fault type")
    for f in faults:
        check_args(f"fault '{f.kind}'", registry.get(f.kind).params, f.params, f.mark, lambda s, v, m: s.check(v, m))


def test_no_flight_code_reads_the_true_head():
    """``head_truth`` is for benchmarks and tests: no core module and no plugin but the simulated
    rover itself (and a plugin's benchmark) calls it."""
    readers = []
    for path in sorted([*(ROOT / "nkauto").rglob("*.py"), *(ROOT / "plugins").rglob("*.py")]):
        rel = path.relative_to(ROOT)
        if rel.parts[:2] == ("plugins", "nkauto_sim") or path.stem == "bench" or path.stem.startswith("bench_") \
                or "bench" in rel.parts:
            continue
        if "head_truth" in path.read_text():
            readers.append(str(rel))
    assert readers == []


def test_bench_render_times_a_fix_per_range_and_rejects_bad_ranges(capsys):
    """``nkauto bench render``: a row per range with both cameras' windows (smaller further out)
    and the driving and standing times; a bad ``--ranges`` is one line and exit 2."""
    from nkauto.cli import main

    assert main(["bench", "render", "--mission", str(ROOT / "missions" / "demo.yaml"), "--repeats", "1",
                 "--ranges", "2,8"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.strip()[:1].isdigit()]
    assert [float(r[0]) for r in rows] == [2.0, 8.0]
    widths = [int(r[1].split("x")[0]) for r in rows]
    assert widths[0] > widths[1]                     # the rover looks smaller at 8 m
    assert all(float(r[3]) > 0 and float(r[4]) > 0 for r in rows)
    with pytest.raises(SystemExit) as e:
        main(["bench", "render", "--ranges", "two"])
    assert e.value.code == 2
    assert "expected ranges in metres" in capsys.readouterr().err


def test_bench_hidden_compares_the_dems_viewsheds_with_the_renderers_lines_of_sight(capsys):
    """``nkauto bench hidden``: a row per DEM (the ground's, the world's) and margin, with the
    seen points, the truly hidden ones and the predicted ones."""
    from nkauto.cli import main

    assert main(["bench", "hidden", "--mission", str(ROOT / "missions" / "ring_survey.yaml"), "--points", "300"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith(("ground DEM", "simulated"))]
    assert len(rows) == 4
    seen = [int(r.split()[-5]) for r in rows]
    assert seen[2] == 300 and 0 < seen[0] <= 300      # the ground's DEM has unseen ground, the world none
