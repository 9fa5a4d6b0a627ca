"""nkauto.mission: loading mission files, and one broken file per kind of mistake."""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from nkauto.errors import MissionError, UserError
from nkauto.mission import (
    LEVELS,
    ControlModel,
    RoverModel,
    load_faults,
    load_mission,
    mission_json_schema,
)
from nkauto.mission.format import library_json_schema
from nkauto.yaml_source import LMap

HERE = Path(__file__).parent
ROOT = HERE.parent
BROKEN = HERE / "broken"
DATA = HERE / "data"

# file -> (file the error is in, relative to tests/broken; line; column; message fragment)
BROKEN_CASES = {
    "yaml_syntax.yaml": (None, 13, 1, "expected ',' or '}': '{' opened at line 12 is not closed"),
    "tab_indent.yaml": (None, 7, 1, "tab character in indentation; indent with spaces"),
    "duplicate_key.yaml": (None, 10, 3, "duplicate key 'lander' (first defined at line 6)"),
    "unknown_key.yaml": (None, 6, 32, "world.lander: unknown key 'radus_m' "
                                      "(did you mean 'radius_m'?)"),
    "wrong_type.yaml": (None, 9, 22, "world.tether.budget_m: expected a length, e.g. 0.3 or "
                                     "'30 cm'; got the text 'thirty metres'"),
    "wrong_unit.yaml": (None, 6, 42, "world.lander.radius_m: expected a length, e.g. 0.3 or "
                                     "'30 cm'; 'deg' is an angle"),
    "missing_required.yaml": (None, 8, 18, "world.rover.start: missing required key "
                                           "'position_m'"),
    "bad_level.yaml": (None, 17, 12, "routines[0].level: 'activty' is not one of: actuation, "
                                     "action, piloting, task, activity, compound_task "
                                     "(did you mean 'activity'?)"),
    "misspelt_key.yaml": (None, 17, 5, "routines[0]: unknown key 'levle' "
                                       "(did you mean 'level'?)"),
    "include_cycle.yaml": ("lib/cycle_b.yaml", 4, 5,
                           "include cycle: lib/cycle_a.yaml -> lib/cycle_b.yaml -> "
                           "lib/cycle_a.yaml"),
    "include_escape.yaml": (None, 15, 11, "include escapes the mission directory: "
                                          "'../../outside.yaml'"),
    "missing_include.yaml": (None, 15, 11, "include file 'lib/nope.yaml' not found"),
    "python_tag.yaml": (None, 3, 14, "tag '!!python/object/apply:os.system' is not allowed: "
                                     "mission files are plain data"),
    "billion_laughs.yaml": (None, 20, 10, "too many alias expansions"),
    "nonconvex_rock.yaml": (None, 11, 59, "rock polygon is not convex (it turns inward at "
                                          "vertex 4, (3.5, 3.3))"),
    "site_in_lander.yaml": (None, 13, 19, "site 'B' at (0.2, -0.1) is inside the lander "
                                          "(radius 0.5 m around (0, 0))"),
    "site_outside_terrain.yaml": (None, 13, 21, "site 'far' at (12, 1) is outside the terrain"),
    "missing_heightmap.yaml": (None, 5, 16, "heightmap file 'terrain/missing.npy' not found"),
    "tiny_resolution.yaml": (None, 5, 48, "is too many cells (at most 4000000); use a coarser resolution_m"),
    "negative_seed.yaml": (None, 6, 33, "world.rock_field.seed: must be at least 0; got -3"),
    "huge_number.yaml": (None, 9, 22, "a whole number of 400 digits is out of range (at most 30 digits)"),
    "missing_ground_dem.yaml": (None, 16, 8, "ground.dem 'terrain/no_such_dem.yaml': no such file"),
    "bad_version.yaml": (None, 1, 9, "unsupported format version 2"),
    "empty.yaml": (None, 1, 1, "the file is empty"),
    "duplicate_routine.yaml": (None, 17, 11, "routine 'reach_site' is defined twice: here and "
                                             "at tests/broken/lib/routines.yaml:3:11"),
    "terrain_both.yaml": (None, 6, 5, "world.terrain: 'heightmap' cannot be combined with "
                                      "'generate'"),
    "plan_two_calls.yaml": (None, 14, 5, "plan[0]: expected one routine call"),
}


