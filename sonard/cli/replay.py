"""``sonard replay``: run recorded cycles through extraction, localisation and mapping."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import IO, Any

from sonard.config import load_config
from sonard.cycles.bounds import InputBounds
from sonard.cycles.jsonl import iter_cycles
from sonard.errors import CycleFileError, SonardError
from sonard.geometry.pose import Pose2
from sonard.maps import load_map, write_map

METHODS = ("psc", "tr", "laser")
MAX_FAULT_LINES = 50


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="run recorded cycles through the pipeline",
        description="Extract lines, localise and build a map from a recorded-cycle file; one "
        "result record (interfaces.md section 5) per cycle.",
    )
    p.add_argument("cycles", help="recorded cycles or dual scans (JSON Lines)")
    p.add_argument("--config", required=True, help="TOML configuration")
    p.add_argument("--map", help="prior map (localisation); without it: SLAM")
    p.add_argument("--out", help="result records (JSON Lines); default: none")
    p.add_argument("--map-out", help="write the built map here")
    p.add_argument("--extractor", default=None, help="comma-separated: psc,tr,laser")
    p.add_argument("--skip-bad", action="store_true", help="skip and count bad input lines")
    p.add_argument(
        "--pose", dest="reset_pose", metavar="X,Y,TH",  # was --reset-pose
        help="initial pose (m, m, rad) instead of the config's",
    )
    p.add_argument(
        "--relocalise", action="store_true",
        help="no initial pose: find it from the --map first (docs/localization.md)",
    )
    p.add_argument("--no-localize", action="store_true", help="extraction only")
    p.add_argument("--quiet", action="store_true", help="no progress or summary")
    p.set_defaults(handler=run)


def _parse_methods(text: str | None) -> list[str] | None:
    if text is None:
        return None
    methods = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise SonardError(f"--extractor: unknown method {', '.join(bad) or '(none)'}; "
                          f"use {','.join(METHODS)}")
    return methods


def _parse_pose(text: str) -> Pose2:
    try:
        x, y, th = (float(v) for v in text.split(","))
    except ValueError:
        raise SonardError(f"--pose: '{text}' is not X,Y,THETA") from None
    return Pose2(x, y, th)


def check_output_path(option: str, path: str) -> None:
    """An output file the command will write: its directory exists and is writable, and it is
    not a directory itself; checked before any work starts (a SonardError otherwise)."""
    target = Path(path)
    if target.is_dir():
        raise SonardError(f"{option}: {path} is a directory, not a file")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise SonardError(f"{option}: {path}: no such directory {parent}")
    writable = os.access(parent, os.W_OK | os.X_OK)
    if not writable or (target.exists() and not os.access(target, os.W_OK)):
        raise SonardError(f"{option}: {path}: not writable")


def _count_lines(path: str) -> int | None:
    try:
        with open(path, "rb") as fh:
            return sum(1 for line in fh if line.strip())
    except OSError:
        return None


class _Progress:
    """A progress bar on a terminal; nothing otherwise."""

    def __init__(self, total: int | None, stream: IO[str]) -> None:
        self.total = total
        self.stream = stream
        self.enabled = stream.isatty()
        self.last = 0.0

    def update(self, n: int, lines: int, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last < 0.1:
            return
        self.last = now
        if self.total:
            frac = min(1.0, n / self.total)
            bar = "#" * int(30 * frac)
            msg = f"\r[{bar:<30}] {n}/{self.total} cycles, {lines} lines"
        else:
            msg = f"\r{n} cycles, {lines} lines"
        self.stream.write(msg)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")


def _warn_geometry(cycles: str, config: str, cfg: Any) -> None:
    """A warning when the file's header record (format 2) names another sensor geometry."""
    from sonard.cycles.header import geometry_differences, read_header

    header = read_header(cycles)
    diffs = [] if header is None else geometry_differences(header, cfg.sensors)
    if diffs:
        more = f" (and {len(diffs) - 3} more)" if len(diffs) > 3 else ""
        print(
            f"sonard replay: warning: {cycles}: header: the recording's sensor geometry "
            f"disagrees with [sensors] of {config}: {'; '.join(diffs[:3])}{more}",
            file=sys.stderr,
        )


