"""Campaign results in SQLite, one row per finished run, committed as each run finishes.

A killed campaign keeps every run that finished; ``--resume`` reopens the file, checks that
it belongs to the same campaign (the identity of :mod:`nkauto.campaign.inputs`: every file the
runs read, the software, the seed and the run count) and runs only the rest.
"""
from __future__ import annotations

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


#: the identity keys of a store written before the resume identity (:mod:`nkauto.campaign.inputs`)
OLD_IDENTITY = {"mission", "faults", "seed", "runs"}
#: the columns of the runs table, in order (what a store to resume must have)
RUN_COLUMNS = ["idx", "seed", "fault_kind", "outcome", "success", "sim_time_s", "wall_s", "recover_s", "result"]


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
            if resume:
                self._check_is_a_store(set(wanted))
            self.db.executescript(SCHEMA)
            stored = dict(self.db.execute("SELECT key, value FROM meta"))
        except sqlite3.DatabaseError as exc:
            raise UserError(f"{path} is not a campaign store ({exc}); use another --out") from None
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
