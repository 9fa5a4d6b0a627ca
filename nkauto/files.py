"""Writing the project's outputs atomically and reading its side files, one way each.

Everything nkauto publishes (reports, DEMs, panoramas, calibrations, records, plots) appears whole
or not at all: a file is written to a hidden temporary sibling and renamed into place
(:func:`atomic_file`, :func:`write_text_atomic`); a set of files is staged in a hidden sibling
folder and moved in at the end (:class:`StagingDir`), a folder replaced as a whole
(:func:`replace_dir`). Published files and folders get the usual umask-derived modes, as if written
directly (``tempfile.mkstemp`` and ``mkdtemp`` would leave them private).

Side files (DEM.yaml, panorama.yaml, rig.yaml, ...) are read by :func:`read_checked`: safe,
located YAML (:mod:`nkauto.yaml_source`) checked by a declarative spec (:mod:`nkauto.spec`), so
every problem is one ``file:line:col: message`` line.
"""
from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import tempfile
import tokenize
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from nkauto.errors import UserError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temp_sibling(path: str | os.PathLike[str]) -> Path:
    """Create an empty, uniquely named hidden file next to ``path`` (folders made as needed) with
    the mode a file written directly would get, and return its path."""
    target = Path(path).absolute()
    target.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], *, keep_mode: bool = False) -> Iterator[Path]:
    """``with atomic_file(p) as tmp:`` write ``tmp``; on leaving the block it replaces ``p``
    (with ``keep_mode``, keeping ``p``'s permissions); on an exception it is removed."""
    target = Path(path)
    tmp = temp_sibling(target)
    try:
        yield tmp
        if keep_mode and target.exists():
            os.chmod(tmp, os.stat(target).st_mode & 0o7777)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str, *, keep_mode: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    with atomic_file(path, keep_mode=keep_mode) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_file(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


#: in every hidden staging folder: the id of the process that writes it, so that a later run can
#: tell the folder of a killed one (whose process is gone) from one still being written
OWNER_FILE = ".nkauto-owner"


def _claim(folder: Path) -> None:
    (folder / OWNER_FILE).write_text(f"{os.getpid()}\n")


def _owner_gone(folder: Path) -> bool:
    """True when ``folder``'s owner file names a process that no longer runs (a SIGKILLed or
    crashed writer); False while it runs, or when the folder has no owner file."""
    try:
        pid = int((folder / OWNER_FILE).read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return False
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:   # (another user's process: it runs)
        return False
    return False


def sweep_stale_staging(parent: Path, name: str) -> list[Path]:
    """Remove the hidden staging folders of ``name`` in ``parent`` (``.NAME.*``) that a killed
    writer left behind; folders of writers still running are kept. Returns what was removed."""
    removed: list[Path] = []
    try:
        candidates = [p for p in parent.glob(f".{name}.*") if p.is_dir() and not p.is_symlink()]
    except OSError:
        return removed
    for folder in candidates:
        if _owner_gone(folder):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def unwritable(target: Path, exc: OSError) -> UserError:
    """The one-line error for an output that cannot be written where the user asked (a missing
    or read-only folder, a file in the way, a full disk)."""
    return UserError(f"{target}: cannot write there ({exc.strerror or exc})")


def _new_staging(where: Path, name: str, target: Path) -> Path:
    """A fresh hidden staging folder ``.NAME.*`` in ``where`` (made if missing), claimed by this
    process, after sweeping the ones killed writers left; an unwritable place is a UserError."""
    try:
        where.mkdir(parents=True, exist_ok=True)
        sweep_stale_staging(where, name)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=where))
        _claim(tmp)
    except OSError as exc:
        raise unwritable(target, exc) from None
    return tmp


class StagingDir:
    """Files written into a hidden sibling folder of ``target`` (:meth:`path`), moved into
    ``target`` by :meth:`commit` (in ``last``-last order: e.g. the YAML that names the .npy files
    after them), or thrown away by :meth:`abort`."""

    def __init__(self, target: str | os.PathLike[str], *, within: str | os.PathLike[str] | None = None,
                 prefix: str | None = None):
        """Stage in a hidden folder in ``within`` (default: beside ``target``)."""
        self.target = Path(target)
        where = Path(within) if within is not None else self.target.parent
        self.tmp = _new_staging(where, prefix or self.target.name, self.target)

    def path(self, name: str) -> Path:
        return self.tmp / name

    def commit(self, last: Sequence[str] = ()) -> Path:
        """Move every staged file into ``target`` (the suffixes in ``last`` after the others)."""
        self.target.mkdir(parents=True, exist_ok=True)
        (self.tmp / OWNER_FILE).unlink(missing_ok=True)
        for item in sorted(self.tmp.iterdir(), key=lambda p: p.suffix in last):
            os.replace(item, self.target / item.name)
        self.tmp.rmdir()
        return self.target

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self) -> StagingDir:
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        if exc_type is None:
            self.commit((".yaml", ".yml", ".html"))
        else:
            self.abort()


