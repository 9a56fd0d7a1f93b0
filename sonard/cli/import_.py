"""``sonard import FORMAT …``: foreign recordings → the recorded-cycle file (docs/real-data.md).

    sonard import carmen LOG[.gz] --out CYCLES.jsonl [--truth TRUTH.jsonl]

A malformed line or message stops the import with its position (exit 2); ``--skip-bad``
counts it and carries on. The output appears only when the import succeeds.
"""

from __future__ import annotations

import argparse
import gzip
import io
import os
import sys
from collections.abc import Iterator
from typing import IO, Any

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
        help="CARMEN laser log (FLASER/RLASER + ODOM), plain or gzip",
        description="One cycle per laser scan: the scan as `laser` (robot frame, max-range "
        "values as no return), the wheel odometry interpolated to the scan's time as `odom`; "
        "the corrected pose of each scan to --truth.",
    )
    c.add_argument("log", help="CARMEN log (plain text or gzip)")
    c.add_argument("--out", required=True, help="recorded cycles to write (JSON Lines)")
    c.add_argument("--truth", help="corrected poses to write (JSON Lines, one per cycle)")
    c.add_argument(
        "--max-range-m", type=float, default=50.0, help="ranges ≥ this are no return (50)"
    )
    c.add_argument("--fov-deg", type=float, default=180.0, help="field of view per scanner")
    c.add_argument(
        "--odom",
        choices=("chained", "logged"),
        default="chained",
        help="chained: undo the SLAM's per-scan re-anchoring of the odometry (default); "
        "logged: the ODOM values as written",
    )
    _common(c)
    c.set_defaults(handler=run_carmen)


def _common(p: argparse.ArgumentParser) -> None:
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
        self.text = io.TextIOWrapper(binary, encoding="utf-8", errors="strict")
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
    from sonard.importers.carmen import CarmenOptions, cycles, parse_log

    opts = CarmenOptions(max_range_m=args.max_range_m, fov_deg=args.fov_deg, odom=args.odom)
    if not (args.max_range_m > 0.0 and 0.0 < args.fov_deg <= 360.0):
        raise ImportInputError(args.log, None, "--max-range-m/--fov-deg", "out of range")
    bad = BadInput(skip_bad=args.skip_bad)
    src = _Lines(args.log)
    prog = Progress("carmen", src.size, enabled=not args.quiet)
    try:
        log = parse_log(_progress_lines(src, prog), args.log, opts, bad)
    finally:
        prog.close()
        src.close()
    if not log.scans:
        raise ImportInputError(args.log, None, "", "no FLASER or RLASER line")
    n_odom = 0
    last_t = -float("inf")
    repaired: list[float] = []  # how far back each repaired scan's timestamp went
    with optional_writer(args.out) as out, optional_writer(args.truth) as truth:
        assert out is not None
        for rec, pose in cycles(log, opts):
            if rec["t"] <= last_t:
                # the logs' timestamps jitter (up to ~0.9 s back on the Intel log); file order
                # is the order of events, and a cycle's t must increase (interfaces.md 3)
                repaired.append(last_t - rec["t"])
                rec["t"] = pose["t"] = round(last_t + 1e-3, 6)
            last_t = rec["t"]
            n_odom += int("odom" in rec)
            out.write(rec)
            if truth is not None:
                truth.write(pose)
        n_cycles = out.count
    if not args.quiet:
        ignored = ", ".join(f"{k} {v}" for k, v in sorted(log.ignored.items())) or "none"
        print(
            f"sonard import carmen: {n_cycles} cycles ({len(log.scans)} laser lines, "
            f"{n_odom} with odometry from {len(log.odom_t)} ODOM samples, odometry {args.odom}, "
            f"{log.reanchors} re-anchoring lines removed) to {args.out}"
            + (f", truth to {args.truth}" if args.truth else "")
            + f"; laser offsets front {log.front_offset_m} m rear {log.rear_offset_m} m; "
            f"ignored: {ignored}; {bad.count} bad lines skipped",
            file=sys.stderr,
        )
        if repaired:
            print(
                f"  {len(repaired)} scan timestamps not after the previous one (up to "
                f"{max(repaired):.3f} s back): set 1 ms after it",
                file=sys.stderr,
            )
        for e in bad.errors[:10]:
            print(f"  skipped {e}", file=sys.stderr)
    return 0