def test_every_broken_file_has_a_case():
    assert sorted(p.name for p in BROKEN.glob("*.yaml")) == sorted(BROKEN_CASES)
    assert len(BROKEN_CASES) >= 14


@pytest.mark.parametrize("name", sorted(BROKEN_CASES))
def test_broken_mission(name, monkeypatch):
    monkeypatch.chdir(HERE.parent)  # marks show paths as given: tests/broken/...
    where, line, col, fragment = BROKEN_CASES[name]
    path = f"tests/broken/{name}"
    with pytest.raises(MissionError) as info:
        load_mission(path)
    err = info.value
    shown = f"tests/broken/{where or name}"
    assert str(err).startswith(f"{shown}:{line}:{col}: "), str(err)
    assert fragment in str(err), str(err)
    assert "\n" not in str(err)


def test_missing_mission_file(tmp_path):
    with pytest.raises(UserError) as info:
        load_mission(tmp_path / "nope.yaml")
    assert str(info.value).endswith("nope.yaml: no such file")


# ---------------------------------------------------------------------- a valid mission


@pytest.fixture(scope="module")
def minimal():
    return load_mission(DATA / "minimal.yaml")


def test_minimal_si_values(minimal):
    m = minimal
    assert m.name == "minimal" and m.seed == 7 and m.description == "smallest useful mission"
    w = m.world
    assert w.lander.radius_m == pytest.approx(0.3)  # "30 cm"
    assert w.lander.tether_anchor_m == (0.3, 0.0)
    assert w.rover.start_heading_rad == pytest.approx(math.pi / 2)  # heading_deg: 90
    assert w.rover.max_speed_m_s == pytest.approx(0.005)  # "5 mm/s"
    assert m.control.heading_tolerance_rad == pytest.approx(math.radians(3))
    assert m.control.time_limit_s == pytest.approx(7200)  # "2 h"
    assert m.sites["B"].position_m == (pytest.approx(-1.5), 3.0)  # "-150 cm"
    assert m.sites["A"].priority == 2 and m.sites["A"].comment == "basalt"
    assert m.sites["A"].mark.line == 28
    assert w.tether_budget_m == 30.0 and w.imaging_head_height_m == 1.5
    assert (w.dt_s, w.gravity_m_s2) == (0.05, 3.71)


def test_minimal_terrain_soil_rocks(minimal):
    w = minimal.world
    t = w.terrain
    assert t.heights.shape == (201, 201) and t.resolution_m == 0.1
    assert t.origin_m == (-10.0, -10.0)
    assert np.isfinite(t.heights).all()
    # 2 deg tilt along x: the +x edge is higher than the -x edge on average
    assert t.heights[:, -1].mean() - t.heights[:, 0].mean() == pytest.approx(
        20 * math.tan(math.radians(2)), abs=0.1)
    sand = w.soils[0]
    assert sand.name == "loose_sand" and len(sand.polygon_m) == 24
    assert (sand.traction, sand.slip) == (0.35, 0.25)
    assert (sand.sinkage_rate, sand.max_sinkage_m) == (0.0, 0.0)  # from default_soil
    assert w.default_soil.traction == 0.7 and w.default_soil.slip == 0.03
    tri, round_rock = w.rocks[0], w.rocks[1]
    assert tri.height_m == pytest.approx(0.1)  # "10 cm"
    assert _area(tri.polygon_m) > 0  # written clockwise, stored counter-clockwise
    assert len(round_rock.polygon_m) == 12
    field = w.rocks[2:]
    assert len(field) == 10
    for rock in field:
        assert _area(rock.polygon_m) > 0 and 0.02 <= rock.height_m <= 0.2
        centre = rock.polygon_m.mean(axis=0)
        assert np.hypot(*centre) >= w.lander.radius_m + 0.4
        for site in minimal.sites.values():
            assert np.hypot(*(centre - site.position_m)) >= 0.4


def test_minimal_is_deterministic(minimal):
    again = load_mission(DATA / "minimal.yaml")
    assert np.array_equal(again.world.terrain.heights, minimal.world.terrain.heights)
    for a, b in zip(again.world.rocks, minimal.world.rocks):
        assert np.array_equal(a.polygon_m, b.polygon_m)