@contextlib.contextmanager
def replace_dir(target: str | os.PathLike[str]) -> Iterator[Path]:
    """``with replace_dir(d) as tmp:`` fill ``tmp``; on leaving the block ``tmp`` becomes ``d``
    (a folder already there is replaced whole); on an exception nothing changes."""
    root = Path(target)
    tmp = _new_staging(root.parent, root.name, root)
    try:
        yield tmp
        (tmp / OWNER_FILE).unlink(missing_ok=True)
        os.chmod(tmp, 0o777 & ~_umask())
        if root.exists():
            old = root.with_name(f".{root.name}.{secrets.token_hex(4)}.old")
            os.replace(root, old)
            os.replace(tmp, root)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def regular_file(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` when it is an existing regular file, else a one-line UserError naming it."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{path}: no such {what}")
    if not p.is_file():
        raise UserError(f"{path}: the {what} must be a regular file")
    return p


def named_file(d: Any, key: Any, base: Path, what: str, beside: str, kind: str, label: str = "") -> Path:
    """The file that ``d[key]`` (a checked YAML mapping or list) names, relative to ``base``: an
    existing regular file, else a MissionError located at that entry, saying it names no ``what``
    (relative to ``beside``) or no regular file (``kind`` beside ``beside``); ``label`` names the
    entry in the message (default: ``key``)."""
    from nkauto.errors import MissionError
    from nkauto.yaml_source import mark_of

    name, mark, label = d[key], mark_of(d, key), label or str(key)
    path = base / name
    try:
        exists = "\0" not in name and path.exists()
    except OSError as exc:   # a name too long, a symlink loop
        raise MissionError(f"{label} '{name[:80]}': cannot be opened ({exc.strerror})", mark) from None
    if not exists:
        raise MissionError(f"{label} {name[:80]}: no such {what} (relative to {beside})", mark)
    if not path.is_file():
        raise MissionError(f"{label} '{name[:80]}': not a regular file ({kind} beside {beside})", mark)
    return path


def read_checked(path: str | os.PathLike[str], spec: Any, what: str) -> Any:
    """A YAML side file read safely with marks and checked by ``spec``
    (:class:`nkauto.spec.Spec`); returns the checked value (SI units, defaults filled). Every
    problem is a located :class:`~nkauto.errors.MissionError` or a UserError naming the file."""
    from nkauto.errors import Mark
    from nkauto.yaml_source import load_yaml

    p = regular_file(path, what)
    doc = load_yaml(p)
    return spec.check(doc, getattr(doc, "mark", None) or Mark(str(p), 1, 1))


#: the largest array a side file may name (cells), checked before it is read
MAX_ARRAY_CELLS = 64_000_000


def npy_header(path: str | os.PathLike[str]) -> tuple[tuple[int, ...], Any]:
    """(shape, dtype) from a ``.npy`` file's header, without reading its data (so that a header
    claiming a huge array costs nothing); a UserError when it is no .npy file."""
    import numpy as np

    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read_header(fh)
    except (OSError, ValueError, SyntaxError, EOFError, TypeError, KeyError, RecursionError, MemoryError,
            tokenize.TokenError) as exc:   # numpy parses the header's text as a Python literal
        why = (str(exc).strip().splitlines() or [""])[0]   # numpy's advice runs on for lines
        raise UserError(f"{path}: not a .npy array ({type(exc).__name__}: {why})") from None
    return tuple(int(n) for n in shape), dtype


def load_npy(path: str | os.PathLike[str], what: str, *, ndim: int | None = None,
             max_cells: int = MAX_ARRAY_CELLS) -> Any:
    """A ``.npy`` array named by a side file: a regular file, no pickles, its header's shape
    checked (dimensions, size) before the data is read; a one-line UserError naming the file
    otherwise."""
    import numpy as np

    p = regular_file(path, f"{what} file")
    shape, dtype = npy_header(p)
    if ndim is not None and len(shape) != ndim:
        raise UserError(f"{path}: {what} must be a {ndim}-D array, got shape {list(shape)}")
    cells = 1
    for n in shape:
        cells *= int(n)
    if cells > max_cells:
        raise UserError(f"{path}: {what} has {cells:,} cells, more than the {max_cells:,} nkauto reads")
    if dtype.hasobject:
        raise UserError(f"{path}: {what} holds Python objects; expected numbers")
    try:
        return np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise UserError(f"{path}: cannot read {what} ({exc})") from None
