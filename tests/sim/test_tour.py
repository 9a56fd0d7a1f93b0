"""Named drives: the office ``tour`` (clearance, coverage), its loading and simulation."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.cycles.jsonl import iter_cycles
from sonard.errors import ConfigError
from sonard.maps.model import LineMap
from sonard.sim.scenarios import (
    SCENARIO_DIR,
    ScenarioFileError,
    load_scenario,
    parse_scenario,
)
from sonard.sim.simulator import Simulator

RING_CLEARANCE_M = 0.45  # ring radius 0.25 m + 0.20 m


@pytest.fixture
def cfg(xr4000_config: Path) -> SonardConfig:
    return load_config(xr4000_config)


def polyline_points(wp: np.ndarray, step: float = 0.01) -> np.ndarray:
    """Points along the waypoint polyline at most ``step`` apart (ends included)."""
    out = [wp[:1]]
    for a, b in zip(wp[:-1], wp[1:], strict=True):
        n = max(int(math.ceil(float(np.hypot(*(b - a))) / step)), 1)
        f = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + f * (b - a))
    return np.concatenate(out)


def segment_distances(pts: np.ndarray, m: LineMap) -> np.ndarray:
    """(points, segments) distance of every point to every map segment."""
    seg = np.array([[s.p1, s.p2] for s in m.segments], dtype=np.float64)
    a, d = seg[:, 0], seg[:, 1] - seg[:, 0]
    u = np.clip(((pts[:, None, :] - a) * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    q = a + u[..., None] * d
    return np.asarray(np.hypot(*(pts[:, None, :] - q).transpose(2, 0, 1)))


def _crosses(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(n, m): does segment a[i]–b[i] cross or touch segment c[j]–d[j]?"""

    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.asarray(
            (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        )

    a, b = a[:, None], b[:, None]
    c, d = c[None], d[None]
    return np.asarray(
        (orient(a, b, c) * orient(a, b, d) <= 0) & (orient(c, d, a) * orient(c, d, b) <= 0)
    )


def faces_seen(pts: np.ndarray, m: LineMap, k: int, reach: float = 1.2) -> bool:
    """Is map segment k within ``reach`` of a path point on its perpendicular, unoccluded?"""
    seg = np.array([[s.p1, s.p2] for s in m.segments], dtype=np.float64)
    a, b = seg[k]
    ln = float(np.hypot(*(b - a)))
    t = (b - a) / ln
    along = (pts - a) @ t
    foot = a + along[:, None] * t
    dist = np.hypot(*(pts - foot).T)
    ok = (along > 0.0) & (along < ln) & (dist <= reach) & (dist > 1e-6)
    if not ok.any():
        return False
    p, f = pts[ok], foot[ok]
    f = f + 1e-3 * (p - f) / dist[ok][:, None]  # stop 1 mm short of the face
    others = np.delete(seg, k, axis=0)
    blocked = _crosses(p, f, others[:, 0], others[:, 1]).any(axis=1)
    return bool((~blocked).any())


def test_office_tour_loads_next_to_the_old_drive() -> None:
    sc = load_scenario("office")
    assert sc.path_names == ("static", "locations", "drive", "tour")
    tour = sc.drive_named("tour")
    assert tour is not None
    assert sc.drive_named("drive") is sc.drive
    assert sc.drive_named("nope") is None
    assert tour.closed
    # the old drive is unchanged (other tests and the default bench depend on it)
    assert sc.drive is not None
    assert tour.duration_s > 3.0 * sc.drive.duration_s
    assert sc.drive.waypoints.tolist() == [
        [0, 0], [0.8, 0], [0.8, 0.9], [-0.4, 0.9], [-0.9, 0.3], [-0.9, 0], [0, 0]
    ]
    corridor = load_scenario("corridor")  # old format: paths.drive only
    assert corridor.drives == ()
    assert corridor.path_names == ("static", "locations", "drive")


def test_office_tour_keeps_clearance_and_passes_every_reachable_face() -> None:
    sc = load_scenario("office")
    tour = sc.drive_named("tour")
    assert tour is not None
    pts = polyline_points(tour.waypoints, 0.01)
    dist = segment_distances(pts, sc.map)
    # every 1 cm of the path at least 0.45 m from every segment (the 0.9 m gaps east of and
    # south of the desk allow exactly that; 1e-9 for the decimal waypoints)
    assert dist.min() >= RING_CLEARANCE_M - 1e-9
    # every face but the box's west one (0.3 m from the west wall: no robot fits there) is
    # passed within 1.2 m on its perpendicular, in line of sight, by a point of the ring
    # (radius 0.25 m, every 15°) about the path: the sensors sit on the ring
    ang = np.radians(np.arange(0.0, 360.0, 15.0))
    ring = (pts[::5, None, :] + 0.25 * np.stack([np.cos(ang), np.sin(ang)], axis=1)).reshape(
        -1, 2
    )
    seen = [faces_seen(ring, sc.map, k) for k in range(len(sc.map.segments))]
    for s, ok in zip(sc.map.segments, seen, strict=True):
        unreachable = s.source == "box" and s.p1[0] == s.p2[0] == -1.2
        assert ok != unreachable, (s.source, s.p1, s.p2)
    # the pose along the drive stays on the polyline (sampled at 0.5 s)
    for t in np.arange(0.0, tour.duration_s, 0.5):
        p = tour.pose_at(float(t))
        assert segment_distances(np.array([[p.x, p.y]]), sc.map).min() >= RING_CLEARANCE_M - 1e-9


def test_tour_simulates(cfg: SonardConfig) -> None:
    sim = Simulator(cfg, "office", noise=True, seed=2, path="tour")
    assert sim.path == "tour"
    tour = sim.scenario.drive_named("tour")
    assert tour is not None
    k = int(32.0 / sim.period)  # 32 s in: on the leg south along x = 2.55
    c = sim.cycle(k)
    assert c.truth == tour.pose_at(k * sim.period)
    assert c.truth.x == pytest.approx(2.55)
    assert (c.cycle.n_echoes > 0).sum() > 10
    poses = sim.sensor_poses(k * sim.period)
    assert not np.allclose(poses[0], poses[7])  # groups fire along the motion
    with pytest.raises(ConfigError, match="tour"):
        Simulator(cfg, "corridor", path="tour")


def test_drive_names_are_checked() -> None:
    data = json.loads((SCENARIO_DIR / "office.json").read_text(encoding="utf-8"))
    data["paths"]["drives"]["locations"] = data["paths"]["drives"]["tour"]
    with pytest.raises(ScenarioFileError, match="reserved"):
        parse_scenario(data, "x.json")
    data["paths"]["drives"] = {"bad": {"waypoints": [[0, 0]]}}
    with pytest.raises(ScenarioFileError, match="waypoints"):
        parse_scenario(data, "x.json")


def test_sim_and_emulate_commands_take_the_tour(tmp_path: Path, xr4000_config: Path) -> None:
    out, truth = tmp_path / "c.jsonl", tmp_path / "t.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "sonard", "sim", "--config", str(xr4000_config), "--scenario",
         "office", "--path", "tour", "--cycles", "24", "--out", str(out), "--truth", str(truth)],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert r.returncode == 0, r.stderr
    assert "(tour)" in r.stderr
    assert len(list(iter_cycles(out, 24))) == 24
    xs = [json.loads(line)["x_m"] for line in truth.read_text().splitlines()]
    assert xs[-1] > 0.5  # 24 cycles = 6 s: driving east along the first leg
    for cmd in (["sim", "--out", str(out)], ["emulate", "--no-zenoh", "--cycles", "1"]):
        r = subprocess.run(
            [sys.executable, "-m", "sonard", *cmd, "--scenario", "corridor", "--path", "tour"],
            capture_output=True, text=True, timeout=60, check=False,
        )
        assert r.returncode == 2, r.stderr
        assert "choose from: static, locations, drive" in r.stderr
