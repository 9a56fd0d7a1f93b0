"""CARMEN laser logs → recorded cycles (one per laser scan) and the corrected poses.

Lines read (CARMEN text log, docs/real-data.md):

- ``PARAM robot_frontlaser_offset X`` / ``robot_rearlaser_offset X``: the scanner's distance
  in front of (front) or behind (rear) the robot's origin, metres;
- ``ODOM x y theta tv rv accel ts host logger_ts``: wheel odometry (m, rad);
- ``FLASER n r_0 … r_{n−1} x y theta odom_x odom_y odom_theta ts host logger_ts`` and
  ``RLASER`` (same fields): n ranges in metres, beam 0 on the scanner's right, counter-clockwise
  (front scanner: −fov/2 … ; rear scanner: π − fov/2 …). With fov = 180° an even n gives
  fov/n spacing (180 → 1° from −90° to +89°), an odd n fov/(n − 1) (181 → 1°, −90° … +90°).
  ``x y theta`` is the pose of the scanner (the truth file gets the robot's: moved back by
  the front mounting, unless the log shows the two are the same: a re-anchoring ODOM line or
  the line's own odom fields repeat it); the ``odom_*`` fields are the odometry only
  with ``--odom laser``. Without ``--fov-deg``, 100, 101, 200, 201, 400 and 401 beams are a
  SICK LMS's 100° modes, other counts 180°.
- ``ROBOTLASER1`` / ``ROBOTLASER2`` (front / rear scanner): ``laser_type start_angle fov
  angular_res max_range accuracy remission_mode n r_0 … r_{n−1} n_rem rem_0 …  laser_x laser_y
  laser_theta robot_x robot_y robot_theta tv rv forward_safety side_safety turn_axis ts host
  logger_ts``: beam k at ``start_angle + k·angular_res`` in the scanner's frame; the scanner's
  mounting is the laser pose seen from the robot pose; the robot pose is the pose of the line.
- ``RAWLASER1`` … ``RAWLASER4``: ``laser_type start_angle fov angular_res max_range accuracy
  remission_mode n r_0 … n_rem rem_0 … ts host logger_ts``: no pose; RAWLASER1 is the front
  scanner (mounting from ``PARAM robot_frontlaser_offset``, ``robot_frontlaser_side_offset``,
  ``robot_frontlaser_angular_offset``), RAWLASER2 the rear one (``robot_rearlaser_offset``,
  facing back); RAWLASER3/4 (and the old LASER3/LASER4) have no documented mounting and are
  counted and ignored.
- ``TRUEPOS true_x true_y true_theta odom_x odom_y odom_theta ts host logger_ts`` (simulator
  logs): ground truth; when present it is the truth file (interpolated to each scan's time).

A scanner reported by several message kinds (a log with both ``ROBOTLASER1`` and ``RAWLASER1``
or ``FLASER`` for the same readings) is imported from one kind only: ROBOTLASER before
FLASER/RLASER before RAWLASER; the other kinds are counted as duplicates. Ranges that are not
finite, ≤ 0 or ≥ the max range (the smaller of ``--max-range-m`` and the line's
``max_range``) are no return, and counted. Everything else (``#``, ``SYNC``, ``NEFF``, …) is
counted and ignored. Field layouts: the CARMEN logger's header (carmen.sourceforge.net,
logger_playback.html) and docs/real-data.md.

Odometry (``odom`` mode ``chained``, the default). A corrected log written by a SLAM system
re-anchors its odometry after every scan: right after the FLASER line comes an ``ODOM`` line
that repeats the scan's corrected pose (timestamp 0), and the following ODOM lines continue
from that corrected pose. Read as absolute poses, the odometry is then corrected once per
scan with ground truth. The importer removes each re-anchoring: the motion the wheels measured
is chained across it, so the odometry drifts as the robot's own dead reckoning did (measured
on the Intel and ACES logs in docs/real-data.md). ``logged`` keeps the logged values as they
are (only the re-anchoring lines themselves, with timestamp 0, are dropped).

The odometry at a scan is interpolated linearly (θ along the shorter arc) between the ODOM
samples around the scan's timestamp; the logs' timestamps jitter by up to ~0.6 s, so the
bracketing pair nearest the scan's place in the file is used.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.importers.common import BadInput, ImportInputError

FloatArray = NDArray[np.float64]
OdomMode = Literal["chained", "logged", "laser"]
TruthMode = Literal["auto", "line", "truepos"]

FRONT_OFFSET = "robot_frontlaser_offset"
REAR_OFFSET = "robot_rearlaser_offset"
FRONT_SIDE = "robot_frontlaser_side_offset"
FRONT_ANGULAR = "robot_frontlaser_angular_offset"
OFFSET_PARAMS = (FRONT_OFFSET, REAR_OFFSET, FRONT_SIDE, FRONT_ANGULAR)
REAR_UNUSED = ("robot_rearlaser_side_offset", "robot_rearlaser_angular_offset")
IGNORED = ("#", "SYNC", "NEFF", "PARAM")
# laser messages → (scanner, family priority: lower wins when a scanner has several kinds)
LASER_KINDS: dict[str, tuple[str, int]] = {
    "ROBOTLASER1": ("front", 0),
    "ROBOTLASER2": ("rear", 0),
    "FLASER": ("front", 1),
    "RLASER": ("rear", 1),
    "RAWLASER1": ("front", 2),
    "RAWLASER2": ("rear", 2),
}
UNMOUNTED = ("RAWLASER3", "RAWLASER4", "LASER3", "LASER4")  # no documented mounting
_SAME_POSE = 1e-5  # m / rad: an ODOM line repeating the scan's pose re-anchors the odometry
_MOUNT_EPS_M = 1e-4  # a ROBOTLASER mounting closer than this to the origin is the origin
_MOUNT_EPS_RAD = 1e-5


@dataclass(frozen=True, slots=True)
class CarmenOptions:
    """How a CARMEN log is read (the ``sonard import carmen`` options)."""

    max_range_m: float = 50.0  # ranges ≥ this (50 or 81.91 in these logs) are no return
    fov_deg: float | None = None  # field of view of one FLASER / RLASER scanner; None: by n
    odom: OdomMode = "chained"
    truth: TruthMode = "auto"
    merge_rear_s: float = 0.05  # a rear scan this close to a front scan joins it in one scan
    window: int = 60  # ODOM samples searched on either side of a scan's place in the file
    odom_gap_s: float = 1.0  # a scan's odometry from a sample further away is reported


@dataclass(frozen=True, slots=True)
class LaserLine:
    """One laser line (any kind), its beams in the robot frame before the mounting shift."""

    line: int
    rear: bool
    t: float
    ranges: FloatArray  # metres, NaN = no return
    pose: Pose2 | None  # the pose on the line (FLASER x y theta, ROBOTLASER robot pose)
    odom_index: int  # ODOM samples read before this line
    kind: str = "FLASER"
    angles: tuple[float, float] | None = None  # (beam 0, spacing) in the scanner's frame
    mount: Pose2 | None = None  # the scanner in the robot frame, from the line (ROBOTLASER)
    line_odom: Pose2 | None = None  # FLASER / RLASER odom_x odom_y odom_theta
    truepos_index: int = 0  # TRUEPOS samples read before this line


@dataclass(slots=True)
class CarmenLog:
    """A parsed log: scans in file order and the (chained or logged) odometry samples."""

    scans: list[LaserLine] = field(default_factory=list)
    odom_t: list[float] = field(default_factory=list)
    odom_pose: list[Pose2] = field(default_factory=list)
    front_offset_m: float = 0.0
    rear_offset_m: float = 0.0
    front_side_m: float = 0.0
    front_angular_rad: float = 0.0
    reanchors: int = 0
    reanchors_same: int = 0  # re-anchoring ODOM lines that repeat the laser line's pose
    ignored: dict[str, int] = field(default_factory=dict)
    true_t: list[float] = field(default_factory=list)
    true_pose: list[Pose2] = field(default_factory=list)
    beams_nonfinite: int = 0
    beams_nonpositive: int = 0
    odom_back: int = 0  # ODOM samples earlier than the one before them
    truncated: ImportInputError | None = None  # the unterminated last line, dropped


SICK_100_DEG = (100, 101, 200, 201, 400, 401)  # beam counts only a 100° SICK LMS scan gives


def old_fov_deg(n: int, fov_deg: float | None) -> float:
    """The field of view of an FLASER / RLASER line with n beams: ``fov_deg`` when given, else
    100° for the beam counts of a SICK LMS's 100° modes (1°, 0.5°, 0.25°: 101, 201, 401 beams,
    or one fewer), else 180°."""
    if fov_deg is not None:
        return fov_deg
    return 100.0 if n in SICK_100_DEG else 180.0


def beam_geometry(n: int, fov_rad: float, rear: bool) -> tuple[float, float]:
    """(angle of beam 0, spacing) in the robot frame of a scanner with n beams."""
    inc = fov_rad / (n - 1 if n % 2 == 1 and n > 1 else n)
    start = -0.5 * fov_rad + (math.pi if rear else 0.0)
    return start, inc


def to_origin(
    ranges: FloatArray, angle_min: float, inc: float, dx: float, dy: float = 0.0
) -> FloatArray:
    """Ranges of a scanner at (dx, dy) whose beam 0 points at ``angle_min`` in the robot frame,
    seen from the robot's origin on the same beam grid: each return goes to the beam nearest
    its bearing from the origin (the nearest return wins a beam); beams that receive none are
    no return."""
    if dx == 0.0 and dy == 0.0:
        return ranges
    a = angle_min + inc * np.arange(ranges.shape[0])
    ok = np.isfinite(ranges)
    x = dx + ranges[ok] * np.cos(a[ok])
    y = ranges[ok] * np.sin(a[ok])
    if dy != 0.0:
        y = dy + y
    r = np.hypot(x, y)
    b = np.mod(np.arctan2(y, x) - angle_min, 2.0 * math.pi)
    k = np.rint(b / inc).astype(np.int64)
    inside = (k >= 0) & (k < ranges.shape[0])
    out = np.full(ranges.shape[0], np.inf)
    np.minimum.at(out, k[inside], r[inside])
    out[~np.isfinite(out)] = np.nan
    return out


def _pose_line(tok: list[str], name: str, n: int, fields: str) -> tuple[Pose2, float]:
    """The pose (fields 1-3) and timestamp (field 7) of an ODOM or TRUEPOS line."""
    kind = tok[0]
    if len(tok) < 8:
        raise ImportInputError(name, n, kind, f"{len(tok) - 1} fields, need 9")
    x, y, th = _floats(tok[1:4], name, n, f"{kind} {fields}")
    (ts,) = _floats(tok[7:8], name, n, f"{kind} timestamp")
    _finite([x, y, th, ts], name, n, kind)
    return Pose2(x, y, wrap_angle(th)), ts


def _floats(tok: list[str], name: str, line: int, what: str) -> list[float]:
    try:
        vals = [float(v) for v in tok]
    except ValueError as e:
        raise ImportInputError(name, line, what, f"not a number ({e})") from None
    return vals


def _finite(vals: list[float], name: str, line: int, what: str) -> None:
    if not all(math.isfinite(v) for v in vals):
        raise ImportInputError(name, line, what, "not finite")


def _count(tok: list[str], i: int, name: str, line: int, what: str, least: int) -> int:
    if len(tok) <= i:
        raise ImportInputError(name, line, what, "missing (line ends early)")
    try:
        v = float(tok[i])
    except ValueError:
        raise ImportInputError(name, line, what, f"'{tok[i]}' is not a count") from None
    if not (math.isfinite(v) and v.is_integer()):
        raise ImportInputError(name, line, what, f"'{tok[i]}' is not a count")
    if v < least or v > 100_000:
        raise ImportInputError(name, line, what, f"{int(v)}, need {least} … 100000")
    return int(v)


def _need(tok: list[str], need: int, name: str, line: int, kind: str, what: str) -> None:
    if len(tok) < need:
        raise ImportInputError(
            name, line, kind, f"{len(tok) - 1} fields, need {need - 1} ({what}; truncated?)"
        )


def parse_log(
    lines: Iterable[tuple[int, str]],
    name: str,
    opts: CarmenOptions,
    bad: BadInput,
) -> CarmenLog:
    """Read a CARMEN log's lines (number, text); malformed lines go to ``bad``.

    A malformed last line without a line end (a log cut off while it was written) is dropped
    and kept in ``truncated`` instead."""
    log = CarmenLog()
    shift = Pose2(0.0, 0.0, 0.0)  # chained = shift ⊕ logged
    last_laser: LaserLine | None = None  # the previous message was this laser line
    for n, text in lines:
        tok = text.split()
        if not tok:
            continue
        kind = tok[0]
        try:
            if kind == "ODOM":
                pose, ts = _pose_line(tok, name, n, "x y theta")
                if last_laser is not None and (
                    ts == 0.0 or (last_laser.pose is not None and _same(pose, last_laser.pose))
                ):
                    # the SLAM's re-anchoring of its odometry at the scan (module doc)
                    log.reanchors += 1
                    if last_laser.pose is not None and _same(pose, last_laser.pose):
                        log.reanchors_same += 1
                    if opts.odom == "chained" and log.odom_pose:
                        shift = log.odom_pose[-1].compose(pose.inverse())
                    last_laser = None
                    continue
                if log.odom_t and ts < log.odom_t[-1]:
                    log.odom_back += 1
                log.odom_t.append(ts)
                log.odom_pose.append(shift.compose(pose))
                last_laser = None
            elif kind in LASER_KINDS:
                last_laser = _laser(tok, n, name, opts, log)
                log.scans.append(last_laser)
            elif kind == "TRUEPOS":
                pose, ts = _pose_line(tok, name, n, "true_x true_y true_theta")
                log.true_t.append(ts)
                log.true_pose.append(pose)
            elif kind == "PARAM" and len(tok) >= 3 and tok[1] in OFFSET_PARAMS:
                (v,) = _floats(tok[2:3], name, n, tok[1])
                _finite([v], name, n, tok[1])
                if tok[1] == FRONT_OFFSET:
                    log.front_offset_m = v
                elif tok[1] == REAR_OFFSET:
                    log.rear_offset_m = v
                elif tok[1] == FRONT_SIDE:
                    log.front_side_m = v
                else:
                    log.front_angular_rad = v
            elif kind == "PARAM" and len(tok) >= 3 and tok[1] in REAR_UNUSED:
                key = f"PARAM {tok[1]} {tok[2]} (not applied: the rear scanner faces back)"
                log.ignored[key] = log.ignored.get(key, 0) + 1
            else:
                if kind.startswith("#"):
                    key = "#"
                elif kind in IGNORED:
                    key = kind
                elif kind in UNMOUNTED:
                    key = f"{kind} (no mounting known, not imported)"
                else:
                    key = f"{kind} (unknown)"
                log.ignored[key] = log.ignored.get(key, 0) + 1
        except ImportInputError as e:
            if not text.endswith("\n"):
                log.truncated = e  # only the last line of a file can lack its line end
                continue
            bad.report(e)
    _one_kind_per_scanner(log)
    return log


def _one_kind_per_scanner(log: CarmenLog) -> None:
    """Keep, per scanner, the laser lines of its best message kind (module doc)."""
    best: dict[str, int] = {}
    for s in log.scans:
        side, prio = LASER_KINDS[s.kind]
        best[side] = min(prio, best.get(side, prio))
    keep: list[LaserLine] = []
    for s in log.scans:
        side, prio = LASER_KINDS[s.kind]
        if prio == best[side]:
            keep.append(s)
        else:
            key = f"{s.kind} (same scanner as a preferred kind)"
            log.ignored[key] = log.ignored.get(key, 0) + 1
    if len(keep) != len(log.scans):
        log.scans = keep


def _same(a: Pose2, b: Pose2) -> bool:
    return (
        abs(a.x - b.x) < _SAME_POSE
        and abs(a.y - b.y) < _SAME_POSE
        and abs(wrap_angle(a.theta - b.theta)) < _SAME_POSE
    )


def _clean(r: FloatArray, max_range: float, log: CarmenLog) -> None:
    bad = ~np.isfinite(r)
    log.beams_nonfinite += int(bad.sum())
    neg = ~bad & (r <= 0.0)
    log.beams_nonpositive += int(neg.sum())
    r[bad | neg | (r >= max_range)] = np.nan


def _line_odom(
    tok: list[str], name: str, line: int, kind: str, opts: CarmenOptions
) -> Pose2 | None:
    """The odom fields of an FLASER / RLASER line; unused unless ``--odom laser``, so they
    are checked only then (None when they are not numbers)."""
    what = f"{kind} odom_x odom_y odom_theta"
    try:
        ox, oy, oth = _floats(tok, name, line, what)
        _finite([ox, oy, oth], name, line, what)
    except ImportInputError:
        if opts.odom == "laser":
            raise
        return None
    return Pose2(ox, oy, wrap_angle(oth))


def _laser(tok: list[str], line: int, name: str, opts: CarmenOptions, log: CarmenLog) -> LaserLine:
    kind = tok[0]
    rear = LASER_KINDS[kind][0] == "rear"
    k, kt = len(log.odom_t), len(log.true_t)
    if kind in ("FLASER", "RLASER"):
        if len(tok) < 2:
            raise ImportInputError(name, line, kind, "no beam count")
        try:
            n = int(tok[1])
        except ValueError:
            raise ImportInputError(name, line, f"{kind} n", f"'{tok[1]}' is not a count") from None
        if n < 2:
            raise ImportInputError(name, line, f"{kind} n", f"{n} beams, need at least 2")
        need = 2 + n + 7
        if len(tok) < need:
            raise ImportInputError(
                name, line, kind, f"{len(tok)} fields, {n} beams need {need} (ranges, 6 pose, ts)"
            )
        r = np.array(_floats(tok[2 : 2 + n], name, line, f"{kind} ranges"), dtype=np.float64)
        x, y, th = _floats(tok[2 + n : 5 + n], name, line, f"{kind} x y theta")
        (ts,) = _floats(tok[8 + n : 9 + n], name, line, f"{kind} timestamp")
        _finite([x, y, th, ts], name, line, kind)
        _clean(r, opts.max_range_m, log)
        return LaserLine(
            line, rear, ts, r, Pose2(x, y, wrap_angle(th)), k, kind,
            line_odom=_line_odom(tok[5 + n : 8 + n], name, line, kind, opts), truepos_index=kt,
        )
    # RAWLASERk / ROBOTLASERk: 7 scanner fields, n, ranges, n_rem, remissions, …
    _need(tok, 9, name, line, kind, "7 scanner fields and the beam count")
    head = _floats(tok[1:8], name, line, f"{kind} laser_type … remission_mode")
    _finite(head, name, line, f"{kind} laser_type … remission_mode")
    start, fov, res, max_r = head[1], head[2], head[3], head[4]
    if not res > 0.0:
        raise ImportInputError(name, line, f"{kind} angular_res", f"{res}, need > 0")
    n = _count(tok, 8, name, line, f"{kind} num_readings", 1)
    i = 9 + n
    _need(tok, i + 1, name, line, kind, f"{n} ranges and the remission count")
    if (n - 1) * res > 2.0 * math.pi * (1.0 + 1e-6):
        raise ImportInputError(
            name, line, f"{kind} angular_res",
            f"{n} beams {res} rad apart span {math.degrees((n - 1) * res):.1f}° > 360°",
        )
    r = np.array(_floats(tok[9:i], name, line, f"{kind} ranges"), dtype=np.float64)
    m = _count(tok, i, name, line, f"{kind} num_remissions", 0)
    i += 1 + m
    pose: Pose2 | None = None
    mount: Pose2 | None = None
    if kind.startswith("ROBOTLASER"):
        _need(tok, i + 12, name, line, kind, f"{n} ranges, {m} remissions, 2 poses, 5 fields, ts")
        lp = _floats(tok[i : i + 3], name, line, f"{kind} laser_x laser_y laser_theta")
        rp = _floats(tok[i + 3 : i + 6], name, line, f"{kind} robot_x robot_y robot_theta")
        _finite(lp + rp, name, line, f"{kind} poses")
        pose = Pose2(rp[0], rp[1], wrap_angle(rp[2]))
        rel = pose.inverse().compose(Pose2(lp[0], lp[1], wrap_angle(lp[2])))
        mount = Pose2(
            rel.x if abs(rel.x) >= _MOUNT_EPS_M else 0.0,
            rel.y if abs(rel.y) >= _MOUNT_EPS_M else 0.0,
            rel.theta if abs(rel.theta) >= _MOUNT_EPS_RAD else 0.0,
        )
        i += 11
    else:
        _need(tok, i + 1, name, line, kind, f"{n} ranges, {m} remissions, ts")
    (ts,) = _floats(tok[i : i + 1], name, line, f"{kind} timestamp")
    _finite([ts], name, line, f"{kind} timestamp")
    top = min(opts.max_range_m, max_r) if max_r > 0.0 else opts.max_range_m
    _clean(r, top, log)
    del fov  # the beams' angles follow from start and res; fov is not needed
    return LaserLine(
        line, rear, ts, r, pose, k, kind, angles=(start, res), mount=mount, truepos_index=kt
    )


def _pose_at(
    times: list[float], poses: list[Pose2], t: float, k: int, window: int
) -> tuple[Pose2, float] | None:
    """The pose at time t for a line after the first k samples in the file, and how far in
    time the nearest sample used is from t."""
    m = len(times)
    if m == 0:
        return None
    if m == 1:
        return poses[0], abs(times[0] - t)
    lo = max(0, k - window)
    hi = min(m - 1, k + window)  # brackets (j, j + 1) for j in [lo, hi)
    ts = np.asarray(times[lo : hi + 1])
    j_all = np.nonzero((ts[:-1] <= t) & (t <= ts[1:]))[0]
    if j_all.shape[0] == 0 and (lo > 0 or hi < m - 1):
        # no pair around t near the line's place in the file (a log written sorted by message
        # kind, or long stretches of one kind): look through all samples
        every = np.asarray(times)
        j_every = np.nonzero((every[:-1] <= t) & (t <= every[1:]))[0]
        if j_every.shape[0]:
            lo, ts, j_all = 0, every, j_every
    if j_all.shape[0] == 0:
        j = lo + int(np.argmin(np.abs(ts - t)))
        return poses[j], abs(times[j] - t)
    j = lo + int(j_all[np.argmin(np.abs(lo + j_all - (k - 1)))])
    t0, t1 = times[j], times[j + 1]
    a, b = poses[j], poses[j + 1]
    gap = min(t - t0, t1 - t)
    if t1 <= t0:
        return b, gap
    return a.lerp(b, (t - t0) / (t1 - t0)), gap


def odom_at(log: CarmenLog, t: float, k: int, window: int) -> Pose2 | None:
    """The odometry at time t for a scan after the first k ODOM samples in the file."""
    got = _pose_at(log.odom_t, log.odom_pose, t, k, window)
    return None if got is None else got[0]


def _scan_record(rng: FloatArray, angle_min: float, inc: float) -> dict[str, Any]:
    return {
        "angle_min_rad": angle_min,
        "angle_increment_rad": inc,
        "ranges_m": [None if not math.isfinite(v) else round(float(v), 6) for v in rng],
    }


def _mount(log: CarmenLog, s: LaserLine) -> Pose2:
    """The scanner of a line in the robot frame (x, y, heading)."""
    if s.mount is not None:
        return s.mount
    if s.rear:
        return Pose2(-log.rear_offset_m, 0.0, math.pi)
    return Pose2(log.front_offset_m, log.front_side_m, log.front_angular_rad)


def _robot_frame(
    log: CarmenLog, s: LaserLine, fov_deg: float | None
) -> tuple[FloatArray, float, float]:
    """(ranges from the robot's origin, beam 0 angle, spacing) of one line."""
    mt = _mount(log, s)
    if s.angles is None:  # FLASER / RLASER: the grid from the beam count and --fov-deg
        n = s.ranges.shape[0]
        start, inc = beam_geometry(n, math.radians(old_fov_deg(n, fov_deg)), s.rear)
        if mt.theta != 0.0 and not s.rear:
            start = start + mt.theta
    else:
        start, inc = s.angles[0] + mt.theta, s.angles[1]
        start = wrap_angle(start)
    return to_origin(s.ranges, start, inc, mt.x, mt.y), start, inc


def _scanner_pose(log: CarmenLog, s: LaserLine) -> bool:
    """Whether the x y theta of an FLASER line is the scanner's pose apart from the robot's: a
    mounting other than the origin, and the log does not say it is the robot's (an ODOM line
    re-anchored on it, or the line's own odom fields equal to it)."""
    mt = _mount(log, s)
    if mt.x == 0.0 and mt.y == 0.0 and mt.theta == 0.0:
        return False
    if log.reanchors_same > 0:
        return False
    return s.pose is not None and not (s.line_odom is not None and _same(s.pose, s.line_odom))


@dataclass(frozen=True, slots=True)
class Cycle:
    """One imported cycle: the recorded-cycle record, the truth record (None: no truth) and
    how far the odometry's nearest sample was from the scan (s; None: no odometry)."""

    record: dict[str, Any]
    truth: dict[str, Any] | None
    odom_gap_s: float | None


def truth_source(log: CarmenLog, opts: CarmenOptions) -> str | None:
    """Where the truth file comes from: "truepos", "line" (the pose on each laser line), or
    None (the log has none)."""
    if opts.truth == "truepos" or (opts.truth == "auto" and log.true_t):
        return "truepos" if log.true_t else None
    return "line" if all(s.pose is not None for s in log.scans) else None


def cycles(log: CarmenLog, opts: CarmenOptions) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(recorded-cycle record, truth record) per scan (the FLASER pose as truth; see
    :func:`import_cycles` for the general case)."""
    for c in import_cycles(log, opts):
        assert c.truth is not None
        yield c.record, c.truth


def import_cycles(log: CarmenLog, opts: CarmenOptions) -> Iterator[Cycle]:
    """One :class:`Cycle` per scan; a rear scan within ``merge_rear_s`` of a front scan on the
    continuing beam grid (same spacing, together at most 360°) joins it as one scan."""
    fov = opts.fov_deg
    truth_from = truth_source(log, opts)
    scans = log.scans
    seq = 0
    i = 0
    while i < len(scans):
        s = scans[i]
        rng, start, inc = _robot_frame(log, s, fov)
        used = 1
        nxt = scans[i + 1] if i + 1 < len(scans) else None
        if nxt is not None and nxt.rear != s.rear and abs(nxt.t - s.t) <= opts.merge_rear_s:
            front, rear = (s, nxt) if not s.rear else (nxt, s)
            fr, f0, finc = _robot_frame(log, front, fov)
            rr, r0, rinc = _robot_frame(log, rear, fov)
            nf, nr = fr.shape[0], rr.shape[0]
            if (
                math.isclose(finc, rinc)
                and (nf + nr) * finc <= 2.0 * math.pi * (1.0 + 1e-9)
                and abs(wrap_angle(f0 + nf * finc - r0)) < 1e-6
            ):
                rng = np.concatenate([fr, rr])
                start, inc, s, used = f0, finc, front, 2
        rec: dict[str, Any] = {"seq": seq, "t": s.t}
        gap: float | None = None
        if opts.odom == "laser":
            odom = s.line_odom if s.line_odom is not None else s.pose
            gap = None if odom is None else 0.0
        else:
            got = _pose_at(log.odom_t, log.odom_pose, s.t, s.odom_index, opts.window)
            odom, gap = (None, None) if got is None else got
        if odom is not None:
            rec["odom"] = {"x_m": odom.x, "y_m": odom.y, "theta_rad": odom.theta}
        rec["echoes"] = []
        rec["laser"] = _scan_record(rng, start, inc)
        truth: dict[str, Any] | None = None
        tp: Pose2 | None = None
        if truth_from == "line":
            tp = s.pose
            if tp is not None and s.kind == "FLASER" and _scanner_pose(log, s):
                # x y theta of an FLASER line is the scanner's pose (CARMEN): the robot's is
                # that pose moved back by the mounting
                tp = tp.compose(_mount(log, s).inverse())
        elif truth_from == "truepos":
            got_t = _pose_at(log.true_t, log.true_pose, s.t, s.truepos_index, opts.window)
            tp = None if got_t is None else got_t[0]
        if tp is not None:
            truth = {
                "seq": seq,
                "t": s.t,
                "x_m": tp.x,
                "y_m": tp.y,
                "theta_rad": tp.theta,
                "line": s.line,
            }
        yield Cycle(rec, truth, gap)
        seq += 1
        i += used
