"""nkauto.spec: validation with units and marks, and the JSON Schema from the same specs."""
from __future__ import annotations

import json
import math
import re

import pytest

from nkauto.errors import Mark, MissionError
from nkauto.spec import (
    IDENT,
    Bool,
    Enum,
    Int,
    ListOf,
    MapOf,
    Num,
    Obj,
    OneOf,
    Raw,
    Spec,
    Str,
    Vec2,
    parse_quantity,
)
from nkauto.yaml_source import LList, LMap, load_yaml_text


def fails(spec: Spec, value, path: str = "x") -> MissionError:
    with pytest.raises(MissionError) as info:
        spec.check(value, None, path)
    return info.value


@pytest.mark.parametrize("unit, value, si", [
    ("m", 0.3, 0.3), ("m", 2, 2.0), ("m", "30 cm", 0.3), ("m", "30cm", 0.3),
    ("m", "1e-3 m", 0.001), ("m", "-5 mm", -0.005), ("s", "2 min", 120.0), ("s", "1 h", 3600.0),
    ("s", "250 ms", 0.25), ("m/s", "5 mm/s", 0.005), ("m/s", "3.6 km/h", 1.0),
    ("deg", 90, math.pi / 2), ("deg", "90 deg", math.pi / 2), ("deg", "1 rad", 1.0),
    ("deg", "180°", math.pi), ("kg", "2500 g", 2.5), ("m/s^2", "3.71 m/s^2", 3.71),
    ("Hz", "2 kHz", 2000.0), (None, 0.7, 0.7),
])
def test_num_converts_to_si(unit, value, si):
    out = Num(unit).check(value)
    assert isinstance(out, float) and out == pytest.approx(si)


def test_num_errors_name_the_dimension():
    e = fails(Num("m"), "3 deg", "world.lander.radius_m")
    assert e.message == ("world.lander.radius_m: expected a length, e.g. 0.3 or '30 cm'; "
                         "'deg' is an angle")
    assert "expected an angle, e.g. 90 or '90 deg'; 'm' is a length" in fails(Num("deg"),
                                                                                "1 m").message
    assert "expected a speed, e.g. 0.005 or '5 mm/s'" in fails(Num("m/s"), "5 mm").message
    assert "boolean" in fails(Num("m"), True).message
    assert "'30' has no unit: write 30 (in m) or '30 m'" in fails(Num("m"), "30").message
    assert "got the text 'far'" in fails(Num("m"), "far").message
    e = fails(Num("m"), "3 cms")
    assert "unknown unit 'cms'" in e.message and e.hint == "did you mean 'cm'?"
    assert "expected a number" in fails(Num(), "3").message
    assert "finite" in fails(Num("m"), math.inf).message
    assert "a list" in fails(Num("m"), [1]).message
    assert "nothing" in fails(Num("m"), None).message


def test_num_bounds_are_in_the_keys_unit():
    assert "must be more than 0 m; got 0 m" in fails(Num("m", gt=0), 0).message
    assert "must be at most 90 deg; got 100 deg" in fails(Num("deg", max=90), "100 deg").message
    assert "must be at least 1 m; got 0.5 m" in fails(Num("m", min=1), "50 cm").message
    assert Num("deg", max=90).check("90 deg") == pytest.approx(math.pi / 2)
    assert Num("m", default=None).check(None) is None


def test_parse_quantity():
    assert parse_quantity("30 cm") == (pytest.approx(0.3), "length", "cm")
    assert parse_quantity(" 4 ") == (4.0, None, None)
    with pytest.raises(ValueError):
        parse_quantity("lots")


