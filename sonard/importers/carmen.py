"""CARMEN laser logs → recorded cycles (one per laser scan) and the corrected poses.

Lines read (CARMEN text log, docs/real-data.md):

- ``PARAM robot_frontlaser_offset X`` / ``robot_rearlaser_offset X``: the scanner's distance
  in front of (front) or behind (rear) the robot's origin, metres;
- ``ODOM x y theta tv rv accel ts host logger_ts``: wheel odometry (m, rad);
- ``FLASER n r_0 … r_{n−1} x y theta odom_x odom_y odom_theta ts host logger_ts`` and
  ``RLASER`` (same fields): n ranges in metres, beam 0 on the scanner's right, counter-clockwise
  (front scanner: −fov/2 … ; rear scanner: π − fov/2 …). With fov = 180° an even n gives
  fov/n spacing (180 → 1° from −90° to +89°), an odd n fov/(n − 1) (181 → 1°, −90° … +90°).
  ``x y theta`` is the corrected pose (the truth file); the ``odom_*`` fields are not used.

Everything else (``#``, ``SYNC``, ``NEFF``, ``TRUEPOS``, …) is counted and ignored.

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
OdomMode = Literal["chained", "logged"]

FRONT_OFFSET = "robot_frontlaser_offset"
REAR_OFFSET = "robot_rearlaser_offset"
IGNORED = ("#", "SYNC", "NEFF", "TRUEPOS", "PARAM")
_SAME_POSE = 1e-5  # m / rad: an ODOM line repeating the scan's pose re-anchors the odometry


@dataclass(frozen=True, slots=True)
class CarmenOptions:
    """How a CARMEN log is read (the ``sonard import carmen`` options)."""

    max_range_m: float = 50.0  # ranges ≥ this (50 or 81.91 in these logs) are no return
    fov_deg: float = 180.0  # field of view of one scanner
    odom: OdomMode = "chained"
    merge_rear_s: float = 0.05  # an RLASER this close to an FLASER joins it in one 360° scan
    window: int = 60  # ODOM samples searched on either side of a scan's place in the file


@dataclass(frozen=True, slots=True)
class LaserLine:
    """One FLASER or RLASER line."""

    line: int
    rear: bool
    t: float
    ranges: FloatArray  # metres, NaN = no return
    pose: Pose2  # the corrected pose on the line
    odom_index: int  # ODOM samples read before this line


@dataclass(slots=True)
class CarmenLog:
    """A parsed log: scans in file order and the (chained or logged) odometry samples."""

    scans: list[LaserLine] = field(default_factory=list)
    odom_t: list[float] = field(default_factory=list)
    odom_pose: list[Pose2] = field(default_factory=list)
    front_offset_m: float = 0.0
    rear_offset_m: float = 0.0
    reanchors: int = 0
    ignored: dict[str, int] = field(default_factory=dict)


def beam_geometry(n: int, fov_rad: float, rear: bool) -> tuple[float, float]:
    """(angle of beam 0, spacing) in the robot frame of a scanner with n beams."""
    inc = fov_rad / (n - 1 if n % 2 == 1 and n > 1 else n)
    start = -0.5 * fov_rad + (math.pi if rear else 0.0)
    return start, inc


def to_origin(ranges: FloatArray, angle_min: float, inc: float, dx: float) -> FloatArray:
    """Ranges of a scanner at (dx, 0) facing like the robot, seen from the robot's origin on
    the same beam grid: each return goes to the beam nearest its bearing from the origin (the
    nearest return wins a beam); beams that receive none are no return."""
    if dx == 0.0:
        return ranges
    a = angle_min + inc * np.arange(ranges.shape[0])
    ok = np.isfinite(ranges)
    x = dx + ranges[ok] * np.cos(a[ok])
    y = ranges[ok] * np.sin(a[ok])
    r = np.hypot(x, y)
    b = np.mod(np.arctan2(y, x) - angle_min, 2.0 * math.pi)
    k = np.rint(b / inc).astype(np.int64)
    inside = (k >= 0) & (k < ranges.shape[0])
    out = np.full(ranges.shape[0], np.inf)
    np.minimum.at(out, k[inside], r[inside])
    out[~np.isfinite(out)] = np.nan
    return out


def _floats(tok: list[str], name: str, line: int, what: str) -> list[float]:
    try:
        vals = [float(v) for v in tok]
    except ValueError as e:
        raise ImportInputError(name, line, what, f"not a number ({e})") from None
    return vals


def _finite(vals: list[float], name: str, line: int, what: str) -> None:
    if not all(math.isfinite(v) for v in vals):
        raise ImportInputError(name, line, what, "not finite")


def parse_log(
    lines: Iterable[tuple[int, str]],
    name: str,
    opts: CarmenOptions,
    bad: BadInput,
) -> CarmenLog:
    """Read a CARMEN log's lines (number, text); malformed lines go to ``bad``."""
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
                if len(tok) < 8:
                    raise ImportInputError(name, n, "ODOM", f"{len(tok) - 1} fields, need 9")
                x, y, th = _floats(tok[1:4], name, n, "ODOM x y theta")
                (ts,) = _floats(tok[7:8], name, n, "ODOM timestamp")
                _finite([x, y, th, ts], name, n, "ODOM")
                pose = Pose2(x, y, wrap_angle(th))
                if last_laser is not None and (ts == 0.0 or _same(pose, last_laser.pose)):
                    # the SLAM's re-anchoring of its odometry at the scan (module doc)
                    log.reanchors += 1
                    if opts.odom == "chained" and log.odom_pose:
                        shift = log.odom_pose[-1].compose(pose.inverse())
                    last_laser = None
                    continue
                log.odom_t.append(ts)
                log.odom_pose.append(shift.compose(pose))
                last_laser = None
            elif kind in ("FLASER", "RLASER"):
                last_laser = _laser(tok, n, name, opts, len(log.odom_t))
                log.scans.append(last_laser)
            elif kind == "PARAM" and len(tok) >= 3 and tok[1] in (FRONT_OFFSET, REAR_OFFSET):
                (v,) = _floats(tok[2:3], name, n, tok[1])
                _finite([v], name, n, tok[1])
                if tok[1] == FRONT_OFFSET:
                    log.front_offset_m = v
                else:
                    log.rear_offset_m = v
            else:
                key = kind if kind in IGNORED or kind.startswith("#") else f"{kind} (unknown)"
                key = "#" if kind.startswith("#") else key
                log.ignored[key] = log.ignored.get(key, 0) + 1
        except ImportInputError as e:
            bad.report(e)
    return log


