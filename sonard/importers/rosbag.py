"""ROS 1 / ROS 2 bags (SQLite or MCAP storage) → recorded cycles, read with ``rosbags``.

Topics (``[importer]`` or the command line):

- sonar, one of ``sensor_msgs/PointCloud`` / ``PointCloud2`` (points in the robot frame, point
  ``cloud_points[s]`` belongs to sensor s; its range is the point's distance from the sensor's
  mount; a point at the origin means no reading, the path was not listened to) or
  ``sensor_msgs/Range`` (one sensor per message, told apart by ``header.frame_id`` through
  ``range_frames``; readings are gathered into cycles of ``range_period_s``, the latest per
  sensor). One cloud is one cycle. A range at or above ``no_return_m`` (or the message's
  ``max_range``) is no echo. Ranges become direct echoes (tof = 2·r/c).
- ``nav_msgs/Odometry``: ``pose.pose`` (x, y, yaw of the quaternion), interpolated to each
  cycle's time.
- ``sensor_msgs/LaserScan``, taken in the robot frame (no tf lookup): with a sonar topic the
  latest scan at most 0.5 s old joins each cycle; without one each scan is a cycle.

A message's time is its ``header.stamp`` (the bag's receive time when the stamp is zero).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.config.model import SonardConfig
from sonard.importers.common import BadInput, ImportInputError, interpolate_poses
from sonard.importers.ranges import direct_echoes

FloatArray = NDArray[np.float64]

CLOUD = ("sensor_msgs/msg/PointCloud", "sensor_msgs/msg/PointCloud2")
RANGE = "sensor_msgs/msg/Range"
LASER = "sensor_msgs/msg/LaserScan"
ODOM = "nav_msgs/msg/Odometry"
LASER_MAX_AGE_S = 0.5
_PC2_TYPES = {7: "f4", 8: "f8"}  # PointField FLOAT32, FLOAT64


@dataclass(frozen=True, slots=True)
class Topics:
    sonar: str = ""
    odom: str = ""
    laser: str = ""


@dataclass(slots=True)
class BagContent:
    """What was read from the bag, in time order per topic."""

    sonar: list[tuple[float, dict[int, float]]] = field(default_factory=list)  # t, sensor→r
    odom_t: list[float] = field(default_factory=list)
    odom_pose: list[tuple[float, float, float]] = field(default_factory=list)
    laser: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    sonar_type: str = ""  # the sonar topic's message type


def _stamp(msg: Any, bag_ns: int) -> float:
    st = msg.header.stamp
    t = float(st.sec) + 1e-9 * float(st.nanosec)
    return t if t > 0.0 else 1e-9 * bag_ns


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def cloud_xy(msg: Any, msgtype: str) -> FloatArray:
    """(N, 2) x, y of a PointCloud or PointCloud2 message."""
    if msgtype == "sensor_msgs/msg/PointCloud":
        return np.array([[p.x, p.y] for p in msg.points], dtype=np.float64).reshape(-1, 2)
    fields = {f.name: f for f in msg.fields}
    if "x" not in fields or "y" not in fields:
        raise ValueError("PointCloud2 without x and y fields")
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.shape[0] < n * step:
        raise ValueError(f"PointCloud2 data has {data.shape[0]} bytes, {n} points need {n * step}")
    rows = data[: n * step].reshape(n, step)
    out = np.empty((n, 2))
    for k, name in enumerate(("x", "y")):
        f = fields[name]
        kind = _PC2_TYPES.get(int(f.datatype))
        if kind is None:
            raise ValueError(f"PointCloud2 field {name}: datatype {f.datatype} not float")
        dt = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
        size = dt.itemsize
        out[:, k] = rows[:, f.offset : f.offset + size].copy().view(dt).reshape(n)
    return out


def cloud_ranges(
    xy: FloatArray, points: Sequence[int], mounts: FloatArray
) -> dict[int, float]:
    """sensor → range (distance of its point from its mount); sensors whose point is absent
    or at the origin (no reading) are left out."""
    out: dict[int, float] = {}
    for s, p in enumerate(points):
        if p >= xy.shape[0] or not np.all(np.isfinite(xy[p])) or (xy[p] == 0.0).all():
            continue
        out[s] = float(math.hypot(xy[p, 0] - mounts[s, 0], xy[p, 1] - mounts[s, 1]))
    return out


def read_bag(
    path: Path,
    cfg: SonardConfig,
    topics: Topics,
    bad: BadInput,
    progress: Callable[[float, str], None] | None = None,
) -> BagContent:
    """Read the topics' messages; a message that does not deserialize or fit goes to ``bad``."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    name = str(path)
    ring = cfg.sensors.ring()
    mounts = np.array([[m.x, m.y] for m in ring.mounts])
    imp = cfg.importer
    points = list(imp.cloud_points) or list(range(ring.count))
    if len(points) != ring.count:
        raise ImportInputError(
            name, None, "importer.cloud_points",
            f"{len(points)} entries, the ring has {ring.count} sensors",
        )
    frames = {f: s for s, f in enumerate(imp.range_frames)}
    out = BagContent()
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as e:  # noqa: BLE001 - rosbags raises many kinds for an unreadable bag
        raise ImportInputError(name, None, "", f"not a readable bag: {e}") from None
    try:
        by_topic = {c.topic: c for c in reader.connections}
        wanted = {t for t in (topics.sonar, topics.odom, topics.laser) if t}
        missing = sorted(t for t in wanted if t not in by_topic)
        if missing:
            known = ", ".join(sorted(by_topic))
            raise ImportInputError(name, None, "topic", f"{missing[0]} not in the bag ({known})")
        for topic, kinds in ((topics.sonar, (*CLOUD, RANGE)), (topics.odom, (ODOM,)),
                             (topics.laser, (LASER,))):
            if topic and by_topic[topic].msgtype not in kinds:
                got = by_topic[topic].msgtype
                raise ImportInputError(
                    name, None, topic, f"is {got}, need one of {', '.join(kinds)}"
                )
        if topics.sonar:
            out.sonar_type = by_topic[topics.sonar].msgtype
        cons = [c for c in reader.connections if c.topic in wanted]
        start, dur = reader.start_time, max(reader.duration, 1)
        index: dict[str, int] = {}
        for con, bag_ns, raw in reader.messages(connections=cons):
            k = index.get(con.topic, 0)
            index[con.topic] = k + 1
            if progress is not None:
                progress((bag_ns - start) / dur, f"{sum(index.values())} messages")
            try:
                msg: Any = reader.deserialize(raw, con.msgtype)
                t = _stamp(msg, bag_ns)
                if con.topic == topics.odom:
                    p = msg.pose.pose
                    pose = (float(p.position.x), float(p.position.y), _yaw(p.orientation))
                    if not all(math.isfinite(v) for v in (*pose, t)):
                        raise ValueError("pose not finite")
                    out.odom_t.append(t)
                    out.odom_pose.append(pose)
                elif con.topic == topics.laser:
                    out.laser.append((t, _laser_record(msg)))
                elif con.msgtype == RANGE:
                    s = frames.get(str(msg.header.frame_id))
                    if s is None:
                        raise ValueError(f"frame_id {msg.header.frame_id!r} not in range_frames")
                    r = float(msg.range)
                    if not math.isfinite(r) or r >= float(msg.max_range):
                        r = math.inf
                    out.sonar.append((t, {s: r}))
                else:
                    out.sonar.append((t, cloud_ranges(cloud_xy(msg, con.msgtype), points, mounts)))
            except Exception as e:  # noqa: BLE001 - a malformed message, whatever the cause
                where = f"message {k} on {con.topic}"
                bad.report(ImportInputError(name, None, where, str(e) or type(e).__name__))
                continue
            out.counts[con.topic] = out.counts.get(con.topic, 0) + 1
    finally:
        reader.close()
    return out


