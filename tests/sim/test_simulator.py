"""Simulator, scenarios, faults, laser, odometry and the ``sonard sim`` command."""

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
from sonard.geometry.pose import Pose2
from sonard.maps.mapfile import load_map
from sonard.maps.model import LineMap, MapSegment
from sonard.sim.acoustics import simulate_echoes
from sonard.sim.faults import FaultSet
from sonard.sim.laser import laser_scan
from sonard.sim.odometry import Odometry, OdometryModel
from sonard.sim.scenarios import SCENARIO_DIR, load_scenario, map_scenario, scenario_names
from sonard.sim.schedule import FiringSchedule
from sonard.sim.simulator import Simulator

WALL = LineMap((MapSegment((1.25, -3.0), (1.25, 3.0)),))


@pytest.fixture
def cfg(xr4000_config: Path) -> SonardConfig:
    return load_config(xr4000_config)


def test_scenarios_load() -> None:
    assert {"office", "corridor", "rectangle"} <= set(scenario_names())
    assert SCENARIO_DIR.is_dir()
    office = load_scenario("office")
    assert len(office.locations) == 17
    assert office.drive is not None
    assert office.drive.closed
    hidden = {s.source for s in office.map.segments if not s.laser_visible}
    assert {"window glass", "low desk", "box"} <= hidden
    assert office.environment.corner_count > 4
    xs = office.map.endpoints()[..., 0]
    ys = office.map.endpoints()[..., 1]
    assert xs.max() - xs.min() == pytest.approx(4.5)
    assert ys.max() - ys.min() == pytest.approx(3.5)
    locs = office.locations
    steps = [math.dist((a.x, a.y), (b.x, b.y)) for a, b in zip(locs, locs[1:], strict=False)]
    assert all(any(abs(s - d) < 1e-6 for d in (0.25, 0.30, 0.50)) for s in steps)
    for name in ("corridor", "rectangle"):
        sc = load_scenario(name)
        assert len(sc.locations) == 17
        assert sc.drive is not None


def test_schedule_of_section_3_2(cfg: SonardConfig) -> None:
    sch = FiringSchedule.for_ring(cfg.sensors.ring())
    assert sch.groups == 8
    assert sch.members(0).tolist() == [0, 8, 16]
    assert sch.duration_s == pytest.approx(0.25)
    assert sch.fire_offsets_s()[7] == pytest.approx(0.14)


def test_noise_off_cycle_matches_geometry(cfg: SonardConfig) -> None:
    sim = Simulator(cfg, map_scenario(WALL), noise=False)
    sc = sim.cycle(0)
    c = cfg.sensors.speed_of_sound
    p = int(sim.ring.paths.index[0, 0])
    assert sc.cycle.tof_us[p, 0] == pytest.approx(2.0 / c * 1e6, abs=1e-6)
    assert sc.cycle.path_count == 168  # every path is listed, heard or not
    assert (sc.cycle.n_echoes == 0).sum() > 0
    assert sc.truth == Pose2(0.0, 0.0, 0.0)
    assert np.array_equal(sc.cycle.tx, sim.ring.paths.tx)


def test_noise_is_seeded_and_switchable(cfg: SonardConfig) -> None:
    a = Simulator(cfg, "office", noise=True, seed=3).cycle(5).cycle.tof_us
    b = Simulator(cfg, "office", noise=True, seed=3).cycle(5).cycle.tof_us
    clean = Simulator(cfg, "office", noise=False, seed=3).cycle(5).cycle.tof_us
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(clean))


def test_drive_fires_groups_from_their_own_poses(cfg: SonardConfig) -> None:
    sim = Simulator(cfg, "corridor", noise=False, path="drive")
    t = 5.0 / 0.3 / 2  # mid-way along the first leg (straight ahead at 0.3 m/s)
    poses = sim.sensor_poses(t)
    assert poses[7, 0] - poses[0, 0] == pytest.approx(0.3 * 0.14)
    assert poses[8, 0] == pytest.approx(poses[0, 0])
    geo = simulate_echoes(sim.ring, sim.scenario.environment, poses)
    still = simulate_echoes(sim.ring, sim.scenario.environment, Pose2(*poses[0]))
    assert not np.array_equal(np.nan_to_num(geo.length_m), np.nan_to_num(still.length_m))


def test_sensor_faults(cfg: SonardConfig) -> None:
    base = Simulator(cfg, map_scenario(WALL), noise=False).cycle(0).cycle
    paths = cfg.sensors.ring().paths

    def run(spec: str) -> object:
        f = FaultSet.parse([spec], 24)
        return Simulator(cfg, map_scenario(WALL), noise=False, faults=f).cycle(0).cycle

    dead = run("0:dead")
    on0 = (paths.tx == 0) | (paths.rx == 0)
    assert dead.n_echoes[on0].sum() == 0
    assert dead.sensor_ok.all()
    assert np.array_equal(dead.n_echoes[~on0], base.n_echoes[~on0])
    assert not run("0:disconnected").sensor_ok[0]
    cov = run("0:covered")
    assert cov.tof_us[paths.index[0, 0]].tolist()[:1] == [1300.0]
    assert cov.n_echoes[on0 & (paths.tx != paths.rx)].sum() == 0
    mis = run("0:miscalibrated:1.2")
    p = paths.index[0, 0]
    assert mis.tof_us[p, 0] == pytest.approx(1.2 * base.tof_us[p, 0])
    sq = run("0:squinting:40")  # the wall's perpendicular is now 40° off sensor 0's axis
    assert sq.n_echoes[p] == 0
    hal = run("5:hallucinating:3")
    assert hal.n_echoes[paths.rx == 5].sum() > base.n_echoes[paths.rx == 5].sum()
    with pytest.raises(ValueError, match="unknown kind"):
        FaultSet.parse(["3:melted"], 24)
    with pytest.raises(ValueError, match="outside"):
        FaultSet.parse(["24:dead"], 24)
    assert FaultSet.parse(["link:crc:0.5"]).link_param("crc") == 0.5


