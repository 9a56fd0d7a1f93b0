"""The fault protocol in SQLite (WAL journal, ``synchronous=FULL``).

:meth:`FaultLog.append` commits before it returns: an entry whose id was returned
(acknowledged) survives a crash or a power cut of the process (dissertation 7.5: "the operator
or the service technician is informed by a fault protocol"). Readers (queryable, CLI) open
their own connections; WAL lets them read while the daemon writes.
"""

from __future__ import annotations

import json
import logging
import os
import sqlite3
import tempfile
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sonard.errors import ConfigError
from sonard.faults.events import FaultEvent

log = logging.getLogger("sonard.faultlog")

SCHEMA = """
CREATE TABLE IF NOT EXISTS faults (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    t REAL NOT NULL,
    severity TEXT NOT NULL CHECK (severity IN ('critical', 'warning', 'cleared')),
    kind TEXT NOT NULL,
    sensors TEXT NOT NULL,
    evidence TEXT NOT NULL,
    message TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS faults_t ON faults (t);
"""


@dataclass(frozen=True, slots=True, kw_only=True)
class FaultEntry(FaultEvent):
    """A stored fault-protocol entry: the event plus its id."""

    id: int

    def as_record(self) -> dict[str, object]:
        """The ``faults`` payload of interfaces.md 6 plus ``id`` and ``evidence``."""
        return {"id": self.id, **FaultEvent.as_record(self)}


def _row(r: tuple[Any, ...]) -> FaultEntry:
    return FaultEntry(
        id=int(r[0]),
        t=float(r[1]),
        severity=r[2],
        kind=str(r[3]),
        sensors=tuple(int(v) for v in json.loads(r[4])),
        evidence={
            str(k): v if isinstance(v, str) else float(v) for k, v in json.loads(r[5]).items()
        },
        message=str(r[6]),
    )


def _writable_dir(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".sonard-probe-"):
            pass
    except OSError:
        return False
    return True


def resolve_fault_db(configured: str) -> tuple[Path, str | None]:
    """The fault database path to use and a warning when it is not the configured one.

    When the configured directory cannot be written (``/var/lib/sonard`` on a developer
    machine): ``$STATE_DIRECTORY/faults.sqlite3`` (systemd ``StateDirectory=``) if set, else
    ``./.sonard/faults.sqlite3``.
    """
    p = Path(configured).expanduser()
    if _writable_dir(p.parent) and (not p.exists() or os.access(p, os.W_OK)):
        return p, None
    candidates: list[Path] = []
    state = os.environ.get("STATE_DIRECTORY", "")
    if state:
        candidates.append(Path(state.split(":")[0]) / "faults.sqlite3")
    candidates.append(Path.cwd() / ".sonard" / "faults.sqlite3")
    for c in candidates:
        if _writable_dir(c.parent):
            return c, f"fault database {p} is not writable; using {c} instead"
    tried = ", ".join(str(c) for c in candidates)
    raise ConfigError(
        configured, "daemon.fault_db", f"not writable, and no fallback is writable (tried {tried})"
    )


