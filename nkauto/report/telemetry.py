"""SQLite telemetry for one dry run: one row per control tick, plus events, tree-node status
transitions and free-form metadata.

The writer is built for a hot loop (a mission has ~20 000 ticks): ``write`` only appends a
tuple to a list; rows go to SQLite in batches through ``executemany``. The database is built
in a temporary file next to the target and renamed onto it by :meth:`TelemetryWriter.close`,
so a run that crashes (or calls :meth:`TelemetryWriter.abort`) never leaves a half-written
``telemetry.sqlite`` behind.

Schema (see ``docs/reports.md``)::

    ticks(tick INTEGER, t_s REAL, x REAL, y REAL, yaw REAL,
          est_x REAL, est_y REAL, est_yaw REAL,          -- NULL when no estimate exists
          cmd_left REAL, cmd_right REAL, tree_status TEXT, active_node TEXT,
          sinkage_m REAL, tether_m REAL, stuck INTEGER)
    events(id INTEGER PRIMARY KEY, t_s REAL, kind TEXT, detail TEXT)
    transitions(id INTEGER PRIMARY KEY, tick INTEGER, t_s REAL, node_path TEXT,
                old_status TEXT, new_status TEXT)
    feedback(id INTEGER PRIMARY KEY, tick INTEGER, t_s REAL, node_path TEXT, message TEXT)
    blackboard(id INTEGER PRIMARY KEY, tick INTEGER, t_s REAL, key TEXT, value TEXT)
    meta(key TEXT PRIMARY KEY, value TEXT)

``feedback`` and ``blackboard`` (schema 2, ``meta.telemetry_schema``) are absent from older files.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sqlite3
from collections.abc import Mapping
from typing import Any

import numpy as np

from nkauto.files import temp_sibling

__all__ = [
    "TICK_COLUMNS",
    "TelemetryWriter",
    "read_ticks",
    "read_events",
    "read_transitions",
    "read_meta",
    "read_feedback",
    "read_blackboard",
    "telemetry_tables",
    "value_summary",
    "SCHEMA_VERSION",
]

#: ``meta.telemetry_schema`` of files written now. 1 (no such key): no ``feedback`` or
#: ``blackboard`` table, and a transition's ``tick`` is the number of ticks completed before it
#: (one less than the ``ticks`` row of the tick it happened in). 2: both tables, every table's
#: ``tick`` is the ``ticks`` row of the tick the change happened in, and a dry run also records
#: a node that a parent reset to INVALID without ticking it.
SCHEMA_VERSION = 2
#: characters kept of a blackboard value's ``repr``
VALUE_CHARS = 160

#: Columns of the ``ticks`` table, in order, with their SQLite types.
TICK_COLUMNS: tuple[tuple[str, str], ...] = (
    ("tick", "INTEGER"),
    ("t_s", "REAL"),
    ("x", "REAL"),
    ("y", "REAL"),
    ("yaw", "REAL"),
    ("est_x", "REAL"),
    ("est_y", "REAL"),
    ("est_yaw", "REAL"),
    ("est_mode", "TEXT"),
    ("cmd_left", "REAL"),
    ("cmd_right", "REAL"),
    ("tree_status", "TEXT"),
    ("active_node", "TEXT"),
    ("sinkage_m", "REAL"),
    ("tether_m", "REAL"),
    ("stuck", "INTEGER"),
)
_NAMES = tuple(name for name, _ in TICK_COLUMNS)
_NAME_SET = frozenset(_NAMES)
_REQUIRED = ("tick", "t_s")
_TEXT = frozenset(name for name, kind in TICK_COLUMNS if kind == "TEXT")

_SCHEMA = (
    "CREATE TABLE ticks ("
    + ", ".join(f"{name} {kind}" for name, kind in TICK_COLUMNS)
    + ")",
    "CREATE TABLE events (id INTEGER PRIMARY KEY, t_s REAL, kind TEXT, detail TEXT)",
    "CREATE TABLE transitions (id INTEGER PRIMARY KEY, tick INTEGER, t_s REAL, "
    "node_path TEXT, old_status TEXT, new_status TEXT)",
    "CREATE TABLE feedback (id INTEGER PRIMARY KEY, tick INTEGER, t_s REAL, node_path TEXT, "
    "message TEXT)",
    "CREATE TABLE blackboard (id INTEGER PRIMARY KEY, tick INTEGER, t_s REAL, key TEXT, value TEXT)",
    "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)",
)
_INSERT_TICK = f"INSERT INTO ticks ({', '.join(_NAMES)}) VALUES ({', '.join('?' * len(_NAMES))})"
_INSERT_EVENT = "INSERT INTO events (t_s, kind, detail) VALUES (?, ?, ?)"
_INSERT_TRANSITION = (
    "INSERT INTO transitions (tick, t_s, node_path, old_status, new_status) "
    "VALUES (?, ?, ?, ?, ?)"
)
_INSERT_FEEDBACK = "INSERT INTO feedback (tick, t_s, node_path, message) VALUES (?, ?, ?, ?)"
_INSERT_BLACKBOARD = "INSERT INTO blackboard (tick, t_s, key, value) VALUES (?, ?, ?, ?)"
_INSERT_META = "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)"


def _status_text(value: Any) -> str | None:
    """py_trees ``Status`` members (and other enums) are stored by value, e.g. 'RUNNING'."""
    if value is None:
        return None
    return str(getattr(value, "value", value))


def _real(value: Any) -> float | None:
    return None if value is None else float(value)


def value_summary(value: Any, limit: int = VALUE_CHARS) -> str:
    """A blackboard value as short text, cut to ``limit`` characters: numbers to 4 significant
    digits, dataclasses, sequences and mappings by their first few items, an array by its shape
    and dtype (so a big one is never formatted), anything else by its ``repr``."""
    try:
        text = _brief(value, 3)
    except Exception as exc:  # noqa: BLE001 - a value whose repr fails is still recorded
        text = f"<{type(value).__name__}: repr failed: {type(exc).__name__}>"
    return text if len(text) <= limit else text[: limit - 1] + "\u2026"


_ITEMS = 6  # items of a sequence or mapping shown


def _brief(value: Any, depth: int) -> str:
    if isinstance(value, (bool, np.bool_)) or value is None:
        return repr(bool(value)) if value is not None else "None"
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.4g}"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, np.ndarray):
        return f"array(shape={value.shape}, dtype={value.dtype})"
    if depth <= 0:
        return f"{type(value).__name__}(\u2026)"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = ", ".join(f"{f.name}={_brief(getattr(value, f.name), depth - 1)}"
                           for f in dataclasses.fields(value)[:12])
        return f"{type(value).__name__}({fields})"
    if isinstance(value, (list, tuple)):
        inner = ", ".join(_brief(v, depth - 1) for v in value[:_ITEMS])
        more = f", \u2026 {len(value)} items" if len(value) > _ITEMS else ""
        return f"[{inner}{more}]" if isinstance(value, list) else f"({inner}{more})"
    if isinstance(value, Mapping):
        items = list(value.items())
        inner = ", ".join(f"{_brief(k, 0)}: {_brief(v, depth - 1)}" for k, v in items[:_ITEMS])
        more = f", \u2026 {len(items)} items" if len(items) > _ITEMS else ""
        return "{" + inner + more + "}"
    text = repr(value)
    return text if len(text) <= VALUE_CHARS else text[: VALUE_CHARS - 1] + "\u2026"


class TelemetryWriter:
    """Buffered, atomically-published SQLite telemetry.

    ``path`` is created only by :meth:`close`; until then the data lives in a temporary file in
    the same directory. Usable as a context manager: a clean exit closes (publishes), an
    exception aborts (removes the temporary file).
    """

    def __init__(self, path: str | os.PathLike[str], *, batch_size: int = 1000):
        if batch_size < 1:
            raise ValueError("batch_size must be >= 1")
        self.path = os.fspath(path)
        self.batch_size = int(batch_size)
        self._tmp_path = os.fspath(temp_sibling(self.path))
        self._ticks: list[tuple] = []
        self._events: list[tuple] = []
        self._transitions: list[tuple] = []
        self._feedback: list[tuple] = []
        self._blackboard: list[tuple] = []
        self._board: dict[str, str | None] = {}  # key -> last recorded summary
        self._pending = 0
        self.rows_written = 0
        self.flushes = 0
        self._closed = False
        try:
            # The temporary file is the unit of atomicity, so SQLite's own journal is not needed.
            self._conn = sqlite3.connect(self._tmp_path, isolation_level=None)
            self._conn.execute("PRAGMA journal_mode=OFF")
            self._conn.execute("PRAGMA synchronous=OFF")
            self._conn.execute("BEGIN")
            for statement in _SCHEMA:
                self._conn.execute(statement)
            self._conn.execute(_INSERT_META, ("telemetry_schema", str(SCHEMA_VERSION)))
        except BaseException:
            self._discard()
            raise

    # -- hot path ----------------------------------------------------------------------------
    def write(self, row: Mapping[str, Any]) -> None:
        """Queue one tick row. ``tick`` and ``t_s`` are required; other columns may be missing
        or ``None`` (stored as NULL). Unknown keys raise ``KeyError`` (they are typos)."""
        self._check_open()
        if not _NAME_SET.issuperset(row):
            unknown = sorted(set(row) - _NAME_SET)
            raise KeyError(f"unknown telemetry column(s): {', '.join(unknown)}")
        get = row.get
        if get("tick") is None or get("t_s") is None:
            raise KeyError("telemetry rows need 'tick' and 't_s'")
        stuck = get("stuck")
        self._ticks.append(
            (
                int(row["tick"]),
                float(row["t_s"]),
                _real(get("x")),
                _real(get("y")),
                _real(get("yaw")),
                _real(get("est_x")),
                _real(get("est_y")),
                _real(get("est_yaw")),
                None if get("est_mode") is None else str(get("est_mode")),
                _real(get("cmd_left")),
                _real(get("cmd_right")),
                _status_text(get("tree_status")),
                None if get("active_node") is None else str(get("active_node")),
                _real(get("sinkage_m")),
                _real(get("tether_m")),
                None if stuck is None else int(bool(stuck)),
            )
        )
        self._bump()

    def event(self, t_s: float, kind: str, detail: str = "") -> None:
        """Record a discrete event (fault injected, plugin error, ISC strategy, safety ...)."""
        self._check_open()
        self._events.append((float(t_s), str(kind), str(detail)))
        self._bump()

    def transition(
        self, tick: int, t_s: float, node_path: str, old_status: Any, new_status: Any
    ) -> None:
        """Record one tree-node status change (``Status`` members or strings)."""
        self._check_open()
        self._transitions.append(
            (int(tick), float(t_s), str(node_path), _status_text(old_status),
             _status_text(new_status))
        )
        self._bump()

    def feedback(self, tick: int, t_s: float, node_path: str, message: str) -> None:
        """Record a node's new ``feedback_message`` (the caller records only changes)."""
        self._check_open()
        self._feedback.append((int(tick), float(t_s), str(node_path), str(message)))
        self._bump()

    def blackboard(self, tick: int, t_s: float, key: str, value: Any, *, deleted: bool = False) -> None:
        """Record a blackboard key's value (:func:`value_summary`) when its summary differs from
        the last one recorded for ``key``; ``deleted`` records that the key went away (NULL)."""
        self._check_open()
        text = None if deleted else value_summary(value)
        if key in self._board and self._board[key] == text:
            return
        self._board[key] = text
        self._blackboard.append((int(tick), float(t_s), str(key), text))
        self._bump()

    def meta(self, key: str, value: Any) -> None:
        """Store a metadata value (non-strings are stored as JSON); a repeated key replaces."""
        self._check_open()
        text = value if isinstance(value, str) else json.dumps(value, default=str)
        self._conn.execute(_INSERT_META, (str(key), text))

    def _bump(self) -> None:
        self._pending += 1
        if self._pending >= self.batch_size:
            self.flush()

    # -- lifecycle ---------------------------------------------------------------------------
    def flush(self) -> None:
        """Send buffered rows to SQLite (into the still-temporary database)."""
        self._check_open()
        if self._ticks:
            self._conn.executemany(_INSERT_TICK, self._ticks)
            self.rows_written += len(self._ticks)
            self._ticks = []
        if self._events:
            self._conn.executemany(_INSERT_EVENT, self._events)
            self._events = []
        if self._transitions:
            self._conn.executemany(_INSERT_TRANSITION, self._transitions)
            self._transitions = []
        if self._feedback:
            self._conn.executemany(_INSERT_FEEDBACK, self._feedback)
            self._feedback = []
        if self._blackboard:
            self._conn.executemany(_INSERT_BLACKBOARD, self._blackboard)
            self._blackboard = []
        if self._pending:
            self.flushes += 1
        self._pending = 0

    def close(self) -> str:
        """Flush, index, commit and rename the temporary file onto ``path``. Idempotent.
        Returns the final path."""
        if self._closed:
            return self.path
        try:
            self.flush()
            self._conn.execute("CREATE INDEX ticks_tick ON ticks (tick)")
            self._conn.execute("CREATE INDEX transitions_tick ON transitions (tick)")
            self._conn.execute("CREATE INDEX feedback_tick ON feedback (tick)")
            self._conn.execute("CREATE INDEX blackboard_tick ON blackboard (tick)")
            self._conn.execute("COMMIT")
            self._conn.close()
            os.replace(self._tmp_path, self.path)
        except BaseException:
            self._discard()
            raise
        self._closed = True
        return self.path

    def abort(self) -> None:
        """Drop everything: close the connection and remove the temporary file. ``path`` is
        left untouched (an older file there survives). Idempotent; no-op after close."""
        if self._closed:
            return
        self._discard()

    def _discard(self) -> None:
        self._closed = True
        conn = getattr(self, "_conn", None)
        if conn is not None:
            try:
                conn.close()
            except sqlite3.Error:
                pass
        for suffix in ("", "-journal", "-wal", "-shm"):
            try:
                os.remove(self._tmp_path + suffix)
            except FileNotFoundError:
                pass

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def temp_path(self) -> str:
        """Where the database lives until :meth:`close` (for diagnostics and tests)."""
        return self._tmp_path

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"telemetry writer for {self.path} is closed")

    def __enter__(self) -> TelemetryWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:  # never publish from a garbage-collected writer
        try:
            if not self._closed:
                self._discard()
        except Exception:
            pass