def _same(a: Pose2, b: Pose2) -> bool:
    return (
        abs(a.x - b.x) < _SAME_POSE
        and abs(a.y - b.y) < _SAME_POSE
        and abs(wrap_angle(a.theta - b.theta)) < _SAME_POSE
    )


def _laser(tok: list[str], line: int, name: str, opts: CarmenOptions, k: int) -> LaserLine:
    kind = tok[0]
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
    r[~np.isfinite(r) | (r <= 0.0) | (r >= opts.max_range_m)] = np.nan
    return LaserLine(line, kind == "RLASER", ts, r, Pose2(x, y, wrap_angle(th)), k)


def odom_at(log: CarmenLog, t: float, k: int, window: int) -> Pose2 | None:
    """The odometry at time t for a scan after the first k ODOM samples in the file."""
    m = len(log.odom_t)
    if m == 0:
        return None
    if m == 1:
        return log.odom_pose[0]
    lo = max(0, k - window)
    hi = min(m - 1, k + window)  # brackets (j, j + 1) for j in [lo, hi)
    ts = np.asarray(log.odom_t[lo : hi + 1])
    j_all = np.nonzero((ts[:-1] <= t) & (t <= ts[1:]))[0]
    if j_all.shape[0] == 0:
        j = lo + int(np.argmin(np.abs(ts - t)))
        return log.odom_pose[j]
    j = lo + int(j_all[np.argmin(np.abs(lo + j_all - (k - 1)))])
    t0, t1 = log.odom_t[j], log.odom_t[j + 1]
    a, b = log.odom_pose[j], log.odom_pose[j + 1]
    if t1 <= t0:
        return b
    f = (t - t0) / (t1 - t0)
    return Pose2(
        a.x + f * (b.x - a.x),
        a.y + f * (b.y - a.y),
        wrap_angle(a.theta + f * wrap_angle(b.theta - a.theta)),
    )


def _scan_record(rng: FloatArray, angle_min: float, inc: float) -> dict[str, Any]:
    return {
        "angle_min_rad": angle_min,
        "angle_increment_rad": inc,
        "ranges_m": [None if not math.isfinite(v) else round(float(v), 6) for v in rng],
    }


def cycles(log: CarmenLog, opts: CarmenOptions) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(recorded-cycle record, truth record) per scan; a rear scan within ``merge_rear_s`` of a
    front scan with the same beams (fov 180°) joins it as one 360° scan."""
    fov = math.radians(opts.fov_deg)
    scans = log.scans
    seq = 0
    i = 0
    while i < len(scans):
        s = scans[i]
        start, inc = beam_geometry(s.ranges.shape[0], fov, s.rear)
        rng = to_origin(s.ranges, start, inc, -log.rear_offset_m if s.rear else log.front_offset_m)
        used = 1
        nxt = scans[i + 1] if i + 1 < len(scans) else None
        if (
            nxt is not None
            and nxt.rear != s.rear
            and abs(nxt.t - s.t) <= opts.merge_rear_s
            and nxt.ranges.shape[0] == s.ranges.shape[0]
            and math.isclose(inc * s.ranges.shape[0], math.pi)
        ):
            front, rear = (s, nxt) if not s.rear else (nxt, s)
            f0, _ = beam_geometry(front.ranges.shape[0], fov, False)
            r0, _ = beam_geometry(rear.ranges.shape[0], fov, True)
            rng = np.concatenate(
                [
                    to_origin(front.ranges, f0, inc, log.front_offset_m),
                    to_origin(rear.ranges, r0, inc, -log.rear_offset_m),
                ]
            )
            start, s, used = f0, front, 2
        rec: dict[str, Any] = {"seq": seq, "t": s.t}
        odom = odom_at(log, s.t, s.odom_index, opts.window)
        if odom is not None:
            rec["odom"] = {"x_m": odom.x, "y_m": odom.y, "theta_rad": odom.theta}
        rec["echoes"] = []
        rec["laser"] = _scan_record(rng, start, inc)
        truth = {
            "seq": seq,
            "t": s.t,
            "x_m": s.pose.x,
            "y_m": s.pose.y,
            "theta_rad": s.pose.theta,
            "line": s.line,
        }
        yield rec, truth
        seq += 1
        i += used