def test_minimal_library_plan_plugins_faults(minimal):
    m = minimal
    assert list(m.routines) == ["reach_site", "excursion"]
    reach = m.routines["reach_site"]
    assert reach.level == "task" and reach.params == {"site": "site", "heading_deg": "angle"}
    assert reach.source == (DATA / "lib" / "standard.yaml").resolve()
    assert reach.mark.file.endswith("lib/standard.yaml") and reach.mark.line == 3
    assert isinstance(reach.tree, LMap) and "sequence" in reach.tree
    assert m.routines["excursion"].level in LEVELS
    [strategy] = m.strategies
    assert (strategy.name, strategy.events, strategy.max_attempts) == (
        "relocalise", ["off_track", "lost"], 2)
    [step] = m.plan
    assert step.routine == "excursion" and step.args == {"sites": ["A", "B"]}
    assert isinstance(step.args, LMap) and step.mark.line == 36
    assert m.plugins == {"rover": "pymunk_world", "localiser": "truth_noise",
                         "planner": "straight_line"}
    assert isinstance(m.plugin_options["truth_noise"], LMap)
    assert m.plugin_options["truth_noise"] == {"sigma_m": 0.005}
    [fault] = m.faults
    assert (fault.kind, fault.start_s, fault.duration_s) == ("loose_soil", 60.0, None)
    assert fault.params == {"traction": 0.2} and fault.params.value_marks["traction"].line == 38
    assert m.files == [(DATA / "minimal.yaml").resolve(), (DATA / "lib/standard.yaml").resolve()]
    assert m.path == (DATA / "minimal.yaml").resolve()


# ---------------------------------------------------------------------- written in tmp_path

BASE = """\
nkauto: 1
name: t
world:
  terrain: {TERRAIN}
  lander: {position_m: [0, 0], radius_m: 0.5}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [0.9, 0]}}
  tether: {budget_m: 30}
plugins: {}
sites: {A: {position_m: [2, 1]}}
plan: [{excursion: null}]
"""
GENERATED = "{generate: {size_m: [10, 10]}}"


def write(tmp_path: Path, text: str, name: str = "m.yaml") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_defaults_come_from_the_model(tmp_path):
    m = load_mission(write(tmp_path, BASE.replace("{TERRAIN}", GENERATED)))
    r = m.world.rover
    for f in dataclasses.fields(RoverModel):
        if f.default is not dataclasses.MISSING:
            assert getattr(r, f.name) == pytest.approx(f.default), f.name
    assert m.control == ControlModel()
    assert m.seed == 0 and m.description == "" and m.routines == {} and m.faults == []
    assert m.world.lander.tether_anchor_m == (0.0, 0.0)
    assert m.plan[0].args == {} and m.plugins == {} and m.plugin_options == {}


def test_heightmap(tmp_path):
    heights = np.linspace(0, 1, 80 * 60).reshape(60, 80).astype(np.float32)
    np.save(tmp_path / "h.npy", heights)
    terrain = "{heightmap: h.npy, resolution_m: 10 cm}"
    m = load_mission(write(tmp_path, BASE.replace("{TERRAIN}", terrain)))
    t = m.world.terrain
    assert t.heights.dtype == np.float64 and t.heights.shape == (60, 80)
    assert t.origin_m == (pytest.approx(-3.95), pytest.approx(-2.95))  # centred on 0, 0
    terrain = "{heightmap: h.npy, resolution_m: 0.5, origin_m: [-1, -1]}"
    m = load_mission(write(tmp_path, BASE.replace("{TERRAIN}", terrain)))
    assert m.world.terrain.origin_m == (-1.0, -1.0)


@pytest.mark.parametrize("array, fragment", [
    (np.zeros((4, 4, 2)), "must be a 2-D grid (ny, nx); its shape is (4, 4, 2)"),
    (np.array([[0.0, np.nan], [0.0, 0.0]] * 20), "non-finite values (NaN or inf), the first "
                                                 "at row 0, column 1"),
    (np.array([["a", "b"], ["c", "d"]]), "must hold numbers"),
    (np.zeros((1, 40)), "at least 2 x 2 cells"),
    (b"not an npy file", "not a .npy array file"),
])
def test_bad_heightmaps(tmp_path, array, fragment):
    if isinstance(array, bytes):
        (tmp_path / "h.npy").write_bytes(array)
    else:
        np.save(tmp_path / "h.npy", array)
    path = write(tmp_path, BASE.replace("{TERRAIN}", "{heightmap: h.npy, resolution_m: 0.5}"))
    with pytest.raises(MissionError) as info:
        load_mission(path)
    assert fragment in info.value.message
    assert (info.value.mark.line, info.value.mark.col) == (4, 24)  # the heightmap value