def _laser_record(msg: Any) -> dict[str, Any]:
    r = np.asarray(msg.ranges, dtype=np.float64)
    # a range at range_max is how many drivers write "no return" (REP 117 asks for +inf)
    ok = np.isfinite(r) & (r >= float(msg.range_min)) & (r < float(msg.range_max)) & (r > 0.0)
    inc = float(msg.angle_increment)
    if not (math.isfinite(inc) and inc > 0.0 and math.isfinite(float(msg.angle_min))):
        raise ValueError(f"angle_increment {inc} / angle_min {msg.angle_min} unusable")
    return {
        "angle_min_rad": float(msg.angle_min),
        "angle_increment_rad": inc,
        "ranges_m": [round(float(v), 6) if k else None for v, k in zip(r, ok, strict=True)],
    }


def _range_cycles(
    sonar: list[tuple[float, dict[int, float]]], period: float
) -> list[tuple[float, dict[int, float]]]:
    """Range readings gathered into cycles of ``period``: the latest reading per sensor."""
    out: list[tuple[float, dict[int, float]]] = []
    if not sonar:
        return out
    t0 = sonar[0][0]
    cur: dict[int, float] = {}
    k = 0
    for t, reading in sonar:
        while t >= t0 + (k + 1) * period:
            if cur:
                out.append((t0 + k * period, cur))
            cur = {}
            k += 1
        cur.update(reading)
    if cur:
        out.append((t0 + k * period, cur))
    return out


def cycles(
    content: BagContent, cfg: SonardConfig, dropped: list[float] | None = None
) -> Iterator[dict[str, Any]]:
    """Recorded-cycle records in time order (strictly increasing ``t``); a cycle stamped at or
    before the previous one is dropped and its stamp appended to ``dropped``."""
    c = cfg.sensors.speed_of_sound
    no_ret = cfg.importer.no_return_m
    ots = np.asarray(content.odom_t, dtype=np.float64)
    ops = np.asarray(content.odom_pose, dtype=np.float64).reshape(-1, 3)
    order = np.argsort(ots, kind="stable")
    ots, ops = ots[order], ops[order]
    laser = sorted(content.laser, key=lambda m: m[0])  # stable: file order among equal stamps
    lts = np.asarray([t for t, _ in laser], dtype=np.float64)
    events: list[tuple[float, dict[int, float] | None]]
    if content.sonar:
        sonar = content.sonar
        if content.sonar_type == RANGE:
            sonar = _range_cycles(sonar, cfg.importer.range_period_s)
        events = [(t, r) for t, r in sonar]
    else:
        events = [(t, None) for t in lts.tolist()]
    last = -math.inf
    seq = 0
    for k, (t, reading) in enumerate(events):
        if t <= last:
            if dropped is not None:
                dropped.append(t)
            continue  # a repeated or out-of-order stamp: the earlier cycle stands
        last = t
        rec: dict[str, Any] = {"seq": seq, "t": round(t, 6)}
        pose = interpolate_poses(ots, ops, t)
        if pose is not None:
            rec["odom"] = {"x_m": pose[0], "y_m": pose[1], "theta_rad": pose[2]}
        if reading is None:
            rec["echoes"] = []
            rec["laser"] = laser[k][1]
        else:
            sensors = sorted(reading)
            rec["echoes"] = direct_echoes([reading[s] for s in sensors], sensors, no_ret, c)
            if lts.shape[0]:
                j = int(np.searchsorted(lts, t, side="right")) - 1
                if j >= 0 and t - lts[j] <= LASER_MAX_AGE_S:
                    rec["laser"] = laser[j][1]
        yield rec
        seq += 1
