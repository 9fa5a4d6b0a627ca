"""nkauto.yaml_source: located, safe, plain-data YAML."""
from __future__ import annotations

import copy
import math
import pickle

import pytest

from nkauto.errors import Mark, MissionError, UserError
from nkauto.yaml_source import (
    MAX_ALIAS_NODES,
    LList,
    LMap,
    key_mark_of,
    load_yaml,
    load_yaml_text,
    mark_of,
    plain,
)


def error(text: str) -> MissionError:
    with pytest.raises(MissionError) as info:
        load_yaml_text(text, "f.yaml")
    return info.value


def test_marks_of_keys_values_and_items():
    doc = load_yaml_text("a: 1\nb:\n  - x\n  - {c: true}\n", "f.yaml")
    assert isinstance(doc, LMap) and doc == {"a": 1, "b": ["x", {"c": True}]}
    assert doc.mark == Mark("f.yaml", 1, 1)
    assert doc.key_marks["b"] == Mark("f.yaml", 2, 1)
    assert doc.value_marks["a"] == Mark("f.yaml", 1, 4)
    items = doc["b"]
    assert isinstance(items, LList)
    assert items.item_marks == [Mark("f.yaml", 3, 5), Mark("f.yaml", 4, 5)]
    assert mark_of(items[1], "c") == Mark("f.yaml", 4, 9)
    assert key_mark_of(items[1], "c") == Mark("f.yaml", 4, 6)
    # fallbacks: the container's own mark
    assert mark_of(doc, "nope") == doc.mark
    assert mark_of(items, 7) == items.mark
    assert key_mark_of(doc, "nope") == doc.mark
    assert mark_of({"plain": 1}, "plain") is None
    assert str(doc.value_marks["a"]) == "f.yaml:1:4"


def test_core_schema_scalars():
    doc = load_yaml_text(
        "s: [yes, no, on, off, 1:20, 2024-01-01, 0777, '3']\n"
        "n: [1, -2, 0o17, 0x1f, 1.5, 1e3, .inf, -.inf, ~, null, true, False]\n"
        "t: [!!str 3, !!int '4', !!float 5, !!bool 'true', !!null '']\n", "f.yaml")
    assert doc["s"] == ["yes", "no", "on", "off", "1:20", "2024-01-01", 777, "3"]
    n = doc["n"]
    assert n[:6] == [1, -2, 15, 31, 1.5, 1000.0]
    assert n[6] == math.inf and n[7] == -math.inf
    assert n[8:] == [None, None, True, False]
    assert doc["t"] == ["3", 4, 5.0, True, None]
    assert type(doc["t"][2]) is float


def test_merge_keys():
    doc = load_yaml_text("base: &b {x: 1, y: 2}\nd:\n  <<: *b\n  y: 3\n", "f.yaml")
    assert doc["d"] == {"x": 1, "y": 3}
    assert doc["d"].value_marks["x"] == Mark("f.yaml", 1, 14)  # where x was written


def test_aliases_are_copies():
    doc = load_yaml_text("a: &a {x: [1]}\nb: *a\n", "f.yaml")
    assert doc["a"] == doc["b"] and doc["a"] is not doc["b"]


def test_located_containers_copy_and_pickle():
    doc = load_yaml_text("a: {b: [1, 2]}\n", "f.yaml")
    for clone in (copy.deepcopy(doc), pickle.loads(pickle.dumps(doc))):
        assert clone == doc and clone["a"].value_marks == doc["a"].value_marks
        assert clone["a"]["b"].item_marks == doc["a"]["b"].item_marks
    assert type(plain(doc)["a"]) is dict and type(plain(doc)["a"]["b"]) is list


def test_duplicate_key_points_at_second():
    e = error("a: 1\nb: 2\na: 3\n")
    assert e.mark == Mark("f.yaml", 3, 1)
    assert "duplicate key 'a'" in e.message and "line 1" in e.message


def test_tab_in_indentation():
    e = error("a:\n  b: 1\n \tc: 2\n")
    assert e.mark == Mark("f.yaml", 3, 2)
    assert e.message == "tab character in indentation; indent with spaces"
    # a tab inside a value is fine
    assert load_yaml_text("a: 'x\ty'\n", "f.yaml") == {"a": "x\ty"}


