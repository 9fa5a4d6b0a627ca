"""``nkauto bench fuzz``: mutate the shipped missions and every side-file format, run the real
commands on them, and count what comes back.

Every input is a copy of the base inputs (the shipped ``missions/`` folder and a few files made
once per run; hard links, so a copy is cheap) with one file mutated: a mission, an included
routine library or fault file, a qualification record, the ground's ``DEM.yaml``, a ``.npy``
heightmap, a file of a ``SEQ_DIR`` (its YAML files or an image), a campaign store
(``campaign.sqlite``), a file of a ``PANORAMA_DIR`` (its YAML files or an image), a calibration
file, or a command line with odd arguments. The mutation is at the text level (byte flips, lines
deleted, duplicated or swapped, odd values, NUL and non-UTF-8 bytes, deep nesting, aliases, tags)
or at the structure level (parsed with safe YAML, one key or value changed, dumped again); a
``.npy`` gets a forged header or damaged data; a campaign store damaged bytes (truncated, flipped,
pages zeroed) or an SQL-level change (a table dropped, a schema changed, odd values, a wrong
identity, a foreign database). The command (``validate``, ``render``, ``plan --dem``,
``localise``, ``campaign --resume``, ``calibrate``, ``terrain``, ``capture``, ...) runs in-process
(``nkauto.cli.main``, handed in by the CLI) in a worker process, under a time and memory limit.

An input's outcome is one of: exit 0; exit 1 where the command has a legitimate failure (no path,
no fix); exit 2 with one located line; *unlocated* (exit 2 but not one line naming the file);
*traceback* (an exception escaped ``main``, or an exit status outside those); *hang* (over the
time limit: the worker is killed); *crash* (the worker died). Each input is a pure function of
``--seed`` and its index, so a run repeats exactly; each bad one is saved under ``--out`` with the
command that reproduces it. The exit status is 0 only when there was no traceback, hang, crash
or unlocated message.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import re
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from nkauto.campaign.store import RUN_COLUMNS, SCHEMA
from nkauto.errors import UserError

REPO = Path(__file__).resolve().parents[2]
MISSIONS = ("demo", "far_sites", "ring_survey", "sol_ops")
#: the input kinds, in the order the report lists them; ``mission`` gets ``--mutations`` inputs,
#: every other kind ``--side-mutations``
KINDS = ("mission", "library", "records", "dem", "npy", "seqdir", "store", "panorama", "calibration", "args")
OUTCOMES = ("exit 0", "exit 1", "exit 2", "unlocated", "traceback", "hang", "crash")
BAD = ("unlocated", "traceback", "hang", "crash")

# ------------------------------------------------------------------------------- mutations

#: odd scalars, as YAML text
NASTY_TEXT = (
    "9" * 400, "-" + "9" * 400, "1e-320", "1e-300", "1e308", "1e309", "-1e308", "-1", "-0", "0", "-0.0",
    ".nan", ".inf", "-.inf", "NaN", "nan", "1e400", "0x7fffffffffffffff", "0o777", "18446744073709551616",
    "9223372036854775808", "-9223372036854775809", "''", "null", "~", "true", "false", "[]", "{}", "[1, 2]",
    "[.nan, .inf]", "{a: 1}", "'\\0'", '"\\0"', '"\\x00\\xff"', "x" * 5000, "1 m", "5 mm/s", "-5 km", "1e400 m",
    "nan m", "inf s", "1e-320 m", "-1 deg", "3.", "1_000", "0.0001", "1e5", "2024-01-01", "yes", "*nope",
    "!!binary aGVsbG8=", "!!python/object/apply:os.system ['true']", "!!python/name:os.system", "!custom x",
    "!!timestamp 2020-01-01", "!!set {a, b}", "!!omap [a: 1]", "&a 1", "'../../../../etc/passwd'", "/dev/zero",
    "'/dev/stdin'", "terrain", "terrain/", "'terrain/demo.npy'", "'terrain/demo_ground.yaml'", "..",
    "'missing.npy'", "' '", "'\t'", "\"\\u202e\"", "'💥'", "[[[[[[[[[[]]]]]]]]]]", "{x: {y: {z: []}}}",
)
#: odd values, as Python (for the structure-level mutations)
NASTY_VALUES: tuple[Any, ...] = (
    10 ** 400, -(10 ** 400), 2 ** 63, -(2 ** 63) - 1, 2 ** 64, 1e-320, 1e-300, 1e308, -1e308, float("nan"),
    float("inf"), float("-inf"), -1, 0, -0.0, 0.5, 1e5, "", "x" * 5000, "\x00", "nan", "1e400 m", "-3 m",
    "5 mm/s", None, True, False, [], {}, [None], [1, 2, 3], [[1, 2], [3, 4]], {"a": 1}, {"": None},
    "../../../etc/passwd", "/dev/zero", "terrain", "missing.npy", "💥", list(range(1000)),
)
NUMBER_RE = r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?"


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _deep(depth: int, flow: str) -> str:
    return "[" * depth + "]" * depth if flow == "[" else "{a: " * depth + "1" + "}" * depth


def text_mutation(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """One text-level mutation of a YAML file's bytes: (mutated bytes, what was done)."""
    lines = _lines(data)
    n = len(lines)
    i = rng.randrange(n)
    op = rng.choice(("flip", "flip", "delete_line", "duplicate_line", "swap_lines", "value", "value", "value",
                     "number", "number", "nul", "non_utf8", "tab", "truncate", "deep", "alias_bomb", "anchor",
                     "tag", "long_line", "empty", "indent", "dup_key"))
    if op == "flip":
        b = bytearray(data)
        k = rng.randrange(max(1, len(b)))
        for _ in range(rng.choice((1, 1, 2, 8))):
            if b:
                b[(k + rng.randrange(8)) % len(b)] = rng.randrange(256)
        return bytes(b), f"byte flip near offset {k}"
    if op == "delete_line":
        return b"\n".join(lines[:i] + lines[i + 1:]), f"line {i + 1} deleted"
    if op == "duplicate_line":
        return b"\n".join(lines[:i + 1] + lines[i:]), f"line {i + 1} duplicated"
    if op == "swap_lines":
        j = rng.randrange(n)
        lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines), f"lines {i + 1} and {j + 1} swapped"
    if op in ("value", "number", "tag", "anchor", "long_line"):
        candidates = [k for k, line in enumerate(lines) if b":" in line or line.strip().startswith(b"-")]
        i = rng.choice(candidates or [i])
        line = lines[i].decode("utf-8", "replace")
        if op == "number" and re.search(NUMBER_RE, line):
            spans = [m.span() for m in re.finditer(NUMBER_RE, line)]
            a, z = rng.choice(spans)
            new = rng.choice([v for v in NASTY_TEXT if len(v) < 500] + ["9" * 400, "1e-320", "1e308"])
            what = f"line {i + 1}: number {line[a:z]!r} -> {new[:40]!r}"
            line = line[:a] + new + line[z:]
        else:
            new = {"tag": rng.choice([v for v in NASTY_TEXT if v.startswith("!")]),
                   "anchor": "&x " + rng.choice(("1", "[1]", "{a: 1}")),
                   "long_line": "x" * rng.choice((10_000, 200_000))}.get(op) or rng.choice(NASTY_TEXT)
            m = re.match(r"^(\s*(?:- )?[^:#]*:\s+)(.*)$", line) or re.match(r"^(\s*- )(.*)$", line)
            if m:
                what = f"line {i + 1}: value {m.group(2)[:40]!r} -> {new[:40]!r}"
                line = m.group(1) + new
            else:
                what = f"line {i + 1} replaced by {new[:40]!r}"
                line = new
        lines[i] = line.encode("utf-8", "surrogateescape")
        if op == "anchor":
            j = rng.randrange(n)
            m2 = re.match(rb"^(\s*(?:- )?[^:#]*:\s+)(.*)$", lines[j])
            if m2:
                lines[j] = m2.group(1) + b"*x"
                what += f", line {j + 1} -> *x"
        return b"\n".join(lines), what
    if op == "nul":
        k = rng.randrange(len(data) + 1)
        return data[:k] + b"\x00" + data[k:], f"NUL byte at offset {k}"
    if op == "non_utf8":
        k = rng.randrange(len(data) + 1)
        bad = rng.choice((b"\xff", b"\xfe\xff", b"\xc3\x28", b"\x80", b"\xed\xa0\x80"))
        return data[:k] + bad + data[k:], f"non-UTF-8 bytes {bad!r} at offset {k}"
    if op == "tab":
        lines[i] = b"\t" + lines[i]
        return b"\n".join(lines), f"tab at the start of line {i + 1}"
    if op == "truncate":
        k = rng.randrange(len(data) + 1)
        return data[:k], f"truncated at offset {k}"
    if op == "deep":
        depth = rng.choice((50, 99, 101, 200, 5000))
        flow = rng.choice("[{")
        mb = re.match(rb"^(\s*[^:#\s][^:#]*:\s+)(.*)$", lines[i])
        if mb:
            lines[i] = mb.group(1) + _deep(depth, flow).encode()
        else:
            lines.append(b"deep: " + _deep(depth, flow).encode())
        return b"\n".join(lines), f"{flow}-nesting {depth} deep at line {i + 1}"
    if op == "alias_bomb":
        bomb = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
        for k in range(1, 9):
            bomb.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]")
        return data + b"\n" + "\n".join(bomb).encode() + b"\n", "alias bomb (10^9 nodes)"
    if op == "empty":
        return rng.choice((b"", b"\n", b"---\n", b"~\n", b"[]\n", b"--- |\n  x\n", b"...\n")), "file emptied"
    if op == "indent":
        lines[i] = b"   " + lines[i]
        return b"\n".join(lines), f"line {i + 1} indented"
    # dup_key: the line again right after itself, so the key repeats
    lines.insert(i, lines[i])
    return b"\n".join(lines), f"line {i + 1} repeated (duplicate key)"


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for k, v in enumerate(doc):
            out += _paths(v, prefix + (k,))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def structure_mutation(rng: random.Random, data: bytes) -> tuple[bytes, str] | None:
    """One structure-level mutation: the file parsed with safe YAML, one key or value changed,
    dumped again; None when the file does not parse."""
    try:
        doc = yaml.safe_load(data)
    except (yaml.YAMLError, ValueError):
        return None
    if doc is None:
        return None
    paths = _paths(doc)
    path = rng.choice(paths[1:] or paths)
    op = rng.choice(("replace", "replace", "replace", "delete", "rename", "wrap", "duplicate", "swap", "add_key",
                     "scale"))
    where = "/".join(map(str, path)) or "(top)"
    if not path:
        op = "replace"
    parent: Any = _get(doc, path[:-1]) if path else None
    key: Any = path[-1] if path else None
    value = _get(doc, path)
    new: Any
    if op == "delete" and parent is not None:
        del parent[key]
        what = f"{where} deleted"
    elif op == "rename" and isinstance(parent, dict):
        new_key = rng.choice((str(key) + "x", str(key).upper(), "", "nkauto", 1, None, "x" * 300))
        parent[new_key] = parent.pop(key)
        what = f"{where} renamed {new_key!r}"
    elif op == "wrap" and parent is not None:
        parent[key] = rng.choice(([value], {"x": value}, [[value]]))
        what = f"{where} wrapped"
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(key, value)
        what = f"{where} duplicated"
    elif op == "swap" and parent is not None:
        other = rng.choice(paths)
        try:
            new = _get(doc, other)
            parent[key] = new
        except (KeyError, IndexError, TypeError):
            return None
        what = f"{where} <- value of {'/'.join(map(str, other))}"
    elif op == "add_key" and isinstance(value, dict):
        value[rng.choice(("extra", "x", "nkauto", "include", "name", "routines"))] = rng.choice(NASTY_VALUES)
        what = f"{where}: key added"
    elif op == "scale" and isinstance(value, (int, float)) and not isinstance(value, bool) and parent is not None:
        factor = rng.choice((-1, 0, 1e-300, 1e300, 1e6, -1e6, 10 ** 300))
        try:
            parent[key] = value * factor
        except OverflowError:
            parent[key] = float("inf")
        what = f"{where} x {factor:g}"
    else:
        new = rng.choice(NASTY_VALUES)
        if not path:
            doc = new
        else:
            parent[key] = new
        what = f"{where} -> {repr(new)[:40]}"
    try:
        out = yaml.safe_dump(doc, sort_keys=False, default_flow_style=rng.choice((None, False, True)), width=100)
    except (yaml.YAMLError, ValueError, TypeError, RecursionError):
        return None
    return out.encode("utf-8"), what


