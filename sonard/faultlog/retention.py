"""Retention of the fault protocol: ``sonard faults prune``.

Entries older than the retention age are archived (JSON Lines, appended) and deleted, in one
``BEGIN IMMEDIATE`` transaction beside a running daemon (WAL). An entry the daemon still holds
is never pruned, however old: the newest entry of each fault (kind and sensors) when it is not
``cleared`` — the fault is active, its entry is what ``status.active_faults`` and a restarted
daemon's operator refer to.
"""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from sonard.errors import ConfigError
from sonard.faultlog.store import _row

HELD = """
SELECT f.id FROM faults f
WHERE f.severity != 'cleared'
  AND f.id = (SELECT max(g.id) FROM faults g WHERE g.kind = f.kind AND g.sensors = f.sensors)
"""


@dataclass(frozen=True, slots=True)
class PruneResult:
    pruned: int  # entries deleted (or that would be, with dry_run)
    held: int  # old entries kept because their fault is still active
    remaining: int  # entries left in the protocol


def prune(
    path: str | Path,
    older_than_s: float,
    *,
    now: float | None = None,
    archive: str | Path | None = None,
    dry_run: bool = False,
) -> PruneResult:
    """Delete entries with ``t < now - older_than_s`` except the held ones; with ``archive``
    they are appended to that JSON Lines file first (the ``faults`` record plus ``id``)."""
    cutoff = (time.time() if now is None else now) - older_than_s
    p = Path(path)
    if not p.is_file():
        raise ConfigError(str(p), "daemon.fault_db", "no such fault database")
    try:
        db = sqlite3.connect(p, timeout=10.0, isolation_level=None)
    except sqlite3.Error as e:
        raise ConfigError(str(p), "daemon.fault_db", f"cannot open: {e}") from None
    try:
        db.execute("BEGIN IMMEDIATE")  # the daemon's appends wait; nothing slips in between
        held = {int(r[0]) for r in db.execute(HELD)}
        rows = db.execute(
            "SELECT id, t, severity, kind, sensors, evidence, message FROM faults "
            "WHERE t < ? ORDER BY id",
            (cutoff,),
        ).fetchall()
        old = [_row(r) for r in rows if int(r[0]) not in held]
        n_held = len(rows) - len(old)
        if archive is not None and old and not dry_run:
            with Path(archive).open("a", encoding="utf-8") as f:
                for entry in old:
                    f.write(json.dumps(entry.as_record(), separators=(",", ":")) + "\n")
                f.flush()
        if not dry_run:
            db.executemany("DELETE FROM faults WHERE id = ?", [(x.id,) for x in old])
        db.execute("ROLLBACK" if dry_run else "COMMIT")
        remaining = int(db.execute("SELECT count(*) FROM faults").fetchone()[0])
    except sqlite3.Error as e:
        raise ConfigError(str(p), "daemon.fault_db", f"cannot prune: {e}") from None
    finally:
        db.close()
    return PruneResult(len(old), n_held, remaining)