def run(args: argparse.Namespace) -> int:
    from sonard.pipeline import CycleProcessor

    for option, path in (("--out", args.out), ("--map-out", args.map_out)):
        if path:
            check_output_path(option, path)
    if args.out and args.map_out and Path(args.out).resolve() == Path(args.map_out).resolve():
        raise SonardError(f"--out and --map-out are the same file {args.out}")
    cfg = load_config(args.config)
    from sonard.dualscan.scanfile import sniff

    if sniff(args.cycles):  # a recorded dual-scan file (interfaces.md section 8)
        from sonard.cli.replay_dualscan import run_dualscan

        return run_dualscan(args, cfg)
    methods = _parse_methods(args.extractor)
    prior = load_map(args.map) if args.map else None
    if not Path(args.cycles).is_file():
        raise CycleFileError(args.cycles, None, "", "no such file")
    _warn_geometry(args.cycles, args.config, cfg)
    proc = CycleProcessor(cfg, prior, methods, localize=not args.no_localize)
    if args.relocalise and args.reset_pose:
        raise SonardError("--relocalise and --reset-pose exclude each other")
    if args.reset_pose:
        proc.reset_pose(_parse_pose(args.reset_pose))
    if args.relocalise and not proc.relocalise():
        raise SonardError("--relocalise needs a prior map (--map) and localisation")
    try:
        out = open(args.out, "w", encoding="utf-8") if args.out else None  # noqa: SIM115
    except OSError as e:
        raise SonardError(f"--out: {args.out}: {e.strerror or e}") from None
    errors: list[CycleFileError] = []
    progress = _Progress(None if args.quiet else _count_lines(args.cycles), sys.stderr)
    progress.enabled &= not args.quiet
    n = 0
    n_lines = 0
    lost = 0
    per_method: dict[str, int] = {}
    faults: list[tuple[int, Any]] = []  # (seq, FaultEvent) of the fault protocol
    t_total: list[float] = []
    started = time.monotonic()
    try:
        for cycle in iter_cycles(
            args.cycles,
            proc.ring.count,
            args.skip_bad,
            errors,
            paths=proc.ring.paths,
            bounds=InputBounds.from_config(cfg.inputs),
        ):
            # the same chain as the daemon's, fault assessment included (recorded time)
            result = proc.process(cycle, now=cycle.t)
            faults += [(cycle.seq, ev) for ev in result.events]
            if out is not None:
                rec = {**result.record(), "source": "replay"}  # t: the recorded time
                out.write(json.dumps(rec, separators=(",", ":")))
                out.write("\n")
            n += 1
            n_lines += len(result.lines)
            for ln in result.lines:
                per_method[ln.method] = per_method.get(ln.method, 0) + 1
            lost += int(result.estimate is not None and result.estimate.lost)
            t_total.append(result.timing_ms["total"])
            progress.update(n, n_lines)
    finally:
        progress.update(n, n_lines, force=True)
        progress.close()
        if out is not None:
            out.close()
    if args.map_out:
        m = proc.line_map()
        if m is not None:
            try:
                write_map(args.map_out, m)
            except OSError as e:
                raise SonardError(f"--map-out: {args.map_out}: {e.strerror or e}") from None
    if not args.quiet:
        t_total.sort()
        med = t_total[len(t_total) // 2] if t_total else 0.0
        counts = ", ".join(f"{k} {v}" for k, v in sorted(per_method.items())) or "none"
        print(
            f"sonard replay: {n} cycles in {time.monotonic() - started:.1f} s, lines: {counts}; "
            f"median {med:.2f} ms/cycle; lost in {lost} cycles; {len(errors)} bad lines skipped",
            file=sys.stderr,
        )
        cal = proc.localizer.calibration if proc.localizer is not None else ()
        if len(cal) == 3:
            print(
                f"  odometry calibration: translation {100.0 * cal[0]:+.1f} %, rotation "
                f"{100.0 * cal[1]:+.1f} %, heading {math.degrees(cal[2]):+.2f}°/m "
                "(corrections the filter applies to the odometry)",
                file=sys.stderr,
            )
        rel = proc.localizer.last_relocalised if proc.localizer is not None else None
        if rel is not None:
            print(
                f"  relocalised after {rel.cycles} cycles at ({rel.pose.x:.3f} m, "
                f"{rel.pose.y:.3f} m, {math.degrees(rel.pose.theta):.1f}°)",
                file=sys.stderr,
            )
        elif args.relocalise:
            print("  not relocalised: no unambiguous pose found", file=sys.stderr)
        print(f"  fault entries: {len(faults)}"
              + (f", faulty at the end: {proc.assessor.declared}" if faults else ""),
              file=sys.stderr)
        for seq, ev in faults[:MAX_FAULT_LINES]:
            sensors = ",".join(str(v) for v in ev.sensors) or "-"
            print(f"    seq {seq:>6}  t {ev.t:10.3f}  {ev.severity:<8} {ev.kind:<18} "
                  f"sensors {sensors:<8} {ev.message}", file=sys.stderr)
        if len(faults) > MAX_FAULT_LINES:
            print(f"    … {len(faults) - MAX_FAULT_LINES} more", file=sys.stderr)
        for bad in errors[:10]:
            print(f"  skipped {bad}", file=sys.stderr)
    return 0