def yaml_mutation(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """A text-level or (a third of the time) structure-level mutation of a YAML file."""
    if rng.random() < 1 / 3:
        got = structure_mutation(rng, data)
        if got is not None:
            return got[0], "structure: " + got[1]
    data, what = text_mutation(rng, data)
    if rng.random() < 0.15:  # now and then a second one on top
        data, what2 = text_mutation(rng, data)
        what = f"{what}; {what2}"
    return data, "text: " + what


def npy_bytes(header: str, body: bytes, version: tuple[int, int] = (1, 0)) -> bytes:
    """A ``.npy`` file with ``header`` (the dict's text) as written, padded as numpy pads it."""
    head = header.encode("latin1")
    size_len = 2 if version == (1, 0) else 4
    pad = (64 - (6 + 2 + size_len + len(head) + 1) % 64) % 64
    head = head + b" " * pad + b"\n"
    size = len(head).to_bytes(size_len, "little")
    return b"\x93NUMPY" + bytes(version) + size + head + body


def npy_mutation(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """A forged header or damaged data for a ``.npy`` heightmap."""
    import ast

    arr = np.load(io.BytesIO(data), allow_pickle=False)
    body = np.ascontiguousarray(arr).tobytes()
    shape, descr = arr.shape, arr.dtype.str
    op = rng.choice(("shape", "shape", "descr", "fortran", "truncate", "extend", "magic", "version", "header_len",
                     "header_text", "flip", "values", "values"))
    if op == "shape":
        new = rng.choice(((200000, 200000), (0, 0), (0, 5), (1, 1), (3, 3), (2, 2), (shape[0],), (5, 5, 5),
                          (shape[1], shape[0]), (10 ** 12, 10 ** 12), (2 ** 62, 4), (1, shape[0] * shape[1]),
                          (shape[0] * 2, shape[1]), (100000, 100000), ()))
        return npy_bytes(f"{{'descr': '{descr}', 'fortran_order': False, 'shape': {new}, }}", body), \
            f"header shape {new} (data {shape})"
    if op == "descr":
        new_d = rng.choice(("|O", "<U8", "|S4", "<c16", "|b1", ">f8", "<i8", "<f2", "|u1", "<M8[s]", "<V8", "x"))
        return npy_bytes(f"{{'descr': '{new_d}', 'fortran_order': False, 'shape': {shape}, }}", body), \
            f"header dtype {new_d!r}"
    if op == "fortran":
        return npy_bytes(f"{{'descr': '{descr}', 'fortran_order': True, 'shape': {shape}, }}", body), \
            "fortran_order True"
    if op == "truncate":
        k = rng.randrange(len(data))
        return data[:k], f"truncated at offset {k} of {len(data)}"
    if op == "extend":
        return data + b"\x00" * rng.choice((1, 7, 8, 1000)), "extra bytes after the data"
    if op == "magic":
        return b"\x93NUMPZ" + data[6:], "bad magic"
    if op == "version":
        v = rng.choice(((3, 0), (2, 0), (9, 9), (0, 0)))
        return data[:6] + bytes(v) + data[8:], f"version {v}"
    if op == "header_len":
        return data[:8] + rng.choice((b"\xff\xff", b"\x00\x00", b"\x01\x00")) + data[10:], "header length forged"
    if op == "header_text":
        text = rng.choice(("{'descr': '<f8', 'fortran_order': False, 'shape': (-1, 4), }",
                           "{'descr': '<f8', 'fortran_order': False, }",
                           "{'descr': '<f8', 'fortran_order': False, 'shape': (2.5, 4), }",
                           "{'descr': '<f8', 'fortran_order': 'no', 'shape': (4, 4), }",
                           "__import__('os').system('true')", "{'descr': [('a', '<f8')], 'fortran_order': False, "
                           "'shape': (4, 4), }", "[1, 2]", "{" * 500 + "}" * 500, ""))
        return npy_bytes(text, body), f"header {text[:40]!r}"
    if op == "flip":
        b = bytearray(data)
        k = rng.randrange(min(len(b), 128))
        b[k] = rng.randrange(256)
        return bytes(b), f"byte flip at offset {k} (header)"
    # values: NaN, inf, huge or tiny heights in the data
    a = np.array(arr, dtype=arr.dtype)
    flat = a.reshape(-1)
    val = rng.choice((np.nan, np.inf, -np.inf, 1e308, -1e308, 1e-320, 1e6))
    with np.errstate(over="ignore", invalid="ignore"):   # 1e308 in a float32 map is inf: as intended
        if rng.random() < 0.3:
            flat[:] = val
            what = f"every value {val}"
        else:
            for _ in range(rng.choice((1, 10, 1000))):
                flat[rng.randrange(flat.size)] = val
            what = f"some values {val}"
    buf = io.BytesIO()
    np.save(buf, a)
    del ast
    return buf.getvalue(), what


def image_mutation(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """A damaged, resized, recoloured or forged PNG."""
    import cv2

    op = rng.choice(("flip", "truncate", "empty", "rgb", "size", "float", "ihdr", "text"))
    if op == "flip":
        b = bytearray(data)
        k = rng.randrange(len(b))
        b[k] = rng.randrange(256)
        return bytes(b), f"byte flip at offset {k}"
    if op == "truncate":
        k = rng.randrange(len(data))
        return data[:k], f"truncated at offset {k}"
    if op == "empty":
        return b"", "empty file"
    if op == "text":
        return b"nkauto: 1\n", "a YAML file named .png"
    img: Any = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if op == "rgb":
        img = cv2.merge([img, img, img])
        what = "3-channel image"
    elif op == "size":
        img = img[: img.shape[0] // 2, :]
        what = "half the height"
    elif op == "float":
        ok, enc = cv2.imencode(".tiff", img.astype(np.float32))
        return enc.tobytes(), "a float TIFF named .png"
    else:  # ihdr: width and height in the header forged (the CRC no longer matches)
        b = bytearray(data)
        w, h = rng.choice(((100000, 100000), (65535, 65535), (0, 0), (1, 1), (2 ** 31 - 1, 1)))
        b[16:24] = w.to_bytes(4, "big") + h.to_bytes(4, "big")
        return bytes(b), f"IHDR claims {w} x {h}"
    ok, enc = cv2.imencode(".png", img)
    return enc.tobytes(), what


#: the tables of a campaign store (:data:`nkauto.campaign.store.SCHEMA`) and their columns
STORE_TABLES = {"meta": ["key", "value"], "runs": list(RUN_COLUMNS)}
#: odd SQL values for a column (NULL, text where a number goes, beyond 64 bits' reach, a blob)
NASTY_SQL: tuple[Any, ...] = (None, "", "x", "1", "-1", "nan", -1, 0, 1, 2, 99, 2 ** 63 - 1, -(2 ** 63), 1e308,
                              float("inf"), float("-inf"), -0.0, 0.5, b"", b"\x00\xff", "x" * 100_000, "💥",
                              "[]", "{}", "null", '{"index": 0}', "\x00")
#: odd JSON texts for a meta value or a run's result
NASTY_JSON = ("", "x", "null", "[]", "{}", '"x"', "1", "-1", "1e999", "NaN", "Infinity", "[1, 2]", '{"a": 1}', "{",
              '{"inputs": 5}', '{"inputs": {"x": 1}}', '"' + "x" * 100_000 + '"', "[" * 5000 + "]" * 5000,
              "9" * 5000, '{"index": 0}', "true")


def _store_rows(data: bytes) -> tuple[dict[str, list[str]], dict[str, list[tuple]]] | None:
    """The tables of a store (the columns and rows of each), or None when it is no store."""
    import sqlite3

    con = sqlite3.connect(":memory:")
    try:
        con.deserialize(data)
        cols = {t: [r[1] for r in con.execute(f"PRAGMA table_info({t})")] for t in STORE_TABLES}
        rows = {t: [tuple(r) for r in con.execute(f"SELECT * FROM {t}")] for t in STORE_TABLES}
    except sqlite3.DatabaseError:
        return None
    finally:
        con.close()
    return cols, rows


def _store_bytes(tables: dict[str, list[str]], rows: dict[str, list[tuple]], typed: bool = True,
                 extra_sql: str = "") -> bytes:
    """A store's file: ``tables`` (name -> columns) with ``rows``, in the store's own schema when
    ``typed`` (and the columns are its own), else with untyped columns and no constraints."""
    import sqlite3

    own = typed and tables == STORE_TABLES
    con = sqlite3.connect(":memory:")
    try:
        if own:
            con.executescript(SCHEMA)
        else:
            for name, columns in tables.items():
                con.execute(f"CREATE TABLE {name} ({', '.join(columns) or 'x'})")
        for name, columns in tables.items():
            for row in rows.get(name, []):
                row = tuple(row)[:len(columns)] + (None,) * (len(columns) - len(row))
                con.execute(f"INSERT INTO {name} VALUES ({', '.join('?' * len(columns))})", row)
        if extra_sql:
            con.executescript(extra_sql)
        con.commit()
        return con.serialize()
    except sqlite3.IntegrityError:   # a value the store's own schema refuses: the same without constraints
        return _store_bytes(tables, rows, False, extra_sql)
    finally:
        con.close()


def _json_mutation(rng: random.Random, text: Any) -> tuple[str, str]:
    """A JSON text (a meta value, a run's result) with one value replaced, deleted or wrapped, or
    its text damaged."""
    try:
        doc = json.loads(text)
    except (TypeError, ValueError):
        doc = None
    if doc is None or rng.random() < 0.3:
        if rng.random() < 0.5 and isinstance(text, str) and text:
            k = rng.randrange(len(text))
            return text[:k] + rng.choice(("", "\x00", "}", "\"", "\\")) + text[k + 1:], f"text damaged at {k}"
        new = rng.choice(NASTY_JSON)
        return new, f"-> {new[:40]!r}"
    paths = _paths(doc)
    path = rng.choice(paths[1:] or paths)
    where = "/".join(map(str, path)) or "(top)"
    value: Any = rng.choice(NASTY_VALUES)
    if not path:
        return json.dumps(value), f"(top) -> {repr(value)[:40]}"
    parent = _get(doc, path[:-1])
    op = rng.choice(("replace", "replace", "delete", "wrap", "rename"))
    if op == "delete":
        del parent[path[-1]]
        what = f"{where} deleted"
    elif op == "wrap":
        parent[path[-1]] = [parent[path[-1]]]
        what = f"{where} wrapped in a list"
    elif op == "rename" and isinstance(parent, dict):
        parent[str(path[-1]) + "x"] = parent.pop(path[-1])
        what = f"{where} renamed"
    else:
        parent[path[-1]] = value
        what = f"{where} -> {repr(value)[:40]}"
    return json.dumps(doc), what


def store_mutation(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """A damaged campaign store: its bytes (truncated, flipped, a page zeroed or garbled) or, two
    times in three, an SQL-level change (a table dropped, rows deleted or added, an odd value in
    a column or in the JSON of a meta value or a result, a wrong identity, another schema, a
    foreign database)."""
    page = 4096
    pages = max(1, len(data) // page)
    got = _store_rows(data)
    if got is None or rng.random() < 1 / 3:
        op = rng.choice(("truncate", "truncate", "flip", "flip", "header", "zero_page", "garbage_page",
                         "swap_pages", "append", "empty", "text", "page_size"))
        b = bytearray(data)
        if op == "truncate":
            k = rng.choice((rng.randrange(len(data)), page * rng.randrange(pages), 100, 16, 0))
            return data[:k], f"bytes: truncated at offset {k} of {len(data)}"
        if op in ("flip", "header"):
            k = rng.randrange(100) if op == "header" else rng.randrange(len(b))
            for _ in range(rng.choice((1, 1, 4, 32))):
                b[(k + rng.randrange(16)) % len(b)] = rng.randrange(256)
            return bytes(b), f"bytes: flipped near offset {k}" + (" (the file header)" if op == "header" else "")
        if op in ("zero_page", "garbage_page"):
            k = rng.randrange(pages)
            fill = bytes(page) if op == "zero_page" else rng.randbytes(page)
            b[k * page:(k + 1) * page] = fill
            return bytes(b), f"bytes: page {k + 1} of {pages} {'zeroed' if op == 'zero_page' else 'garbled'}"
        if op == "swap_pages" and pages > 1:
            i, j = rng.sample(range(pages), 2)
            pi, pj = bytes(b[i * page:(i + 1) * page]), bytes(b[j * page:(j + 1) * page])
            b[i * page:(i + 1) * page], b[j * page:(j + 1) * page] = pj, pi
            return bytes(b), f"bytes: pages {i + 1} and {j + 1} swapped"
        if op == "append":
            return data + rng.randbytes(rng.choice((1, 100, page))), "bytes: garbage appended"
        if op == "empty":
            return b"", "bytes: empty file"
        if op == "text":
            return b"nkauto: 1\n", "bytes: a YAML file named campaign.sqlite"
        size = rng.choice((0, 1, 512, 3, 65535, 0x8000))   # the page size the header claims
        b[16:18] = size.to_bytes(2, "big")
        return bytes(b), f"bytes: header page size {size}"
    cols, rows = got
    tables = {t: list(c) for t, c in cols.items() if c}
    rows = {t: list(r) for t, r in rows.items()}
    typed = True
    extra_sql = ""
    op = rng.choice(("drop", "delete_rows", "delete_rows", "meta_value", "meta_value", "identity", "identity",
                     "identity", "meta_key", "column", "column", "column", "result", "result", "result", "idx",
                     "schema", "schema", "foreign", "pragma"))
    if op == "drop":
        name = rng.choice(list(tables))
        del tables[name]
        what = f"table {name} dropped"
    elif op == "delete_rows":
        name = rng.choice(list(tables))
        if rng.random() < 0.5 or not rows[name]:
            rows[name] = []
            what = f"every row of {name} deleted"
        else:
            k = rng.randrange(len(rows[name]))
            del rows[name][k]
            what = f"row {k + 1} of {name} deleted"
    elif op in ("meta_value", "identity") and rows["meta"]:
        k = rng.randrange(len(rows["meta"]))
        key, value = rows["meta"][k]
        if op == "meta_value":
            new: Any = rng.choice(NASTY_JSON + (None, b"\xff", 5))
            what = f"meta {key!r} -> {repr(new)[:40]}"
        else:
            new, what = _json_mutation(rng, value)
            what = f"meta {key!r}: {what}"
        rows["meta"][k] = (key, new)
        typed = new is not None
    elif op == "meta_key" and rows["meta"]:
        k = rng.randrange(len(rows["meta"]))
        key, value = rows["meta"][k]
        new_key = rng.choice((key + "x", key.upper(), "", None, "x" * 5000, "runs", "inputs"))
        if rng.random() < 0.5:
            rows["meta"][k] = (new_key, value)
            what = f"meta key {key!r} renamed {repr(new_key)[:40]}"
        else:
            rows["meta"].append((new_key, value))
            what = f"meta key {repr(new_key)[:40]} added"
        typed = False
    elif op == "column" and rows["runs"]:
        k = rng.randrange(len(rows["runs"]))
        c = rng.randrange(len(tables["runs"]))
        value = rng.choice(NASTY_SQL)
        row = list(rows["runs"][k])
        row[c] = value
        rows["runs"][k] = tuple(row)
        typed = False
        what = f"runs row {k + 1}: {tables['runs'][c]} -> {repr(value)[:40]}"
    elif op == "result" and rows["runs"] and tables["runs"][-1:] == ["result"]:
        k = rng.randrange(len(rows["runs"]))
        row = list(rows["runs"][k])
        row[-1], what = _json_mutation(rng, row[-1])
        rows["runs"][k] = tuple(row)
        what = f"runs row {k + 1}: result {what}"
    elif op == "idx" and rows["runs"]:
        k = rng.randrange(len(rows["runs"]))
        row = list(rows["runs"][k])
        new = rng.choice((-1, len(rows["runs"]), 5, 2 ** 40, 2 ** 63 - 1, row[0]))
        if rng.random() < 0.5:
            row[0] = new
            rows["runs"][k] = tuple(row)
            what = f"runs row {k + 1}: idx -> {new}"
        else:
            rows["runs"].append(tuple([new] + row[1:]))
            what = f"runs row {k + 1} copied as idx {new}"
    elif op == "schema":
        change = rng.choice(("untyped", "extra_column", "missing_column", "renamed_column", "reversed", "view",
                             "extra_table", "index", "trigger"))
        name = rng.choice(list(tables))
        what = f"schema: {change} ({name})"
        if change == "untyped":
            typed = False
        elif change == "extra_column":
            tables[name] = tables[name] + ["extra"]
        elif change == "missing_column" and len(tables[name]) > 1:
            c = rng.randrange(len(tables[name]))
            tables[name] = tables[name][:c] + tables[name][c + 1:]
            rows[name] = [r[:c] + r[c + 1:] for r in rows[name]]
        elif change == "renamed_column":
            c = rng.randrange(len(tables[name]))
            tables[name] = tables[name][:c] + [tables[name][c] + "_x"] + tables[name][c + 1:]
        elif change == "reversed":
            tables[name] = tables[name][::-1]
            rows[name] = [r[::-1] for r in rows[name]]
        elif change == "view":
            columns, data_rows = tables.pop(name), rows.pop(name)
            tables[name + "_data"], rows[name + "_data"] = columns, data_rows
            extra_sql = f"CREATE VIEW {name} AS SELECT * FROM {name}_data;"
        elif change == "extra_table":
            tables["extra"] = ["x"]
            rows["extra"] = [(1,)]
        elif change == "index":
            extra_sql = f"CREATE INDEX extra_index ON {name} ({tables[name][-1]});"
        else:
            extra_sql = (f"CREATE TRIGGER extra_trigger AFTER INSERT ON {name} "
                         f"BEGIN SELECT RAISE(ABORT, 'no'); END;")
    elif op == "foreign":
        tables = {rng.choice(("ticks", "events", "meta", "runs")): ["t", "kind", "text"]}
        rows = {t: [(0.0, "start", "x"), (1.0, "end", None)] for t in tables}
        what = f"a foreign database (one table, {next(iter(tables))})"
    else:
        pragma = rng.choice(("PRAGMA user_version = 7;", "PRAGMA application_id = 1;"))
        extra_sql = pragma
        what = f"pragma {pragma}"
    return _store_bytes(tables, rows, typed, extra_sql), "sql: " + what


# ------------------------------------------------------------------------------- inputs


@dataclass
class Case:
    """One input: the mutated file (relative to the case folder), what was done, the command."""

    index: int
    kind: str
    file: str
    mutation: str
    argv: list[str]
    ok_codes: tuple[int, ...] = (0, 2)
    data: bytes = b""
    extra: dict[str, bytes] = field(default_factory=dict)   # further files, for a SEQ_DIR's image


#: a short mission (two runs of it take about a second) whose campaign store is fuzzed, with the
#: fault file of its campaign; the store is in ``store/camp`` of the base inputs
STORE_MISSION = """\
nkauto: 1
name: fuzz_store
description: a short mission, for a campaign store to damage
include: [nkauto:standard]
world:
  terrain: {generate: {size_m: [6, 6], resolution_m: 0.1}}
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [0.9, 0], heading_deg: 0}}
  tether: {budget_m: 30}
control: {time_limit_s: 600}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: straight_line}
sites:
  A: {position_m: [1.3, 0.0]}
plan:
  - excursion: {sites: [A]}
"""
STORE_FAULTS = """\
nkauto: 1
faults:
  - {kind: degraded_track, start_s: 20, track: left, factor: 0.6}
  - {kind: localisation_dropout, start_s: 40, duration_s: 20}
"""
#: the campaign that made the store (with ``--resume``: what each store input runs, which reads
#: the store, finds every run done, prints the summary and writes the report)
STORE_ARGV = ["campaign", "store/mission.yaml", "--faults", "store/faults.yaml", "--runs", "2", "--out",
              "store/camp", "-q"]
#: the panorama of the base inputs: 2 rings x 3 segments of 128 x 128 px, so that ``calibrate``
#: or ``terrain`` on it takes about a second; ``calibrate`` writes its calibration.yaml beside it
PANORAMA_ARGV = ["panorama", "headpano", "--seed", "0", "--rings", "2", "--segments", "3", "--size", "128x128"]


def build_base(base: Path, missions: Path, main: Main) -> None:
    """The unmutated inputs: the shipped missions and their side files, the shipped routine
    library and fault file, one small simulated SEQ_DIR, a finished campaign's store and a small
    panorama with its calibration, the last two made by the commands themselves (``main``)."""
    shutil.copytree(missions, base / "missions", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    lib = base / "library"
    lib.mkdir()
    for name in ("standard.yaml", "catalogue.yaml"):
        shutil.copy(REPO / "nkauto" / "library" / name, lib / name)
    make_seqdir(base / "seq")
    (base / "store").mkdir()
    (base / "store" / "mission.yaml").write_text(STORE_MISSION)
    (base / "store" / "faults.yaml").write_text(STORE_FAULTS)
    here = os.getcwd()
    os.chdir(base)
    try:
        for argv in (STORE_ARGV, PANORAMA_ARGV, ["calibrate", "headpano", "-q"]):
            rc, out, err, tb = run_in_process(main, argv)
            if rc != 0:
                raise RuntimeError(f"fuzz: the base inputs: nkauto {' '.join(argv)} failed:\n{err}{tb}")
    finally:
        os.chdir(here)
    for name in ("campaign.html", "success.png"):   # written anew by each input (not into a hard link)
        (base / "store" / "camp" / name).unlink()


def make_seqdir(root: Path, seed: int = 1) -> Path:
    """A simulated flashing sequence (a rover 1.6 m from the head on flat ground), small images."""
    from nkauto import camera as cm
    from nkauto.sim import render as sim_render

    rig = cm.stereo_rig(f_px=800.0, image_size=(320, 240))
    scene = sim_render.SceneRenderer(np.zeros((120, 120)), 0.05, (-3.0, -3.0), [], seed=seed)
    P_h = np.array([0.0, 0.0, 1.5])
    body = cm.RoverBody(1.0, 0.2, 0.0, 0.0, 0.0, 0.4)
    ptu = cm.PTU()
    R_ws = ptu.R_world_scs(*ptu.point_at(P_h, body.ocs_origin_world))
    frames = sim_render.render_sequence(scene, rig, R_ws, P_h, body, np.random.default_rng(seed))
    gravity = {"up_scs": R_ws.T @ np.array([0.0, 0.0, 1.0]), "roll": 0.0, "pitch": 0.0}
    R_true, p_true = R_ws.T @ body.R_world, R_ws.T @ (body.ocs_origin_world - P_h)
    extra = {"v_pred": cm.pose_to_vector(R_true, p_true + 0.01)}
    return cm.save_seqdir(cm.SeqData(rig, cm.default_markers(), frames, gravity, extra=extra), root)


ODD_ARGS: tuple[list[str], ...] = (
    ["validate", "{m}", "--faults", "{x}"],
    ["render", "{m}", "-o", "{x}"],
    ["plan", "--dem", "{dem}", "--start={x}", "--goal=2.9,-0.6", "--no-validate"],
    ["plan", "--dem", "{dem}", "--start=2,0.9,0", "--goal={x}", "--no-validate"],
    ["plan", "--dem", "{dem}", "--start=2,0.9,0", "--goal=2.9,-0.6", "--no-validate", "--tether-used", "{x}"],
    ["plan", "--dem", "{dem}", "--start=2,0.9,0", "--goal=2.9,-0.6", "--no-validate", "--corridor-margin", "{x}"],
    ["plan", "--dem", "{dem}", "--start=2,0.9,0", "--goal=2.9,-0.6", "--no-validate", "--weights", "{x}"],
    ["dry-run", "{m}", "--seed", "{x}", "--report", "{out}"],
    ["campaign", "{m}", "--runs", "1", "--scheduler", "{x}", "--out", "{out}", "-q"],
    ["campaign", "{m}", "--runs", "{x}", "--workers", "0", "--out", "{out}", "-q"],
    ["campaign", "{m}", "--runs", "1", "--workers", "{x}", "--scheduler", "tcp://127.0.0.1:1", "--out", "{out}"],
    ["qualify", "{m}", "--seed", "{x}"],
    ["qualify", "{m}", "--jobs", "{x}", "--seed", "-1"],
    ["qualify", "{m}", "--terrain", "{x}", "--jobs", "0"],
    ["sol-ops", "{m}", "--seed", "{x}", "--report", "{out}"],
    ["localise", "{seq}", "--plugin", "{x}"],
    ["localise", "{seq}", "--localiser", "{x}"],
    ["localise", "{x}"],
    ["validate", "{x}"],
)
ODD_ARG_VALUES = ("-1", "-" + "9" * 400, "9" * 400, "nan", "inf", "-inf", "1e308", "", " ", "\x00", "x",
                  "tcp://", "tcp://:", "tcp://host:99999", "tcp://[::1", "garbage://x", "tcp://127.0.0.1:1",
                  "tcp://256.1.1.1:8786", "inproc://nothing", "ucx://x:1", "1,2", "1,2,3,4", "nan,nan,0",
                  "1e308,1e308,0", "-2,0,0", ",", "a=1", "slope=nan", "=", "/dev/null", "/", "missions",
                  "out/tree.exe", "x" * 5000, "💥", "-0", "0", "2.5")


class Inputs:
    """The inputs of a run, each a pure function of (seed, index)."""

    def __init__(self, base: Path, seed: int, mutations: int, side: int, kinds: tuple[str, ...] = KINDS):
        self.base, self.seed = base, seed
        self.counts = {k: (mutations if k == "mission" else side) for k in kinds}
        order: list[str] = []
        left = dict(self.counts)
        while any(left.values()):   # interleaved, so that progress shows every kind early
            for k in kinds:
                if left[k]:
                    order.append(k)
                    left[k] -= 1
        self.order = order
        self._cache: dict[str, bytes] = {}

    def __len__(self) -> int:
        return len(self.order)

    def _read(self, rel: str) -> bytes:
        if rel not in self._cache:
            self._cache[rel] = (self.base / rel).read_bytes()
        return self._cache[rel]

    def case(self, index: int) -> Case:
        """The run's input number ``index``."""
        return self.make(self.order[index], index)

    def make(self, kind: str, index: int) -> Case:
        """Input number ``index`` of ``kind`` (any index: the tests draw them)."""
        rng = random.Random(f"nkauto-fuzz/{self.seed}/{kind}/{index}")
        return getattr(self, f"_{kind}")(rng, index)

    def _mission(self, rng: random.Random, index: int) -> Case:
        name = rng.choice(MISSIONS)
        rel = f"missions/{name}.yaml"
        data, what = yaml_mutation(rng, self._read(rel))
        argv = ["validate", rel] if rng.random() < 0.8 else ["render", rel, "-o", "out/tree." + rng.choice(
            ("txt", "dot", "svg"))]
        return Case(index, "mission", rel, what, argv, data=data)

    def _library(self, rng: random.Random, index: int) -> Case:
        rel = rng.choice(("library/standard.yaml", "library/catalogue.yaml"))
        data, what = yaml_mutation(rng, self._read(rel))
        return Case(index, "library", rel, what, ["validate", rel], data=data)

    def _records(self, rng: random.Random, index: int) -> Case:
        name = rng.choice(MISSIONS)
        rel = f"missions/.qualification/{name}.yaml"
        data, what = yaml_mutation(rng, self._read(rel))
        return Case(index, "records", rel, what, ["validate", f"missions/{name}.yaml"], data=data)

    def _dem(self, rng: random.Random, index: int) -> Case:
        rel = "missions/terrain/demo_ground.yaml"
        data, what = yaml_mutation(rng, self._read(rel))
        argv = ["plan", "--dem", rel, "--start=2,0.9,0", "--goal=2.9,-0.6", "--no-validate"]
        return Case(index, "dem", rel, what, argv, ok_codes=(0, 1, 2), data=data)

    def _npy(self, rng: random.Random, index: int) -> Case:
        codes: tuple[int, ...]
        if rng.random() < 0.5:
            rel, argv, codes = "missions/terrain/demo.npy", ["validate", "missions/demo.yaml"], (0, 2)
        else:
            rel = "missions/terrain/demo_ground_heights.npy"
            argv = ["plan", "--dem", "missions/terrain/demo_ground.yaml", "--start=2,0.9,0", "--goal=2.9,-0.6",
                    "--no-validate"]
            codes = (0, 1, 2)
        data, what = npy_mutation(rng, self._read(rel))
        return Case(index, "npy", rel, what, argv, ok_codes=codes, data=data)

    def _seqdir(self, rng: random.Random, index: int) -> Case:
        argv = ["localise", "seq", "--compact"] + (["--no-inclinometer"] if rng.random() < 0.2 else [])
        if rng.random() < 0.25:
            frames = sorted(p.name for p in (self.base / "seq").glob("*.png"))
            rel = f"seq/{rng.choice(frames)}"
            data, what = image_mutation(rng, self._read(rel))
        else:
            rel = f"seq/{rng.choice(('rig.yaml', 'markers.yaml', 'frames.yaml'))}"
            data, what = yaml_mutation(rng, self._read(rel))
        return Case(index, "seqdir", rel, what, argv, ok_codes=(0, 1, 2), data=data)

    def _store(self, rng: random.Random, index: int) -> Case:
        rel = "store/camp/campaign.sqlite"
        data, what = store_mutation(rng, self._read(rel))
        return Case(index, "store", rel, what, STORE_ARGV + ["--resume"], data=data)

    def _panorama(self, rng: random.Random, index: int) -> Case:
        r = rng.random()
        if r < 0.3:
            rel = f"headpano/{rng.choice(sorted(p.name for p in (self.base / 'headpano').glob('*.png')))}"
            data, what = image_mutation(rng, self._read(rel))
        else:
            rel = "headpano/" + ("panorama.yaml" if r < 0.75 else "rig.yaml" if r < 0.88 else
                                 rng.choice(("truth.yaml", "truth_rig.yaml")))
            data, what = yaml_mutation(rng, self._read(rel))
        argv = ["calibrate", "headpano", "-o", "out/calibration.yaml", "-q"] if rng.random() < 0.6 else \
            ["terrain", "headpano", "-o", "out/dem.yaml", "--resolution", "0.1", "-q"]
        return Case(index, "panorama", rel, what, argv, data=data)

    def _calibration(self, rng: random.Random, index: int) -> Case:
        if rng.random() < 0.25:   # a mission's calibration, as capture --rig reads it
            rel = "missions/calibration/demo.yaml"
            argv = ["capture", "missions/demo.yaml", "--pose", "2,0.9,0", "--rig", rel, "-o", "out/seq"]
        else:                     # the panorama's own, or named with --calibration
            rel = "headpano/calibration.yaml"
            argv = ["terrain", "headpano", "-o", "out/dem.yaml", "--resolution", "0.1", "-q"] + \
                (["--calibration", rel] if rng.random() < 0.5 else [])
        data, what = yaml_mutation(rng, self._read(rel))
        return Case(index, "calibration", rel, what, argv, data=data)

    def _args(self, rng: random.Random, index: int) -> Case:
        template = rng.choice(ODD_ARGS)
        value = rng.choice(ODD_ARG_VALUES)
        slow = template[0] in ("dry-run", "campaign", "qualify", "sol-ops")
        while slow and (value.strip().lstrip("+").isdigit() or value in ("-0", "")):
            value = rng.choice(ODD_ARG_VALUES)   # a value such a command accepts would run it for minutes
        subs = {"{m}": "missions/demo.yaml", "{dem}": "missions/terrain/demo_ground.yaml", "{seq}": "seq",
                "{out}": "out/run"}
        argv = [subs[a] if a in subs else a.replace("{x}", value) for a in template]
        return Case(index, "args", "", f"argv {template[0]} ... {value[:40]!r}", argv,
                    ok_codes=(0, 1, 2) if not slow else (1, 2))


# ------------------------------------------------------------------------------- running


def case_dir(work: Path, base: Path, case: Case) -> Path:
    """A fresh folder with the base inputs hard-linked and the case's file written in place."""
    d = work / f"case{case.index}"
    if d.exists():
        shutil.rmtree(d)
    shutil.copytree(base, d, copy_function=os.link)
    if case.file:
        target = d / case.file
        target.unlink()
        target.write_bytes(case.data)
    return d


def located(case: Case, folder: Path, stderr: str) -> bool:
    """Whether an exit-2 message is located: one line, or one line per independent problem of a
    checked file (a mission, a DEM, a rig: the checks list them all), each naming a file where
    the input has one (the case's own file, a file it reads, or the argument given)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    if not lines or (len(lines) > 1 and case.kind == "args"):
        return False
    if case.kind == "args":
        return True
    names = {Path(case.file).name, Path(case.argv[1]).name if len(case.argv) > 1 else "", "nkauto:standard",
             "nkauto:catalogue", str(folder)}
    names |= {Path(a).name for a in case.argv if "/" in a}

    def names_a_file(line: str) -> bool:
        return bool(re.match(r"^[^\s:]+\.[A-Za-z]+(:\d+:\d+)?: ", line)   # FILE: or FILE:LINE:COL:
                    or any(n and n in line for n in names))

    return all(names_a_file(line) for line in lines)


#: the command line's entry point, ``nkauto.cli.main`` (passed in: the CLI sits above the benchmarks)
Main = Callable[[list[str]], int]


def run_in_process(main: Main, argv: list[str]) -> tuple[int | None, str, str, str]:
    """``main(argv)`` with its output captured: (exit status, stdout, stderr, traceback or '')."""
    out, err = io.StringIO(), io.StringIO()
    tb = ""
    rc: int | None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:   # argparse's usage errors: what the process would exit with
            code = exc.code
            rc = code if isinstance(code, int) else (0 if code is None else 1)
        except BaseException:  # noqa: BLE001 - anything escaping main is what the fuzzer is for
            rc = None
            tb = traceback.format_exc()
    return rc, out.getvalue(), err.getvalue(), tb


def _worker(conn: Any, memory_bytes: int, main: Main) -> None:
    """A worker process: runs the cases it is sent, one at a time, in their folders."""
    import resource

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if memory_bytes:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        folder, argv = job
        os.chdir(folder)
        t0 = time.perf_counter()
        rc, out, err, tb = run_in_process(main, argv)
        conn.send((rc, out[-2000:], err[:100_000], tb[-8000:], time.perf_counter() - t0))


class Pool:
    """Worker processes with a per-input time limit: a worker over it is killed (a hang) and a
    fresh one takes its place."""

    def __init__(self, main: Main, workers: int, time_limit_s: float, memory_bytes: int):
        import multiprocessing as mp

        self.main = main
        self.ctx = mp.get_context("fork")
        self.n, self.limit, self.memory = workers, time_limit_s, memory_bytes
        self.procs: list[Any] = [None] * workers
        self.conns: list[Any] = [None] * workers

    def _start(self, k: int) -> None:
        parent, child = self.ctx.Pipe()
        p = self.ctx.Process(target=_worker, args=(child, self.memory, self.main), daemon=True)
        p.start()
        child.close()
        self.procs[k], self.conns[k] = p, parent

    def _kill(self, k: int) -> None:
        p = self.procs[k]
        if p is not None and p.is_alive():
            os.kill(p.pid, signal.SIGKILL)
        if p is not None:
            p.join()
        self.procs[k] = None

    def run(self, jobs: list[tuple[Case, Path]], done: Callable[[Case, Path, dict[str, Any]], None]) -> None:
        """Run ``jobs`` (case, folder); ``done(case, folder, result)`` as each finishes."""
        from multiprocessing.connection import wait

        pending = list(reversed(jobs))
        busy: dict[int, tuple[Case, Path, float]] = {}
        while pending or busy:
            for k in range(self.n):
                if k not in busy and pending:
                    if self.procs[k] is None or not self.procs[k].is_alive():
                        self._start(k)
                    case, folder = pending.pop()
                    self.conns[k].send((str(folder), case.argv))
                    busy[k] = (case, folder, time.monotonic())
            now = time.monotonic()
            timeout = max(0.0, min(t + self.limit - now for _, _, t in busy.values()))
            ready = wait([self.conns[k] for k in busy], timeout=timeout)
            for k in list(busy):
                case, folder, t0 = busy[k]
                if self.conns[k] in ready:
                    try:
                        rc, out, err, tb, secs = self.conns[k].recv()
                        result = {"rc": rc, "stdout": out, "stderr": err, "traceback": tb, "seconds": secs}
                    except (EOFError, OSError):
                        code = self.procs[k].exitcode if self.procs[k] is not None else None
                        self._kill(k)
                        result = {"rc": None, "stdout": "", "stderr": "", "crash": f"worker died (exit {code})",
                                  "traceback": "", "seconds": time.monotonic() - t0}
                    del busy[k]
                    done(case, folder, result)
                elif time.monotonic() - t0 > self.limit:
                    self._kill(k)
                    del busy[k]
                    done(case, folder, {"rc": None, "stdout": "", "stderr": "", "traceback": "", "hang": True,
                                        "seconds": time.monotonic() - t0})

    def close(self) -> None:
        for k in range(self.n):
            if self.procs[k] is not None:
                with contextlib.suppress(OSError, BrokenPipeError):
                    self.conns[k].send(None)
                self.procs[k].join(timeout=5)
                self._kill(k)


def classify(case: Case, folder: Path, result: dict[str, Any]) -> str:
    """The outcome of one input (one of :data:`OUTCOMES`)."""
    if result.get("hang"):
        return "hang"
    if result.get("crash"):
        return "crash"
    rc = result["rc"]
    if result["traceback"] or rc is None or rc not in case.ok_codes:
        return "traceback"
    if rc == 2 and not located(case, folder, result["stderr"]):
        return "unlocated"
    return f"exit {rc}"


def save_reproducer(out: Path, case: Case, folder: Path, outcome: str, result: dict[str, Any]) -> Path:
    """The case's folder (its inputs, as files), the command and what came back, under ``out``."""
    dst = out / f"{outcome}-{case.kind}-{case.index}"
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(folder, dst, ignore=shutil.ignore_patterns("out"))
    argv = " ".join(_quote(a) for a in case.argv)
    (dst / "REPRODUCE.txt").write_text(
        f"kind: {case.kind}\nmutated file: {case.file or '(none: the arguments)'}\nmutation: {case.mutation}\n"
        f"outcome: {outcome}\ncommand (from this folder): nkauto {argv}\n\n--- stderr\n{result.get('stderr', '')}\n"
        f"--- traceback\n{result.get('traceback', '')}\n", encoding="utf-8", errors="backslashreplace")
    return dst


def _quote(arg: str) -> str:
    import shlex

    return shlex.quote(arg.encode("unicode_escape").decode() if "\x00" in arg else arg)


@dataclass
class Report:
    counts: dict[str, Counter] = field(default_factory=dict)
    bad: list[tuple[str, Case, Path | None, str]] = field(default_factory=list)  # outcome, case, repro, line
    seconds: float = 0.0
    slowest: tuple[float, str] = (0.0, "")

    def add(self, case: Case, outcome: str) -> None:
        self.counts.setdefault(case.kind, Counter())[outcome] += 1

    @property
    def failed(self) -> int:
        return sum(c[o] for c in self.counts.values() for o in BAD)

    def table(self) -> str:
        rows: list[tuple[str, ...]] = [("kind", "inputs", *OUTCOMES)]
        total: Counter = Counter()
        for kind in KINDS:
            c = self.counts.get(kind)
            if c is None:
                continue
            total += c
            rows.append((kind, str(sum(c.values())), *(str(c[o]) for o in OUTCOMES)))
        rows.append(("all", str(sum(total.values())), *(str(total[o]) for o in OUTCOMES)))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines = ["  ".join(c.rjust(w) if k else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths))) for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(lines)


def fuzz(main: Main, seed: int, mutations: int, side: int, time_limit_s: float, out: Path, workers: int = 1,
         memory_mb: int = 4096, kinds: tuple[str, ...] = KINDS, progress: Callable[[str], None] | None = None,
         missions: Path | None = None) -> Report:
    """Run the fuzzer; reproducers of bad inputs go under ``out``."""
    missions = missions or REPO / "missions"
    if not (missions / "demo.yaml").is_file():
        raise UserError(f"{missions}: the shipped missions are not there (run from a source checkout)")
    out.mkdir(parents=True, exist_ok=True)
    report = Report()
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="nkauto-fuzz-") as tmp:
        work = Path(tmp)
        base = work / "base"
        base.mkdir()
        build_base(base, missions, main)
        inputs = Inputs(base, seed, mutations, side, kinds)
        from nkauto.host import create_host

        create_host()   # the plugins loaded once here, so that every forked worker has them
        pool = Pool(main, workers, time_limit_s, memory_mb * 2 ** 20)
        done_n = [0]
        last = [time.perf_counter()]

        def done(case: Case, folder: Path, result: dict[str, Any]) -> None:
            outcome = classify(case, folder, result)
            report.add(case, outcome)
            if result["seconds"] > report.slowest[0]:
                report.slowest = (result["seconds"], f"{case.kind} #{case.index} ({case.mutation[:60]})")
            if outcome in BAD:
                repro = save_reproducer(out, case, folder, outcome, result)
                why = (result["traceback"].strip().splitlines() or [""])[-1] if outcome == "traceback" else \
                    result.get("crash") or ("over the time limit" if outcome == "hang" else
                                            (result["stderr"].strip().splitlines() or ["(nothing)"])[0])
                if outcome == "traceback" and not result["traceback"]:
                    why = f"exit {result['rc']}: {(result['stderr'].strip().splitlines() or [''])[-1]}"
                report.bad.append((outcome, case, repro, why[:300]))
                if progress:
                    progress(f"  {outcome}: {case.kind} #{case.index} {case.mutation[:80]} -> {why[:160]}")
            shutil.rmtree(folder, ignore_errors=True)
            done_n[0] += 1
            now = time.perf_counter()
            if progress and (now - last[0] > 30 or done_n[0] == len(inputs)):
                last[0] = now
                progress(f"{done_n[0]}/{len(inputs)} inputs, {report.failed} bad, {now - t_start:.0f} s")

        try:
            batch = max(1, workers * 4)
            for start in range(0, len(inputs), batch):   # a few folders on disk at a time
                cases = [inputs.case(i) for i in range(start, min(start + batch, len(inputs)))]
                pool.run([(c, case_dir(work, base, c)) for c in cases], done)
        finally:
            pool.close()
    report.seconds = time.perf_counter() - t_start
    return report


def cmd_bench_fuzz(args: Any, main: Main) -> int:
    """``nkauto bench fuzz``, running the commands through ``main``."""
    if args.mutations < 0 or args.side_mutations is not None and args.side_mutations < 0:
        raise UserError("--mutations and --side-mutations must be 0 or more")
    if not (math.isfinite(args.time_limit_s) and args.time_limit_s > 0):
        raise UserError(f"--time-limit-s must be a positive number of seconds, got {args.time_limit_s}")
    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    kinds = tuple(k for k in (args.kinds.split(",") if args.kinds else KINDS) if k)
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise UserError(f"--kinds: unknown kind {unknown[0]!r} (known: {', '.join(KINDS)})")
    side = args.side_mutations if args.side_mutations is not None else max(20, args.mutations // 10)
    out = Path(args.out)

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    say(f"bench fuzz: seed {args.seed}, {args.mutations} mission mutations, {side} per side-file kind "
        f"({', '.join(k for k in kinds if k != 'mission')}), time limit {args.time_limit_s:g} s per input, "
        f"{args.workers} worker(s); reproducers in {out}")
    report = fuzz(main, args.seed, args.mutations, side, args.time_limit_s, out, args.workers, args.memory_mb, kinds,
                  progress=None if args.quiet else say)
    print(report.table())
    print(f"wall {report.seconds:.0f} s; slowest input {report.slowest[0]:.1f} s: {report.slowest[1]}")
    for outcome, case, repro, why in report.bad:
        print(f"{outcome}: {case.kind} #{case.index}: {case.mutation[:100]}\n    nkauto "
              f"{' '.join(_quote(a) for a in case.argv)[:200]}\n    -> {why}\n    reproducer: {repro}")
    summary = {"seed": args.seed, "counts": {k: dict(v) for k, v in report.counts.items()},
               "wall_s": round(report.seconds, 1), "bad": [(o, c.kind, c.index, c.mutation, w)
                                                           for o, c, _, w in report.bad]}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    print(f"{report.failed} traceback(s), hang(s), crash(es) or unlocated message(s)")
    return 0 if report.failed == 0 else 1


def add_arguments(b: Any) -> None:
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--mutations", type=int, default=500, help="mission mutations (default 500)")
    b.add_argument("--side-mutations", type=int, default=None,
                   help="inputs per side-file kind (default: a tenth of --mutations, at least 20)")
    b.add_argument("--time-limit-s", type=float, default=20.0, help="per input; over it is a hang (default 20)")
    b.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    b.add_argument("--memory-mb", type=int, default=4096, help="address-space limit per worker (default 4096)")
    b.add_argument("--kinds", default=None, help=f"comma-separated subset of {','.join(KINDS)}")
    b.add_argument("--out", default="out/fuzz", help="folder for the reproducers and summary.json")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