def test_laser_ignores_glass_and_low_objects() -> None:
    office = load_scenario("office")
    scan = laser_scan(office.environment, Pose2(0.0, 0.0, 0.0))
    assert scan.ranges.shape == (720,)
    assert scan.angle_min == pytest.approx(-math.pi)
    ahead = int(round(math.pi / scan.angle_increment))  # angle 0: desk and glass, no return
    assert math.isnan(scan.ranges[ahead])
    left = int(round(1.5 * math.pi / scan.angle_increment))  # +90°: north wall at y = 2
    assert scan.ranges[left] == pytest.approx(2.0)
    back = 0  # −180°: west wall at x = −1.5
    assert scan.ranges[back] == pytest.approx(1.5)
    turned = laser_scan(office.environment, Pose2(0.0, 0.0, math.pi / 2))
    assert turned.ranges[ahead] == pytest.approx(2.0)


def test_odometry_drift() -> None:
    ideal = Odometry(OdometryModel(0.0, 0.0, 0.0), Pose2(0, 0, 0))
    drift = Odometry(OdometryModel(0.02, 0.0, 0.0), Pose2(0, 0, 0))
    bias = Odometry(OdometryModel(0.0, 0.0, 0.01), Pose2(0, 0, 0))
    for k in range(1, 11):
        truth = Pose2(0.1 * k, 0.0, 0.0)
        a, b, c = ideal.update(truth), drift.update(truth), bias.update(truth)
    assert a.x == pytest.approx(1.0)
    assert b.x == pytest.approx(1.02)
    assert c.theta == pytest.approx(0.01)
    assert c.y > 0.0



def test_sim_command_writes_a_recording(tmp_path: Path, xr4000_config: Path) -> None:
    out, truth = tmp_path / "c.jsonl", tmp_path / "t.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "sonard", "sim", "--config", str(xr4000_config),
         "--scenario", "office", "--path", "locations", "--cycles", "17", "--noise", "off",
         "--laser", "--fault", "3:dead", "--out", str(out), "--truth", str(truth)],
        capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert "17 cycles of office" in r.stderr
    cycles = list(iter_cycles(out, 24))
    assert len(cycles) == 17
    assert cycles[0].laser is not None
    assert cycles[0].odom is not None
    poses = [json.loads(line) for line in truth.read_text().splitlines()]
    assert poses[16]["x_m"] == pytest.approx(-0.05)
    assert all(c.path_count == 168 for c in cycles)


def test_sim_command_static_pose_on_a_map(tmp_path: Path) -> None:
    m = tmp_path / "m.json"
    m.write_text(json.dumps({"segments": [{"p1": [2.0, -3], "p2": [2.0, 3]}]}))
    out = tmp_path / "c.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "sonard", "sim", "--map", str(m), "--pose", "0.75,0,0",
         "--cycles", "2", "--noise", "off", "--out", str(out)],
        capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 0, r.stderr
    first = next(iter_cycles(out, 24))
    c = load_config(None).sensors.speed_of_sound
    assert first.tof_us[0, 0] == pytest.approx(2.0 / c * 1e6)


def test_sim_command_writes_the_scene_map_for_replay(tmp_path: Path, xr4000_config: Path) -> None:
    out, m = tmp_path / "c.jsonl", tmp_path / "office-map.json"
    r = subprocess.run(
        [sys.executable, "-m", "sonard", "sim", "--config", str(xr4000_config),
         "--scenario", "office", "--cycles", "4", "--fault", "5:dead", "--out", str(out),
         "--map-out", str(m)],
        capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert load_map(m) == load_scenario("office").map
    r = subprocess.run(
        [sys.executable, "-m", "sonard", "sim", "--scenario", "office", "--out", str(out),
         "--map-out", str(tmp_path / "no" / "such" / "m.json")],
        capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 2
    assert "--map-out:" in r.stderr


def test_sim_command_bad_input_exits_2(tmp_path: Path) -> None:
    for extra in (["--scenario", "nowhere"], ["--scenario", "office", "--fault", "99:dead"],
                  ["--scenario", "office", "--pose", "1,2"]):
        r = subprocess.run(
            [sys.executable, "-m", "sonard", "sim", *extra, "--out", str(tmp_path / "x")],
            capture_output=True, text=True, timeout=60,
        )
        assert r.returncode == 2, (extra, r.stderr)
        assert "error" in r.stderr


def test_faults_from_the_config(tmp_path: Path) -> None:
    from sonard.errors import ConfigError

    good = tmp_path / "f.toml"
    good.write_text('[sim]\nfaults = ["0:dead", "link:drop:0.5"]\n')
    cfg = load_config(good)
    sim = Simulator(cfg, map_scenario(WALL), noise=False)
    assert sim.faults.sensors[0].kind == "dead"
    assert sim.cycle(0).cycle.n_echoes[0] == 0
    bad = tmp_path / "b.toml"
    bad.write_text('[sim]\nfaults = ["0:deadish"]\n')
    with pytest.raises(ConfigError, match="deadish"):
        load_config(bad)
    far = tmp_path / "c.toml"
    far.write_text('[sim]\nfaults = ["40:dead"]\n')
    with pytest.raises(ConfigError, match="outside"):
        Simulator(load_config(far), map_scenario(WALL))
