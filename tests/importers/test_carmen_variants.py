"""``sonard import carmen`` on the message kinds and the damage found in CARMEN logs in the wild
(synthetic logs written here, field layouts as in the CARMEN logger's header): ROBOTLASER1/2,
RAWLASER1/2, TRUEPOS, mounting PARAMs, odd beam counts and fields of view, bad ranges, CRLF,
comments, gzip, truncated and garbage lines, missing or sparse odometry, timestamps going back.
Every failure is one line naming the file, the line and what is wrong (exit 2)."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import CONFIG_DIR
from tests.conftest import jsonl_records as records
from tests.conftest import run_sonard as sonard


def _f(v: float) -> str:
    return repr(float(v))


def robotlaser(
    ranges: list[float], robot: tuple, ts: float, *, start: float = -math.pi / 2,
    res: float = math.radians(1.0), max_range: float = 80.0, mount: tuple = (0.0, 0.0, 0.0),
    kind: str = "ROBOTLASER1", remissions: int = 0,
) -> str:
    c, s = math.cos(robot[2]), math.sin(robot[2])
    lp = (robot[0] + c * mount[0] - s * mount[1], robot[1] + s * mount[0] + c * mount[1],
          robot[2] + mount[2])
    fov = res * (len(ranges) - 1)
    return (
        f"{kind} 0 {_f(start)} {_f(fov)} {_f(res)} {_f(max_range)} 0.01 0 {len(ranges)} "
        + " ".join(_f(v) for v in ranges)
        + f" {remissions}" + " 0.5" * remissions
        + " " + " ".join(_f(v) for v in lp) + " " + " ".join(_f(v) for v in robot)
        + f" 0.1 0.0 0.5 0.3 0.0 {ts!r} host {ts!r}\n"
    )


def rawlaser(ranges: list[float], ts: float, *, start: float, res: float,
             max_range: float = 30.0, kind: str = "RAWLASER1") -> str:
    return (
        f"{kind} 0 {_f(start)} {_f(res * len(ranges))} {_f(res)} {_f(max_range)} 0.01 0 "
        f"{len(ranges)} " + " ".join(_f(v) for v in ranges) + f" 0 {ts!r} host {ts!r}\n"
    )


def flaser(ranges: list[float], pose: tuple, ts: float, odom: tuple | None = None,
           kind: str = "FLASER") -> str:
    o = pose if odom is None else odom
    return (f"{kind} {len(ranges)} " + " ".join(_f(v) for v in ranges) + " "
            + " ".join(_f(v) for v in pose) + " " + " ".join(_f(v) for v in o)
            + f" {ts!r} host {ts!r}\n")


def odom(pose: tuple, ts: float) -> str:
    return f"ODOM {pose[0]!r} {pose[1]!r} {pose[2]!r} 0.2 0.0 0.0 {ts!r} host {ts!r}\n"


def truepos(pose: tuple, ts: float) -> str:
    p = " ".join(_f(v) for v in pose)
    return f"TRUEPOS {p} {p} {ts!r} host {ts!r}\n"


def ranges_of(c: dict) -> list[float | None]:
    return c["laser"]["ranges_m"]


def run_ok(*args: str | Path) -> str:
    r = sonard("import", "carmen", *args)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    return r.stderr


def run_fails(log: Path, *extra: str | Path) -> str:
    """The import fails with one line on stderr naming the file; returns that line."""
    out = log.parent / "fail.jsonl"
    r = sonard("import", "carmen", log, "--out", out, *extra)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert str(log) in lines[0]
    assert not out.exists()
    return lines[0]


def test_robotlaser1_361_beams_bad_ranges_crlf_comments(tmp_path: Path) -> None:
    """361 beams 0.5° apart from −90°: angles from the line, ranges ≥ the line's max_range,
    NaN, inf and negative values are no return; the robot pose is the truth; ODOM interpolated;
    CRLF, comments, blank lines and trailing blanks change nothing; gzip reads the same."""
    r0 = [2.0 + 0.001 * k for k in range(361)]
    r0[0], r0[1], r0[2], r0[3], r0[4] = 30.0, math.nan, math.inf, -1.0, 35.0
    text = (
        "# CARMEN Logfile\n"
        "# message formats defined: PARAM SYNC ODOM RAWLASER1 ROBOTLASER1\n"
        "\n"
        "PARAM robot_frontlaser_offset 0.0 nohost 0   \n"
        + odom((0.0, 0.0, 0.0), 10.0)
        + odom((1.0, 0.5, 0.2), 11.0)
        + robotlaser(r0, (7.0, 8.0, 1.0), 10.25, res=math.radians(0.5), max_range=30.0,
                     remissions=361)
        + "SYNC tag\n"
        + odom((2.0, 1.0, 0.4), 12.0)
        + robotlaser([3.0] * 361, (7.5, 8.0, 1.1), 11.5, res=math.radians(0.5))
    )
    log = tmp_path / "r.log"
    log.write_bytes(text.replace("\n", "  \r\n").encode())
    out, truth = tmp_path / "c.jsonl", tmp_path / "t.jsonl"
    err = run_ok(log, "--out", out, "--truth", truth)
    assert "ROBOTLASER1" in err
    assert "no return: 2 NaN/inf ranges, 1 ranges ≤ 0" in err
    c, t = records(out), records(truth)
    assert len(c) == len(t) == 2
    las = c[0]["laser"]
    assert las["angle_min_rad"] == pytest.approx(-math.pi / 2)
    assert las["angle_increment_rad"] == pytest.approx(math.radians(0.5))
    assert ranges_of(c[0])[:5] == [None] * 5
    assert ranges_of(c[0])[5:] == pytest.approx(r0[5:])
    assert len(ranges_of(c[0])) == 361
    assert (t[0]["x_m"], t[0]["y_m"], t[0]["theta_rad"]) == pytest.approx((7.0, 8.0, 1.0))
    assert t[0]["line"] == 7
    o = c[0]["odom"]
    assert (o["x_m"], o["y_m"], o["theta_rad"]) == pytest.approx((0.25, 0.125, 0.05))
    o = c[1]["odom"]
    assert (o["x_m"], o["y_m"], o["theta_rad"]) == pytest.approx((1.5, 0.75, 0.3))
    assert c[0]["t"] == 10.25
    assert c[1]["t"] == 11.5
    gz = tmp_path / "r.log.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    out2, truth2 = tmp_path / "c2.jsonl", tmp_path / "t2.jsonl"
    run_ok(gz, "--out", out2, "--truth", truth2)
    assert records(out2) == c
    assert records(truth2) == t


def test_robotlaser_mounting_from_the_laser_pose(tmp_path: Path) -> None:
    """A scanner 0.3 m ahead and 0.1 m left of the origin, turned 10°, sees a wall at x = 2
    (robot frame): every return of the imported scan lies on x = 2 seen from the origin."""
    mount = (0.3, 0.1, math.radians(10.0))
    a = -math.pi / 2 + np.radians(np.arange(181))  # scanner frame
    ha = a + mount[2]  # heading of each beam in the robot frame
    with np.errstate(divide="ignore"):
        rr = np.where(np.cos(ha) > 0.3, (2.0 - mount[0]) / np.cos(ha), 90.0)
    log = tmp_path / "m.log"
    log.write_text(
        odom((0.0, 0.0, 0.0), 1.0)
        + robotlaser(list(rr), (4.0, -1.0, 2.0), 1.0, mount=mount)
    )
    out = tmp_path / "c.jsonl"
    run_ok(log, "--out", out, "--quiet")
    las = records(out)[0]["laser"]
    r = np.array([np.nan if v is None else v for v in las["ranges_m"]])
    b = las["angle_min_rad"] + las["angle_increment_rad"] * np.arange(r.shape[0])
    ok = np.isfinite(r)
    assert ok.sum() > 100
    # each return keeps its range from the origin and goes to the nearest beam: its x is off
    # by at most the half-beam turn of the bearing
    half = 0.5 * las["angle_increment_rad"]
    slack = r[ok] * (np.abs(np.sin(b[ok])) * half + 0.5 * half**2) + 1e-6
    assert np.all(np.abs(r[ok] * np.cos(b[ok]) - 2.0) <= slack)
    k = int(np.argmin(np.abs(b)))  # the beam straight ahead of the origin
    assert r[k] == pytest.approx(2.0 / math.cos(b[k]), abs=0.02)
    assert las["angle_min_rad"] == pytest.approx(-math.pi / 2 + mount[2])


def test_rawlaser_270_deg_quarter_degree_param_mounting_and_truepos(tmp_path: Path) -> None:
    """RAWLASER1 has no pose: 1081 beams 0.25° apart over 270°, the mounting's heading from
    PARAM robot_frontlaser_angular_offset; TRUEPOS (interpolated) is the truth; without TRUEPOS
    --truth fails clearly, and plain import works."""
    n = 1081
    res = math.radians(0.25)
    rr = [1.5] * n
    rr[-1] = 30.0  # = max_range: no return
    body = (
        "PARAM robot_frontlaser_angular_offset 0.1 nohost 0\n"
        + odom((0.0, 0.0, 0.0), 0.0)
        + truepos((1.0, 1.0, 0.0), 0.0)
        + odom((1.0, 0.0, 0.0), 1.0)
        + truepos((2.0, 1.0, 0.0), 1.0)
        + rawlaser(rr, 0.5, start=-3 * math.pi / 4, res=res)
    )
    log = tmp_path / "raw.log"
    log.write_text(body)
    out, truth = tmp_path / "c.jsonl", tmp_path / "t.jsonl"
    err = run_ok(log, "--out", out, "--truth", truth)
    assert "truth (TRUEPOS)" in err
    c, t = records(out), records(truth)
    las = c[0]["laser"]
    assert las["angle_min_rad"] == pytest.approx(-3 * math.pi / 4 + 0.1)
    assert las["angle_increment_rad"] == pytest.approx(res)
    assert ranges_of(c[0])[:-1] == [1.5] * (n - 1)
    assert ranges_of(c[0])[-1] is None
    assert c[0]["odom"]["x_m"] == pytest.approx(0.5)
    assert (t[0]["x_m"], t[0]["y_m"]) == pytest.approx((1.5, 1.0))
    log2 = tmp_path / "raw2.log"
    log2.write_text("\n".join(ln for ln in body.splitlines() if not ln.startswith("TRUEPOS")))
    msg = run_fails(log2, "--truth", tmp_path / "t2.jsonl")
    assert "--truth: this log has no ground truth" in msg
    run_ok(log2, "--out", tmp_path / "c2.jsonl", "--quiet")


def test_rear_rawlaser_faces_back_and_joins_the_front_scan(tmp_path: Path) -> None:
    res = math.radians(1.0)
    log = tmp_path / "fr.log"
    log.write_text(
        odom((0.0, 0.0, 0.0), 1.0)
        + rawlaser([1.0] * 180, 1.0, start=-math.pi / 2, res=res)
        + rawlaser([2.0] * 180, 1.01, start=-math.pi / 2, res=res, kind="RAWLASER2")
        + rawlaser([3.0] * 180, 2.0, start=-math.pi / 2, res=res, kind="RAWLASER2")
        + "PARAM robot_rearlaser_angular_offset 3.14159 nohost 0\n"
    )
    out = tmp_path / "c.jsonl"
    err = run_ok(log, "--out", out)
    assert "PARAM robot_rearlaser_angular_offset 3.14159 (not applied" in err
    c = records(out)
    assert len(c) == 2
    assert len(ranges_of(c[0])) == 360
    assert ranges_of(c[0])[:180] == [1.0] * 180
    assert ranges_of(c[0])[180:] == [2.0] * 180
    assert c[0]["laser"]["angle_min_rad"] == pytest.approx(-math.pi / 2)
    assert c[1]["laser"]["angle_min_rad"] == pytest.approx(math.pi / 2)  # rear alone


def test_one_message_kind_per_scanner(tmp_path: Path) -> None:
    """A log with ROBOTLASER1, RAWLASER1 and FLASER for the same readings gives one cycle per
    reading (from ROBOTLASER1), the others counted as duplicates; unknown kinds and RAWLASER3
    are counted and ignored."""
    body = odom((0.0, 0.0, 0.0), 0.0) + odom((1.0, 0.0, 0.0), 10.0)
    for k in range(3):
        ts = 1.0 + k
        body += rawlaser([1.0] * 180, ts, start=-math.pi / 2, res=math.radians(1.0))
        body += robotlaser([2.0] * 180, (k, 0.0, 0.0), ts)
        body += flaser([3.0] * 180, (k, 0.0, 0.0), ts)
        body += rawlaser([4.0] * 180, ts, start=0.0, res=0.01, kind="RAWLASER3")
        body += f"GPSNMEA whatever {ts} host {ts}\n"
    log = tmp_path / "dup.log"
    log.write_text(body)
    out = tmp_path / "c.jsonl"
    err = run_ok(log, "--out", out)
    c = records(out)
    assert len(c) == 3
    assert all(ranges_of(x) == [2.0] * 180 for x in c)
    assert "RAWLASER1 (same scanner as a preferred kind) 3" in err
    assert "FLASER (same scanner as a preferred kind) 3" in err
    assert "RAWLASER3 (no mounting known, not imported) 3" in err
    assert "GPSNMEA (unknown) 3" in err


def test_flaser_181_and_fov_option(tmp_path: Path) -> None:
    log = tmp_path / "f.log"
    log.write_text(
        odom((0.0, 0.0, 0.0), 0.0)
        + flaser([1.0] * 181, (0.0, 0.0, 0.0), 0.5)
        + flaser([1.0] * 100, (0.0, 0.0, 0.0), 0.6)
    )
    out = tmp_path / "c.jsonl"
    run_ok(log, "--out", out, "--quiet", "--fov-deg", "100")
    c = records(out)
    assert c[0]["laser"]["angle_min_rad"] == pytest.approx(math.radians(-50.0))
    assert c[0]["laser"]["angle_increment_rad"] == pytest.approx(math.radians(100.0 / 180))
    assert c[1]["laser"]["angle_increment_rad"] == pytest.approx(math.radians(1.0))


def test_no_odom_lines_said_clearly_and_odom_from_laser_lines(tmp_path: Path) -> None:
    log = tmp_path / "noodom.log"
    log.write_text(
        flaser([1.0] * 180, (5.0, 5.0, 0.0), 1.0, odom=(0.0, 0.0, 0.0))
        + flaser([1.0] * 180, (6.0, 5.0, 0.0), 2.0, odom=(0.9, 0.1, 0.05))
    )
    out = tmp_path / "c.jsonl"
    err = run_ok(log, "--out", out)
    assert "no ODOM line: the cycles carry no odometry" in err
    assert all("odom" not in c for c in records(out))
    run_ok(log, "--out", out, "--odom", "laser", "--quiet")
    o = [c["odom"] for c in records(out)]
    assert (o[1]["x_m"], o[1]["y_m"], o[1]["theta_rad"]) == pytest.approx((0.9, 0.1, 0.05))
    bad = tmp_path / "badodom.log"  # garbage odom fields matter only when they are used
    bad.write_text(odom((0.0, 0.0, 0.0), 0.0) + flaser([1.0] * 180, (0, 0, 0), 1.0,
                                                       odom=(math.nan, 0.0, 0.0)))
    run_ok(bad, "--out", out, "--quiet")
    assert f"{bad}:2: FLASER odom_x odom_y odom_theta: not finite" in run_fails(
        bad, "--odom", "laser")
    raw = tmp_path / "raw.log"
    raw.write_text(rawlaser([1.0] * 10, 1.0, start=0.0, res=0.01))
    assert "the laser lines carry no pose" in run_fails(raw, "--odom", "laser")


def test_sparse_odom_and_odom_only_before_first_scan(tmp_path: Path) -> None:
    log = tmp_path / "sparse.log"
    log.write_text(
        odom((0.0, 0.0, 0.0), 0.0)
        + odom((0.1, 0.0, 0.0), 0.1)
        + flaser([1.0] * 180, (0.0, 0.0, 0.0), 0.05)
        + flaser([1.0] * 180, (0.0, 0.0, 0.0), 7.0)  # 6.9 s after the last ODOM
    )
    out = tmp_path / "c.jsonl"
    err = run_ok(log, "--out", out)
    assert "1 scans have no ODOM sample within 1 s (up to 6.9 s away)" in err
    c = records(out)
    assert c[1]["odom"]["x_m"] == pytest.approx(0.1)  # held, and said so


def test_timestamps_going_back_are_repaired_and_reported(tmp_path: Path) -> None:
    log = tmp_path / "back.log"
    log.write_text(
        odom((0.0, 0.0, 0.0), 0.0) + odom((0.0, 0.0, 0.0), 5.0) + odom((0.0, 0.0, 0.0), 4.0)
        + flaser([1.0] * 180, (0.0, 0.0, 0.0), 2.0)
        + flaser([1.0] * 180, (0.0, 0.0, 0.0), 1.5)
    )
    out, truth = tmp_path / "c.jsonl", tmp_path / "t.jsonl"
    err = run_ok(log, "--out", out, "--truth", truth)
    assert "1 scan timestamps not after the previous one (up to 0.500 s back)" in err
    assert "1 ODOM timestamps earlier than the one before" in err
    assert [c["t"] for c in records(out)] == [2.0, 2.001] == [t["t"] for t in records(truth)]


def test_truncated_last_line_is_dropped_with_a_warning(tmp_path: Path) -> None:
    full = flaser([1.0] * 180, (0.0, 0.0, 0.0), 1.0)
    log = tmp_path / "cut.log"
    log.write_text(odom((0.0, 0.0, 0.0), 1.0) + full + full[: len(full) // 2])
    out = tmp_path / "c.jsonl"
    err = run_ok(log, "--out", out)
    assert f"dropped the unterminated last line (truncated log): {log}:3: FLASER" in err
    assert len(records(out)) == 1
    # the same line cut in the middle of the file is an error
    log.write_text(odom((0.0, 0.0, 0.0), 1.0) + full[: len(full) // 2] + "\n" + full)
    assert f"{log}:2: FLASER" in run_fails(log)


@pytest.mark.parametrize(
    ("line", "expect"),
    [
        ("ROBOTLASER1 0 -1.57 3.14 0.0174 80 0.01 0 2.5 1 1 0 0 0 0 0 0 0 0 0 0 0 0 1 h 1",
         "ROBOTLASER1 num_readings: '2.5' is not a count"),
        ("ROBOTLASER1 0 -1.57 3.14 0 80 0.01 0 2 1 1 0 0 0 0 0 0 0 0 0 0 0 0 1 h 1",
         "ROBOTLASER1 angular_res: 0.0, need > 0"),
        ("ROBOTLASER1 0 -1.57 3.14 0.0174 80 0.01 0 3 1 1 1",
         "ROBOTLASER1: 11 fields, need 12"),
        ("ROBOTLASER1 0 -1.57 3.14 0.0174 80 0.01 0 2 1 x 0 0 0 0 0 0 0 0 0 0 0 0 1 h 1",
         "ROBOTLASER1 ranges: not a number"),
        ("ROBOTLASER1 0 -1.57 3.14 0.0174 80 0.01 0 2 1 1 0 0 0 nan 0 0 0 0 0 0 0 0 1 h 1",
         "ROBOTLASER1 poses: not finite"),
        ("RAWLASER1 0 -1.57 3.14 0.1 80 0.01 0 100 " + "1 " * 100 + "0 1 h 1",
         "RAWLASER1 angular_res: 100 beams 0.1 rad apart span 567.2° > 360°"),
        ("RAWLASER1 0 -1.57 3.14 0.01 80 0.01 0 -3 1 h 1",
         "RAWLASER1 num_readings: -3, need 1"),
        ("RAWLASER1 0 -1.57 3.14 0.01 80 0.01 0 2 1 1 5 1 1 h 1",
         "RAWLASER1: 15 fields, need 17"),
        ("RAWLASER1 0 -1.57 3.14 0.01 80", "RAWLASER1: 5 fields, need 8"),
        ("FLASER 3 1 2", "FLASER: 4 fields, 3 beams need 12"),
        ("FLASER 2 1 1 0 0 inf 0 0 0 1 h 1", "FLASER: not finite"),
        ("TRUEPOS 1 2 x 0 0 0 1 h 1", "TRUEPOS true_x true_y true_theta: not a number"),
        ("PARAM robot_frontlaser_offset abc nohost 0", "robot_frontlaser_offset: not a number"),
    ],
)
def test_garbage_lines_fail_with_file_line_and_field(tmp_path: Path, line: str,
                                                     expect: str) -> None:
    log = tmp_path / "g.log"
    log.write_text(odom((0.0, 0.0, 0.0), 0.0) + line + "\n" + flaser([1.0] * 180, (0, 0, 0), 1))
    msg = run_fails(log)
    assert f"{log}:2: {expect}" in msg
    r = sonard("import", "carmen", log, "--out", tmp_path / "c.jsonl", "--skip-bad")
    assert r.returncode == 0, r.stderr
    assert "1 bad lines skipped" in r.stderr


def test_files_with_no_scans_or_unreadable(tmp_path: Path) -> None:
    empty = tmp_path / "empty.log"
    empty.write_text("")
    assert "no laser line" in run_fails(empty)
    only = tmp_path / "only.log"
    only.write_text("# c\n" + odom((0.0, 0.0, 0.0), 0.0))
    assert "no laser line (FLASER, RLASER, ROBOTLASER1/2, RAWLASER1/2); found: # 1" in \
        run_fails(only)
    binary = tmp_path / "bin.log"
    binary.write_bytes(odom((0.0, 0.0, 0.0), 0.0).encode() + b"\xff\xfe\x00garbage\n")
    assert "unreadable" in run_fails(binary)
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(gzip.compress((odom((0.0, 0.0, 0.0), 0.0) * 200).encode())[:-30])
    assert "unreadable" in run_fails(cut)
    bom = tmp_path / "bom.log"
    bom.write_bytes(b"\xef\xbb\xbf" + flaser([1.0] * 180, (0, 0, 0), 1).encode())
    run_ok(bom, "--out", tmp_path / "b.jsonl", "--quiet")


def test_replay_of_a_robotlaser_import(tmp_path: Path) -> None:
    """An imported ROBOTLASER1 log (a square room, 361 beams at 0.5°) replays with the laser
    config: lines are found in every cycle."""
    a = -math.pi / 2 + np.radians(0.5) * np.arange(361)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 1e-9, 3.0 / c, np.inf)
        ty = np.where(np.abs(s) > 1e-9, 2.0 / np.abs(s), np.inf)
    rr = list(np.minimum(tx, ty))
    body = ""
    for k in range(4):
        body += odom((0.0, 0.0, 0.0), float(k)) + robotlaser(rr, (0.0, 0.0, 0.0), k + 0.5)
    log = tmp_path / "room.log"
    log.write_text(body)
    out, res = tmp_path / "c.jsonl", tmp_path / "r.jsonl"
    run_ok(log, "--out", out, "--quiet")
    r = sonard("replay", out, "--config", CONFIG_DIR / "carmen.toml", "--out", res)
    assert r.returncode == 0, r.stderr
    recs = records(res)
    assert len(recs) == 4
    assert all(len(rec["lines"]) >= 2 for rec in recs)


def test_poses_that_are_odometry_are_flagged(tmp_path: Path) -> None:
    """A raw log (the laser lines' pose is the odometry, no re-anchoring): --truth warns that
    the truth file would be odometry."""
    body = ""
    for k in range(5):
        p = (0.1 * k, 0.0, 0.0)
        body += odom(p, float(k)) + flaser([1.0] * 180, p, float(k) + 0.001)
    log = tmp_path / "raw.log"
    log.write_text(body)
    err = run_ok(log, "--out", tmp_path / "c.jsonl", "--truth", tmp_path / "t.jsonl")
    assert "warning: the poses on the laser lines follow the ODOM odometry" in err


@pytest.mark.parametrize("kind", ["ROBOTLASER1", "RAWLASER1"])
def test_real_log_in_the_new_message_formats(real_data: Path, tmp_path: Path,
                                             kind: str) -> None:
    """The ACES log rewritten as ROBOTLASER1 lines (or RAWLASER1 + TRUEPOS lines), with CRLF
    line ends, imports to the same cycles as the FLASER original, and the same truth."""
    res = repr(math.pi / 180)
    conv = tmp_path / f"aces-{kind}.log"
    with gzip.open(real_data / "aces-corrected.log.gz", "rt") as f, open(
        conv, "w", newline=""
    ) as o:
        for ln in f:
            t = ln.split()
            if not t or t[0] != "FLASER":
                o.write(ln.rstrip("\n") + "\r\n")
                continue
            n = int(t[1])
            r, pose, rest = t[2 : 2 + n], " ".join(t[2 + n : 5 + n]), " ".join(t[8 + n :])
            head = f"0 {-math.pi / 2!r} {math.pi!r} {res} 81.9 0.01 0 {n} " + " ".join(r)
            if kind == "ROBOTLASER1":
                o.write(f"ROBOTLASER1 {head} 0 {pose} {pose} 0 0 0.5 0.3 0 {rest}\r\n")
            else:
                o.write(f"RAWLASER1 {head} 0 {rest}\r\nTRUEPOS {pose} {pose} {rest}\r\n")
    out0, tru0 = tmp_path / "c0.jsonl", tmp_path / "t0.jsonl"
    run_ok(real_data / "aces-corrected.log.gz", "--out", out0, "--truth", tru0, "--quiet")
    out1, tru1 = tmp_path / "c1.jsonl", tmp_path / "t1.jsonl"
    run_ok(conv, "--out", out1, "--truth", tru1, "--quiet")
    assert records(out1) == records(out0)
    t0, t1 = records(tru0), records(tru1)
    assert len(t0) == len(t1) == 440
    for a, b in zip(t0, t1, strict=True):
        assert a["t"] == b["t"]
        assert (a["x_m"], a["y_m"], a["theta_rad"]) == pytest.approx(
            (b["x_m"], b["y_m"], b["theta_rad"]), abs=1e-12
        )


@pytest.mark.parametrize(("n", "fov", "inc"), [(401, 100.0, 0.25), (201, 100.0, 0.5),
                                               (101, 100.0, 1.0), (361, 180.0, 0.5),
                                               (180, 180.0, 1.0)])
def test_flaser_field_of_view_from_the_beam_count(tmp_path: Path, n: int, fov: float,
                                                  inc: float) -> None:
    """Without --fov-deg, the beam counts of a SICK LMS's 100° modes are read as 100°."""
    log = tmp_path / "f.log"
    log.write_text(odom((0.0, 0.0, 0.0), 0.0) + flaser([1.0] * n, (0.0, 0.0, 0.0), 0.5))
    out = tmp_path / "c.jsonl"
    run_ok(log, "--out", out, "--quiet")
    las = records(out)[0]["laser"]
    assert las["angle_min_rad"] == pytest.approx(math.radians(-fov / 2))
    assert las["angle_increment_rad"] == pytest.approx(math.radians(inc))


def test_flaser_pose_is_the_scanners_and_truth_is_the_robots(tmp_path: Path) -> None:
    """With the scanner 0.4 m in front, an FLASER's x y theta is the scanner's pose: the
    truth is the robot's pose 0.4 m behind it along its heading."""
    th = 0.5
    laser_pose = (3.0 + 0.4 * math.cos(th), 1.0 + 0.4 * math.sin(th), th)
    log = tmp_path / "o.log"
    log.write_text(
        "PARAM robot_frontlaser_offset 0.4 nohost 0\n"
        + odom((0.0, 0.0, 0.0), 0.0)
        + flaser([1.0] * 180, laser_pose, 0.5, odom=(3.0, 1.0, th))
    )
    truth = tmp_path / "t.jsonl"
    run_ok(log, "--out", tmp_path / "c.jsonl", "--truth", truth, "--quiet")
    t = records(truth)[0]
    assert (t["x_m"], t["y_m"], t["theta_rad"]) == pytest.approx((3.0, 1.0, th))
    # a log whose line pose is repeated by its odom fields wrote the robot's pose there
    log.write_text(
        "PARAM robot_frontlaser_offset 0.4 nohost 0\n"
        + odom((0.0, 0.0, 0.0), 0.0)
        + flaser([1.0] * 180, (3.0, 1.0, th), 0.5)
    )
    run_ok(log, "--out", tmp_path / "c.jsonl", "--truth", truth, "--quiet")
    t = records(truth)[0]
    assert (t["x_m"], t["y_m"], t["theta_rad"]) == pytest.approx((3.0, 1.0, th))


def test_log_sorted_by_message_kind(tmp_path: Path) -> None:
    """All ODOM lines first, then all laser lines (a log written sorted by kind): each scan
    still gets the odometry of its time."""
    body = "".join(odom((0.1 * k, 0.0, 0.0), float(k)) for k in range(300))
    body += "".join(flaser([1.0] * 180, (0.0, 0.0, 0.0), k + 0.5) for k in range(0, 290, 50))
    log = tmp_path / "sorted.log"
    log.write_text(body)
    out = tmp_path / "c.jsonl"
    err = run_ok(log, "--out", out)
    assert "no ODOM sample within" not in err
    xs = [c["odom"]["x_m"] for c in records(out)]
    assert xs == pytest.approx([0.1 * (k + 0.5) for k in range(0, 290, 50)])