def test_int_bool_str_enum():
    assert Int().check(3) == 3 and Int().check(4.0) == 4
    assert "whole number" in fails(Int(), 2.5).message
    assert "whole number" in fails(Int(), True).message
    assert "at least 1" in fails(Int(min=1), 0).message
    assert Bool().check(False) is False
    assert "true or false" in fails(Bool(), "yes").message
    assert Str().check("x") == "x"
    e = fails(Str(), 12)
    assert "expected text" in e.message and e.hint == "quote it: '12'"
    e = fails(Str(IDENT, pattern_doc="an identifier"), "Reach Site")
    assert "'Reach Site' is not valid here: expected an identifier" in e.message
    levels = Enum(["actuation", "task", "activity"])
    assert levels.check("task") == "task"
    e = fails(levels, "activty", "routines[0].level")
    assert e.message.startswith("routines[0].level: 'activty' is not one of: actuation, task")
    assert e.hint == "did you mean 'activity'?"
    assert Enum([1]).check(1) == 1
    assert fails(Enum([1]), True)


def test_vec2_and_lists():
    assert Vec2("m").check([1, "20 cm"]) == (1.0, pytest.approx(0.2))
    assert "expected [x, y]" in fails(Vec2("m"), [1]).message
    assert "expected [x, y]" in fails(Vec2("m"), "1, 2").message
    assert Vec2("deg").check([90, 0]) == (pytest.approx(math.pi / 2), 0.0)
    doc = load_yaml_text("v: [1, 2, oops]\n", "f.yaml")
    e = pytest.raises(MissionError, ListOf(Num("m")).check, doc["v"], doc.mark, "v").value
    assert e.mark == Mark("f.yaml", 1, 11) and e.message.startswith("v[2]: expected a length")
    out = ListOf(Int()).check(load_yaml_text("- 1\n- 2\n", "f.yaml"))
    assert isinstance(out, LList) and out.item_marks[1] == Mark("f.yaml", 2, 3)
    assert "at least 3 items" in fails(ListOf(Int(), min_len=3), [1]).message
    assert "exactly 3 items" in fails(ListOf(Int(), min_len=3, max_len=3), [1, 2, 3, 4]).message


def test_map_of():
    spec = MapOf(Num("m"), key_pattern=r"[A-Z]+", key_doc="capital letters")
    doc = load_yaml_text("A: 1\nb: 2\n", "f.yaml")
    e = pytest.raises(MissionError, spec.check, doc, doc.mark, "sites").value
    assert e.mark == Mark("f.yaml", 2, 1) and "expected capital letters" in e.message
    out = spec.check(load_yaml_text("A: 10 cm\n", "f.yaml"))
    assert isinstance(out, LMap) and out["A"] == pytest.approx(0.1)
    assert out.value_marks["A"] == Mark("f.yaml", 1, 4)


LANDER = Obj({
    "position_m": Vec2("m", default=[0, 0]),
    "radius_m": Num("m", gt=0, doc="footprint radius"),
    "legs": Int(default=None),
    "inner": Obj({"a": Bool(default=True)}, default={}),
}, required=("radius_m",), doc="the lander")


def test_obj_fills_defaults_and_keeps_marks():
    doc = load_yaml_text("lander:\n  radius_m: 50 cm\n", "f.yaml")
    out = LANDER.check(doc["lander"], doc.value_marks["lander"], "world.lander")
    assert out == {"position_m": (0.0, 0.0), "radius_m": 0.5, "legs": None,
                   "inner": {"a": True}}
    assert isinstance(out, LMap) and out.value_marks["radius_m"] == Mark("f.yaml", 2, 13)
    assert out.value_marks["legs"] == out.mark  # defaults point at the mapping


def test_obj_unknown_key_with_did_you_mean():
    doc = load_yaml_text("lander:\n  radius_m: 1\n  radus_m: 0.5\n", "f.yaml")
    e = pytest.raises(MissionError, LANDER.check, doc["lander"], None, "world.lander").value
    assert e.mark == Mark("f.yaml", 3, 3)
    assert str(e) == ("f.yaml:3:3: world.lander: unknown key 'radus_m' "
                      "(did you mean 'radius_m'?)")
    e = fails(LANDER, {"radius_m": 1, "zzz": 2})
    assert e.hint.startswith("known keys: position_m, radius_m")