class FaultLog:
    """Append-only fault journal. Thread-safe: one writer connection behind a lock."""

    def __init__(self, path: str | Path, *, readonly: bool = False) -> None:
        """``readonly``: a reader's connection (SQLite ``mode=ro``): nothing is created,
        converted or checkpointed, so an operator with read access only can use it."""
        self.path = Path(path)
        self.readonly = readonly
        self._lock = threading.Lock()
        try:
            if readonly:
                uri = self.path.resolve().as_uri() + "?mode=ro"
                self._db = sqlite3.connect(
                    uri, uri=True, check_same_thread=False, isolation_level=None)
                self._db.execute("SELECT count(*) FROM faults").fetchone()  # is it one?
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._db = sqlite3.connect(
                    self.path, check_same_thread=False, isolation_level=None)
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute("PRAGMA synchronous=FULL")
                self._db.executescript(SCHEMA)
        except (OSError, sqlite3.Error) as e:
            raise ConfigError(str(self.path), "daemon.fault_db", f"cannot open: {e}") from None
        self.appended = 0

    def append(self, ev: FaultEvent) -> int:
        """Store ``ev`` and return its id once the transaction is durably committed."""
        with self._lock:
            cur = self._db.execute(
                "INSERT INTO faults (t, severity, kind, sensors, evidence, message)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (
                    float(ev.t),
                    ev.severity,
                    ev.kind,
                    json.dumps([int(s) for s in ev.sensors]),
                    json.dumps(
                        {k: v if isinstance(v, str) else float(v) for k, v in ev.evidence.items()}
                    ),
                    ev.message,
                ),
            )  # autocommit mode: the INSERT is its own transaction, fsynced (synchronous=FULL)
            self.appended += 1
            rowid = cur.lastrowid
            assert rowid is not None
            return int(rowid)

    def with_clears(self, ev: FaultEvent) -> FaultEvent:
        """A ``cleared`` event naming the id it clears (evidence ``clears``, message suffix):
        the newest earlier entry of the same kind and sensors that is not a ``cleared``."""
        if ev.severity != "cleared" or "clears" in ev.evidence:
            return ev
        with self._lock:
            row = self._db.execute(
                "SELECT id, severity FROM faults WHERE kind = ? AND sensors = ?"
                " ORDER BY id DESC LIMIT 1",
                (ev.kind, json.dumps([int(s) for s in ev.sensors])),
            ).fetchone()
        if row is None or row[1] == "cleared":
            return ev
        return replace(
            ev, message=f"{ev.message} (clears #{int(row[0])})",
            evidence={**ev.evidence, "clears": float(row[0])},
        )

    def _query(self, sql: str, args: tuple[Any, ...]) -> list[FaultEntry]:
        with self._lock:
            rows = self._db.execute(sql, args).fetchall()
        return [_row(r) for r in rows]

    def get(self, entry_id: int) -> FaultEntry | None:
        got = self._query("SELECT * FROM faults WHERE id = ?", (entry_id,))
        return got[0] if got else None

    def history(
        self,
        *,
        limit: int = 100,
        after_id: int = 0,
        since_t: float | None = None,
        severity: str | None = None,
        kind: str | None = None,
        sensor: int | None = None,
    ) -> list[FaultEntry]:
        """The newest ``limit`` entries matching the filters, oldest first (``sensor``:
        entries naming that sensor)."""
        where = ["id > ?"]
        args: list[Any] = [after_id]
        if since_t is not None:
            where.append("t >= ?")
            args.append(since_t)
        if severity:
            where.append("severity = ?")
            args.append(severity)
        if kind:
            where.append("kind = ?")
            args.append(kind)
        if sensor is not None:
            where.append("EXISTS (SELECT 1 FROM json_each(faults.sensors) WHERE value = ?)")
            args.append(int(sensor))
        sql = (
            f"SELECT * FROM (SELECT * FROM faults WHERE {' AND '.join(where)}"  # noqa: S608
            " ORDER BY id DESC LIMIT ?) ORDER BY id"
        )
        return self._query(sql, (*args, int(limit)))

    def after(self, entry_id: int, limit: int = 1000) -> list[FaultEntry]:
        """Entries with an id above ``entry_id``, oldest first (for ``tail``)."""
        return self._query(
            "SELECT * FROM faults WHERE id > ? ORDER BY id LIMIT ?", (entry_id, limit)
        )

    def count(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT count(*) FROM faults").fetchone()[0])

    def close(self) -> None:
        with self._lock:
            if not self.readonly:
                try:
                    self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
                except sqlite3.Error as e:
                    log.debug("checkpoint failed: %s", e)
            self._db.close()


def open_readonly(path: str | Path) -> FaultLog:
    """Open an existing fault database for reading (CLI); a missing file, or one that is not
    a fault database, is a :class:`ConfigError`."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(str(p), "daemon.fault_db", "no fault database at this path")
    return FaultLog(p, readonly=True)
