"""``sonard import FORMAT …``: foreign recordings → the recorded-cycle file (docs/real-data.md).

    sonard import carmen LOG[.gz] --out CYCLES.jsonl [--truth TRUTH.jsonl]

A malformed line or message stops the import with its position (exit 2); ``--skip-bad``
counts it and carries on. The output appears only when the import succeeds.
"""

from __future__ import annotations

import argparse
import gzip
import io
import math
import os
import statistics
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from sonard.cycles.header import header_record
from sonard.importers.common import BadInput, ImportInputError, Progress, optional_writer

GZIP_MAGIC = b"\x1f\x8b"


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "import",
        help="convert a foreign recording (CARMEN log, …) to recorded cycles",
        description="Convert a recording made by another robot into the recorded-cycle file "
        "(interfaces.md section 3) that sonard replay reads.",
    )
    fmt = p.add_subparsers(dest="format", metavar="FORMAT", required=True)

    c = fmt.add_parser(
        "carmen",
        help="CARMEN laser log (FLASER/RLASER, ROBOTLASER1/2, RAWLASER1/2 + ODOM), plain or gzip",
        description="One cycle per laser scan (FLASER/RLASER, ROBOTLASER1/2, RAWLASER1/2; one "
        "kind per scanner): the scan as `laser` (robot frame, mounting applied, max-range, NaN "
        "and negative values as no return), the ODOM odometry interpolated to the scan's time "
        "as `odom`; to --truth the TRUEPOS poses if the log has any, else the pose on each "
        "laser line. A malformed line stops the import with FILE:LINE (exit 2); a truncated "
        "last line is dropped with a warning (docs/real-data.md).",
    )
    c.add_argument("log", help="CARMEN log (plain text or gzip)")
    c.add_argument("--out", required=True, help="recorded cycles to write (JSON Lines)")
    c.add_argument("--truth", help="corrected poses to write (JSON Lines, one per cycle)")
    c.add_argument(
        "--max-range-m", type=float, default=50.0, help="ranges ≥ this are no return (50)"
    )
    c.add_argument(
        "--fov-deg", type=float, default=None,
        help="field of view of an FLASER/RLASER scanner (default: 100 for 100, 101, 200, 201, "
        "400, 401 beams — a SICK LMS's 100° modes — else 180)",
    )
    c.add_argument(
        "--odom",
        choices=("chained", "logged", "laser"),
        default="chained",
        help="chained: undo the SLAM's per-scan re-anchoring of the odometry (default); "
        "logged: the ODOM values as written; laser: the odom_x odom_y odom_theta of FLASER / "
        "RLASER lines (ROBOTLASER: the robot pose), for logs without ODOM lines",
    )
    c.add_argument(
        "--truth-from",
        choices=("auto", "line", "truepos"),
        default="auto",
        help="truth: TRUEPOS lines if the log has any, else the pose on each laser line "
        "(auto); line; truepos",
    )
    _common(c)
    c.set_defaults(handler=run_carmen)

    r = fmt.add_parser(
        "ranges",
        help="per-sensor range table (CSV, one row per cycle), e.g. the SCITOS G5 ring",
        description="One cycle per row: each range as a direct echo (tof = 2r/c); a range at "
        "or above [importer] no_return_m is no echo. Column order, row period: [importer] "
        "csv_columns, csv_period_s; the ring: [sensors].",
    )
    r.add_argument("table", help="CSV file: one range column per sensor, then anything")
    _common(r, config=True)
    r.set_defaults(handler=run_ranges)

    b = fmt.add_parser(
        "rosbag",
        help="ROS 1 or ROS 2 bag (also MCAP): sonar, laser, odometry topics",
        description="Sonar as sensor_msgs/PointCloud, PointCloud2 or Range, "
        "sensor_msgs/LaserScan, nav_msgs/Odometry (read with the rosbags library). Topics "
        "default to the config's [importer] keys.",
    )
    b.add_argument("bag", help="a ROS 1 .bag file or a ROS 2 bag folder / .mcap / .db3")
    b.add_argument("--sonar-topic", help="sonar topic (PointCloud, PointCloud2 or Range)")
    b.add_argument("--odom-topic", help="nav_msgs/Odometry topic")
    b.add_argument("--laser-topic", help="sensor_msgs/LaserScan topic")
    _common(b, config=True)
    b.set_defaults(handler=run_rosbag)


