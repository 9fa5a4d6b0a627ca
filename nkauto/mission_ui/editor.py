"""Round-trip editing of a mission file's ``sites:`` mapping, keeping comments and layout.

The Mission Interface changes only the sites; everything else in the file must stay as the
author wrote it (comments, key order, flow or block style, quoting, blank lines). ruamel.yaml's
round-trip parser (``typ="rt"``: comments and key order kept, no arbitrary Python objects
constructed) locates the ``sites:`` mapping and every site in it (line and column); the edit is
then a splice of text lines:

- an unchanged site keeps its lines byte for byte;
- a changed site is rewritten as one flow-style line at the same indentation (rendered by
  ruamel.yaml, so names and comments are quoted where YAML needs it); the comment at the end of
  its key line stays at the end of the new line, any other comment inside it stays as a comment
  line just above;
- a removed site loses its lines, but comment lines between sites are kept;
- a new site is appended after the last one.

Library files cannot hold sites (``nkauto/mission/format.py``: ``LIBRARY_SPEC``), so the sites
always live in the mission file itself. The result is checked before anything is written: the
new text re-parsed must hold exactly the requested sites and, apart from ``sites:``, the same
data as before, every comment outside removed sites must still be there, and the mission must
pass ``validate`` (by default the project loader plus the plugin check of ``nkauto validate``)
from a temporary file beside the original, which then replaces it atomically (:func:`nkauto.files.atomic_file`).
If any check fails nothing is written and :class:`~nkauto.errors.UserError` says why. A save holds
an exclusive lock on the file from reading it to replacing it (:func:`locked`), so that two
servers or processes saving at once cannot lose one another's edit.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from nkauto.errors import UserError
from nkauto.files import atomic_file, unwritable

if TYPE_CHECKING:
    from ruamel.yaml.comments import CommentedMap

SITE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")  # as nkauto/mission/format.py's _NAME
POSITION_DECIMALS = 3  # sites are written to the millimetre


@dataclass
class SiteEdit:
    """One site as the Mission Interface wants it; ``was`` is its name in the file (None: new)."""

    name: str
    position_m: tuple[float, float]
    priority: int = 1
    comment: str = ""
    was: str | None = None


@dataclass
class SaveResult:
    path: Path
    added: list[str]
    changed: list[str]
    removed: list[str]
    unchanged: list[str]
    written: bool

    def summary(self) -> str:
        parts = [f"{len(v)} {k}" for k, v in (("added", self.added), ("changed", self.changed),
                                                ("removed", self.removed)) if v]
        what = ", ".join(parts) if parts else "no change"
        return f"{'saved' if self.written else 'unchanged'} {self.path.name}: {what}"


# ---------------------------------------------------------------------------------- reading


def _yaml():
    from ruamel.yaml import YAML

    y = YAML(typ="rt")
    y.width = 1 << 16  # one site per line, however long its comment
    y.preserve_quotes = True  # an unchanged comment keeps its quotes when its site is rewritten
    return y


def _parse(text: str, display: str) -> Any:
    from ruamel.yaml.error import MarkedYAMLError, YAMLError

    try:
        return _yaml().load(text)
    except MarkedYAMLError as exc:
        m = exc.problem_mark
        where = f"{display}:{m.line + 1}:{m.column + 1}" if m is not None else display
        raise UserError(f"{where}: {exc.problem}") from None
    except YAMLError as exc:
        raise UserError(f"{display}: {str(exc).splitlines()[0]}") from None


def _plain(node: Any) -> Any:
    """A round-trip node as plain dicts/lists/scalars (for comparing data)."""
    if isinstance(node, dict):
        return {str(k): _plain(v) for k, v in node.items()}
    if isinstance(node, (list, tuple)):
        return [_plain(v) for v in node]
    if isinstance(node, float):
        return float(node)
    if isinstance(node, bool) or node is None:
        return node
    if isinstance(node, int):
        return int(node)
    if isinstance(node, str):
        return str(node)
    return node


def split_comment(line: str) -> tuple[str, str]:
    """(content, comment) of one YAML line: the comment starts at a ``#`` outside quotes that
    begins the line or follows a space or tab; the content keeps its trailing spaces."""
    quote = None
    k = 0
    n = len(line)
    while k < n:
        c = line[k]
        if quote == "'":
            if c == "'":
                if k + 1 < n and line[k + 1] == "'":
                    k += 1
                else:
                    quote = None
        elif quote == '"':
            if c == "\\":
                k += 1
            elif c == '"':
                quote = None
        elif c in "'\"":
            prev = line[k - 1] if k else " "
            if prev in " \t[{,:-":  # a quote only opens a scalar at its start
                quote = c
        elif c == "#" and (k == 0 or line[k - 1] in " \t"):
            return line[:k], line[k:].rstrip("\r\n")
        k += 1
    return line.rstrip("\r\n"), ""


def _metres(v: Any) -> float:
    """A coordinate as written: a number (metres) or a length quantity such as ``"30 cm"``."""
    if isinstance(v, str):
        from nkauto.spec import parse_quantity

        return float(parse_quantity(v.strip(), "length")[0])
    return float(v)


def _is_filler(line: str) -> bool:
    """A blank or comment-only line (it belongs to no site)."""
    s = line.strip()
    return not s or s.startswith("#")


@dataclass
class _Layout:
    lines: list[str]
    eol: str
    top: Any
    sites_key_line: int  # 0-based line of "sites:"
    flow: bool  # sites written as one flow mapping
    region_end: int  # first line after the sites mapping's content
    indent: int  # column of the site keys (block style)
    spans: dict[str, tuple[int, int]]  # site name -> [first, end) lines (block style)


def _layout(text: str, display: str) -> _Layout:
    top = _parse(text, display)
    if not isinstance(top, dict):
        raise UserError(f"{display}: not a mission file (the top level is not a mapping)")
    top = cast("CommentedMap", top)  # the round-trip loader makes every mapping one
    if "sites" not in top:
        raise UserError(f"{display}: the mission has no 'sites:' mapping to edit")
    lines = text.splitlines(keepends=True)
    eol = "\r\n" if text.count("\r\n") * 2 > text.count("\n") else "\n"
    keys = list(top.keys())
    k = keys.index("sites")
    key_line = top.lc.key("sites")[0]
    next_line = top.lc.key(keys[k + 1])[0] if k + 1 < len(keys) else len(lines)
    end = next_line
    while end > key_line + 1 and _is_filler(lines[end - 1]):
        end -= 1
    sites = top["sites"]
    if not isinstance(sites, dict):
        raise UserError(f"{display}:{key_line + 1}:1: 'sites:' is not a mapping")
    sites = cast("CommentedMap", sites)
    if getattr(sites, "merge", None):
        raise UserError(f"{display}:{key_line + 1}:1: 'sites:' uses a merge key (<<); write the sites out "
                        f"for the Mission Interface to edit them")
    if sites.lc.line is not None and sites.lc.line < key_line:
        raise UserError(f"{display}:{key_line + 1}:1: 'sites:' is an alias; write the sites out for the "
                        f"Mission Interface to edit them")
    flow = bool(sites.fa.flow_style()) or not sites
    spans: dict[str, tuple[int, int]] = {}
    indent = 2
    if not flow:
        names = list(sites.keys())
        firsts = [sites.lc.key(n)[0] for n in names]
        indent = sites.lc.key(names[0])[1]
        for n, (name, first) in enumerate(zip(names, firsts)):
            stop = firsts[n + 1] if n + 1 < len(names) else end
            while stop > first + 1 and _is_filler(lines[stop - 1]):
                stop -= 1
            spans[str(name)] = (first, stop)
    return _Layout(lines, eol, top, key_line, flow, end, indent, spans)


def read_sites(path: str | Path) -> list[SiteEdit]:
    """The sites of a mission file, in file order, as written (no unit conversion: positions are
    metres in the format)."""
    path = Path(path)
    lay = _layout(_read_text(path), str(path))
    out = []
    for name, s in lay.top["sites"].items():
        pos = s.get("position_m", [math.nan, math.nan]) if isinstance(s, dict) else [math.nan, math.nan]
        out.append(SiteEdit(str(name), (_metres(pos[0]), _metres(pos[1])), int(s.get("priority", 1)),
                            str(s.get("comment", "")), was=str(name)))
    return out


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None


def _decode(data: bytes, path: Path) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not UTF-8 text") from None


def _read_text(path: Path) -> str:
    return _decode(_read_bytes(path), path)


# ---------------------------------------------------------------------------------- checking


def check_sites(items: Any) -> list[SiteEdit]:
    """Turn a JSON-like list of site objects into :class:`SiteEdit`; bad input raises UserError
    naming the site and the field."""
    if not isinstance(items, list):
        raise UserError("sites: expected a list of site objects")
    out: list[SiteEdit] = []
    seen: set[str] = set()
    for k, item in enumerate(items):
        where = f"sites[{k}]"
        if not isinstance(item, dict):
            raise UserError(f"{where}: expected an object with name, position_m, priority, comment")
        unknown = set(item) - {"name", "position_m", "priority", "comment", "was", "zone"}
        if unknown:
            raise UserError(f"{where}: unknown field(s) {', '.join(sorted(map(str, unknown)))}")
        name = item.get("name")
        if not isinstance(name, str) or not SITE_NAME.match(name):
            raise UserError(f"{where}: site name {name!r} must be letters, digits and '_', not starting with a digit")
        where = f"site '{name}'"
        if name in seen:
            raise UserError(f"{where}: the name is used twice")
        seen.add(name)
        pos = item.get("position_m")
        if (not isinstance(pos, (list, tuple)) or len(pos) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pos)):
            raise UserError(f"{where}: position_m must be [x, y], two finite numbers (metres)")
        prio = item.get("priority", 1)
        if isinstance(prio, float) and prio.is_integer():
            prio = int(prio)
        if not isinstance(prio, int) or isinstance(prio, bool):
            raise UserError(f"{where}: priority must be an integer, got {prio!r}")
        comment = item.get("comment", "")
        if not isinstance(comment, str):
            raise UserError(f"{where}: comment must be text")
        if "\n" in comment or "\r" in comment:
            raise UserError(f"{where}: comment must be one line")
        was = item.get("was")
        if was is not None and not isinstance(was, str):
            raise UserError(f"{where}: 'was' must be the site's name in the file")
        out.append(SiteEdit(name, (float(pos[0]), float(pos[1])), prio, comment, was))
    return out


# ---------------------------------------------------------------------------------- rendering


def _same(site: SiteEdit, old: Any) -> bool:
    if not isinstance(old, dict):
        return False
    pos: Any = old.get("position_m")  # anything the author wrote (None and the like: TypeError below)
    try:
        same_pos = all(abs(_metres(a) - b) <= 1e-9 for a, b in zip(pos, site.position_m))
    except (TypeError, ValueError):
        return False
    return (same_pos and len(pos) == 2 and old.get("priority", 1) == site.priority
            and str(old.get("comment", "")) == site.comment)


def _flow_text(site: SiteEdit, old: Any) -> str:
    """``name: {position_m: [x, y], priority: p, comment: c}`` (no newline), rendered by ruamel."""
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    pos = CommentedSeq([float(round(v, POSITION_DECIMALS)) for v in site.position_m])
    pos.fa.set_flow_style()
    m = CommentedMap()
    m["position_m"] = pos
    had = old if isinstance(old, dict) else {}
    if site.priority != 1 or "priority" in had:
        m["priority"] = site.priority
    if site.comment or "comment" in had:
        same = "comment" in had and str(had["comment"]) == site.comment
        m["comment"] = had["comment"] if same else site.comment
    m.fa.set_flow_style()
    buf = io.StringIO()
    _yaml().dump({site.name: m}, buf)
    text = buf.getvalue().rstrip("\n")
    if "\n" in text:  # cannot happen for one-line comments; guard the line splice
        raise UserError(f"site '{site.name}': cannot be written on one line")
    return text


def _comments(lines: Iterable[str]) -> list[str]:
    return [c for c in (split_comment(line)[1] for line in lines) if c]


def render(text: str, sites: list[SiteEdit], display: str = "mission") -> tuple[str, dict[str, list[str]]]:
    """The mission text with its sites replaced by ``sites`` (see the module docstring), and the
    names added / changed / removed / unchanged."""
    lay = _layout(text, display)
    old = lay.top["sites"]
    old_names = [str(n) for n in old.keys()]
    kept: dict[str, SiteEdit] = {}  # old name -> edit
    for s in sites:
        src = s.was if s.was is not None else (s.name if s.name in old_names else None)
        if src is not None and src in old_names:
            if src in kept:
                raise UserError(f"site '{s.name}': two sites claim to be '{src}' of the file")
            kept[src] = s
    claimed = {id(s) for s in kept.values()}
    new = [s for s in sites if id(s) not in claimed]
    taken = set(s.name for s in sites)
    if len(taken) != len(sites):
        raise UserError("sites: a name is used twice")
    report: dict[str, list[str]] = {"added": [s.name for s in new], "changed": [], "removed": [], "unchanged": []}
    for name in old_names:
        if name not in kept:
            report["removed"].append(name)
        elif kept[name].name == name and _same(kept[name], old[name]):
            report["unchanged"].append(name)
        else:
            report["changed"].append(name)
    eol, lines = lay.eol, lay.lines
    if lay.flow or not sites:  # rewrite the whole mapping in block style (or as {} when empty)
        key_content, key_comment = split_comment(lines[lay.sites_key_line])
        head = (key_content[:key_content.index("sites")] + ("sites:" if sites else "sites: {}")
                + (" " + key_comment if key_comment else ""))
        inner = _comments(lines[lay.sites_key_line + 1:lay.region_end])
        body = [" " * 2 + c + eol for c in inner]
        by_old = {id(v): k for k, v in kept.items()}
        for s in sites:
            body.append(" " * 2 + _flow_text(s, old.get(by_old.get(id(s)))) + eol)
        out = lines[:lay.sites_key_line] + [head + eol] + body + lines[lay.region_end:]
        return "".join(out), report
    pad = " " * lay.indent
    out = []
    pos = 0
    last_stop = max(stop for _, stop in lay.spans.values())
    for name in old_names:
        first, stop = lay.spans[name]
        out.extend(lines[pos:first])
        pos = stop
        if name in report["removed"]:
            continue
        if name in report["unchanged"]:
            out.extend(lines[first:stop])
            continue
        key_comment = split_comment(lines[first])[1]
        for c in _comments(lines[first + 1:stop]):
            out.append(pad + c + eol)
        line = pad + _flow_text(kept[name], old[name]) + (("  " + key_comment) if key_comment else "")
        out.append(line + eol)
    out.extend(lines[pos:last_stop])
    if new and out and not out[-1].endswith(("\n", "\r")):
        out[-1] += eol
    for s in new:
        out.append(pad + _flow_text(s, None) + eol)
    out.extend(lines[last_stop:])
    return "".join(out), report


# ---------------------------------------------------------------------------------- saving


def project_validate(path: Path) -> None:
    """What ``nkauto validate`` checks: the loader, then the plan and options against the
    installed plugins (a removed site still named in the plan fails here)."""
    from nkauto.host.host import create_host
    from nkauto.mission import load_mission
    from nkauto.run.prepare import prepare

    prepare(load_mission(path), create_host())


def _verify(before: str, after: str, sites: list[SiteEdit], report: dict[str, list[str]], display: str) -> None:
    """The spliced text holds exactly the requested sites, the rest of the data and every kept
    comment; a failure here is a bug in the splice, reported rather than written."""
    a, b = _parse(before, display), _parse(after, display)
    rest_a = {k: _plain(v) for k, v in a.items() if k != "sites"}
    rest_b = {k: _plain(v) for k, v in b.items() if k != "sites"}
    if rest_a != rest_b or list(a.keys()) != list(b.keys()):
        raise UserError(f"{display}: editing the sites would change other parts of the file; nothing written")
    want: dict[str, list[Any]] = {s.name: [list(s.position_m), s.priority, s.comment] for s in sites}
    got: dict[str, list[Any]] = {}
    for name, v in b["sites"].items():
        v = _plain(v)
        got[str(name)] = [[_metres(p) for p in v["position_m"]], v.get("priority", 1), v.get("comment", "")]
    tol = 0.5 * 10 ** -POSITION_DECIMALS + 1e-9  # changed and new sites are written to the millimetre
    if set(want) != set(got) or any(
            want[n][1:] != got[n][1:] or max(abs(a - b) for a, b in zip(want[n][0], got[n][0])) > tol for n in want):
        raise UserError(f"{display}: the edited file would not hold the requested sites; nothing written")
    lay = _layout(before, display)
    removed: set[int] = set()
    for name in report["removed"]:
        if name in lay.spans:
            first, stop = lay.spans[name]
            removed.update(range(first, stop))
    missing = [c for n, line in enumerate(lay.lines) if n not in removed
               for c in [split_comment(line)[1]] if c and c not in after]
    if missing:
        raise UserError(f"{display}: editing the sites would lose the comment {missing[0]!r}; nothing written")


class StaleVersion(UserError):
    """The file is no longer the version the edit was made on (nothing written)."""


class LockTimeout(UserError):
    """Another save held the file for longer than :data:`LOCK_WAIT_S` (nothing written)."""


class WriteFailed(UserError):
    """The edited file could not be written (a read-only folder, a full disk); ``errno`` says why."""

    def __init__(self, message: str, errno_: int | None):
        super().__init__(message)
        self.errno = errno_


def file_version(data: bytes) -> str:
    """The version of a mission file's bytes that a save can be made against (a short SHA-256)."""
    return hashlib.sha256(data).hexdigest()[:16]


