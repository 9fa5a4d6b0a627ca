"""Declarative field types: one definition validates located YAML *and* emits JSON Schema.

A spec describes one value::

    LANDER = Obj({
        "position_m": Vec2("m", doc="lander centre"),
        "radius_m": Num("m", gt=0, doc="footprint radius"),
        "legs": Int(min=3, default=4),
    }, required=("position_m", "radius_m"), doc="the lander")

    lander = LANDER.check(lmap, mark, path="world.lander")   # -> LMap of SI values
    schema = LANDER.json_schema()                              # -> JSON Schema dict

Every spec has two methods:

``check(value, mark=None, path="")``
    validate ``value`` (usually from :mod:`nkauto.yaml_source`) and return it converted;
    raise :class:`~nkauto.errors.MissionError` at the most precise mark known (a key's value,
    an unknown key, a list item; ``mark`` when nothing better is known). ``path`` (like
    ``world.lander``) prefixes messages.
``json_schema()``
    a JSON Schema (2020-12) fragment; ``doc`` becomes its ``description``.

All constructors take ``default=`` and ``doc=``. A default is written as a user would write
it (in the key's unit, possibly a quantity string) and goes through ``check``, so it is
converted too. ``default=None`` means "may be absent or null, giving None".

Units: ``Num(unit)`` takes a number in ``unit`` or a quantity string such as ``"30 cm"``,
``"5 mm/s"``, ``"90 deg"``, ``"2 min"``, and returns SI: metres, seconds, m/s, **radians**,
kg, m/s^2, Hz. Bounds (``min``, ``max``, ``gt``) are in the key's unit. See :data:`UNITS`.

To add a kind of value, subclass :class:`Spec` and implement ``check`` and ``json_schema``.
"""
from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NoReturn

import numpy as np

from nkauto.errors import Mark, MissionError, did_you_mean, one_line, raise_collected
from nkauto.yaml_source import LList, LMap, key_mark_of, mark_of, plain

__all__ = [
    "Spec", "Num", "Int", "Bool", "Str", "Enum", "Vec2", "Matrix", "ListOf", "MapOf", "Obj", "OneOf",
    "Raw", "MISSING", "UNITS", "DIMENSIONS", "parse_quantity", "IDENT",
]


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


#: "No default": the key is required, or absent keys give None (see :class:`Obj`).
MISSING: Any = _Missing()

#: Pattern of identifiers (routine, parameter, plugin names).
IDENT = r"[a-z_][a-z0-9_]*"

_DEG = math.pi / 180.0

#: unit -> (dimension, factor to SI)
UNITS: dict[str, tuple[str, float]] = {
    "m": ("length", 1.0), "cm": ("length", 0.01), "mm": ("length", 0.001),
    "km": ("length", 1000.0), "um": ("length", 1e-6), "µm": ("length", 1e-6),
    "s": ("time", 1.0), "ms": ("time", 0.001), "min": ("time", 60.0), "h": ("time", 3600.0),
    "m/s": ("speed", 1.0), "cm/s": ("speed", 0.01), "mm/s": ("speed", 0.001),
    "m/min": ("speed", 1 / 60), "cm/min": ("speed", 0.01 / 60), "m/h": ("speed", 1 / 3600),
    "km/h": ("speed", 1 / 3.6),
    "rad": ("angle", 1.0), "mrad": ("angle", 0.001), "deg": ("angle", _DEG), "°": ("angle", _DEG),
    "kg": ("mass", 1.0), "g": ("mass", 0.001),
    "m/s^2": ("acceleration", 1.0), "m/s2": ("acceleration", 1.0),
    "cm/s^2": ("acceleration", 0.01), "mm/s^2": ("acceleration", 0.001),
    "Hz": ("frequency", 1.0), "kHz": ("frequency", 1000.0), "mHz": ("frequency", 0.001),
}

#: dimension -> (SI unit, example SI value, example quantity string)
DIMENSIONS: dict[str, tuple[str, float, str]] = {
    "length": ("m", 0.3, "30 cm"),
    "time": ("s", 120.0, "2 min"),
    "speed": ("m/s", 0.005, "5 mm/s"),
    "angle": ("rad", math.pi / 2, "90 deg"),
    "mass": ("kg", 2.5, "2500 g"),
    "acceleration": ("m/s^2", 3.71, "3.71 m/s^2"),
    "frequency": ("Hz", 1.0, "1 Hz"),
}

