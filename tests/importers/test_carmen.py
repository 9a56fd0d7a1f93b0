"""``sonard import carmen`` on an excerpt of the ACES log, on small hand-made logs and (when
present) on the two real logs; the CLI runs as a real subprocess."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import CONFIG_DIR, ROOT
from tests.conftest import jsonl_records as records
from tests.conftest import run_sonard as sonard

EXCERPT = ROOT / "tests" / "data" / "aces-excerpt.log"


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple:
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def inverse(a: tuple[float, float, float]) -> tuple:
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2])


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def excerpt_messages() -> list[list[str]]:
    return [ln.split() for ln in EXCERPT.read_text().splitlines() if ln.strip()]


def test_excerpt_conventions(tmp_path: Path) -> None:
    out, truth = tmp_path / "c.jsonl", tmp_path / "t.jsonl"
    r = sonard("import", "carmen", EXCERPT, "--out", out, "--truth", truth)
    assert r.returncode == 0, r.stderr
    cyc, tru = records(out), records(truth)
    lasers = [m for m in excerpt_messages() if m[0] == "FLASER"]
    assert len(cyc) == len(tru) == len(lasers) == 8
    for c, t, m in zip(cyc, tru, lasers, strict=True):
        n = int(m[1])
        assert c["echoes"] == []
        assert "sensor_ok" not in c
        las = c["laser"]
        assert las["angle_min_rad"] == pytest.approx(-math.pi / 2)  # beam 0 on the right
        assert las["angle_increment_rad"] == pytest.approx(math.radians(1.0))
        raw = [float(v) for v in m[2 : 2 + n]]
        assert [None if v >= 50.0 else v for v in raw] == las["ranges_m"]
        assert c["t"] == t["t"] == float(m[2 + n + 6])
        assert (t["x_m"], t["y_m"], t["theta_rad"]) == pytest.approx(
            tuple(float(v) for v in m[2 + n : 5 + n])
        )
    assert any(v is None for v in cyc[0]["laser"]["ranges_m"])  # the excerpt has max ranges
    assert [c["seq"] for c in cyc] == list(range(8))


def _pre_anchor_odometry() -> tuple[list[tuple], list[tuple]]:
    """(ODOM at each scan's time, the scan's corrected pose) read directly off the excerpt."""
    msgs = excerpt_messages()
    pre, corr = [], []
    for k, m in enumerate(msgs):
        if m[0] == "FLASER":
            n = int(m[1])
            before = next(msgs[j] for j in range(k - 1, -1, -1) if msgs[j][0] == "ODOM")
            assert float(before[7]) == float(m[2 + n + 6])  # the ODOM at the scan's time
            pre.append(tuple(float(v) for v in before[1:4]))
            corr.append(tuple(float(v) for v in m[2 + n : 5 + n]))
    return pre, corr


def test_excerpt_odometry_chained_across_reanchoring(tmp_path: Path) -> None:
    """After each scan the log's ODOM restarts at the corrected pose; the importer chains the
    wheels' motion (corrected_k⁻¹ ⊕ ODOM at scan k+1) instead."""
    out = tmp_path / "c.jsonl"
    assert sonard("import", "carmen", EXCERPT, "--out", out, "--quiet").returncode == 0
    odom = [(c["odom"]["x_m"], c["odom"]["y_m"], c["odom"]["theta_rad"]) for c in records(out)]
    pre, corr = _pre_anchor_odometry()
    expect = [pre[0]]
    for k in range(1, len(pre)):
        expect.append(compose(expect[-1], compose(inverse(corr[k - 1]), pre[k])))
    for got, want in zip(odom, expect, strict=True):
        assert got[:2] == pytest.approx(want[:2], abs=1e-9)
        assert wrap(got[2] - want[2]) == pytest.approx(0.0, abs=1e-9)
    # the chained odometry has drifted away from the logged (re-anchored) values
    assert max(math.dist(o[:2], p[:2]) for o, p in zip(odom, pre, strict=True)) > 0.01


def test_excerpt_odometry_logged_and_gzip(tmp_path: Path) -> None:
    gz = tmp_path / "aces.log.gz"
    gz.write_bytes(gzip.compress(EXCERPT.read_bytes()))
    out = tmp_path / "c.jsonl"
    r = sonard("import", "carmen", gz, "--out", out, "--odom", "logged")
    assert r.returncode == 0, r.stderr
    assert "re-anchoring" in r.stderr
    pre, _ = _pre_anchor_odometry()
    odom = [(c["odom"]["x_m"], c["odom"]["y_m"], c["odom"]["theta_rad"]) for c in records(out)]
    assert np.allclose(odom, [(p[0], p[1], wrap(p[2])) for p in pre], atol=1e-12)