def test_obj_missing_required_and_wrong_value():
    doc = load_yaml_text("lander:\n  legs: 3\n", "f.yaml")
    e = pytest.raises(MissionError, LANDER.check, doc["lander"], None, "world.lander").value
    assert str(e) == "f.yaml:2:3: world.lander: missing required key 'radius_m'"
    doc = load_yaml_text("lander: {radius_m: '3 deg'}\n", "f.yaml")
    e = pytest.raises(MissionError, LANDER.check, doc["lander"], None, "world.lander").value
    assert e.mark == Mark("f.yaml", 1, 20) and "'deg' is an angle" in e.message
    assert "expected a mapping" in fails(LANDER, [1]).message


def test_obj_extra_and_raw():
    spec = Obj({"kind": Str()}, required=("kind",), extra=Raw())
    out = spec.check(load_yaml_text("kind: k\nfoo: {bar: 1}\n", "f.yaml"))
    assert out["foo"] == {"bar": 1} and isinstance(out["foo"], LMap)
    assert "expected a mapping" in fails(Raw("map"), 3).message
    assert Raw("map", default={}).default_value() == {}


def test_one_of():
    spec = OneOf({
        "circle": Obj({"circle": Num("m"), "h": Num("m")}, required=("circle",)),
        "polygon": Obj({"polygon": ListOf(Vec2("m")), "h": Num("m")}, required=("polygon",)),
    })
    assert spec.check({"circle": 1})["circle"] == 1.0
    assert "cannot be combined" in fails(spec, {"circle": 1, "polygon": []}).message
    e = fails(spec, {"cirle": 1})
    assert "unknown key 'cirle'" in e.message and e.hint == "did you mean 'circle'?"
    assert "expected one of the keys 'circle' or 'polygon'" in fails(spec, {"h": 1}).message
    assert "unknown key 'hh'" in fails(spec, {"circle": 1, "hh": 2}).message


def test_json_schema():
    schema = LANDER.json_schema()
    json.dumps(schema)
    assert schema["type"] == "object" and schema["additionalProperties"] is False
    assert schema["required"] == ["radius_m"]
    assert schema["description"] == "the lander"
    radius = schema["properties"]["radius_m"]
    number, text = radius["anyOf"]
    assert number == {"type": "number", "exclusiveMinimum": 0}
    assert text["type"] == "string" and re.match(text["pattern"], "30 cm")
    assert not re.match(text["pattern"], "30 deg")
    assert radius["description"].startswith("footprint radius")
    assert schema["properties"]["position_m"]["default"] == [0, 0]
    assert schema["properties"]["position_m"]["minItems"] == 2
    assert Enum(["a", "b"]).json_schema() == {"enum": ["a", "b"]}
    assert Str(IDENT).json_schema()["pattern"] == f"^(?:{IDENT})$"
    assert MapOf(Int(), key_pattern="[a-z]+").json_schema()["propertyNames"] == {
        "pattern": "^(?:[a-z]+)$"}
    assert Raw(doc="tree").json_schema() == {"description": "tree"}
    assert "oneOf" in OneOf({"a": Obj({"a": Int()}, required=("a",))}).json_schema()


def test_a_file_spec_accepts_its_keywords_and_names_a_missing_file(tmp_path):
    """``File(keywords=...)``: a keyword stands for no file (stereo_pose's ``calibration:
    nominal``); any other text must name a file beside the mission."""
    from nkauto import spec as nkspec

    (tmp_path / "cal.yaml").write_text("x: 1\n")
    params = {"calibration": nkspec.File(default=None, keywords=("nominal",))}
    assert nkspec.missing_files(params, {}, {"calibration": "nominal"}, tmp_path) == []
    assert nkspec.missing_files(params, {}, {"calibration": "cal.yaml"}, tmp_path) == []
    (text, _mark), = nkspec.missing_files(params, {}, {"calibration": "nope.yaml"}, tmp_path)
    assert text == "'nope.yaml': no such file (relative to the mission file)"
