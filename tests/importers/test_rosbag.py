"""``sonard import rosbag`` on bags written here with the rosbags writers (ROS 1, ROS 2 with
MCAP and SQLite storage) and, when present, on the real Pioneer 3-DX bag; real subprocesses."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from tests.conftest import CONFIG_DIR
from tests.conftest import jsonl_records as records
from tests.conftest import run_sonard as sonard

TS = get_typestore(Stores.ROS1_NOETIC)
C = math.sqrt(1.402 * 287.0 * 293.15)  # speed of sound at 20 °C (interfaces.md 1)
PIONEER = CONFIG_DIR / "pioneer3dx.toml"
# the Pioneer's mounts in the config's sensor order (right to left), ARIA point index
MOUNTS = [(0.069, -0.136, -90), (0.114, -0.119, -50), (0.148, -0.078, -30), (0.166, -0.027, -10),
          (0.166, 0.027, 10), (0.148, 0.078, 30), (0.114, 0.119, 50), (0.069, 0.136, 90)]


def header(t: float, frame: str = "base_link") -> Any:
    T = TS.types
    sec = int(t)
    return T["std_msgs/msg/Header"](
        seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9))),
        frame_id=frame,
    )


def cloud(t: float, ranges: list[float]) -> Any:
    """A RosAria-like sonar cloud: ARIA point k is sonar k (left to right), 8 zero points."""
    T = TS.types
    pts = []
    for k in range(8):
        x, y, h = MOUNTS[7 - k]
        a = math.radians(h)
        r = ranges[k]
        p32 = T["geometry_msgs/msg/Point32"]
        pts.append(p32(x=x + r * math.cos(a), y=y + r * math.sin(a), z=0.0))
    pts += [T["geometry_msgs/msg/Point32"](x=0.0, y=0.0, z=0.0) for _ in range(8)]
    return T["sensor_msgs/msg/PointCloud"](header=header(t), points=pts, channels=[])


def cloud2(t: float, ranges: list[float], truncate: bool = False) -> Any:
    T = TS.types
    xyz = []
    for k in range(8):
        x, y, h = MOUNTS[7 - k]
        a = math.radians(h)
        xyz.append((x + ranges[k] * math.cos(a), y + ranges[k] * math.sin(a), 0.0))
    data = np.array(xyz, dtype="<f4").view(np.uint8).reshape(-1)
    if truncate:
        data = data[:20]
    fields = [T["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
              for i, n in enumerate("xyz")]
    return T["sensor_msgs/msg/PointCloud2"](
        header=header(t), height=1, width=8, fields=fields, is_bigendian=False, point_step=12,
        row_step=96, data=data, is_dense=True,
    )


def odom(t: float, x: float, y: float, yaw: float) -> Any:
    T = TS.types
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )
    cov = np.zeros(36)
    twist = T["geometry_msgs/msg/Twist"](
        linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
    )
    return T["nav_msgs/msg/Odometry"](
        header=header(t, "odom"), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
    )


def scan(t: float) -> Any:
    r = np.array([1.0, 2.0, float("inf"), 40.0, 3.0], dtype=np.float32)
    return TS.types["sensor_msgs/msg/LaserScan"](
        header=header(t, "laser"), angle_min=-1.0, angle_max=1.0, angle_increment=0.5,
        time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=30.0, ranges=r,
        intensities=np.zeros(0, dtype=np.float32),
    )


def rng(t: float, frame: str, r: float) -> Any:
    return TS.types["sensor_msgs/msg/Range"](
        header=header(t, frame), radiation_type=0, field_of_view=0.5, min_range=0.1,
        max_range=4.0, range=r,
    )


def write(path: Path, msgs: list[tuple[str, str, float, Any]], version: int = 1,
          storage: StoragePlugin = StoragePlugin.MCAP) -> Path:
    """Write (topic, type, t, message) to a ROS 1 bag or a ROS 2 bag folder."""
    ros2 = version == 2
    w: Any = (Writer2(path, version=9, storage_plugin=storage) if ros2 else Writer1(path))
    with w:
        cons: dict[str, Any] = {}
        for topic, msgtype, t, msg in msgs:
            if topic not in cons:
                cons[topic] = w.add_connection(topic, msgtype, typestore=TS)
            data = TS.serialize_cdr(msg, msgtype) if ros2 else TS.serialize_ros1(msg, msgtype)
            w.write(cons[topic], int(t * 1e9), data)
    return path


def ranges_of(rec: dict) -> dict[int, float | None]:
    return {e[0]: (C * e[2][0] * 1e-6 / 2.0 if e[2] else None) for e in rec["echoes"]}


SON = "/RosAria/sonar"
ODO = "/RosAria/pose"
R8 = [0.5, 1.0, 1.5, 2.0, 5.0, 2.5, 3.0, 3.5]  # ARIA sonar 0 … 7; 5.0 = no echo


def test_ros1_pointcloud_odometry_and_laser(tmp_path: Path) -> None:
    bag = write(tmp_path / "p.bag", [
        (ODO, "nav_msgs/msg/Odometry", 10.0, odom(10.0, 0.0, 0.0, 3.0)),
        (SON, "sensor_msgs/msg/PointCloud", 10.05, cloud(10.05, R8)),
        ("/scan", "sensor_msgs/msg/LaserScan", 10.08, scan(10.08)),
        (ODO, "nav_msgs/msg/Odometry", 10.1, odom(10.1, 1.0, 0.0, -3.0)),
        (SON, "sensor_msgs/msg/PointCloud", 10.15, cloud(10.15, R8[::-1])),
    ])
    out = tmp_path / "c.jsonl"
    r = sonard("import", "rosbag", bag, "--config", PIONEER, "--out", out, "--laser-topic", "/scan")
    assert r.returncode == 0, r.stderr
    c = records(out)
    assert len(c) == 2
    got = ranges_of(c[0])
    want = {7 - k: (None if v >= 5.0 else v) for k, v in enumerate(R8)}  # ARIA k → sensor 7-k
    assert got.keys() == want.keys()
    for s, v in want.items():
        assert (got[s] is None) if v is None else got[s] == pytest.approx(v, abs=1e-5)
    o = c[0]["odom"]
    assert (o["x_m"], o["y_m"]) == pytest.approx((0.5, 0.0))  # halfway in time
    assert abs(abs(o["theta_rad"]) - math.pi) < 1e-6  # 3.0 → −3.0 along the short arc
    assert "laser" not in c[0]  # the scan came after the first cloud
    las = c[1]["laser"]
    assert las["ranges_m"] == [1.0, 2.0, None, None, 3.0]  # inf and > range_max: no return
    assert las["angle_min_rad"] == pytest.approx(-1.0)
    assert c[1]["odom"]["x_m"] == pytest.approx(1.0)  # after the last sample: the last pose


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_ros2_pointcloud2_and_bad_message(tmp_path: Path, storage: StoragePlugin) -> None:
    msgs = [(SON, "sensor_msgs/msg/PointCloud2", 1.0 + 0.1 * k, cloud2(1.0 + 0.1 * k, R8, k == 2))
            for k in range(4)]
    bag = write(tmp_path / "b2", msgs, version=2, storage=storage)
    out = tmp_path / "c.jsonl"
    r = sonard("import", "rosbag", bag, "--config", PIONEER, "--out", out, "--odom-topic", "")
    assert r.returncode == 2
    assert f"message 2 on {SON}" in r.stderr
    assert not out.exists()
    r = sonard("import", "rosbag", bag, "--config", PIONEER, "--out", out, "--odom-topic", "",
               "--skip-bad")
    assert r.returncode == 0, r.stderr
    assert "1 bad messages skipped" in r.stderr
    c = records(out)
    assert len(c) == 3
    assert ranges_of(c[0])[0] == pytest.approx(3.5, abs=1e-5)  # sensor 0 = ARIA sonar 7
    assert "odom" not in c[0]


def test_range_messages_gathered_into_cycles(tmp_path: Path) -> None:
    cfg = tmp_path / "r.toml"
    cfg.write_text(
        "[sensors]\ncount = 3\nspacing_deg = 120\nneighbors = 0\nrange_max_m = 4.0\n"
        '[importer]\nsonar_topic = "/sonar"\nrange_frames = ["s0", "s1", "s2"]\n'
        "range_period_s = 0.5\n"
    )
    msgs = [("/sonar", "sensor_msgs/msg/Range", t, rng(t, f, r)) for t, f, r in [
        (0.0, "s0", 1.0), (0.1, "s1", 2.0), (0.2, "s2", 4.5), (0.3, "s0", 1.2),
        (0.6, "s1", 2.2), (0.7, "s2", 3.0)]]
    bag = write(tmp_path / "r.bag", msgs)
    out = tmp_path / "c.jsonl"
    r = sonard("import", "rosbag", bag, "--config", cfg, "--out", out)
    assert r.returncode == 0, r.stderr
    c = records(out)
    assert [x["t"] for x in c] == pytest.approx([0.0, 0.5])
    first = ranges_of(c[0])
    assert first[0] == pytest.approx(1.2, abs=1e-5)  # the latest reading of the period
    assert first[1] == pytest.approx(2.0, abs=1e-5)
    assert first[2] is None  # at or above max_range: no echo
    second = ranges_of(c[1])
    assert sorted(second) == [1, 2]  # s0 not heard in that period: not listened to
    bad = write(tmp_path / "bad.bag",
                [("/sonar", "sensor_msgs/msg/Range", 0.0, rng(0.0, "x", 1.0))])
    r = sonard("import", "rosbag", bad, "--config", cfg, "--out", out)
    assert r.returncode == 2
    assert "frame_id 'x'" in r.stderr


def test_unknown_topic_and_unreadable_bag(tmp_path: Path) -> None:
    bag = write(tmp_path / "p.bag", [(SON, "sensor_msgs/msg/PointCloud", 1.0, cloud(1.0, R8))])
    r = sonard("import", "rosbag", bag, "--config", PIONEER, "--out", tmp_path / "c.jsonl")
    assert r.returncode == 2  # the config's odometry topic is not in this bag
    assert "/RosAria/pose not in the bag" in r.stderr
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    r = sonard("import", "rosbag", junk, "--config", PIONEER, "--out", tmp_path / "c.jsonl")
    assert r.returncode == 2
    assert "not a readable bag" in r.stderr


def test_real_pioneer_bag(real_data: Path, tmp_path: Path) -> None:
    bag = real_data / "pioneer3dx-corridor" / "short_corredor_fast_250822.bag"
    out, res = tmp_path / "c.jsonl", tmp_path / "r.jsonl"
    r = sonard("import", "rosbag", bag, "--config", PIONEER, "--out", out)
    assert r.returncode == 0, r.stderr
    c = records(out)
    assert len(c) == 663
    assert all(len(x["echoes"]) == 8 for x in c)
    assert all("odom" in x for x in c)
    xy = [(x["odom"]["x_m"], x["odom"]["y_m"]) for x in c]
    travelled = sum(math.dist(a, b) for a, b in zip(xy, xy[1:], strict=False))
    assert 25.0 < travelled < 33.0  # about 29 m by odometry (README)
    # the corridor: the side sonars (±90°) see walls about 1 m away in the first cycle
    first = ranges_of(c[0])
    assert first[0] == pytest.approx(1.035, abs=0.01)
    assert first[7] == pytest.approx(0.974, abs=0.01)
    head = tmp_path / "head.jsonl"
    head.write_text("".join(out.read_text().splitlines(keepends=True)[:121]))
    r = sonard("replay", head, "--config", PIONEER, "--out", res)
    assert r.returncode == 0, r.stderr
    assert len(records(res)) == 120


def test_laser_stamps_out_of_order_and_range_max(tmp_path: Path) -> None:
    """Scans whose header stamps go back are put in time order, not lost; a repeated stamp is
    dropped and said so; a range equal to range_max is no return."""
    def scan_at(t: float, last: float) -> Any:
        r = np.array([1.0, 30.0, last], dtype=np.float32)
        return TS.types["sensor_msgs/msg/LaserScan"](
            header=header(t, "laser"), angle_min=-1.0, angle_max=1.0, angle_increment=1.0,
            time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=30.0, ranges=r,
            intensities=np.zeros(0, dtype=np.float32),
        )

    stamps = [1.0, 0.9, 1.2, 1.2]
    bag = write(tmp_path / "l.bag", [
        ("/scan", "sensor_msgs/msg/LaserScan", 1.0 + 0.1 * k, scan_at(t, float(k + 2)))
        for k, t in enumerate(stamps)
    ])
    out = tmp_path / "c.jsonl"
    r = sonard("import", "rosbag", bag, "--config", PIONEER, "--out", out, "--laser-topic",
               "/scan", "--sonar-topic", "", "--odom-topic", "")
    assert r.returncode == 0, r.stderr
    assert "1 cycles stamped at or before the previous one dropped" in r.stderr
    c = records(out)
    assert [x["t"] for x in c] == pytest.approx([0.9, 1.0, 1.2])
    assert [x["laser"]["ranges_m"] for x in c] == [[1.0, None, 3.0], [1.0, None, 2.0],
                                                   [1.0, None, 4.0]]