def _scan(kind: str, ranges: list[float], pose: tuple, ts: float) -> str:
    r = " ".join(f"{v:g}" for v in ranges)
    p = " ".join(f"{v:g}" for v in pose)
    return f"{kind} {len(ranges)} {r} {p} {p} {ts} host {ts}\n"


def _odom(pose: tuple, ts: float) -> str:
    return f"ODOM {pose[0]:g} {pose[1]:g} {pose[2]:g} 0 0 0 {ts} host {ts}\n"


def test_beam_counts_rear_merge_and_interpolation(tmp_path: Path) -> None:
    log = tmp_path / "robot.log"
    log.write_text(
        "PARAM robot_frontlaser_offset 0.0 host 0\n"
        + _odom((0.0, 0.0, 3.0), 1.0)
        + _odom((1.0, 0.0, -3.0), 2.0)  # θ across ±π: interpolate along the short arc
        + _scan("FLASER", [1.0] * 181, (5.0, 5.0, 0.0), 1.5)  # 181 beams: −90° … +90°
        + _scan("FLASER", [2.0] * 360, (5.0, 5.0, 0.0), 1.75)  # 360 beams: 0.5°
        + _scan("RLASER", [3.0] * 360, (5.0, 5.0, 0.0), 1.8)  # 50 ms after: its own cycle
        + _scan("FLASER", [4.0] * 180 , (5.0, 5.0, 0.0), 1.9)
        + _scan("RLASER", [81.9] + [5.0] * 179, (5.0, 5.0, 0.0), 1.91)  # merged: 360°
    )
    out = tmp_path / "c.jsonl"
    r = sonard("import", "carmen", log, "--out", out)
    assert r.returncode == 0, r.stderr
    c = records(out)
    assert len(c) == 4
    assert c[0]["laser"]["angle_increment_rad"] == pytest.approx(math.radians(1.0))
    assert c[1]["laser"]["angle_increment_rad"] == pytest.approx(math.radians(0.5))
    assert c[2]["laser"]["angle_min_rad"] == pytest.approx(math.pi / 2)  # rear faces back
    merged = c[3]["laser"]
    assert len(merged["ranges_m"]) == 360
    assert merged["angle_min_rad"] == pytest.approx(-math.pi / 2)
    assert merged["ranges_m"][179] == 4.0
    assert merged["ranges_m"][180] is None
    assert merged["ranges_m"][181] == 5.0
    o = c[0]["odom"]
    assert (o["x_m"], o["y_m"]) == pytest.approx((0.5, 0.0))
    assert abs(wrap(o["theta_rad"] - math.pi)) < 1e-9  # halfway 3.0 → −3.0 is ±π


def test_laser_offset_moves_returns_to_the_robot_origin(tmp_path: Path) -> None:
    """A scanner 0.5 m in front sees a wall 2 m ahead of it at 2 m: from the robot's origin
    the wall is 2.5 m ahead, and each beam's return keeps its world position."""
    ang = -math.pi / 2 + np.radians(np.arange(180))
    ranges = np.where(np.abs(ang) < 1.0, 2.0 / np.cos(ang), 60.0)  # wall x = 2 (scanner)
    log = tmp_path / "off.log"
    log.write_text(
        "PARAM robot_frontlaser_offset 0.5 host 0\n"
        + _odom((0.0, 0.0, 0.0), 1.0)
        + _scan("FLASER", list(ranges), (0.0, 0.0, 0.0), 1.0)
    )
    out = tmp_path / "c.jsonl"
    assert sonard("import", "carmen", log, "--out", out, "--quiet").returncode == 0
    las = records(out)[0]["laser"]
    r = np.array([np.nan if v is None else v for v in las["ranges_m"]])
    a = las["angle_min_rad"] + las["angle_increment_rad"] * np.arange(r.shape[0])
    ok = np.isfinite(r)
    x = r[ok] * np.cos(a[ok])
    assert ok.sum() > 90
    assert x == pytest.approx(2.5, abs=0.05)  # every return on the wall x = 2.5 (robot)
    assert r[90] == pytest.approx(2.5, abs=1e-6)