def _common(p: argparse.ArgumentParser, *, config: bool = False) -> None:
    if config:
        p.add_argument(
            "--config", required=True, help="TOML configuration ([sensors], [importer])"
        )
        p.add_argument("--out", required=True, help="recorded cycles to write (JSON Lines)")
    p.add_argument("--skip-bad", action="store_true", help="count bad lines and carry on")
    p.add_argument("--quiet", action="store_true", help="no progress or summary")


class _Lines:
    """Numbered lines of a plain or gzip text file; ``position`` / ``size`` for progress."""

    def __init__(self, path: str) -> None:
        self.name = path
        try:
            self.raw: IO[bytes] = open(path, "rb")  # noqa: SIM115
            self.size = os.fstat(self.raw.fileno()).st_size
            head = self.raw.read(2)
            self.raw.seek(0)
        except OSError as e:
            raise ImportInputError(path, None, "", e.strerror or str(e)) from None
        binary: IO[bytes] = (
            gzip.GzipFile(fileobj=self.raw, mode="rb")  # type: ignore[assignment]
            if head == GZIP_MAGIC
            else self.raw
        )
        # utf-8-sig: a byte-order mark is not part of the first message; CRLF line ends are
        # read as LF (universal newlines)
        self.text = io.TextIOWrapper(binary, encoding="utf-8-sig", errors="strict")
        self.count = 0

    @property
    def position(self) -> int:
        return self.raw.tell()

    def __iter__(self) -> Iterator[tuple[int, str]]:
        n = 0
        try:
            for n, text in enumerate(self.text, start=1):  # noqa: B007
                self.count = n
                yield n, text
        except (OSError, EOFError, UnicodeDecodeError) as e:
            raise ImportInputError(self.name, n + 1, "", f"unreadable: {e}") from None

    def close(self) -> None:
        self.text.close()
        self.raw.close()


def _progress_lines(lines: _Lines, prog: Progress) -> Iterator[tuple[int, str]]:
    for item in lines:
        prog.update(lines.position, f"line {item[0]}")
        yield item


