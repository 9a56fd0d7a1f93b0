"""``sonard replay`` end to end on simulated recordings (real subprocesses, real files)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from sonard.maps import load_map
from tests.conftest import CONFIG_DIR, ROOT

XR = str(CONFIG_DIR / "xr4000.toml")


def sonard(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sonard", *args],
        capture_output=True, text=True, timeout=120, cwd=ROOT, check=False,
    )


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    d = tmp_path_factory.mktemp("drive")
    cycles, truth, prior = d / "cycles.jsonl", d / "truth.jsonl", d / "office.json"
    r = sonard("sim", "--config", XR, "--scenario", "office", "--path", "drive",
               "--cycles", "120", "--out", str(cycles), "--truth", str(truth))
    assert r.returncode == 0, r.stderr
    scenario = json.loads((CONFIG_DIR / "scenarios" / "office.json").read_text())
    prior.write_text(json.dumps(scenario["map"]))
    return cycles, truth, prior


def _errors(results: Path, truth: Path) -> list[float]:
    res = [json.loads(x) for x in results.read_text().splitlines()]
    tru = [json.loads(x) for x in truth.read_text().splitlines()]
    assert [r["seq"] for r in res] == [t["seq"] for t in tru]
    return [
        math.hypot(r["pose"]["x_m"] - t["x_m"], r["pose"]["y_m"] - t["y_m"])
        for r, t in zip(res, tru, strict=True)
    ]


def test_replay_with_prior_map_tracks_the_truth(
    drive: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    cycles, truth, prior = drive
    out, map_out = tmp_path / "res.jsonl", tmp_path / "built.json"
    r = sonard("replay", str(cycles), "--config", XR, "--map", str(prior),
               "--out", str(out), "--map-out", str(map_out))
    assert r.returncode == 0, r.stderr
    assert "120 cycles" in r.stderr
    assert "odometry calibration: translation" in r.stderr  # what the filter learnt
    records = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(records) == 120
    first = records[0]
    assert set(first) >= {"seq", "t", "lines", "pose", "confidence", "timing_ms"}
    methods = {ln["method"] for rec in records for ln in rec["lines"]}
    assert methods == {"psc", "tr"}
    for rec in records:
        for ln in rec["lines"]:
            assert ln["rho_m"] >= 0.0
            assert -math.pi < ln["theta_rad"] <= math.pi
            assert ln["frame"] == "robot"
    errs = _errors(out, truth)
    assert max(errs) < 0.15
    assert math.sqrt(sum(e * e for e in errs) / len(errs)) < 0.05
    built = load_map(map_out)  # readable back as a prior map
    assert len(built.segments) > 0


def test_replay_relocalise_finds_the_pose_without_an_initial_one(
    drive: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    """``--relocalise``: the pose comes from the map; lost until then, on the truth after."""
    cycles, truth, prior = drive
    out = tmp_path / "res.jsonl"
    r = sonard("replay", str(cycles), "--config", XR, "--map", str(prior), "--relocalise",
               "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "relocalised after" in r.stderr
    records = [json.loads(x) for x in out.read_text().splitlines()]
    lost = [rec["pose"]["lost"] for rec in records]
    first = lost.index(False)
    assert 0 < first <= 10
    assert all(lost[:first])
    errs = _errors(out, truth)
    assert max(errs[first:]) < 0.15
    bad = sonard("replay", str(cycles), "--config", XR, "--relocalise")
    assert bad.returncode == 2
    assert "--relocalise needs a prior map" in bad.stderr


def test_replay_extractor_choice_and_bad_choice(
    drive: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    cycles, _, _ = drive
    out = tmp_path / "res.jsonl"
    r = sonard("replay", str(cycles), "--config", XR, "--extractor", "psc", "--out", str(out))
    assert r.returncode == 0, r.stderr
    methods = {ln["method"] for x in out.read_text().splitlines() for ln in json.loads(x)["lines"]}
    assert methods == {"psc"}
    bad = sonard("replay", str(cycles), "--config", XR, "--extractor", "psc,sonar")
    assert bad.returncode == 2
    assert "--extractor" in bad.stderr
    assert "sonar" in bad.stderr


def test_replay_bad_line_exit_2_or_skipped(drive: tuple[Path, Path, Path], tmp_path: Path) -> None:
    cycles, _, _ = drive
    lines = cycles.read_text().splitlines()[:5]
    broken = json.loads(lines[2])
    broken["echoes"][0][2] = ["late"]
    lines[2] = json.dumps(broken)
    f = tmp_path / "bad.jsonl"
    f.write_text("\n".join(lines) + "\n")
    r = sonard("replay", str(f), "--config", XR)
    assert r.returncode == 2
    assert f"{f}:3" in r.stderr
    assert "echoes.0.2.0" in r.stderr
    out = tmp_path / "res.jsonl"
    r = sonard("replay", str(f), "--config", XR, "--skip-bad", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "1 bad lines skipped" in r.stderr
    assert [json.loads(x)["seq"] for x in out.read_text().splitlines()] == [0, 1, 3, 4]


def test_replay_missing_inputs_exit_2(tmp_path: Path) -> None:
    r = sonard("replay", str(tmp_path / "none.jsonl"), "--config", XR)
    assert r.returncode == 2
    assert "none.jsonl" in r.stderr
    empty = tmp_path / "c.jsonl"
    empty.write_text("")
    r = sonard("replay", str(empty), "--config", XR, "--map", str(tmp_path / "nomap.json"))
    assert r.returncode == 2
    assert "nomap.json" in r.stderr


def _off_walls(built: Path, prior: Path) -> list[float]:
    """Per built segment: the larger distance of its two end points from the nearest true
    sonar-visible wall segment."""
    import numpy as np

    walls = [s for s in load_map(prior).segments if s.sonar_visible]

    def dist(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        pa, ba = np.subtract(p, a), np.subtract(b, a)
        u = float(np.clip(pa @ ba / max(float(ba @ ba), 1e-12), 0.0, 1.0))
        return float(np.hypot(*(pa - u * ba)))

    out = []
    for s in load_map(built).segments:
        out.append(min(max(dist(s.p1, w.p1, w.p2), dist(s.p2, w.p1, w.p2)) for w in walls))
    return out


@pytest.mark.parametrize("strategy", ["coupled", "decoupled"])
def test_replay_without_map_builds_one(
    drive: tuple[Path, Path, Path], tmp_path: Path, strategy: str
) -> None:
    """SLAM (``localization.slam``): the pose follows the truth and the map lies on the walls."""
    cycles, truth, prior = drive
    cfg = tmp_path / "slam.toml"
    setting = f'[localization]\nslam = "{strategy}"\n'
    text = Path(XR).read_text().replace("[localization]\n", setting)
    assert f'slam = "{strategy}"' in text
    cfg.write_text(text)
    out, map_out = tmp_path / "res.jsonl", tmp_path / "built.json"
    r = sonard("replay", str(cycles), "--config", str(cfg), "--out", str(out),
               "--map-out", str(map_out))
    assert r.returncode == 0, r.stderr
    errs = _errors(out, truth)
    assert math.sqrt(sum(e * e for e in errs) / len(errs)) < 0.05
    off = _off_walls(map_out, prior)
    assert len(off) >= 4
    assert sum(d <= 0.05 for d in off) >= 0.8 * len(off), off