def test_malformed_line_stops_or_is_skipped(tmp_path: Path) -> None:
    text = EXCERPT.read_text().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(text) if ln.startswith("FLASER") and i > 40)
    broken = text[k].split()
    broken[10] = "1.2x"
    text[k] = " ".join(broken) + "\n"
    text.insert(5, "ODOM 1 2\n")
    log = tmp_path / "bad.log"
    log.write_text("".join(text))
    out = tmp_path / "c.jsonl"
    r = sonard("import", "carmen", log, "--out", out)
    assert r.returncode == 2
    assert f"{log}:6: ODOM" in r.stderr
    assert not out.exists()  # nothing half-written
    r = sonard("import", "carmen", log, "--out", out, "--skip-bad")
    assert r.returncode == 0, r.stderr
    assert "2 bad lines skipped" in r.stderr
    assert f"{log}:{k + 2}: FLASER ranges" in r.stderr
    assert len(records(out)) == 7
    r = sonard("import", "carmen", tmp_path / "missing.log", "--out", out)
    assert r.returncode == 2
    assert "missing.log" in r.stderr


def test_replay_of_imported_excerpt(tmp_path: Path) -> None:
    out, res = tmp_path / "c.jsonl", tmp_path / "r.jsonl"
    assert sonard("import", "carmen", EXCERPT, "--out", out, "--quiet").returncode == 0
    r = sonard("replay", out, "--config", CONFIG_DIR / "carmen.toml", "--out", res)
    assert r.returncode == 0, r.stderr
    recs = records(res)
    assert len(recs) == 8
    assert all(ln["method"] == "laser" for rec in recs for ln in rec["lines"])
    assert sum(len(rec["lines"]) for rec in recs) > 8 * 5
    assert all(rec["pose"] is not None for rec in recs)


def _world_points(c: dict, t: dict, mirror: bool) -> np.ndarray:
    las = c["laser"]
    r = np.array([np.nan if v is None else v for v in las["ranges_m"]])
    a = las["angle_min_rad"] + las["angle_increment_rad"] * np.arange(r.shape[0])
    a = -a if mirror else a
    ok = np.isfinite(r) & (r < 20.0)
    x, y = r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])
    c0, s0 = math.cos(t["theta_rad"]), math.sin(t["theta_rad"])
    return np.stack([t["x_m"] + c0 * x - s0 * y, t["y_m"] + s0 * x + c0 * y], axis=1)


@pytest.mark.parametrize("log", ["aces-corrected.log.gz", "intel-corrected.log.gz"])
def test_real_log(real_data: Path, tmp_path: Path, log: str) -> None:
    """Conventions on the real logs: consecutive scans placed at their corrected poses overlap
    (median nearest-neighbour distance a few cm) and mirrored beams do not; the chained
    odometry's motion between scans agrees with the corrected motion."""
    from scipy.spatial import cKDTree

    out, truth = tmp_path / "c.jsonl", tmp_path / "t.jsonl"
    r = sonard("import", "carmen", real_data / log, "--out", out, "--truth", truth)
    assert r.returncode == 0, r.stderr
    cyc, tru = records(out), records(truth)
    assert len(cyc) == {"aces-corrected.log.gz": 440, "intel-corrected.log.gz": 910}[log]
    assert all(b["t"] > a["t"] for a, b in zip(cyc, cyc[1:], strict=False))
    for mirror, lo, hi in ((False, 0.0, 0.08), (True, 0.25, 10.0)):
        d = []
        for k in range(0, len(cyc) - 1, 10):
            tree = cKDTree(_world_points(cyc[k], tru[k], mirror))
            d.append(np.median(tree.query(_world_points(cyc[k + 1], tru[k + 1], mirror))[0]))
        assert lo <= float(np.median(d)) <= hi
    odo = np.array([[c["odom"][k] for k in ("x_m", "y_m", "theta_rad")] for c in cyc])
    gt = np.array([[t[k] for k in ("x_m", "y_m", "theta_rad")] for t in tru])

    def steps(p: np.ndarray) -> np.ndarray:
        d = np.diff(p, axis=0)
        c, s = np.cos(p[:-1, 2]), np.sin(p[:-1, 2])
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    err = np.hypot(*(steps(odo) - steps(gt)).T)
    assert float(np.median(err)) < 0.1  # per-scan motion agrees with the corrected motion
