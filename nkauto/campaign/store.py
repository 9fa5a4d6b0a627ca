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
        self.db = sqlite3.connect(path)
        self.db.executescript(SCHEMA)
        stored = dict(self.db.execute("SELECT key, value FROM meta"))
        wanted = {k: json.dumps(v) for k, v in identity.items()}
        if stored and stored != wanted:
            diff = sorted(k for k in wanted if stored.get(k) != wanted[k])
            raise UserError(f"{path} holds another campaign (different {', '.join(diff)}); "
                            "use another --out")
        if not stored:
            self.db.executemany("INSERT INTO meta VALUES (?, ?)", wanted.items())
            self.db.commit()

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