_NUMBER = r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
_QUANTITY_RE = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")


def _lower(bound: float) -> float:
    return bound - 1e-9 * abs(bound)


def _upper(bound: float) -> float:
    return bound + 1e-9 * abs(bound)


def _article(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def parse_quantity(text: str, dimension: str | None = None
                   ) -> tuple[float, str | None, str | None]:
    """Parse ``"30 cm"`` into ``(0.3, "length", "cm")``; ``"30"`` into ``(30.0, None, None)``.

    Raises ``ValueError(message[, hint])`` for text that is not a quantity; an unknown unit
    gets a did-you-mean hint among the units of ``dimension`` first.
    """
    m = _QUANTITY_RE.match(text)
    if not m:
        raise ValueError(f"got the text '{_shown(text)}'")
    number, unit = float(m.group(1)), m.group(2)
    if not unit:
        return number, None, None
    if unit not in UNITS:
        hint = did_you_mean(unit, [u for u, (d, _) in UNITS.items() if d == dimension]) \
            or did_you_mean(unit, UNITS)
        raise ValueError(f"unknown unit '{_shown(unit)}' in '{_shown(text)}'", hint)
    dimension, factor = UNITS[unit]
    return number * factor, dimension, unit


def _shown(text: str) -> str:
    """A text from a file as a message shows it: control characters escaped, at most 60
    characters (a 5 000-character value would bury the message)."""
    return one_line(text, 60)


def _got(value: Any) -> str:
    if value is None:
        return "nothing (an empty value)"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f"the text '{_shown(value)}'"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return "a list"
    return repr(value)


def _join(path: str, key: Any) -> str:
    if isinstance(key, int) and not isinstance(key, bool):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def _jsonable(value: Any) -> Any:
    value = plain(value)
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError):
        return MISSING
    return value


class Spec:
    """Base class: a kind of value with an optional default and a doc string."""

    def __init__(self, *, default: Any = MISSING, doc: str = ""):
        self.default = default
        self.doc = doc

    @property
    def has_default(self) -> bool:
        return self.default is not MISSING

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        """Validate ``value`` and return it converted (see the module docstring)."""
        raise NotImplementedError

    def json_schema(self) -> dict:
        """A JSON Schema (2020-12) fragment for this value."""
        raise NotImplementedError

    def default_value(self, mark: Mark | None = None, path: str = "") -> Any:
        """The converted default (None when the default is None or there is none)."""
        if self.default is MISSING or self.default is None:
            return None
        return self.check(self.default, mark, path)

    # helpers for subclasses -------------------------------------------------------------

    @staticmethod
    def fail(message: str, mark: Mark | None, path: str = "", hint: str | None = None) -> NoReturn:
        """Raise a MissionError, prefixing ``message`` with ``path``."""
        raise MissionError(f"{path}: {message}" if path else message, mark, hint)

    def _annotate(self, schema: dict) -> dict:
        if self.doc:
            schema["description"] = self.doc
        if self.has_default:
            default = _jsonable(self.default)
            if default is not MISSING:
                schema["default"] = default
        return schema

    def _none_ok(self, value: Any) -> bool:
        return value is None and self.default is None