def test_includes_relative_nested_and_shared(tmp_path):
    lib = "nkauto: 1\ninclude: [common.yaml]\nroutines:\n  - {name: %s, level: task, tree: x}\n"
    write(tmp_path, lib % "one", "lib/a.yaml")
    write(tmp_path, lib % "two", "lib/b.yaml")
    write(tmp_path, "nkauto: 1\nroutines: [{name: shared, level: action, tree: y}]\n",
          "lib/common.yaml")
    text = BASE.replace("{TERRAIN}", GENERATED) + "include: [lib/a.yaml, lib/b.yaml]\n"
    m = load_mission(write(tmp_path, text))
    assert list(m.routines) == ["shared", "one", "two"]
    assert [p.name for p in m.files] == ["m.yaml", "a.yaml", "common.yaml", "b.yaml"]


def test_include_symlink_escape(tmp_path):
    outside = write(tmp_path, "nkauto: 1\n", "outside.yaml")
    (tmp_path / "mission").mkdir()
    (tmp_path / "mission" / "lib.yaml").symlink_to(outside)
    text = BASE.replace("{TERRAIN}", GENERATED) + "include: [lib.yaml]\n"
    with pytest.raises(MissionError, match="include escapes the mission directory"):
        load_mission(write(tmp_path, text, "mission/m.yaml"))


def test_a_shipped_library_is_included_by_name_from_anywhere(tmp_path):
    """``nkauto:standard`` is the package's own file, found from a folder outside the repo; an
    unknown name and a path leaving the folder are located errors that say what nkauto ships."""
    from nkauto import library

    text = BASE.replace("{TERRAIN}", GENERATED) + "include: [nkauto:standard]\n"
    m = load_mission(write(tmp_path, text))
    assert {"reach_site", "visit_site", "excursion"} <= set(m.routines)
    assert m.routines["reach_site"].source == library.DIRECTORY / "standard.yaml"
    assert "back_into_view" in {s.name for s in m.strategies}
    for entry, fragment in (("nkauto:standrd", "nkauto ships no such file (it ships nkauto:standard)"),
                            ("nkauto:../x", "nkauto ships no such file"),
                            ("nkauto:catalogue", "that is a fault file (for --faults), not a routine library"),
                            ("../outside.yaml", "or include a library nkauto ships by name: nkauto:standard")):
        text = BASE.replace("{TERRAIN}", GENERATED) + f"include: ['{entry}']\n"
        with pytest.raises(MissionError) as info:
            load_mission(write(tmp_path, text))
        assert fragment in str(info.value) and info.value.mark is not None and info.value.mark.line > 1


def test_an_include_must_be_a_library(tmp_path):
    write(tmp_path, "nkauto: 1\nname: nope\n", "lib.yaml")
    text = BASE.replace("{TERRAIN}", GENERATED) + "include: [lib.yaml]\n"
    with pytest.raises(MissionError) as info:
        load_mission(write(tmp_path, text))
    assert info.value.mark.file.endswith("lib.yaml") and "unknown key 'name'" in str(info.value)


@pytest.mark.parametrize("change, fragment", [
    (("radius_m: 0.5}", "radius_m: 0.5}\n  rock_field: {count: 500, annulus_m: [1, 1.2]}"),
     "could place only"),
    (("radius_m: 0.5}", "radius_m: 0.5}\n  rock_field: {count: 2, radius_m: [0.2, 0.1]}"),
     "expected [min, max] with min <= max"),
    (("position_m: [0.9, 0]", "position_m: [0.2, 0]"), "the rover start (0.2, 0) is inside"),
    (("name: t", "name: t\nnkauto: 1"), "duplicate key 'nkauto'"),
    (("plan: [{excursion: null}]", "plan: []"), "plan: expected at least 1 item"),
    (("plugins: {}", "plugins: {rover: Pymunk}"), "plugins.rover: 'Pymunk' is not valid"),
    (("radius_m: 0.5}", "radius_m: 0.5}\n  soil: [{polygon_m: [[0, 0], [1, 1], [1, 0], "
                        "[0, 1]]}]"), "soil patch polygon crosses itself"),
    (("radius_m: 0.5}", "radius_m: 0.5}\n  rocks: [{polygon_m: [[0, 0], [1, 1], [2, 2]], "
                        "height_m: 1}]"), "rock polygon has no area"),
    (("sites: {A:", "sites: {A-1:"), "sites: 'A-1' is not valid here"),
])
def test_more_mistakes(tmp_path, change, fragment):
    text = BASE.replace("{TERRAIN}", GENERATED).replace(*change)
    with pytest.raises(MissionError) as info:
        load_mission(write(tmp_path, text))
    assert fragment in str(info.value)
    assert info.value.mark is not None


