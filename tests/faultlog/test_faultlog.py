"""The fault protocol journal: durability (kill -9), history queries, path fallback, CLI."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sonard.cli import main
from sonard.errors import ConfigError
from sonard.faultlog.store import FaultLog, open_readonly, resolve_fault_db
from sonard.faults.events import FaultEvent

WRITER = r"""
import sys, time
from sonard.faultlog.store import FaultLog
from sonard.faults.events import FaultEvent
log = FaultLog(sys.argv[1])
i = 0
while True:
    ev = FaultEvent(t=time.time(), severity="warning", kind="crc_storm",
                    message=f"entry {i}", sensors=(i % 24,), evidence={"n": float(i)})
    print(log.append(ev), flush=True)
    i += 1
"""


def test_acknowledged_entries_survive_kill_9(tmp_path: Path) -> None:
    db = tmp_path / "faults.sqlite3"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(db)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    acked: list[int] = []
    deadline = time.monotonic() + 20
    while len(acked) < 200 and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        acked.append(int(line))
    os.kill(proc.pid, signal.SIGKILL)  # mid-stream, without any chance to flush
    # whatever the writer acknowledged in the pipe buffer counts too
    rest = proc.stdout.read()
    acked += [int(v) for v in rest.split()]
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert len(acked) >= 200
    log = FaultLog(db)
    stored = {e.id: e for e in log.history(limit=1_000_000)}
    missing = [i for i in acked if i not in stored]
    assert missing == []
    e = stored[acked[-1]]
    assert e.kind == "crc_storm"
    assert e.message == f"entry {len(acked) - 1}"
    assert e.evidence == {"n": float(len(acked) - 1)}


def ev(i: int, severity: str = "warning", kind: str = "sensor_not_ok") -> FaultEvent:
    return FaultEvent(
        t=100.0 + i,
        severity=severity,
        kind=kind,
        message=f"m{i}",  # type: ignore[arg-type]
        sensors=(i,),
    )


def test_history_filters_and_order(tmp_path: Path) -> None:
    log = FaultLog(tmp_path / "f.db")
    ids = [log.append(ev(i, "critical" if i % 3 == 0 else "warning")) for i in range(10)]
    assert ids == sorted(ids)
    assert [e.id for e in log.history(limit=3)] == ids[-3:]
    assert [e.sensors for e in log.history(severity="critical")] == [(0,), (3,), (6,), (9,)]
    assert [e.id for e in log.after(ids[7])] == ids[8:]
    assert [e.id for e in log.history(since_t=108.0)] == ids[8:]
    got = log.get(ids[2])
    assert got is not None
    assert got.as_record()["message"] == "m2"
    assert log.get(9999) is None
    assert log.count() == 10
    log.close()
    # WAL and synchronous=FULL are in force
    import sqlite3

    con = sqlite3.connect(tmp_path / "f.db")
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_unwritable_fault_db_falls_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if os.geteuid() == 0:
        target = "/proc/sonard-cannot-exist/faults.sqlite3"  # not writable even for root
    else:
        target = "/var/lib/sonard-test-nonexistent/faults.sqlite3"
    monkeypatch.setenv("STATE_DIRECTORY", str(tmp_path / "state"))
    p, warn = resolve_fault_db(target)
    assert p == tmp_path / "state" / "faults.sqlite3"
    assert warn is not None
    assert target in warn
    monkeypatch.delenv("STATE_DIRECTORY")
    monkeypatch.chdir(tmp_path)
    p, warn = resolve_fault_db(target)
    assert p == tmp_path / ".sonard" / "faults.sqlite3"
    ok = tmp_path / "x" / "faults.sqlite3"
    assert resolve_fault_db(str(ok)) == (ok, None)


def test_cli_list_show_tail(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "f.db"
    log = FaultLog(db)
    ids = [
        log.append(ev(i, kind="supply_voltage" if i == 1 else "sensor_not_ok")) for i in range(4)
    ]
    log.close()
    assert main(["faults", "list", "--db", str(db)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 4
    assert "supply_voltage" in out[1]
    assert main(["faults", "list", "--db", str(db), "--kind", "supply_voltage", "--json"]) == 0
    import json

    recs = [json.loads(v) for v in capsys.readouterr().out.splitlines()]
    assert [r["id"] for r in recs] == [ids[1]]
    assert main(["faults", "show", str(ids[2]), "--db", str(db)]) == 0
    shown = capsys.readouterr().out
    assert "m2" in shown
    assert "sensors" in shown
    assert main(["faults", "show", "999", "--db", str(db)]) == 2
    assert main(["faults", "tail", "-n", "2", "--db", str(db)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2
    assert main(["faults", "list", "--db", str(tmp_path / "missing.db")]) == 2
    assert "missing.db" in capsys.readouterr().err


def test_cli_tail_follow_sees_new_entries(tmp_path: Path) -> None:
    db = tmp_path / "f.db"
    log = FaultLog(db)
    log.append(ev(0))
    proc = subprocess.Popen(
        [sys.executable, "-m", "sonard", "faults", "tail", "--follow", "--db", str(db)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    try:
        assert "m0" in proc.stdout.readline()
        log.append(ev(1, "critical", "link_lost"))
        line = proc.stdout.readline()
        assert "link_lost" in line
        assert "critical" in line
    finally:
        proc.terminate()
        proc.wait(5)
    assert proc.returncode == 0


def test_readers_open_read_only_and_change_nothing(tmp_path: Path) -> None:
    """The CLI's connection neither writes nor converts: an operator with read access only
    can list the protocol while the daemon writes, and the file stays as it was."""
    db = tmp_path / "faults.sqlite3"
    writer = FaultLog(db)
    ev = FaultEvent(t=1.0, severity="critical", kind="link_lost", message="m", sensors=())
    writer.append(ev)
    reader = open_readonly(db)  # while the writer is open (WAL in use)
    assert [e.kind for e in reader.history()] == ["link_lost"]
    writer.append(ev)
    assert reader.count() == 2  # sees the writer's new entries
    with pytest.raises(sqlite3.OperationalError):
        reader._db.execute("DELETE FROM faults")
    reader.close()
    writer.close()
    before = db.read_bytes()
    reader = open_readonly(db)  # with the writer gone and the WAL checkpointed
    assert reader.count() == 2
    reader.close()
    assert db.read_bytes() == before
    junk = tmp_path / "junk.sqlite3"
    junk.write_text("not a database")
    with pytest.raises(ConfigError, match="cannot open"):
        open_readonly(junk)