#: how long a save waits for another one (another server, another tab's request) to finish
LOCK_WAIT_S = 30.0


@contextlib.contextmanager
def locked(path: Path, wait_s: float = LOCK_WAIT_S) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the mission file itself (no lock file is left beside it, and
    a read-only folder can still be locked) for a check-then-write. A save replaces the file, so
    the lock is taken again when the path names another file than the one locked."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError as exc:
            raise UserError(f"{path}: cannot read ({exc.strerror})") from None
        try:
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        raise LockTimeout(f"{path}: another save has held the file for {wait_s:g} s; "
                                        f"nothing written, try again") from None
                    time.sleep(0.02)
            held, now = os.fstat(fd), os.stat(path)
            if (held.st_dev, held.st_ino) == (now.st_dev, now.st_ino):
                yield
                return
        finally:
            os.close(fd)  # (releases the lock)


def save_sites(path: str | Path, sites: list[SiteEdit],
               validate: Callable[[Path], None] | None = project_validate,
               version: str | None = None) -> SaveResult:
    """Write ``sites`` into the mission file at ``path`` (see the module docstring). The file is
    replaced only if the result validates; otherwise UserError (nothing written). With
    ``version`` (:func:`file_version`), the file must still be that version: the check and the
    write happen under :func:`locked`, so of two saves made on one version only the first writes
    and the other raises :class:`StaleVersion`."""
    path = Path(path)
    display = str(path)
    with locked(path):
        data = _read_bytes(path)
        if version is not None and file_version(data) != version:
            raise StaleVersion(f"{path.name} changed since this page loaded it (edited elsewhere?); "
                               f"reload the page: nothing written")
        before = _decode(data, path)
        after, report = render(before, sites, display)
        result = SaveResult(path, report["added"], report["changed"], report["removed"], report["unchanged"], False)
        if after == before:
            return result
        _verify(before, after, sites, report, display)
        try:
            with atomic_file(path, keep_mode=True) as tmp:
                with open(tmp, "w", encoding="utf-8", newline="") as f:
                    f.write(after)
                if validate is not None:
                    try:
                        validate(tmp)
                    except UserError as exc:
                        raise UserError(str(exc).replace(str(tmp), display)
                                        + " (after the edit; nothing written)") from None
        except OSError as exc:
            raise WriteFailed(f"{unwritable(path, exc)}; nothing written", exc.errno) from None
    result.written = True
    return result
