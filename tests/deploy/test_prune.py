"""Retention: ``sonard faults prune`` deletes (or archives) old entries, never one of a fault
that is still active, as typed by an operator."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from sonard.faultlog.store import FaultLog
from sonard.faults.events import FaultEvent

SONARD = [sys.executable, "-m", "sonard"]


def sonard(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SONARD, *args], capture_output=True, text=True, timeout=timeout)


def test_faults_prune_keeps_entries_of_active_faults(tmp_path: Path) -> None:
    db = tmp_path / "f.sqlite3"
    log = FaultLog(db)
    day = 86400.0
    old = time.time() - 100 * day

    def ev(sev: str, kind: str, sensors: tuple[int, ...], t: float) -> FaultEvent:
        return FaultEvent(t=t, severity=sev, kind=kind, sensors=sensors,  # type: ignore[arg-type]
                          message=kind, evidence={})

    # link_lost: raised and cleared long ago → prunable; dead sensor 4: still active (held)
    ids = [log.append(ev("critical", "link_lost", (), old)),
           log.append(ev("cleared", "link_lost", (), old + 1)),
           log.append(ev("warning", "dead", (4,), old + 2)),
           log.append(ev("warning", "dead", (7,), time.time()))]  # new: kept by age
    log.close()
    con = sqlite3.connect(db)  # entries carry wall-clock t as the daemon stamps them
    for i, t in zip(ids[:3], (old, old + 1, old + 2), strict=True):
        con.execute("UPDATE faults SET t = ? WHERE id = ?", (t, i))
    con.commit()
    con.close()
    p = sonard("faults", "prune", "--db", str(db), "--older-than-days", "30", "--dry-run")
    assert p.returncode == 0, p.stderr
    assert "would prune 2 entries" in p.stdout
    archive = tmp_path / "old.jsonl"
    p = sonard("faults", "prune", "--db", str(db), "--older-than-days", "30", "--archive",
               str(archive))
    assert p.returncode == 0, p.stderr
    assert "pruned 2 entries" in p.stdout
    assert "kept 1 old entries of active faults" in p.stdout
    left = [r[0] for r in sqlite3.connect(db).execute("SELECT id FROM faults ORDER BY id")]
    assert left == ids[2:]
    assert [json.loads(ln)["id"] for ln in archive.read_text().splitlines()] == ids[:2]
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[daemon]\nfault_db = "{db}"\n')
    p = sonard("faults", "prune", "--config", str(cfg))
    assert p.returncode == 2
    assert "daemon.fault_retention_days" in p.stderr
    cfg.write_text(f'[daemon]\nfault_db = "{db}"\nfault_retention_days = 30\n')
    p = sonard("faults", "prune", "--config", str(cfg))
    assert p.returncode == 0, p.stderr
    assert "pruned 0 entries" in p.stdout


def test_unwritable_fault_db_names_every_fallback_tried(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[daemon]\nfault_db = "/proc/sonard-x/faults.sqlite3"\n'
                   '[serial]\nport = "emulator"\n[zenoh]\nlisten = []\n')
    p = subprocess.run([*SONARD, "run", "--config", str(cfg)], capture_output=True, text=True,
                       timeout=120, cwd="/proc", env={**__import__("os").environ,
                                                      "STATE_DIRECTORY": "/proc/sonard-y"})
    assert p.returncode == 2, p.stderr
    assert "daemon.fault_db: not writable" in p.stderr
    assert "tried /proc/sonard-y/faults.sqlite3, /proc/.sonard/faults.sqlite3" in p.stderr
