"""``sonard faults`` for operators: filters (--since, --sensor, --kind validated, --severity),
the diagnosis in ``show``, ``cleared`` entries naming the id they clear."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from sonard.faultlog.store import FaultLog
from sonard.faults.events import KINDS, FaultEvent


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sonard", "faults", *args],
        capture_output=True, text=True, timeout=60, check=False,
    )


def fill(db: Path) -> list[int]:
    log = FaultLog(db)
    now = time.time()
    evs = [
        FaultEvent(now - 7200, "critical", "link_lost", "link lost"),
        FaultEvent(now - 60, "warning", "miscalibrated", "sensor 3 miscalibrated", (3,),
                   {"diagnosis": "miscalibrated", "size": 1.3, "size_unit": "factor",
                    "heading_deg": 45.0, "seq": 12.0}),
        FaultEvent(now - 50, "warning", "dead", "sensor 5 dead", (5,), {"diagnosis": "dead"}),
        FaultEvent(now - 40, "critical", "blind_sector", "blind", (4, 5, 6), {"width": 3.0}),
    ]
    ids = [log.append(e) for e in evs]
    cleared = log.with_clears(FaultEvent(now - 10, "cleared", "dead", "sensor 5 healthy", (5,)))
    ids.append(log.append(cleared))
    log.close()
    return ids


def test_cleared_names_the_id_it_clears(tmp_path: Path) -> None:
    db = tmp_path / "f.sqlite3"
    ids = fill(db)
    log = FaultLog(db)
    last = log.get(ids[-1])
    assert last is not None
    assert last.evidence["clears"] == float(ids[2])
    assert f"(clears #{ids[2]})" in last.message
    # nothing open of that kind and sensor: nothing named
    again = log.with_clears(FaultEvent(0.0, "cleared", "dead", "x", (5,)))
    assert "clears" not in again.evidence
    log.close()


def test_list_filters(tmp_path: Path) -> None:
    db = tmp_path / "f.sqlite3"
    ids = fill(db)

    def listed(*a: str) -> list[int]:
        r = cli("list", "--db", str(db), *a)
        assert r.returncode == 0, r.stderr
        return [int(line.split()[0]) for line in r.stdout.splitlines() if line.strip()]

    assert listed() == ids
    assert listed("--sensor", "5") == [ids[2], ids[3], ids[4]]
    assert listed("--sensor", "3") == [ids[1]]
    assert listed("--kind", "dead") == [ids[2], ids[4]]
    assert listed("--severity", "critical") == [ids[0], ids[3]]
    assert listed("--since", "30m") == ids[1:]
    log = FaultLog(db)
    t_cleared = log.get(ids[4]).t  # type: ignore[union-attr]
    log.close()
    # epoch seconds (an age like 45s would depend on how fast this machine runs the CLI)
    assert listed("--since", str(t_cleared - 5.0), "--sensor", "5") == [ids[4]]
    assert listed("--since", "2000-01-01T00:00") == ids
    bad = cli("list", "--db", str(db), "--kind", "deadd")
    assert bad.returncode == 2
    assert "deadd" in bad.stderr
    assert all(k in bad.stderr for k in KINDS)
    assert cli("list", "--db", str(db), "--since", "yesterday").returncode == 2


def test_show_prints_the_diagnosis(tmp_path: Path) -> None:
    db = tmp_path / "f.sqlite3"
    ids = fill(db)
    r = cli("show", "--db", str(db), str(ids[1]))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "miscalibrated" in out
    assert "size: 1.3" in out
    assert "heading_deg: 45" in out
