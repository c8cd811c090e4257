"""The library index: one SQLite file, ``OUT/index.sqlite``, next to the glbs.

It is what a gallery or an asset system reads to know what is in a converted
library: per model its source, content hash, status, error, timings per
stage, sizes, parts and d-cylinders per LOD and every file written. The full
schema with example queries is in docs/index-schema.md (schema 1: tables
meta, settings, runs, models, stage_times, lods, files).

Paths in ``models.source`` are relative to the batch's source root and in
``models.glb`` / ``files.path`` relative to the folder holding the index,
always with ``/``; so a library can be moved or served as it is.

One writer: only the coordinating process writes (workers return bytes), one
WAL transaction per finished model, committed after its files are renamed
into place; a model in flight has no row (or its previous one), so an
interrupted run leaves nothing to repair (docs/decisions/batch.md).
"""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

SCHEMA_VERSION = 1
FILENAME = "index.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS settings (hash TEXT PRIMARY KEY, json TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    command TEXT NOT NULL,
    started REAL NOT NULL,
    finished REAL,
    source_root TEXT,
    settings TEXT REFERENCES settings(hash),
    engine TEXT,
    workers INTEGER,
    total INTEGER,
    converted INTEGER,
    skipped INTEGER,
    failed INTEGER,
    seconds REAL,
    status TEXT NOT NULL CHECK (status IN ('running', 'finished', 'interrupted'))
);
CREATE TABLE IF NOT EXISTS models (
    id INTEGER PRIMARY KEY,
    source TEXT NOT NULL UNIQUE,
    source_path TEXT NOT NULL,
    source_bytes INTEGER,
    source_mtime_ns INTEGER,
    source_sha256 TEXT,
    settings TEXT REFERENCES settings(hash),
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    error TEXT,
    error_kind TEXT CHECK (error_kind IN ('input', 'timeout', 'memory', 'crash', 'bug', 'render')),
    glb TEXT,
    glb_bytes INTEGER,
    faces INTEGER,
    vertices INTEGER,
    parts INTEGER,
    seconds REAL,
    worker TEXT,
    run INTEGER REFERENCES runs(id),
    updated REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS models_status ON models(status);
CREATE INDEX IF NOT EXISTS models_sha ON models(source_sha256);
CREATE TABLE IF NOT EXISTS stage_times (
    model INTEGER NOT NULL REFERENCES models(id) ON DELETE CASCADE,
    stage TEXT NOT NULL,
    seconds REAL NOT NULL,
    PRIMARY KEY (model, stage)
);
CREATE TABLE IF NOT EXISTS lods (
    model INTEGER NOT NULL REFERENCES models(id) ON DELETE CASCADE,
    budget INTEGER NOT NULL,
    cylinders INTEGER NOT NULL,
    parts_shown INTEGER NOT NULL,
    parts_dropped INTEGER NOT NULL,
    error REAL NOT NULL,
    PRIMARY KEY (model, budget)
);
CREATE TABLE IF NOT EXISTS files (
    model INTEGER NOT NULL REFERENCES models(id) ON DELETE CASCADE,
    path TEXT NOT NULL,
    kind TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    PRIMARY KEY (model, path)
);
"""

# columns of `models` a finished model's record fills in (besides id/run/updated)
MODEL_COLUMNS = ("source", "source_path", "source_bytes", "source_mtime_ns", "source_sha256",
                 "settings", "status", "error", "error_kind", "glb", "glb_bytes", "faces",
                 "vertices", "parts", "seconds", "worker")  # fmt: skip


@dataclass(frozen=True)
class Row:
    """What the incremental check needs of one model's current row."""

    id: int
    source: str
    source_bytes: int | None
    source_mtime_ns: int | None
    source_sha256: str | None
    settings: str | None
    status: str
    glb: str | None
    error_kind: str | None


def file_kind(rel: str) -> str:
    """The ``files.kind`` of an output file, from its OUT-relative path."""
    name = rel.rsplit("/", 1)[-1]
    if "/" in rel and ".render/" in rel:
        if name.startswith("frame_"):
            return "frame"
        return {"poster.png": "poster", "contact.png": "contact", "compare.png": "compare"}.get(
            name, "animation" if name.startswith("turntable.") else "render"
        )
    kind = "split" if ".lod" in name else "glb"
    return f"instanced-{kind}" if ".instanced." in name else kind


class Index:
    """The index of one output folder. Use as a context manager."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.path = self.folder / FILENAME
        self.db = sqlite3.connect(self.path, timeout=30, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        self.db.execute("PRAGMA foreign_keys=ON")
        version = self._schema_version()
        if version is not None and version != SCHEMA_VERSION:
            from ..errors import InputError

            self.db.close()
            raise InputError(
                self.path, f"index schema {version} is not supported (this is {SCHEMA_VERSION})"
            )
        self.db.executescript(_SCHEMA)  # idempotent; a batch holds OUT's lock
        if version is None:
            from .. import __version__

            with self.db:
                self.db.execute("BEGIN")
                self.db.executemany(
                    "INSERT OR REPLACE INTO meta VALUES (?, ?)",
                    [
                        ("schema_version", str(SCHEMA_VERSION)),
                        ("created_by", f"gltf-thumbs {__version__}"),
                    ],
                )

    def _schema_version(self) -> int | None:
        try:
            row = self.db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        except sqlite3.OperationalError:
            return None
        return int(row[0]) if row else None

    def __enter__(self) -> Index:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.db.close()

    # ---- reading ---------------------------------------------------------------

    def rows(self) -> dict[str, Row]:
        """Every model's row, by source path (relative to the source root)."""
        cur = self.db.execute(
            "SELECT id, source, source_bytes, source_mtime_ns, source_sha256, settings, status, glb, error_kind "
            "FROM models"
        )
        return {r[1]: Row(*r) for r in cur}

    def settings_json(self, digest: str) -> dict | None:
        row = self.db.execute("SELECT json FROM settings WHERE hash=?", (digest,)).fetchone()
        return json.loads(row[0]) if row else None

    def files(self, model_id: int) -> list[str]:
        return [r[0] for r in self.db.execute("SELECT path FROM files WHERE model=?", (model_id,))]

    def source_columns(self) -> dict[str, dict]:
        """Per source: the columns that describe the source (``relod`` keeps them)."""
        cols = ("source", "source_path", "source_bytes", "source_mtime_ns", "source_sha256",
                "faces", "vertices")  # fmt: skip
        rows = self.db.execute(f"SELECT {', '.join(cols)} FROM models")
        return {r[0]: dict(zip(cols, r)) for r in rows}

    def snapshot(self) -> dict[str, dict]:
        """Per source: the row's stable content (no times, run ids or workers).

        Two runs over the same sources and settings give equal snapshots,
        however they were scheduled or interrupted (the tests compare them).
        """
        out: dict[str, dict] = {}
        cols = ("source", "source_bytes", "source_sha256", "settings", "status", "error",
                "error_kind", "glb", "glb_bytes", "faces", "vertices", "parts")  # fmt: skip
        for r in self.db.execute(f"SELECT id, {', '.join(cols)} FROM models ORDER BY source"):
            row = dict(zip(cols, r[1:]))
            row["lods"] = [list(x) for x in self.db.execute(
                "SELECT budget, cylinders, parts_shown, parts_dropped, round(error, 9) FROM lods "
                "WHERE model=? ORDER BY budget", (r[0],))]  # fmt: skip
            row["files"] = [list(x) for x in self.db.execute(
                "SELECT path, kind, bytes FROM files WHERE model=? ORDER BY path", (r[0],))]  # fmt: skip
            row["stages"] = sorted(x[0] for x in self.db.execute(
                "SELECT stage FROM stage_times WHERE model=?", (r[0],)))  # fmt: skip
            out[row["source"]] = row
        return out

    def totals(self) -> dict[str, int]:
        """Models per status and the bytes of every file of done models."""
        out = dict(
            self.db.execute("SELECT status, count(*) FROM models GROUP BY status").fetchall()
        )
        out["bytes"] = self.db.execute(
            "SELECT coalesce(sum(f.bytes), 0) FROM files f JOIN models m ON m.id=f.model WHERE m.status='done'"
        ).fetchone()[0]
        return out

    # ---- writing (one transaction each) ----------------------------------------

    def add_settings(self, digest: str, settings: dict) -> None:
        with self.db:
            self.db.execute("BEGIN")
            self.db.execute(
                "INSERT OR IGNORE INTO settings VALUES (?, ?)",
                (digest, json.dumps(settings, sort_keys=True)),
            )

    def update_stats(self, stats: list[tuple[int, int, str]]) -> None:
        """(source_bytes, source_mtime_ns, source) of sources touched but not changed."""
        if stats:
            with self.db:
                self.db.execute("BEGIN")
                self.db.executemany(
                    "UPDATE models SET source_bytes=?, source_mtime_ns=? WHERE source=?", stats
                )

    def start_run(self, command: str, source_root: str | None, settings: str | None, engine: str,
                  workers: int, total: int) -> int:  # fmt: skip
        with self.db:
            self.db.execute("BEGIN")
            cur = self.db.execute(
                "INSERT INTO runs (command, started, source_root, settings, engine, workers, total, status) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, 'running')",
                (command, time.time(), source_root, settings, engine, workers, total),
            )
            return int(cur.lastrowid)

    def finish_run(self, run: int, converted: int, skipped: int, failed: int, seconds: float,
                   interrupted: bool = False) -> None:  # fmt: skip
        with self.db:
            self.db.execute("BEGIN")
            self.db.execute(
                "UPDATE runs SET finished=?, converted=?, skipped=?, failed=?, seconds=?, status=? WHERE id=?",
                (
                    time.time(),
                    converted,
                    skipped,
                    failed,
                    seconds,
                    "interrupted" if interrupted else "finished",
                    run,
                ),  # fmt: skip
            )

    def record(self, run: int, model: dict, stages: dict[str, float], lods: list[tuple],
               files: list[tuple[str, str, int]], keep_stages: bool = False) -> list[str]:  # fmt: skip
        """Insert or replace one model's row with its stages, LODs and files.

        model  : MODEL_COLUMNS -> value
        lods   : (budget, cylinders, parts_shown, parts_dropped, error) per LOD
        files  : (path relative to the index folder, kind, bytes)
        keep_stages : update the given stages and keep the others (relod)
        Returns the paths the row listed before that it no longer lists, so
        the caller can delete them once this commit is done.
        """
        cols = ", ".join(MODEL_COLUMNS)
        values = [model.get(c) for c in MODEL_COLUMNS]
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            old = self.db.execute(
                "SELECT id FROM models WHERE source=?", (model["source"],)
            ).fetchone()
            stale: set[str] = set()
            if old:
                mid = old[0]
                stale = {
                    r[0] for r in self.db.execute("SELECT path FROM files WHERE model=?", (mid,))
                }
                sets = ", ".join(f"{c}=?" for c in MODEL_COLUMNS)
                self.db.execute(f"UPDATE models SET {sets}, run=?, updated=? WHERE id=?",
                                (*values, run, time.time(), mid))  # fmt: skip
                for table in ("lods", "files") + (() if keep_stages else ("stage_times",)):
                    self.db.execute(f"DELETE FROM {table} WHERE model=?", (mid,))
            else:
                cur = self.db.execute(
                    f"INSERT INTO models ({cols}, run, updated) VALUES ({', '.join('?' * len(values))}, ?, ?)",
                    (*values, run, time.time()),
                )
                mid = cur.lastrowid
            self.db.executemany("INSERT OR REPLACE INTO stage_times VALUES (?, ?, ?)",
                                [(mid, k, float(v)) for k, v in stages.items()])  # fmt: skip
            self.db.executemany(
                "INSERT INTO lods VALUES (?, ?, ?, ?, ?, ?)", [(mid, *x) for x in lods]
            )
            self.db.executemany("INSERT INTO files VALUES (?, ?, ?, ?)", [(mid, *x) for x in files])
        return sorted(stale - {f[0] for f in files})