def test_load_faults(tmp_path):
    path = write(tmp_path, "faults:\n  - {kind: wheel_stall, start_s: 2 min, duration_s: 30, "
                           "track: left}\n  - {kind: lost}\n", "faults.yaml")
    stall, lost = load_faults(path)
    assert (stall.kind, stall.start_s, stall.duration_s) == ("wheel_stall", 120.0, 30.0)
    assert stall.params == {"track": "left"} and stall.params.value_marks["track"].line == 2
    assert (lost.start_s, lost.duration_s, lost.params) == (0.0, None, {})
    path = write(tmp_path, "nkauto: 1\nfaults: []\nroutines: []\n", "bad.yaml")
    with pytest.raises(MissionError, match="unknown key 'routines'"):
        load_faults(path)


def test_faults_placed_by_share_of_the_run(tmp_path):
    path = write(tmp_path, "faults:\n  - {kind: lost, start_frac: 0.4}\n", "rel.yaml")
    (lost,) = load_faults(path)
    assert lost.start_frac == 0.4 and math.isnan(lost.start_s)   # placed before the run
    path = write(tmp_path, "faults:\n  - {kind: lost, start_s: 10, start_frac: 0.4}\n", "both.yaml")
    with pytest.raises(MissionError, match="start_s or start_frac, not both") as info:
        load_faults(path)
    assert info.value.mark is not None and info.value.mark.line == 2
    path = write(tmp_path, "faults:\n  - {kind: lost, start_frac: 1.5}\n", "over.yaml")
    with pytest.raises(MissionError, match="start_frac"):
        load_faults(path)


def test_json_schema():
    schema = mission_json_schema()
    json.dumps(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert set(schema["required"]) == {"nkauto", "name", "world", "plugins", "sites", "plan"}
    props = schema["properties"]
    assert props["nkauto"]["enum"] == [1]
    routine = props["routines"]["items"]
    assert routine["properties"]["level"]["enum"] == list(LEVELS)
    assert "type" not in routine["properties"]["tree"]  # free-form, checked by the builder
    lander = props["world"]["properties"]["lander"]
    assert "anyOf" in lander["properties"]["radius_m"]
    assert len(props["world"]["properties"]["terrain"]["oneOf"]) == 2
    assert props["plan"]["minItems"] == 1
    assert library_json_schema()["required"] == ["nkauto"]


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) / 2


def test_json_schema_agrees_with_the_loader():
    jsonschema = pytest.importorskip("jsonschema")
    from nkauto.yaml_source import load_yaml, plain
    validator = jsonschema.Draft202012Validator(mission_json_schema())
    jsonschema.Draft202012Validator.check_schema(mission_json_schema())
    assert not list(validator.iter_errors(plain(load_yaml(DATA / "minimal.yaml"))))
    for name in ("unknown_key.yaml", "wrong_type.yaml", "wrong_unit.yaml", "bad_level.yaml",
                 "missing_required.yaml", "bad_version.yaml", "terrain_both.yaml"):
        assert list(validator.iter_errors(plain(load_yaml(BROKEN / name)))), name


def test_strategy_guard_fields_are_loaded_and_checked(tmp_path):
    from nkauto.errors import MissionError
    from nkauto.mission import load_mission

    base = (Path(__file__).parent / "data" / "semantic_base.yaml").read_text()
    good = base.replace("      max_attempts: 2\n", "      max_attempts: 2\n      category: measurement\n"
                        "      hypotheses: [fix_outliers]\n      min_severity: 0.5\n      max_remaining_m: 2 m\n"
                        "      cost: 20\n", 1)
    (tmp_path / "good.yaml").write_text(good)
    s = load_mission(tmp_path / "good.yaml").strategies[0]
    assert (s.category, s.hypotheses, s.min_severity, s.max_remaining_m, s.cost) == \
        ("measurement", ["fix_outliers"], 0.5, 2.0, 20.0)
    bad = good.replace("category: measurement", "category: measurment")
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(MissionError) as err:
        load_mission(tmp_path / "bad.yaml")
    assert "measurment" in str(err.value) and err.value.mark is not None