def run_carmen(args: argparse.Namespace) -> int:
    from sonard.importers.carmen import (
        CarmenOptions,
        import_cycles,
        old_fov_deg,
        parse_log,
        truth_source,
    )

    if not (args.max_range_m > 0.0 and (args.fov_deg is None or 0.0 < args.fov_deg <= 360.0)):
        raise ImportInputError(args.log, None, "--max-range-m/--fov-deg", "out of range")
    opts = CarmenOptions(
        max_range_m=args.max_range_m, fov_deg=args.fov_deg, odom=args.odom, truth=args.truth_from
    )
    bad = BadInput(skip_bad=args.skip_bad)
    src = _Lines(args.log)
    prog = Progress("carmen", src.size, enabled=not args.quiet)
    try:
        log = parse_log(_progress_lines(src, prog), args.log, opts, bad)
    finally:
        prog.close()
        src.close()
    if not log.scans:
        found = ", ".join(f"{k} {v}" for k, v in sorted(log.ignored.items())) or "nothing"
        raise ImportInputError(
            args.log, None, "",
            "no laser line (FLASER, RLASER, ROBOTLASER1/2, RAWLASER1/2); found: " + found,
        )
    truth_from = truth_source(log, opts)
    if args.truth and truth_from is None:
        raise ImportInputError(
            args.log, None, "--truth",
            "this log has no ground truth (no TRUEPOS line"
            + (", and RAWLASER lines carry no pose)" if opts.truth == "auto" else ")")
            + "; import without --truth",
        )
    if args.odom != "laser" and not log.odom_t:
        odom_note = "no ODOM line: the cycles carry no odometry (--odom laser takes the pose " \
            "fields of the laser lines, if they are odometry)"
    elif args.odom == "laser" and not any(
        s.line_odom is not None or s.pose is not None for s in log.scans
    ):
        raise ImportInputError(args.log, None, "--odom laser", "the laser lines carry no pose")
    else:
        odom_note = ""
    n_odom = 0
    last_t = -float("inf")
    repaired: list[float] = []  # how far back each repaired scan's timestamp went
    far: list[float] = []  # odometry gaps over opts.odom_gap_s
    pose_vs_odom: list[float] = []  # distance of each truth pose from the cycle's odometry
    kinds = sorted({s.kind for s in log.scans})
    rear = any(s.rear for s in log.scans)
    front = any(not s.rear for s in log.scans)
    # FLASER / RLASER: the (widest) field of view their beam counts were read with
    old_fovs = {old_fov_deg(s.ranges.shape[0], args.fov_deg) for s in log.scans if s.angles is None}
    fov_deg = max(old_fovs) if old_fovs else 180.0
    laser: dict[str, Any] = {
        "scanners": [n for n, used in (("front", front), ("rear", rear)) if used],
        "fov_deg": fov_deg,
        "front_offset_m": log.front_offset_m,
        "rear_offset_m": log.rear_offset_m,
        "frame": "robot origin (offsets applied)",
    }
    if kinds not in (["FLASER"], ["RLASER"], ["FLASER", "RLASER"]):
        laser["messages"] = kinds
        del laser["fov_deg"]  # the new-format lines carry their own angles
    if log.front_side_m or log.front_angular_rad:
        laser["front_side_offset_m"] = log.front_side_m
        laser["front_angular_offset_rad"] = log.front_angular_rad
    source = {"kind": "carmen", "file": Path(args.log).name,
              "options": {"odom": args.odom, "max_range_m": args.max_range_m}}
    with optional_writer(args.out) as out, optional_writer(args.truth) as truth:
        assert out is not None
        out.write(header_record(source, None, laser), count=False)
        for cyc in import_cycles(log, opts):
            rec, pose = cyc.record, cyc.truth
            if rec["t"] <= last_t:
                # the logs' timestamps jitter (up to ~0.9 s back on the Intel log); file order
                # is the order of events, and a cycle's t must increase (interfaces.md 3)
                repaired.append(last_t - rec["t"])
                rec["t"] = round(last_t + 1e-3, 6)
                if pose is not None:
                    pose["t"] = rec["t"]
            last_t = rec["t"]
            n_odom += int("odom" in rec)
            if cyc.odom_gap_s is not None and cyc.odom_gap_s > opts.odom_gap_s:
                far.append(cyc.odom_gap_s)
            out.write(rec)
            if pose is not None and "odom" in rec:
                pose_vs_odom.append(math.hypot(pose["x_m"] - rec["odom"]["x_m"],
                                               pose["y_m"] - rec["odom"]["y_m"]))
            if truth is not None:
                assert pose is not None
                truth.write(pose)
        n_cycles = out.count
    if not args.quiet:
        ignored = ", ".join(f"{k} {v}" for k, v in sorted(log.ignored.items())) or "none"
        new_kinds = "" if kinds == ["FLASER"] else f"{' + '.join(kinds)}, "
        print(
            f"sonard import carmen: {n_cycles} cycles ({new_kinds}{len(log.scans)} laser "
            f"lines, {n_odom} with odometry from {len(log.odom_t)} ODOM samples, odometry "
            f"{args.odom}, {log.reanchors} re-anchoring lines removed) to {args.out}"
            + (f", truth ({'TRUEPOS' if truth_from == 'truepos' else 'laser line poses'}) "
               f"to {args.truth}" if args.truth else "")
            + f"; laser offsets front {log.front_offset_m} m rear {log.rear_offset_m} m; "
            f"ignored: {ignored}; {bad.count} bad lines skipped",
            file=sys.stderr,
        )
        if odom_note:
            print(f"  {odom_note}", file=sys.stderr)
        if (
            args.truth and truth_from == "line" and log.reanchors == 0
            and len(pose_vs_odom) >= 2 and statistics.median(pose_vs_odom) < 0.01
        ):
            print(
                "  warning: the poses on the laser lines follow the ODOM odometry (median "
                f"{statistics.median(pose_vs_odom):.4f} m apart): they are probably the "
                "robot's odometry, not corrected poses, so the truth file is odometry",
                file=sys.stderr,
            )
        if repaired:
            print(
                f"  {len(repaired)} scan timestamps not after the previous one (up to "
                f"{max(repaired):.3f} s back): set 1 ms after it",
                file=sys.stderr,
            )
        if log.odom_back:
            print(f"  {log.odom_back} ODOM timestamps earlier than the one before (the "
                  "bracketing pair nearest the scan's place in the file is used)",
                  file=sys.stderr)
        if far:
            print(
                f"  {len(far)} scans have no ODOM sample within {opts.odom_gap_s:g} s (up to "
                f"{max(far):.1f} s away): their odometry is interpolated over the gap or held "
                "from the nearest sample",
                file=sys.stderr,
            )
        if log.beams_nonfinite or log.beams_nonpositive:
            print(
                f"  no return: {log.beams_nonfinite} NaN/inf ranges, "
                f"{log.beams_nonpositive} ranges ≤ 0",
                file=sys.stderr,
            )
        if log.truncated is not None:
            print(f"  dropped the unterminated last line (truncated log): {log.truncated}",
                  file=sys.stderr)
        for e in bad.errors[:10]:
            print(f"  skipped {e}", file=sys.stderr)
    return 0