@pytest.mark.parametrize("text, tag", [
    ("a: !!python/object/apply:os.system ['ls']\n", "!!python/object/apply:os.system"),
    ("a: !!python/name:os.system\n", "!!python/name:os.system"),
    ("a: !!binary aGk=\n", "!!binary"),
    ("a: !!set {x}\n", "!!set"),
    ("a: !!timestamp 2024-01-01\n", "!!timestamp"),
    ("a: !custom {x: 1}\n", "!custom"),
])
def test_non_core_tags_are_refused(text, tag):
    e = error(text)
    assert e.message == f"tag '{tag}' is not allowed: mission files are plain data"
    assert e.mark == Mark("f.yaml", 1, 4)


def test_billion_laughs_is_refused_before_it_expands():
    lines = ['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for prev, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    e = error("\n".join(lines) + "\n")  # 9^9 strings if expanded: the limit stops it at line 5
    assert "too many alias expansions" in e.message
    assert e.mark.line == 5  # the alias that crosses the limit


def test_modest_aliases_are_fine():
    text = "a: &a [" + ", ".join(["1"] * 99) + "]\n" + "".join(
        f"k{i}: *a\n" for i in range(MAX_ALIAS_NODES // 100 - 1))
    doc = load_yaml_text(text, "f.yaml")
    assert len(doc["k0"]) == 99


def test_recursive_alias():
    e = error("a: &a [1, *a]\n")
    assert "recursive alias" in e.message and e.mark == Mark("f.yaml", 1, 11)


@pytest.mark.parametrize("text, line, col, fragment", [
    ("a: [1, 2\nb: 3\n", 2, 2, "'[' opened at line 1 is not closed"),
    ("a: {x: 1\n", 2, 1, "'{' opened at line 1"),
    ("a: b: c\n", 1, 5, "unexpected ':'"),
    ("a: 1\n b: 2\n", 2, 3, "unexpected ':'"),
    ("- a\nb: 1\n", 2, 1, "bad indentation"),
    ("a: 'x\n", 2, 1, "ends inside a quoted string"),
    ("a: *nope\n", 1, 4, "alias '*nope' has no anchor '&nope'"),
    ("a: 1\n---\nb: 2\n", 2, 1, "only one YAML document"),
    ("a: @x\n", 1, 4, "'@' cannot start a value"),
    ("a: \"\\q\"\n", 1, 6, "unknown escape sequence"),
    ("x: &a 1\ny: &a 2\n", 2, 4, "anchor '&a' is defined twice"),
    ("? [a]\n: 1\n", 1, 3, "mapping key must be a plain value"),
    ("a: !!int x\n", 1, 4, "'x' is not a valid !!int"),
    ("a: \x07\n", 1, 4, "control character"),
])
def test_syntax_errors_in_plain_words(text, line, col, fragment):
    e = error(text)
    assert (e.mark.line, e.mark.col) == (line, col), str(e)
    assert fragment in e.message, str(e)
    assert "while parsing" not in e.message and "while scanning" not in e.message


def test_empty_file(tmp_path):
    (tmp_path / "e.yaml").write_text("# only a comment\n")
    with pytest.raises(MissionError, match="the file is empty"):
        load_yaml(tmp_path / "e.yaml")


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(UserError) as info:
        load_yaml(tmp_path / "nope.yaml")
    assert str(info.value) == f"{tmp_path / 'nope.yaml'}: no such file"
    with pytest.raises(MissionError, match="is a directory"):
        load_yaml(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("a: 1\nb: caf\u00e9\n".encode("latin-1"))
    with pytest.raises(MissionError) as info:
        load_yaml(path)
    assert info.value.mark == Mark(str(path), 2, 7)
    assert "not UTF-8" in info.value.message


def test_bom_and_display_name(tmp_path):
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbfa: 1\n")
    doc = load_yaml(path, "shown.yaml")
    assert doc == {"a": 1} and doc.mark.file == "shown.yaml"


def test_top_level_scalar_and_list():
    assert load_yaml_text("42\n", "f.yaml") == 42
    doc = load_yaml_text("- 1\n- 2\n", "f.yaml")
    assert isinstance(doc, LList) and doc.item_marks[1] == Mark("f.yaml", 2, 3)


def test_deep_nesting_is_an_error_not_a_crash():
    e = error("a: " + "[" * 5000 + "]" * 5000 + "\n")
    assert "nesting is too deep" in e.message and e.mark.line == 1
