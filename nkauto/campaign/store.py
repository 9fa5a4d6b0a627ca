"""Campaign results in SQLite, one row per finished run, committed as each run finishes.

A killed campaign keeps every run that finished; ``--resume`` reopens the file, checks that
it belongs to the same campaign (mission, fault file, seed, runs) and runs only the rest.
"""
from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from nkauto.errors import UserError

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    idx INTEGER PRIMARY KEY, seed INTEGER NOT NULL, fault_kind TEXT NOT NULL,
    outcome TEXT NOT NULL, success INTEGER NOT NULL, sim_time_s REAL, wall_s REAL,
    recover_s REAL, result TEXT NOT NULL
);
"""


#: the columns of the runs table, in order (what a store to resume must have)
RUN_COLUMNS = ["idx", "seed", "fault_kind", "outcome", "success", "sim_time_s", "wall_s", "recover_s", "result"]


def file_digest(path: str | None) -> str:
    return "none" if path is None else hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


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
            if resume:
                self._check_is_a_store(set(wanted))
            self.db.executescript(SCHEMA)
            stored = dict(self.db.execute("SELECT key, value FROM meta"))
        except sqlite3.DatabaseError as exc:
            raise UserError(f"{path} is not a campaign store ({exc}); use another --out") from None
        if stored and stored != wanted:
            diff = sorted(k for k in wanted if stored.get(k) != wanted[k])
            raise UserError(f"{path} holds another campaign (different {', '.join(diff)}); "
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
        if columns != RUN_COLUMNS or meta != keys:
            raise UserError(f"{self.path} is not a campaign store nkauto wrote (tables: "
                            f"{', '.join(sorted(tables)) or 'none'}); use another --out")

    def done(self) -> set[int]:
        return {row[0] for row in self.db.execute("SELECT idx FROM runs")}

    def add(self, result: dict[str, Any]) -> None:
        self.db.execute("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (result["index"], result["seed"], result["fault_kind"], result["outcome"],
                         int(result["success"]), result["sim_time_s"], result["wall_s"],
                         result["recover_s"], json.dumps(result)))
        self.db.commit()

    def walls_by_kind(self) -> dict[str, list[float]]:
        """The wall times of the stored runs by fault kind (what a resumed campaign schedules by)."""
        out: dict[str, list[float]] = {}
        for kind, wall in self.db.execute("SELECT fault_kind, wall_s FROM runs WHERE wall_s IS NOT NULL"):
            out.setdefault(kind, []).append(float(wall))
        return out

    def results(self) -> list[dict[str, Any]]:
        return [json.loads(r[0]) for r in self.db.execute("SELECT result FROM runs ORDER BY idx")]

    def close(self) -> None:
        self.db.close()

    def add_all(self, results: Iterable[dict[str, Any]]) -> None:
        for result in results:
            self.add(result)