def _summary(fmt: str, n: int, out: str, extra: str, bad: BadInput, quiet: bool) -> None:
    if quiet:
        return
    print(
        f"sonard import {fmt}: {n} cycles to {out}{extra}; {bad.count} bad "
        f"{'messages' if fmt == 'rosbag' else 'lines'} skipped",
        file=sys.stderr,
    )
    for e in bad.errors[:10]:
        print(f"  skipped {e}", file=sys.stderr)


def run_ranges(args: argparse.Namespace) -> int:
    from sonard.config import load_config
    from sonard.importers.ranges import column_sensors, cycles

    cfg = load_config(args.config)
    ring = cfg.sensors.ring()
    sensors = column_sensors(cfg.importer.csv_columns, ring.count, args.config)
    bad = BadInput(skip_bad=args.skip_bad)
    src = _Lines(args.table)
    prog = Progress("ranges", src.size, enabled=not args.quiet)
    no_echo = 0
    notes: list[str] = []
    try:
        with optional_writer(args.out) as out:
            assert out is not None
            source = {"kind": "ranges", "file": Path(args.table).name, "config": args.config}
            out.write(header_record(source, cfg.sensors), count=False)
            for rec in cycles(
                _progress_lines(src, prog), args.table, sensors, cfg.importer.no_return_m,
                cfg.sensors.speed_of_sound, cfg.importer.csv_period_s, bad, notes,
            ):
                no_echo += sum(1 for e in rec["echoes"] if not e[2])
                out.write(rec)
            n = out.count
            if n == 0:
                raise ImportInputError(args.table, None, "", "no rows")
    finally:
        prog.close()
        src.close()
    share = no_echo / max(1, n * len(sensors))
    _summary("ranges", n, args.out, f" ({100.0 * share:.1f} % of readings no echo)", bad,
             args.quiet)
    if not args.quiet:
        for note in notes:
            print(f"  {note}", file=sys.stderr)
    return 0


def run_rosbag(args: argparse.Namespace) -> int:
    from sonard.config import load_config
    from sonard.importers.rosbag import Topics, cycles, read_bag

    cfg = load_config(args.config)
    imp = cfg.importer
    topics = Topics(
        sonar=args.sonar_topic if args.sonar_topic is not None else imp.sonar_topic,
        odom=args.odom_topic if args.odom_topic is not None else imp.odom_topic,
        laser=args.laser_topic if args.laser_topic is not None else imp.laser_topic,
    )
    if not (topics.sonar or topics.laser):
        raise ImportInputError(args.bag, None, "--sonar-topic/--laser-topic", "none given")
    bad = BadInput(skip_bad=args.skip_bad)
    prog = Progress("rosbag", 1.0, enabled=not args.quiet)
    try:
        content = read_bag(Path(args.bag), cfg, topics, bad, prog.update)
    finally:
        prog.close()
    with optional_writer(args.out) as out:
        assert out is not None
        source = {"kind": "rosbag", "file": Path(args.bag).name, "config": args.config,
                  "topics": {"sonar": topics.sonar, "odom": topics.odom, "laser": topics.laser}}
        sensors = cfg.sensors if topics.sonar else None
        out.write(header_record(source, sensors), count=False)
        dropped: list[float] = []
        for rec in cycles(content, cfg, dropped):
            out.write(rec)
        n = out.count
        if n == 0:
            raise ImportInputError(args.bag, None, "", "no sonar or laser message")
    counts = ", ".join(f"{k} {v}" for k, v in sorted(content.counts.items()))
    _summary("rosbag", n, args.out, f" (messages: {counts})", bad, args.quiet)
    if dropped and not args.quiet:
        print(f"  {len(dropped)} cycles stamped at or before the previous one dropped (the "
              "earlier cycle stands)", file=sys.stderr)
    return 0