# -- readers ---------------------------------------------------------------------------------
def _connect_ro(path: str | os.PathLike[str]) -> sqlite3.Connection:
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    return sqlite3.connect(f"file:{_uri_quote(os.path.abspath(path))}?mode=ro", uri=True)


def _uri_quote(path: str) -> str:
    from urllib.parse import quote

    return quote(path)


def read_ticks(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """All tick rows ordered by tick, one array per column.

    REAL columns are float64 with NULL as NaN; ``tick`` is int64; ``stuck`` is bool (NULL as
    False); TEXT columns are object arrays with NULL as None.
    """
    conn = _connect_ro(path)
    try:
        rows = conn.execute(f"SELECT {', '.join(_NAMES)} FROM ticks ORDER BY tick, rowid").fetchall()
    finally:
        conn.close()
    columns = list(zip(*rows)) if rows else [()] * len(_NAMES)
    out: dict[str, np.ndarray] = {}
    for (name, _kind), values in zip(TICK_COLUMNS, columns):
        if name in _TEXT:
            arr = np.empty(len(values), dtype=object)
            arr[:] = values
            out[name] = arr
        elif name == "tick":
            out[name] = np.asarray(values, dtype=np.int64)
        elif name == "stuck":
            out[name] = np.asarray([bool(v) for v in values], dtype=bool)
        else:
            out[name] = np.asarray([np.nan if v is None else v for v in values], dtype=np.float64)
    return out


def read_events(path: str | os.PathLike[str]) -> list[tuple[float, str, str]]:
    """``(t_s, kind, detail)`` in the order they were recorded."""
    conn = _connect_ro(path)
    try:
        return conn.execute("SELECT t_s, kind, detail FROM events ORDER BY id").fetchall()
    finally:
        conn.close()


def read_transitions(path: str | os.PathLike[str]) -> list[tuple[int, float, str, str, str]]:
    """``(tick, t_s, node_path, old_status, new_status)`` in the order they were recorded."""
    conn = _connect_ro(path)
    try:
        return conn.execute(
            "SELECT tick, t_s, node_path, old_status, new_status FROM transitions ORDER BY id"
        ).fetchall()
    finally:
        conn.close()


def telemetry_tables(path: str | os.PathLike[str]) -> set[str]:
    """The names of the tables in a telemetry file (older files lack ``feedback``, ``blackboard``)."""
    conn = _connect_ro(path)
    try:
        return {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    finally:
        conn.close()


def read_feedback(path: str | os.PathLike[str]) -> list[tuple[int, float, str, str]]:
    """``(tick, t_s, node_path, message)`` in the order recorded; [] for a file without the table."""
    return _read_optional(path, "SELECT tick, t_s, node_path, message FROM feedback ORDER BY id", "feedback")


def read_blackboard(path: str | os.PathLike[str]) -> list[tuple[int, float, str, str | None]]:
    """``(tick, t_s, key, value)`` in the order recorded (value NULL: the key went away); [] for
    a file without the table."""
    return _read_optional(path, "SELECT tick, t_s, key, value FROM blackboard ORDER BY id", "blackboard")


def _read_optional(path: str | os.PathLike[str], query: str, table: str) -> list[Any]:
    conn = _connect_ro(path)
    try:
        if conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (table,)).fetchone() is None:
            return []
        return conn.execute(query).fetchall()
    finally:
        conn.close()


def read_meta(path: str | os.PathLike[str]) -> dict[str, str]:
    """The ``meta`` table as a dict of strings (JSON-encoded for non-string values)."""
    conn = _connect_ro(path)
    try:
        return dict(conn.execute("SELECT key, value FROM meta").fetchall())
    finally:
        conn.close()