def test_an_unknown_plugin_role_is_a_located_error(tmp_path):
    text = (ROOT / "missions" / "demo.yaml").read_text().replace("  rover: pymunk_world\n",
                                                                  "  rover: pymunk_world\n  camera: foo\n")
    shutil.copytree(ROOT / "missions" / "terrain", tmp_path / "terrain")
    (tmp_path / "m.yaml").write_text(text)
    with pytest.raises(MissionError) as info:
        load_mission(tmp_path / "m.yaml")
    line = text.splitlines().index("  camera: foo") + 1
    assert info.value.mark.line == line and "unknown key 'camera'" in info.value.message


def test_a_plugin_option_naming_a_missing_file_is_a_located_error(tmp_path):
    from nkauto.run.prepare import load_prepared

    shutil.copytree(ROOT / "missions" / "terrain", tmp_path / "terrain")
    shutil.copytree(ROOT / "missions" / "calibration", tmp_path / "calibration")
    text = (ROOT / "missions" / "demo.yaml").read_text()
    (tmp_path / "m.yaml").write_text(text)
    load_prepared(tmp_path / "m.yaml")   # the calibration file is there
    (tmp_path / "m.yaml").write_text(text.replace("calibration/demo.yaml", "calibration/nohead.yaml"))
    with pytest.raises(MissionError) as info:
        load_prepared(tmp_path / "m.yaml")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "calibration: calibration/demo.yaml" in s)
    assert info.value.mark.line == line and "'calibration/nohead.yaml': no such file" in info.value.message


@pytest.mark.parametrize("case, fragment", [
    ("nul", "a file name cannot contain a NUL byte"),
    ("long", "cannot be opened: File name too long"),
    ("loop", "cannot be opened: Too many levels of symbolic links"),
    ("fifo", "is not a regular file (a FIFO, socket or device)"),
    ("folder", "is a folder"),
])
def test_unusable_file_names_are_located_errors_not_tracebacks_or_hangs(tmp_path, case, fragment):
    """Issue 16's mutations: a NUL byte or a 300-character include, an include that is a symlink
    loop, a FIFO as heightmap (np.load would block on it for ever), a folder as heightmap."""
    import os

    include, terrain = "", GENERATED
    if case == "nul":
        include = 'include: ["lib\\0.yaml"]\n'
    elif case == "long":
        include = f"include: [{'a' * 300}.yaml]\n"
    elif case == "loop":
        os.symlink("loop.yaml", tmp_path / "loop.yaml")
        include = "include: [loop.yaml]\n"
    elif case == "fifo":
        os.mkfifo(tmp_path / "h.npy")
        terrain = "{heightmap: h.npy, resolution_m: 0.1}"
    else:
        (tmp_path / "h.npy").mkdir()
        terrain = "{heightmap: h.npy, resolution_m: 0.1}"
    with pytest.raises(MissionError) as info:
        load_mission(write(tmp_path, BASE.replace("{TERRAIN}", terrain) + include))
    assert fragment in str(info.value) and info.value.mark is not None and info.value.mark.line > 1


FOUR_STRUCTURAL = """\
nkauto: 1
name: four_errors
world:
  terrain:
    generate: {size_m: [8, 8], resolution_m: 0.1}
  lander: {position_m: [0, 0], radius_m: -0.5, tether_anchor_m: [0.5, 0]}
  rover: {start: {position_m: [0.9, 0], heading_deg: 0}, colour: red}
  imaging_head: {height_m: 1.5}
  tether: {budget_m: 20}
control: {rate_hz: 1, tolerance_m: 5 meters}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: straight_line}
sites:
  A: {position_m: [2, 1, 3]}
plan:
  - excursion: {sites: [A]}
"""

FOUR_SEMANTIC = """\
nkauto: 1
name: four_errors
include: [nkauto:standard]
world:
  terrain:
    generate: {size_m: [8, 8], resolution_m: 0.1}
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  rover: {start: {position_m: [0.9, 0], heading_deg: 0}}
  imaging_head: {height_m: 1.5}
  tether: {budget_m: 20}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: straight_lin}
sites:
  A: {position_m: [2, 1]}
routines:
  - {name: r1, level: task, tree: {sequence: [localise, {wiat: {seconds: 2}}]}}
  - {name: r2, level: task, tree: {sequence: [localise, {wait: {secs: 2}}]}}
plan:
  - excursion: {sites: [A, Q]}
"""


