"""Campaign results in SQLite, one row per finished run, committed as each run finishes.

A killed campaign keeps every run that finished; ``--resume`` reopens the file, checks that
it belongs to the same campaign (the identity of :mod:`nkauto.campaign.inputs`: every file the
runs read, the software, the seed and the run count) and runs only the rest.

A file to resume is checked before anything is written into it or run: SQLite's own check of
its pages, the store's exact schema, an identity of the right shape, and every stored run: its
result a run's (:data:`RESULT_SPEC`) and its columns what that result says. A damaged or foreign
file is one line naming it (:class:`~nkauto.errors.UserError`), never a traceback.
"""
from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NoReturn

from nkauto import spec
from nkauto.errors import MissionError, UserError

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    idx INTEGER PRIMARY KEY, seed INTEGER NOT NULL, fault_kind TEXT NOT NULL,
    outcome TEXT NOT NULL, success INTEGER NOT NULL, sim_time_s REAL, wall_s REAL,
    recover_s REAL, result TEXT NOT NULL
);
"""


#: the identity keys of a store written before the resume identity (:mod:`nkauto.campaign.inputs`)
OLD_IDENTITY = {"mission", "faults", "seed", "runs"}
#: the columns of the runs table, in order (what a store to resume must have)
RUN_COLUMNS = ["idx", "seed", "fault_kind", "outcome", "success", "sim_time_s", "wall_s", "recover_s", "result"]
#: a stored run's result (what :func:`nkauto.campaign.runs.run_one` returns; keys it may add later
#: are kept): what the summary and the report read of it
RESULT_SPEC = spec.Obj({
    "index": spec.Int(min=0), "seed": spec.Int(min=0), "fault_kind": spec.Str(), "outcome": spec.Str(),
    "success": spec.Bool(), "fault_fired": spec.Bool(default=True), "fault_start_s": spec.Num(default=None),
    "fault_planned_s": spec.Num(default=None), "sites_reached": spec.Int(min=0, default=0),
    "sites_planned": spec.Int(min=0, default=0), "sim_time_s": spec.Num(min=0), "wall_s": spec.Num(min=0),
    "recover_s": spec.Num(default=None), "strategies": spec.ListOf(spec.Str()),
    "violations": spec.ListOf(spec.Str()), "plugin_errors": spec.Int(min=0, default=0),
    "coverage": spec.MapOf(spec.ListOf(spec.Str())),
}, required=("index", "seed", "fault_kind", "outcome", "success", "sim_time_s", "wall_s", "recover_s", "strategies",
             "violations", "coverage"), extra=spec.Raw(), doc="a campaign run's result")


def _columns(result: dict[str, Any]) -> tuple:
    """The columns of the runs table (but the result itself) for ``result``."""
    return (result["index"], result["seed"], result["fault_kind"], result["outcome"], int(result["success"]),
            result["sim_time_s"], result["wall_s"], result["recover_s"])


def _schema() -> list[tuple]:
    """The schema a store of :data:`SCHEMA` has (its ``sqlite_master`` rows)."""
    db = sqlite3.connect(":memory:")
    try:
        db.executescript(SCHEMA)
        return sorted(db.execute("SELECT type, name, tbl_name, sql FROM sqlite_master"), key=repr)
    finally:
        db.close()


def file_digest(path: str | None) -> str:
    """A short digest of the file at ``path`` ("none" for no file)."""
    from nkauto.campaign.inputs import digest

    return "none" if path is None else digest(Path(path))


class CampaignStore:
    """The campaign's SQLite file."""

    def __init__(self, path: Path, identity: dict[str, Any], resume: bool):
        self.path = path
        if path.exists() and not resume:
            raise UserError(f"{path} exists: use --resume to continue that campaign, or another --out")
        if resume and not path.exists():
            raise UserError(f"{path}: nothing to resume")
        path.parent.mkdir(parents=True, exist_ok=True)
        wanted = {k: json.dumps(v) for k, v in identity.items()}
        try:
            self.db = sqlite3.connect(path)
        except sqlite3.DatabaseError as exc:
            raise UserError(f"{path} is not a campaign store ({exc}); use another --out") from None
        try:
            if resume:
                self._check_is_a_store(set(wanted))
                then = self._identity(json.loads(json.dumps(identity)))
                self._rows()   # every stored run readable and whole, before anything is written
            self.db.executescript(SCHEMA)
            stored = dict(self.db.execute("SELECT key, value FROM meta"))
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise UserError(f"{path} is not a campaign store ({exc}); use another --out") from None
        except UserError:
            self.db.close()
            raise
        if not resume:
            then = {k: json.loads(v) for k, v in stored.items()}
        if stored and then != json.loads(json.dumps(identity)):   # (as stored: tuples read back as lists)
            from nkauto.campaign.inputs import differences

            self.db.close()
            diff = differences(then, identity)
            shown = "; ".join(diff[:3]) + (f"; and {len(diff) - 3} more" if len(diff) > 3 else "")
            raise UserError(f"{path} holds another campaign: {shown or 'its identity differs'}; "
                            "use another --out")
        if not stored:
            self.db.executemany("INSERT INTO meta VALUES (?, ?)", wanted.items())
            self.db.commit()

    def _check_is_a_store(self, keys: set[str]) -> None:
        """A file to resume must be one this class wrote: its two tables, the runs' columns, and
        a campaign identity with the same keys (a foreign SQLite file is refused, not written into)."""
        tables = {row[0] for row in self.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        columns = [row[1] for row in self.db.execute("PRAGMA table_info(runs)")] if "runs" in tables else []
        meta = {row[0] for row in self.db.execute("SELECT key FROM meta")} if "meta" in tables else set()
        if columns == RUN_COLUMNS and meta == OLD_IDENTITY:
            raise UserError(f"{self.path} was started by an nkauto that kept no digest of the included and "
                            "side files, so a resume cannot be checked; use another --out")
        if columns != RUN_COLUMNS or meta != keys:
            raise UserError(f"{self.path} is not a campaign store nkauto wrote (tables: "
                            f"{', '.join(sorted(tables)) or 'none'}); use another --out")
        problems = [line for row in self.db.execute("PRAGMA quick_check") for line in str(row[0]).splitlines()
                    if line and not line.startswith("***")]   # (a heading "*** in database main ***")
        if problems != ["ok"]:   # pages damaged: a table read later would fail half-way
            self._damaged(f"SQLite finds it damaged: {problems[0] if problems else 'no answer'}")
        schema = sorted(self.db.execute("SELECT type, name, tbl_name, sql FROM sqlite_master"), key=repr)
        own = _schema()
        if schema != own:
            extra = [f"{t} {n}" for t, n, _, _ in schema if (t, n) not in {(a, b) for a, b, _, _ in own}]
            self._damaged(f"it has {', '.join(extra)}" if extra else "its columns' types or constraints differ")

    def _damaged(self, why: str) -> NoReturn:
        raise UserError(f"{self.path} is not a campaign store nkauto wrote ({why}); use another --out")

    def _identity(self, wanted: dict[str, Any]) -> dict[str, Any]:
        """The stored identity, each value of the shape of the ``wanted`` one's (as JSON: the
        inputs and the software mappings of names to text, the seed and the run count numbers)."""
        then: dict[str, Any] = {}
        for key, text in self.db.execute("SELECT key, value FROM meta"):
            try:
                then[key] = value = json.loads(text)
            except (TypeError, ValueError, RecursionError):
                self._damaged(f"meta {key!r} is not JSON")
            want = wanted.get(key)
            if isinstance(want, dict):
                ok = isinstance(value, dict) and all(isinstance(v, str) for v in value.values())
            else:
                ok = type(value) is type(want)
            if not ok:
                kind = {dict: "a mapping of names to text", int: "a whole number", str: "text"}.get(type(want), "")
                self._damaged(f"meta {key!r} is not {kind or 'what nkauto writes there'}")
        return then

    def _rows(self) -> list[dict[str, Any]]:
        """The stored runs' results by index, each checked: its result a run's, its columns what
        that result says (a UserError naming the run otherwise)."""
        out = []
        try:
            rows = list(self.db.execute("SELECT * FROM runs ORDER BY idx"))
        except sqlite3.DatabaseError as exc:
            self._damaged(f"its runs cannot be read: {'a run is not UTF-8 text' if 'decode' in str(exc) else exc}")
        for *columns, text in rows:
            idx = columns[0]
            try:
                result = json.loads(text)
                RESULT_SPEC.check(result, None, "result")
            except (TypeError, ValueError, RecursionError):
                self._damaged(f"run #{idx}: its result is not JSON")
            except MissionError as err:
                self._damaged(f"run #{idx}: {err.message}")
            if tuple(columns) != _columns(result):
                name, col, res = next(x for x in zip(RUN_COLUMNS, columns, _columns(result)) if x[1] != x[2])
                self._damaged(f"run #{idx}: column {name} is {col!r}, its result says {res!r}")
            out.append(result)
        return out

    def check_planned(self, specs: list[Any]) -> None:
        """Every stored run is one of ``specs`` (the campaign's runs: index, seed, fault kind)."""
        for result in self._rows():
            i = result["index"]
            if i >= len(specs):
                self._damaged(f"run #{i} is not one of the campaign's runs #0 to #{len(specs) - 1}")
            if (result["seed"], result["fault_kind"]) != (specs[i].seed, specs[i].fault_kind):
                self._damaged(f"run #{i} was run with seed {result['seed']}, fault {result['fault_kind']}; "
                              f"the campaign's run #{i} has seed {specs[i].seed}, fault {specs[i].fault_kind}")

    def done(self) -> set[int]:
        return {r["index"] for r in self._rows()}

    def add(self, result: dict[str, Any]) -> None:
        try:
            self.db.execute("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                            (*_columns(result), json.dumps(result)))
            self.db.commit()
        except sqlite3.DatabaseError as exc:
            raise UserError(f"{self.path}: run #{result['index']} could not be stored ({exc})") from None

    def walls_by_kind(self) -> dict[str, list[float]]:
        """The wall times of the stored runs by fault kind (what a resumed campaign schedules by)."""
        out: dict[str, list[float]] = {}
        for r in self._rows():
            out.setdefault(r["fault_kind"], []).append(float(r["wall_s"]))
        return out

    def results(self) -> list[dict[str, Any]]:
        return self._rows()

    def close(self) -> None:
        self.db.close()

    def add_all(self, results: Iterable[dict[str, Any]]) -> None:
        for result in results:
            self.add(result)
