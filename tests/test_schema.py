"""`nkauto schema`: trees typed from the plugin registry, checked with a standard JSON-Schema
validator (what an editor's YAML extension does)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from nkauto.cli import main
from nkauto.yaml_source import load_yaml, plain

jsonschema = pytest.importorskip("jsonschema")
ROOT = Path(__file__).resolve().parent.parent
MISSIONS = sorted((ROOT / "missions").glob("*.yaml"))

GOOD_ROUTINE = "  - {name: pause, level: action, tree: {sequence: [stop_tracks, {wait: {seconds: 2 min}}]}}\n"
MISSION = """\
nkauto: 1
name: schema_test
include: [nkauto:standard]
world:
  terrain: {generate: {size_m: [8, 8], resolution_m: 0.1}}
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  rover: {start: {position_m: [0.9, 0], heading_deg: 0}}
  imaging_head: {height_m: 1.5}
  tether: {budget_m: 20}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: straight_line}
sites:
  A: {position_m: [2, 1]}
routines:
ROUTINE
plan:
  - excursion: {sites: [A]}
"""


@pytest.fixture(scope="module")
def default_schema() -> dict:
    """``nkauto schema`` with no file: the trees typed for nkauto:standard's routines."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["schema"]) == 0
    schema = json.loads(out.getvalue())
    jsonschema.Draft202012Validator.check_schema(schema)
    return schema


def _schema(capsys, *args: str) -> dict:
    assert main(["schema", *args]) == 0
    schema = json.loads(capsys.readouterr().out)
    jsonschema.Draft202012Validator.check_schema(schema)
    return schema


def _errors(schema: dict, text_or_path) -> list[str]:
    doc = load_yaml(text_or_path) if isinstance(text_or_path, Path) else None
    if doc is None:
        import yaml
        doc = yaml.safe_load(text_or_path)
    return [e.message for e in jsonschema.Draft202012Validator(schema).iter_errors(plain(doc))]


@pytest.mark.parametrize("mission", MISSIONS, ids=[m.stem for m in MISSIONS])
def test_every_shipped_mission_validates_against_the_typed_schema(capsys, default_schema, mission):
    assert _errors(_schema(capsys, str(mission)), mission) == []
    assert _errors(default_schema, mission) == []   # the default one: nkauto:standard's routines


def test_the_standard_library_validates_against_its_library_schema(capsys):
    schema = _schema(capsys, "nkauto:standard")
    assert "world" not in schema["properties"]
    assert _errors(schema, ROOT / "nkauto" / "library" / "standard.yaml") == []


@pytest.mark.parametrize("bad", [
    "  - {name: pause, level: action, tree: {sequence: [stop_tracks, {wiat: {seconds: 2}}]}}\n",   # misspelt leaf
    "  - {name: pause, level: action, tree: {sequence: [stop_tracks, {wait: {secs: 2}}]}}\n",      # unknown parameter
    "  - {name: pause, level: action, tree: {sequence: [stop_tracks, {wait: {seconds: 5 meters}}]}}\n",  # wrong unit
    "  - {name: pause, level: action, tree: {sequence: [stop_tracks, {wait: {seconds: 5 m}}]}}\n",  # a length
    "  - {name: pause, level: action, tree: {sequence: [stop_tracks, wiat]}}\n",                    # misspelt bare leaf
], ids=["misspelt-leaf", "unknown-parameter", "unknown-unit", "wrong-dimension", "misspelt-bare-leaf"])
def test_a_mistake_inside_a_tree_is_rejected_by_the_schema(default_schema, bad):
    schema = default_schema
    assert _errors(schema, MISSION.replace("ROUTINE\n", GOOD_ROUTINE)) == []
    assert _errors(schema, MISSION.replace("ROUTINE\n", bad))


def test_a_leaf_parameter_carries_its_unit_and_doc_for_an_editor(default_schema):
    wait = default_schema["$defs"]["node"]["anyOf"][1]["properties"]["wait"]
    assert wait["required"] == ["seconds"] and wait["description"].startswith("actuation leaf:")
    seconds = wait["properties"]["seconds"]
    assert seconds["description"] == "Time: a number in s, or a quantity string like '2 min'."
    assert {"type": "string", "pattern": r"^\$[a-z_][a-z0-9_]*$"}.items() <= seconds["anyOf"][1].items()


FAULTY = (MISSION.replace("ROUTINE\n", GOOD_ROUTINE)
          + "faults:\n  - {kind: loose_soil, start_s: 60, duration_s: 2 min}\n")


@pytest.mark.parametrize("bad", [
    ("localiser: truth_noise", "localiser: truth_nose"),          # a localiser nobody installed
    ("kind: loose_soil", "kind: loose_sol"),                      # a fault type nobody installed
    ("duration_s: 2 min}", "duration_s: 2 min, radius_m: 3 s}"),  # a fault parameter with the wrong unit
    ("duration_s: 2 min}", "duration_s: 2 min, radius: 3}"),      # a fault parameter the type lacks
], ids=["unknown-localiser", "unknown-fault-kind", "fault-parameter-unit", "unknown-fault-parameter"])
def test_plugin_choices_and_faults_are_typed_from_the_installed_plugins(default_schema, bad):
    """Outside trees too: the plugins chosen must be installed ones, a fault's kind an installed
    fault type, and its parameters that type's, with their units (what validate checks)."""
    assert _errors(default_schema, FAULTY) == []
    old, new = bad
    assert old in FAULTY
    assert _errors(default_schema, FAULTY.replace(old, new))