class Num(Spec):
    """A real number in ``unit`` (or a quantity string), returned in SI as ``float``.

    ``unit=None`` means a plain number (no quantity strings). ``min``/``max`` are inclusive,
    ``gt`` an exclusive lower bound, all in ``unit``. Booleans and NaN/inf are rejected.
    """

    def __init__(self, unit: str | None = None, min: float | None = None,
                 max: float | None = None, gt: float | None = None, *,
                 default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        if unit is not None and unit not in UNITS:
            raise ValueError(f"unknown unit {unit!r}")
        self.unit, self.min, self.max, self.gt = unit, min, max, gt
        self.dimension: str | None
        self.factor: float
        self.dimension, self.factor = UNITS[unit] if unit else (None, 1.0)

    def _expected(self) -> str:
        if self.dimension is None:
            return "expected a number"
        _, example, quantity = DIMENSIONS[self.dimension]
        return (f"expected {_article(self.dimension)}, "
                f"e.g. {example / self.factor:.4g} or '{quantity}'")

    def _in_unit(self, si: float) -> str:
        return f"{si / self.factor:g}" + (f" {self.unit}" if self.unit else "")

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            self.fail(f"{self._expected()}; got {_got(value)}", mark, path)
        if isinstance(value, str):
            try:
                si, dimension, unit = parse_quantity(value, self.dimension)
            except ValueError as exc:
                self.fail(f"{self._expected()}; {exc.args[0]}", mark, path,
                          exc.args[1] if len(exc.args) > 1 else None)
            if self.dimension is None:
                self.fail(f"expected a number; got {_got(value)}", mark, path,
                          None if dimension else "remove the quotes")
            if dimension is None:
                self.fail(f"'{value}' has no unit: write {si:g} (in {self.unit}) "
                          f"or '{si:g} {self.unit}'", mark, path)
            if dimension != self.dimension:
                self.fail(f"{self._expected()}; '{unit}' is {_article(dimension)}", mark, path)
        else:
            try:
                si = float(value) * self.factor
            except OverflowError:   # an int beyond any float (400 digits)
                si = math.inf if value > 0 else -math.inf
        if not math.isfinite(si):
            self.fail(f"must be a finite number; got {value}", mark, path)
        if self.gt is not None and not si > self.gt * self.factor:
            self.fail(f"must be more than {self._in_unit(self.gt * self.factor)}; "
                      f"got {self._in_unit(si)}", mark, path)
        if self.min is not None and si < _lower(self.min * self.factor):
            self.fail(f"must be at least {self._in_unit(self.min * self.factor)}; "
                      f"got {self._in_unit(si)}", mark, path)
        if self.max is not None and si > _upper(self.max * self.factor):
            self.fail(f"must be at most {self._in_unit(self.max * self.factor)}; "
                      f"got {self._in_unit(si)}", mark, path)
        return si

    def json_schema(self) -> dict:
        number: dict[str, Any] = {"type": "number"}
        if self.min is not None:
            number["minimum"] = self.min
        if self.max is not None:
            number["maximum"] = self.max
        if self.gt is not None:
            number["exclusiveMinimum"] = self.gt
        if self.dimension is None:
            schema = number
        else:
            units = sorted((u for u, (d, _) in UNITS.items() if d == self.dimension),
                           key=len, reverse=True)
            pattern = rf"^\s*{_NUMBER}\s*({'|'.join(re.escape(u) for u in units)})\s*$"
            schema = {"anyOf": [number, {"type": "string", "pattern": pattern}]}
        if self.default is None:
            schema = {"anyOf": [schema, {"type": "null"}]}
        self._annotate(schema)
        if self.dimension is not None:
            _, _, quantity = DIMENSIONS[self.dimension]
            note = (f"{self.dimension.capitalize()}: a number in {self.unit}, "
                    f"or a quantity string like '{quantity}'.")
            schema["description"] = f"{self.doc} ({note})" if self.doc else note
        return schema


class Int(Spec):
    """A whole number (an integral float like ``4.0`` is accepted; booleans are not)."""

    def __init__(self, min: int | None = None, max: int | None = None, *,
                 default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.min, self.max = min, max

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(f"expected a whole number; got {_got(value)}", mark, path)
        if self.min is not None and value < self.min:
            self.fail(f"must be at least {self.min}; got {value}", mark, path)
        if self.max is not None and value > self.max:
            self.fail(f"must be at most {self.max}; got {value}", mark, path)
        return value

    def json_schema(self) -> dict:
        schema: dict[str, Any] = {"type": "integer" if self.default is not None
                                  else ["integer", "null"]}
        if self.min is not None:
            schema["minimum"] = self.min
        if self.max is not None:
            schema["maximum"] = self.max
        return self._annotate(schema)


class Bool(Spec):
    """``true`` or ``false``."""

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if not isinstance(value, bool):
            self.fail(f"expected true or false; got {_got(value)}", mark, path)
        return value

    def json_schema(self) -> dict:
        return self._annotate({"type": "boolean" if self.default is not None
                               else ["boolean", "null"]})


class Str(Spec):
    """Text, optionally matching ``pattern`` in full (described by ``pattern_doc``)."""

    def __init__(self, pattern: str | None = None, *, pattern_doc: str | None = None,
                 default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.pattern = pattern
        self.pattern_doc = pattern_doc
        self._re = re.compile(pattern) if pattern else None

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if not isinstance(value, str):
            hint = f"quote it: '{value}'" if isinstance(value, (int, float)) else None
            self.fail(f"expected text; got {_got(value)}", mark, path, hint)
        if self._re is not None and not self._re.fullmatch(value):
            what = self.pattern_doc or f"text matching {self.pattern}"
            self.fail(f"'{value}' is not valid here: expected {what}", mark, path)
        return value

    def json_schema(self) -> dict:
        schema: dict[str, Any] = {"type": "string" if self.default is not None
                                  else ["string", "null"]}
        if self.pattern:
            schema["pattern"] = f"^(?:{self.pattern})$"
        return self._annotate(schema)


class File(Str):
    """A path to an existing file, relative to the mission file (``prepare`` checks that it
    exists, so ``nkauto validate`` names a missing one with its line and column); ``keywords``:
    words that stand for no file (e.g. ``nominal``), accepted as they are."""

    def __init__(self, pattern: str | None = None, *, keywords: tuple[str, ...] = (), **kwargs: Any):
        super().__init__(pattern, **kwargs)
        self.keywords = tuple(keywords)

    def json_schema(self) -> dict:
        fmt = "path relative to the mission file" + (f", or one of {', '.join(self.keywords)}" if self.keywords else "")
        return {**super().json_schema(), "format": fmt}


def missing_files(params: dict[str, Any], raw: Any, values: dict[str, Any], base: Any) -> list[tuple[str, Any]]:
    """(text, mark) of each :class:`File` value in ``values`` that names no file under ``base``."""
    from pathlib import Path

    out = []
    for name, pspec in params.items():
        value = values.get(name)
        if isinstance(pspec, File) and isinstance(value, str) and value not in pspec.keywords \
                and not (Path(base) / value).is_file():
            out.append((f"'{value}': no such file (relative to the mission file)", mark_of(raw, name)))
    return out


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (dict, list)) or isinstance(b, (dict, list)):
        return False
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    return a == b


class Enum(Spec):
    """One of ``choices`` (strings or other scalars), with a did-you-mean hint."""

    def __init__(self, choices: Iterable[Any], *, default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.choices = list(choices)

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        ok = any(_same(value, c) for c in self.choices)
        if not ok:
            names = ", ".join(str(c) for c in self.choices)
            shown = f"'{value}'" if isinstance(value, str) else _got(value)
            self.fail(f"{shown} is not one of: {names}", mark, path,
                      did_you_mean(str(value), [str(c) for c in self.choices])
                      if isinstance(value, str) else None)
        return value

    def json_schema(self) -> dict:
        choices = self.choices + ([None] if self.default is None else [])
        return self._annotate({"enum": choices})


class Vec2(Spec):
    """``[x, y]``: a list of two :class:`Num` in ``unit``, returned as a tuple of floats."""

    def __init__(self, unit: str | None = None, min: float | None = None,
                 max: float | None = None, *, default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.unit = unit
        self.item = Num(unit, min=min, max=max)

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            what = (f"{len(value)} item{'' if len(value) == 1 else 's'}"
                    if isinstance(value, (list, tuple)) else _got(value))
            unit = f" in {self.unit}" if self.unit else ""
            self.fail(f"expected [x, y], a list of two numbers{unit}; got {what}", mark, path)
        return tuple(self.item.check(v, mark_of(value, i) or mark, _join(path, i))
                     for i, v in enumerate(value))

    def json_schema(self) -> dict:
        schema = {"type": "array", "items": self.item.json_schema(), "minItems": 2,
                  "maxItems": 2}
        if self.default is None:
            schema = {"anyOf": [schema, {"type": "null"}]}
        return self._annotate(schema)


#: the largest magnitude a :class:`Matrix` takes by default: far beyond any pixel, metre or degree
#: a side file holds, small enough that later arithmetic (rounding to cells, squares) cannot overflow
MATRIX_MAX_ABS = 1e6


class Matrix(Spec):
    """A fixed-shape array of finite numbers written as nested lists (a vector ``[a, b, c]``, a
    3 x 3 matrix ``[[..], [..], [..]]``), returned as a float numpy array."""

    def __init__(self, shape: Sequence[int], *, max_abs: float = MATRIX_MAX_ABS, default: Any = MISSING,
                 doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.shape = tuple(int(n) for n in shape)
        self.max_abs = max_abs

    def _expected(self) -> str:
        if len(self.shape) == 1:
            return f"a list of {self.shape[0]} numbers"
        return f"{' x '.join(map(str, self.shape))} numbers as nested lists"

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        ok = True
        try:
            arr = np.asarray(plain(value), dtype=float)
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok or _has_bool(value) or arr.shape != self.shape:
            got = f"shape {list(arr.shape)}" if ok and not _has_bool(value) else _got(value)
            self.fail(f"expected {self._expected()}; got {got}", mark, path)
        if not np.all(np.isfinite(arr)):
            self.fail("expected finite numbers; got NaN or infinity", mark, path)
        if np.any(np.abs(arr) > self.max_abs):
            self.fail(f"expected numbers from -{self.max_abs:g} to {self.max_abs:g}; got {np.abs(arr).max():g}",
                      mark, path)
        return arr

    def json_schema(self) -> dict:
        schema: dict[str, Any] = {"type": "number", "minimum": -self.max_abs, "maximum": self.max_abs}
        for n in reversed(self.shape):
            schema = {"type": "array", "items": schema, "minItems": n, "maxItems": n}
        if self.default is None:
            schema = {"anyOf": [schema, {"type": "null"}]}
        return self._annotate(schema)


def _has_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return False


class ListOf(Spec):
    """A list of ``item``; returns an :class:`~nkauto.yaml_source.LList` (marks kept)."""

    def __init__(self, item: Spec, min_len: int = 0, max_len: int | None = None, *,
                 default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.item, self.min_len, self.max_len = item, min_len, max_len

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if not isinstance(value, (list, tuple)):
            self.fail(f"expected a list; got {_got(value)}", mark, path)
        n = len(value)
        if n < self.min_len or (self.max_len is not None and n > self.max_len):
            if self.max_len == self.min_len:
                want = f"exactly {self.min_len}"
            elif n < self.min_len:
                want = f"at least {self.min_len}"
            else:
                want = f"at most {self.max_len}"
            self.fail(f"expected {want} item{'s' if want[-1] != '1' else ''}; got {n}",
                      mark, path)
        out = LList(mark=getattr(value, "mark", None) or mark)
        errors: list[MissionError] = []   # every item is checked: its problems are independent
        for i, item in enumerate(value):
            item_mark = mark_of(value, i) or mark
            try:
                out.add(self.item.check(item, item_mark, _join(path, i)), item_mark)
            except MissionError as err:
                errors.append(err)
        raise_collected(errors)
        return out

    def json_schema(self) -> dict:
        schema: dict[str, Any] = {"type": "array", "items": self.item.json_schema()}
        if self.min_len:
            schema["minItems"] = self.min_len
        if self.max_len is not None:
            schema["maxItems"] = self.max_len
        return self._annotate(schema)


class MapOf(Spec):
    """A mapping of text keys (matching ``key_pattern``) to ``value``; returns an LMap."""

    def __init__(self, value: Spec, key_pattern: str | None = None, *,
                 key_doc: str | None = None, default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.value = value
        self.key = Str(key_pattern, pattern_doc=key_doc)

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if not isinstance(value, Mapping):
            self.fail(f"expected a mapping (key: value); got {_got(value)}", mark, path)
        out = LMap(mark=getattr(value, "mark", None) or mark)
        errors: list[MissionError] = []   # every entry is checked: its problems are independent
        for key, item in value.items():
            kmark = key_mark_of(value, key) or mark
            vmark = mark_of(value, key) or mark
            try:
                self.key.check(key, kmark, path)
                out.set(key, self.value.check(item, vmark, _join(path, key)), kmark, vmark)
            except MissionError as err:
                errors.append(err)
        raise_collected(errors)
        return out

    def json_schema(self) -> dict:
        schema: dict[str, Any] = {"type": "object", "additionalProperties":
                                  self.value.json_schema()}
        if self.key.pattern:
            schema["propertyNames"] = {"pattern": f"^(?:{self.key.pattern})$"}
        return self._annotate(schema)


class Obj(Spec):
    """A mapping with known keys; returns an LMap with every field.

    Unknown keys are errors (with did-you-mean) unless ``extra`` is a spec for them; keys in
    ``required`` must be present; absent keys get their field's (converted) default, or
    None when the field has none.
    """

    def __init__(self, fields: Mapping[str, Spec], required: Sequence[str] = (), *,
                 extra: Spec | None = None, default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.fields = dict(fields)
        self.required = tuple(required)
        self.extra = extra
        for key in self.required:
            if key not in self.fields:
                raise ValueError(f"required key {key!r} is not a field")

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if not isinstance(value, Mapping):
            self.fail(f"expected a mapping (key: value); got {_got(value)}", mark, path)
        where = getattr(value, "mark", None) or mark
        out = LMap(mark=where)
        extras = []
        errors: list[MissionError] = []   # every key is checked: its problems are independent
        unknown: list[str] = []
        for key, item in value.items():
            kmark = key_mark_of(value, key) or where
            vmark = mark_of(value, key) or where
            spec = self.fields.get(key) if isinstance(key, str) else None
            try:
                if spec is None:
                    if self.extra is None:
                        unknown.append(str(key))
                        hint = did_you_mean(str(key), self.fields)
                        if hint is None and self.fields:
                            hint = "known keys: " + ", ".join(self.fields)
                        self.fail(f"unknown key '{key}'", kmark, path, hint)
                    extras.append((key, self.extra.check(item, vmark, _join(path, key)),
                                   kmark, vmark))
                    continue
                out.set(key, spec.check(item, vmark, _join(path, key)), kmark, vmark)
            except MissionError as err:
                errors.append(err)
        for key in self.required:
            # a required key missing because it is misspelt is one problem, said once
            misspelt = any(did_you_mean(u, [key]) for u in unknown)
            if key not in out and key not in value and not misspelt:
                try:
                    self.fail(f"missing required key '{key}'", where, path)
                except MissionError as err:
                    errors.append(err)
        raise_collected(errors)
        result = LMap(mark=where)
        for key, spec in self.fields.items():
            if key in out:
                result.set(key, out[key], out.key_marks[key], out.value_marks[key])
            else:
                result.set(key, spec.default_value(where, _join(path, key)), where, where)
        for key, item, kmark, vmark in extras:
            result.set(key, item, kmark, vmark)
        return result

    def json_schema(self) -> dict:
        schema: dict[str, Any] = {
            "type": "object",
            "properties": {k: s.json_schema() for k, s in self.fields.items()},
            "additionalProperties": False if self.extra is None else self.extra.json_schema(),
        }
        if self.required:
            schema["required"] = list(self.required)
        if self.default is None:
            schema = {"anyOf": [schema, {"type": "null"}]}
        return self._annotate(schema)


class OneOf(Spec):
    """A mapping that takes one of several shapes, chosen by which key it has.

    ``alternatives`` maps a key to the :class:`Obj` used when the mapping has that key;
    exactly one of the keys must be present.
    """

    def __init__(self, alternatives: Mapping[str, Obj], *, default: Any = MISSING,
                 doc: str = ""):
        super().__init__(default=default, doc=doc)
        self.alternatives = dict(alternatives)

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        keys = list(self.alternatives)
        choice = " or ".join(f"'{k}'" for k in keys)
        if not isinstance(value, Mapping):
            self.fail(f"expected a mapping with {choice}; got {_got(value)}", mark, path)
        where = getattr(value, "mark", None) or mark
        present = [k for k in value if k in self.alternatives]
        if len(present) > 1:
            self.fail(f"'{present[1]}' cannot be combined with '{present[0]}'",
                      key_mark_of(value, present[1]) or where, path)
        if not present:
            known = set(keys).union(*(alt.fields for alt in self.alternatives.values()))
            for key in value:
                if str(key) not in known:
                    hint = did_you_mean(str(key), keys)
                    if hint:
                        self.fail(f"unknown key '{key}'", key_mark_of(value, key) or where,
                                  path, hint)
            self.fail(f"expected one of the keys {choice}", where, path)
        return self.alternatives[present[0]].check(value, mark, path)

    def json_schema(self) -> dict:
        return self._annotate({"oneOf": [alt.json_schema()
                                         for alt in self.alternatives.values()]})


class Raw(Spec):
    """Any value, returned unchanged (still located); validated later by someone else.

    ``kind`` may require a ``"map"`` or a ``"list"``.
    """

    def __init__(self, kind: str | None = None, *, default: Any = MISSING, doc: str = ""):
        super().__init__(default=default, doc=doc)
        if kind not in (None, "map", "list"):
            raise ValueError(f"Raw kind must be None, 'map' or 'list', not {kind!r}")
        self.kind = kind

    def check(self, value: Any, mark: Mark | None = None, path: str = "") -> Any:
        if self._none_ok(value):
            return None
        if self.kind == "map" and not isinstance(value, Mapping):
            self.fail(f"expected a mapping (key: value); got {_got(value)}", mark, path)
        if self.kind == "list" and not isinstance(value, (list, tuple)):
            self.fail(f"expected a list; got {_got(value)}", mark, path)
        return value

    def default_value(self, mark: Mark | None = None, path: str = "") -> Any:
        if self.default is MISSING or self.default is None:
            return None
        if isinstance(self.default, Mapping) and not isinstance(self.default, LMap):
            out = LMap(mark=mark)
            for k, v in self.default.items():
                out.set(k, v)
            return out
        if isinstance(self.default, list) and not isinstance(self.default, LList):
            items = LList(mark=mark)
            for v in self.default:
                items.add(v)
            return items
        return self.default

    def json_schema(self) -> dict:
        schema: dict[str, Any] = {}
        if self.kind == "map":
            schema["type"] = "object"
        elif self.kind == "list":
            schema["type"] = "array"
        return self._annotate(schema)


def check_args(what: str, params: dict[str, Any], raw: Any, mark: Mark | None,
               check_value: Any, skip: Any = None, also: tuple[str, ...] = ()) -> dict[str, Any]:
    """Check a mapping of arguments against parameter specs: unknown names (with a
    did-you-mean), missing required ones, each value by ``check_value(spec, value, mark)``.
    Values for which ``skip(value, mark)`` is true are left unchecked. ``also``: names the
    caller has taken out of ``raw`` already (listed in the unknown-name message). Returns
    converted values with defaults filled in. Every problem is reported, each at its key (an
    unknown name and a bad value of another key: two lines)."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise MissionError(f"arguments of {what} must be a mapping of parameter: value", mark)
    errors: list[MissionError] = []
    names = list(params) + list(also)
    for key in raw:
        if key not in params:
            errors.append(MissionError(f"{what} has no parameter '{key}' (parameters: {', '.join(names) or 'none'})",
                                       key_mark_of(raw, key), did_you_mean(key, names)))
    unknown = bool(errors)   # a misspelt required name is one problem, not also a missing one
    args: dict[str, Any] = {}
    for pname, pspec in params.items():
        if pname not in raw:
            if isinstance(pspec, str) or not pspec.has_default:
                if not unknown:
                    errors.append(MissionError(f"{what} needs parameter '{pname}'", mark))
            else:
                args[pname] = pspec.default_value(mark)
        elif skip is None or not skip(raw[pname], mark_of(raw, pname) or mark):
            try:
                args[pname] = check_value(pspec, raw[pname], mark_of(raw, pname) or mark)
            except MissionError as err:
                if not err.message.startswith(what):
                    err.message = f"{what} parameter '{pname}': {err.message}"
                errors.append(err)
    raise_collected(errors)
    return args