def test_every_misplaced_site_is_reported_in_one_run(tmp_path, capsys):
    """A site inside the lander and another off the terrain: two located lines, one run."""
    from nkauto.cli import main

    text = ((ROOT / "missions") / "demo.yaml").read_text()
    assert "  A: {position_m: [2.0, 0.9]" in text and "  B: {position_m:" in text
    import re

    text = text.replace("  A: {position_m: [2.0, 0.9]", "  A: {position_m: [0.1, 0.1]")
    text = re.sub(r"  B: \{position_m: \[[^\]]*\]", "  B: {position_m: [300, 0]", text)
    shutil.copytree((ROOT / "missions"), tmp_path / "m", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    (tmp_path / "m" / "demo.yaml").write_text(text)
    assert main(["validate", str(tmp_path / "m" / "demo.yaml")]) == 2
    err = capsys.readouterr().err
    assert "site 'A' at (0.1, 0.1) is inside the lander" in err and "site 'B' at (300, 0) is outside the terrain" in err
    assert err.count("\n") == 2, err


def _validate_r2(tmp_path, capsys, tree: str) -> str:
    """``nkauto validate`` on FOUR_SEMANTIC with routine r2's tree replaced by ``tree``: its
    stderr (the exit status must be 2)."""
    from nkauto.cli import main

    text = FOUR_SEMANTIC.replace("{sequence: [localise, {wait: {secs: 2}}]}", tree)
    assert text != FOUR_SEMANTIC
    path = tmp_path / "m.yaml"
    path.write_text(text)
    assert main(["validate", str(path)]) == 2
    return capsys.readouterr().err


def test_two_mistakes_in_one_routine_are_both_reported(tmp_path, capsys):
    """A misspelt leaf does not hide its sibling's wrong unit: both lines, each naming the routine."""
    err = _validate_r2(tmp_path, capsys, "{sequence: [spinn, {rotate_to: {heading_deg: 2 m}}]}")
    assert "unknown leaf type or routine 'spinn' in routine 'r2'" in err, err
    assert "'rotate_to' (in routine 'r2') parameter 'heading_deg': expected an angle" in err, err


def test_two_unknown_names_in_one_mapping_are_both_reported(tmp_path, capsys):
    """Two misspelt parameters of one leaf: a line each, at each key, and no extra line for the
    required parameter that one of them misspells."""
    err = _validate_r2(tmp_path, capsys, "{sequence: [localise, {wait: {secs: 2, sekonds: 3}}]}")
    assert "has no parameter 'secs'" in err and "has no parameter 'sekonds'" in err, err
    assert "needs parameter" not in err, err


@pytest.mark.parametrize("text, expected", [
    (FOUR_STRUCTURAL, [(6, 42, "world.lander.radius_m: must be more than 0 m"),
                       (7, 58, "world.rover: unknown key 'colour'"),
                       (10, 36, "control.tolerance_m: expected a length"),
                       (13, 19, "sites.A.position_m: expected [x, y]")]),
    (FOUR_SEMANTIC, [(11, 65, "unknown planner 'straight_lin'"),
                     (15, 58, "unknown leaf type or routine 'wiat' in routine 'r1'"),
                     (16, 65, "'wait' (in routine 'r2') has no parameter 'secs'"),
                     (18, 28, "unknown site 'Q'")]),
], ids=["structure", "plugins-trees-plan"])
def test_validate_reports_every_independent_error_in_one_run(tmp_path, capsys, text, expected):
    """Four independent mistakes (different keys, routines, plan steps): four located lines
    from one validate run, in file order, exit 2, no traceback."""
    from nkauto.cli import main

    path = tmp_path / "four.yaml"
    path.write_text(text)
    assert main(["validate", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 4, lines
    for line, (row, col, fragment) in zip(lines, expected):
        assert line.startswith(f"{path}:{row}:{col}: "), line
        assert fragment in line, line


def test_a_misspelt_required_key_is_one_problem_not_two(tmp_path):
    """'levle' is an unknown key with a did-you-mean; the missing 'level' is the same mistake."""
    with pytest.raises(MissionError) as err:
        load_mission(BROKEN / "misspelt_key.yaml")
    assert "\n" not in str(err.value) and "missing required key" not in str(err.value)
