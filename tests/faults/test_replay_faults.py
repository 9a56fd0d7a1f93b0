"""``sonard replay`` computes what the daemon publishes: a covered sensor in a recording is a
fault entry in the replay summary and faulty in the result records (real subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.conftest import CONFIG_DIR, ROOT

XR = str(CONFIG_DIR / "xr4000.toml")


def sonard(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sonard", *args],
        capture_output=True, text=True, timeout=120, cwd=ROOT, check=False,
    )


def test_replay_reports_a_covered_sensor(tmp_path: Path) -> None:
    cycles, out, prior = tmp_path / "c.jsonl", tmp_path / "r.jsonl", tmp_path / "office.json"
    r = sonard("sim", "--config", XR, "--scenario", "office", "--path", "static",
               "--cycles", "12", "--fault", "1:covered", "--out", str(cycles))
    assert r.returncode == 0, r.stderr
    scenario = json.loads((CONFIG_DIR / "scenarios" / "office.json").read_text())
    prior.write_text(json.dumps(scenario["map"]))
    r = sonard("replay", str(cycles), "--config", XR, "--map", str(prior), "--out", str(out))
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "covered" in ln]
    assert lines, r.stderr
    assert "sensors 1 " in lines[0]
    assert "warning" in lines[0]
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    last = recs[-1]["confidence"]
    assert last["faulty"] == [1]
    assert len(last["simulation"]) == 24
    assert last["model"] == "map"
    assert "faults" in recs[-1]["timing_ms"]
    # the first cycles: co, cs and cn as the text defines them, tf = 1/42
    first = recs[0]["confidence"]
    assert first["threshold"] == [round(1 / 42, 4)] * 24
    for cs, cn, co in zip(first["simulation"], first["neighborhood"], first["overall"],
                          strict=True):
        assert abs(co - (7 * cs + 35 * cn) / 42) < 2e-4
