"""Safe YAML loading that remembers where every key and value came from.

Mission files are plain data. This module composes YAML with :class:`yaml.SafeLoader`'s
parser and composer (never an unsafe constructor) and builds the Python values itself:

* mappings become :class:`LMap` (a ``dict``) with ``.mark``, ``.key_marks[key]`` and
  ``.value_marks[key]``;
* sequences become :class:`LList` (a ``list``) with ``.mark`` and ``.item_marks[i]``;
* scalars are plain ``str``/``int``/``float``/``bool``/``None``; their marks live in the
  parent container.

Scalars are resolved with the YAML 1.2 *core* schema, not PyYAML's YAML 1.1 rules: ``yes``,
``on`` and ``2024-01-01`` are strings, ``0o17``/``0x1f`` are integers, ``1:20`` is a string.
Merge keys (``<<: *anchor``) are supported.

Everything that can go wrong raises :class:`~nkauto.errors.MissionError` with a
:class:`~nkauto.errors.Mark` (1-based line and column) and one plain sentence: syntax errors,
a tab in indentation, duplicate keys, tags outside the core schema (``!!python/object`` ...),
recursive aliases and alias bombs (more than :data:`MAX_ALIAS_NODES` nodes reached through
aliases), nesting deeper than :data:`MAX_DEPTH`, an empty file, text that is not UTF-8, a missing file.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, cast

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from nkauto.errors import Mark, MissionError

__all__ = [
    "LMap",
    "LList",
    "MAX_ALIAS_NODES",
    "MAX_DEPTH",
    "load_yaml",
    "load_yaml_text",
    "mark_of",
    "key_mark_of",
    "plain",
]

#: Most nodes that aliases may add to a document, counted as if every alias were expanded.
MAX_ALIAS_NODES = 10_000
#: Deepest nesting of lists and mappings in a file.
MAX_DEPTH = 100

_CORE = "tag:yaml.org,2002:"
_STR, _INT, _FLOAT, _BOOL, _NULL = (_CORE + t for t in ("str", "int", "float", "bool", "null"))
_MAP, _SEQ, _MERGE = _CORE + "map", _CORE + "seq", _CORE + "merge"


class LMap(dict):
    """A mapping from YAML that knows where it, its keys and its values are."""

    def __init__(self, *args: Any, mark: Mark | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.mark: Mark | None = mark
        self.key_marks: dict[Any, Mark | None] = {}
        self.value_marks: dict[Any, Mark | None] = {}

    def set(self, key: Any, value: Any, key_mark: Mark | None = None,
            value_mark: Mark | None = None) -> None:
        """Store ``value`` under ``key`` with its marks (defaulting to the mapping's)."""
        self[key] = value
        self.key_marks[key] = key_mark or self.mark
        self.value_marks[key] = value_mark or key_mark or self.mark


class LList(list):
    """A sequence from YAML that knows where it and each of its items are."""

    def __init__(self, *args: Any, mark: Mark | None = None):
        super().__init__(*args)
        self.mark: Mark | None = mark
        self.item_marks: list[Mark | None] = []

    def add(self, value: Any, mark: Mark | None = None) -> None:
        """Append ``value`` with its mark (defaulting to the list's)."""
        self.append(value)
        self.item_marks.append(mark or self.mark)


def mark_of(container: Any, key_or_index: Any) -> Mark | None:
    """The mark of ``container[key_or_index]``; the container's own mark when unknown."""
    if isinstance(container, LMap):
        return container.value_marks.get(key_or_index) or container.mark
    if isinstance(container, LList):
        if isinstance(key_or_index, int) and -len(container.item_marks) <= key_or_index < len(
                container.item_marks):
            return container.item_marks[key_or_index] or container.mark
        return container.mark
    return getattr(container, "mark", None)


def key_mark_of(lmap: Any, key: Any) -> Mark | None:
    """The mark of ``key`` itself in ``lmap``; the mapping's mark when unknown."""
    if isinstance(lmap, LMap):
        return lmap.key_marks.get(key) or lmap.mark
    return getattr(lmap, "mark", None)


def plain(value: Any) -> Any:
    """A copy of ``value`` with plain ``dict``/``list`` instead of located containers."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


# --------------------------------------------------------------------------------------
# loading


def load_yaml(path: str | Path, name: str | None = None) -> Any:
    """Read and parse the YAML file at ``path``; marks name ``name`` (default ``str(path)``)."""
    name = str(path) if name is None else name
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise MissionError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise MissionError(f"{name}: is a directory, not a file") from None
    except PermissionError:
        raise MissionError(f"{name}: permission denied") from None
    except OSError as exc:
        raise MissionError(f"{name}: cannot read ({exc.strerror or exc})") from None
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = data[: exc.start]
        line = before.count(b"\n") + 1
        col = len(before) - (before.rfind(b"\n") + 1) + 1
        raise MissionError(
            f"not UTF-8 text (byte 0x{data[exc.start]:02x}); save the file as UTF-8",
            Mark(name, line, col)) from None
    return load_yaml_text(text, name)


def load_yaml_text(text: str, filename: str = "<string>") -> Any:
    """Parse YAML ``text``; marks name ``filename``."""
    _check_tabs(text, filename)
    try:
        loader = _Loader(text, filename)
        try:
            node = loader.get_single_node()
        finally:
            loader.dispose()
    except yaml.MarkedYAMLError as exc:
        raise _syntax_error(exc, filename) from None
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        col = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        char = exc.character if isinstance(exc.character, str) else chr(exc.character)
        raise MissionError(f"control character {char!r} is not allowed in a YAML file",
                           Mark(filename, line, col)) from None
    except yaml.YAMLError as exc:  # pragma: no cover - every PyYAML error above is marked
        raise MissionError(f"YAML error: {exc}", Mark(filename, 1, 1)) from None
    if node is None:
        raise MissionError("the file is empty (expected a YAML mapping of keys)",
                           Mark(filename, 1, 1))
    try:
        _Counter(filename).check(node)
        return _Builder(filename).build(node)
    except RecursionError:
        raise MissionError("nesting is too deep (aliases inside aliases inside ...)",
                           Mark(filename, 1, 1)) from None


# --------------------------------------------------------------------------------------
# composing with YAML 1.2 core-schema resolution and alias positions


_NULL_RE = re.compile(r"^(?:~|null|Null|NULL|)$")
_BOOL_RE = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
#: the longest whole number a file may write (any quantity or seed nkauto reads fits in 2**63)
MAX_INT_DIGITS = 30
_INT_RE = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT_RE = re.compile(
    r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$")


class _AliasNode(Node):
    """Where an alias (``*name``) occurs; ``target`` is the anchored node."""

    id = "alias"

    def __init__(self, target: Node, start_mark: Any, end_mark: Any):
        super().__init__(target.tag, None, start_mark, end_mark)
        self.target = target


class _Loader(yaml.SafeLoader):
    def __init__(self, text: str, filename: str):
        super().__init__(text)
        self.name = filename

    def resolve(self, kind, value, implicit):  # noqa: D401 - PyYAML hook
        if kind is ScalarNode:
            if not implicit[0]:
                return _STR  # quoted or block scalar
            if value == "<<":
                return _MERGE
            if _NULL_RE.match(value):
                return _NULL
            if _BOOL_RE.match(value):
                return _BOOL
            if _INT_RE.match(value):
                return _INT
            if _FLOAT_RE.match(value):
                return _FLOAT
            return _STR
        if kind is SequenceNode:
            return _SEQ
        return _MAP

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            target = cast(Node, super().compose_node(parent, index))  # an alias names an anchored node
            return _AliasNode(target, event.start_mark, event.end_mark)
        self.depth = getattr(self, "depth", 0) + 1
        if self.depth > MAX_DEPTH:
            raise MissionError(f"nesting is too deep (more than {MAX_DEPTH} levels)",
                               _mark(self.name, self.peek_event().start_mark))
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


def _mark(filename: str, ymark: Any) -> Mark:
    if ymark is None:
        return Mark(filename, 1, 1)
    return Mark(filename, ymark.line + 1, ymark.column + 1)


def _check_tabs(text: str, filename: str) -> None:
    for number, line in enumerate(text.split("\n"), start=1):
        stripped = line.lstrip(" \t")
        if not stripped.strip() or stripped.startswith("#"):
            continue
        indent = line[: len(line) - len(stripped)]
        if "\t" in indent:
            raise MissionError("tab character in indentation; indent with spaces",
                               Mark(filename, number, indent.index("\t") + 1))


_SYNTAX = [
    ("expected a single document", "only one YAML document is allowed per file "
                                    "(remove the second '---')"),
    ("mapping values are not allowed here",
     "unexpected ':' here (check the indentation, or quote a value that contains ': ')"),
    ("could not find expected ':'",
     "expected 'key: value' (a ':' is missing, or a quote or bracket above is not closed)"),
    ("did not find expected key",
     "expected another 'key: value' of this mapping (check the indentation)"),
    ("did not find expected '-' indicator",
     "expected another '- item' of this list (check the indentation)"),
    ("did not find expected ',' or ']'", "expected ',' or ']': '[' {opened} is not closed"),
    ("expected ',' or ']'", "expected ',' or ']': '[' {opened} is not closed"),
    ("expected ',' or '}'", "expected ',' or '}': '{{' {opened} is not closed"),
    ("found unexpected end of stream",
     "the file ends inside a quoted string or bracket {opened}; close it"),
    ("expected <block end>", "bad indentation: this line does not line up with the lines above"),
    ("found a tab character", "tab character in indentation; indent with spaces"),
    ("found character '\\t'", "tab character in indentation; indent with spaces"),
    ("found unknown escape character",
     "unknown escape sequence in a double-quoted string (use single quotes, or '\\\\')"),
    ("expected alphabetic or numeric character", "invalid anchor or alias name"),
    ("found unexpected ':'", "unexpected ':' (quote a value that contains ':')"),
    ("while scanning a block scalar", "bad block scalar header after '|' or '>'"),
]


def _syntax_error(exc: yaml.MarkedYAMLError, filename: str) -> MissionError:
    problem = exc.problem or exc.context or "syntax error"
    ymark = exc.problem_mark or exc.context_mark
    m = re.match(r"found undefined alias '?([^']*)'?", problem)
    if m:
        return MissionError(f"alias '*{m.group(1)}' has no anchor '&{m.group(1)}' before it",
                            _mark(filename, ymark))
    m = re.match(r"found duplicate anchor '?([^';]*)'?", exc.context or "")
    if m:
        return MissionError(f"anchor '&{m.group(1)}' is defined twice",
                            _mark(filename, exc.problem_mark))
    m = re.match(r"found character '(.)' that cannot start any token", problem)
    if m and m.group(1) != "\t":
        return MissionError(f"'{m.group(1)}' cannot start a value; quote the text",
                            _mark(filename, ymark))
    opened = (f"opened at line {exc.context_mark.line + 1}" if exc.context_mark is not None
              else "above")
    for fragment, words in _SYNTAX:
        if fragment in problem or fragment in (exc.context or ""):
            return MissionError(words.replace("{opened}", opened).replace("{{", "{"),
                                _mark(filename, ymark))
    return MissionError(f"YAML syntax error: {problem}", _mark(filename, ymark))


def _tag_name(tag: str) -> str:
    return "!!" + tag[len(_CORE):] if tag.startswith(_CORE) else tag


def _forbidden_tag(tag: str, mark: Mark) -> MissionError:
    return MissionError(f"tag '{_tag_name(tag)}' is not allowed: mission files are plain data",
                        mark)


class _Counter:
    """Counts the nodes aliases add, as if expanded, without expanding them."""

    def __init__(self, filename: str):
        self.filename = filename
        self.sizes: dict[int, int] = {}
        self.active: set[int] = set()
        self.added = 0

    def size(self, node: Node, alias: _AliasNode | None = None) -> int:
        if isinstance(node, _AliasNode):
            return self.size(node.target, node)
        key = id(node)
        if key in self.sizes:
            return self.sizes[key]
        if key in self.active:
            raise MissionError("recursive alias: an anchored value cannot contain an alias to "
                               "itself", _mark(self.filename, (alias or node).start_mark))
        self.active.add(key)
        total = 1
        if isinstance(node, SequenceNode):
            for child in node.value:
                total += self.size(child)
        elif isinstance(node, MappingNode):
            for k, v in node.value:
                total += self.size(k) + self.size(v)
        self.active.discard(key)
        total = min(total, MAX_ALIAS_NODES * 10)
        self.sizes[key] = total
        return total

    def check(self, node: Node) -> None:
        """Walk the document once, adding up what each alias would expand to."""
        stack = [node]
        while stack:
            n = stack.pop()
            if isinstance(n, _AliasNode):
                self.added += self.size(n)
                if self.added > MAX_ALIAS_NODES:
                    raise MissionError(
                        f"too many alias expansions: aliases expand to more than "
                        f"{MAX_ALIAS_NODES} nodes", _mark(self.filename, n.start_mark))
            elif isinstance(n, SequenceNode):
                stack.extend(reversed(n.value))
            elif isinstance(n, MappingNode):
                for k, v in reversed(n.value):
                    stack.extend((v, k))


class _Builder:
    """Turns composed nodes into LMap / LList / scalars, expanding aliases as copies."""

    def __init__(self, filename: str):
        self.filename = filename

    def mark(self, node: Node) -> Mark:
        return _mark(self.filename, node.start_mark)

    def build(self, node: Node) -> Any:
        if isinstance(node, _AliasNode):
            return self.build(node.target)
        if isinstance(node, ScalarNode):
            return self.scalar(node)
        if isinstance(node, SequenceNode):
            if node.tag != _SEQ:
                raise self.wrong_tag(node, "a list")
            out = LList(mark=self.mark(node))
            for child in node.value:
                out.add(self.build(child), self.mark(child))
            return out
        if isinstance(node, MappingNode):
            if node.tag != _MAP:
                raise self.wrong_tag(node, "a mapping")
            return self.mapping(node)
        raise MissionError("unsupported YAML node", self.mark(node))  # pragma: no cover

    def wrong_tag(self, node: Node, what: str) -> MissionError:
        if node.tag in (_STR, _INT, _FLOAT, _BOOL, _NULL, _MAP, _SEQ):
            return MissionError(f"tag '{_tag_name(node.tag)}' cannot be used on {what}",
                                self.mark(node))
        return _forbidden_tag(node.tag, self.mark(node))

    def scalar(self, node: ScalarNode) -> Any:
        tag, text = node.tag, node.value
        if tag == _STR:
            return text
        if tag == _MERGE:
            raise MissionError("'<<' (merge key) can only be used as a mapping key",
                               self.mark(node))
        if tag == _NULL:
            if _NULL_RE.match(text):
                return None
        elif tag == _BOOL:
            if _BOOL_RE.match(text):
                return text.lower() == "true"
        elif tag == _INT:
            if _INT_RE.match(text):
                if len(text.lstrip("+-")) > MAX_INT_DIGITS:
                    raise MissionError(f"a whole number of {len(text.lstrip('+-'))} digits is out of range "
                                       f"(at most {MAX_INT_DIGITS} digits)", self.mark(node))
                if text.startswith("0o"):
                    return int(text[2:], 8)
                if text.startswith("0x"):
                    return int(text[2:], 16)
                return int(text)
        elif tag == _FLOAT:
            if _FLOAT_RE.match(text) or _INT_RE.match(text):
                low = text.lower()
                if low.endswith(".inf"):
                    return -math.inf if low.startswith("-") else math.inf
                if low == ".nan":
                    return math.nan
                if _INT_RE.match(text) and text[:2] in ("0o", "0x"):
                    return float(int(text[2:], 8 if text[1] == "o" else 16))
                return float(text)
        elif tag in (_MAP, _SEQ):
            raise self.wrong_tag(node, "a plain value")
        else:
            raise _forbidden_tag(tag, self.mark(node))
        raise MissionError(f"{text!r} is not a valid {_tag_name(tag)}", self.mark(node))

    def mapping(self, node: MappingNode) -> LMap:
        out = LMap(mark=self.mark(node))
        merges: list[tuple[Node, Node]] = []
        for knode, vnode in node.value:
            target = knode.target if isinstance(knode, _AliasNode) else knode
            if isinstance(target, ScalarNode) and target.tag == _MERGE:
                merges.append((knode, vnode))
                continue
            if not isinstance(target, ScalarNode):
                raise MissionError("a mapping key must be a plain value, not a list or mapping",
                                   self.mark(knode))
            key = self.scalar(target)
            kmark = self.mark(knode)
            try:
                seen = key in out
            except TypeError:  # pragma: no cover - scalars are hashable
                seen = False
            if seen:
                first = cast(Mark, out.key_marks[key])  # set from self.mark(knode) below
                raise MissionError(f"duplicate key '{key}' (first defined at line {first.line})",
                                   kmark)
            out.set(key, self.build(vnode), kmark, self.mark(vnode))
        for _knode, vnode in merges:
            sources = self.build(vnode)
            if isinstance(sources, LMap):
                sources = [sources]
            if not isinstance(sources, list) or not all(isinstance(s, LMap) for s in sources):
                raise MissionError("'<<' (merge key) needs a mapping or a list of mappings",
                                   self.mark(vnode))
            for source in sources:
                for key, value in source.items():
                    if key not in out:
                        out.set(key, value, source.key_marks.get(key),
                                source.value_marks.get(key))
        return out
