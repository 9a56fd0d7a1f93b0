"""``sonard record --config FILE --out CYCLES.jsonl [--cycles N]``: serial port → recorded cycles.

Decodes the DSP frames arriving on ``[serial] port`` and writes every intact one as a line of
the recorded-cycle file (interfaces.md section 3), ``t`` = host monotonic arrival time (s).
The file starts with a header record (format 2: the ``[sensors]`` geometry, source
``record``). Like the daemon it takes the place of, it opens the ``[zenoh]`` session and
subscribes to the ``odom`` and ``laser`` input keys: each cycle gets the odometry interpolated
to its time between the two samples around it (the latest when none is newer; receive times
on the host monotonic clock, the cycles' clock) and the latest laser scan when it arrived at
most one ``cycle_period_s`` before the cycle. ``--no-bus``: no Zenoh, echoes only.
N = 0 records until SIGINT/SIGTERM, then flushes and exits 0. The port reconnects like the
daemon's. A live counter goes to stderr when it is a terminal, otherwise a line per state
change and every ``--progress-s`` seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import json
import signal
import sys
import time
from typing import IO, Any

from sonard.acquisition.serial_source import LinkState, SerialSource
from sonard.bus.keys import Keys
from sonard.bus.payloads import InputValidator
from sonard.bus.pubsub import Subscription
from sonard.bus.session import open_session
from sonard.config import load_config
from sonard.config.model import SonardConfig
from sonard.cycles.header import header_record
from sonard.cycles.jsonl import cycle_to_json
from sonard.cycles.model import Cycle, LaserScan
from sonard.errors import ConfigError
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2

EXIT_BAD_INPUT = 2


def add_parser(sub: Any) -> None:
    p = sub.add_parser("record", help="record decoded cycles from the serial port")
    p.add_argument("--config", required=True, help="TOML configuration ([serial] port)")
    p.add_argument("--out", required=True, help="recorded-cycle file to write (JSON Lines)")
    p.add_argument(
        "--cycles", type=int, default=0, help="stop after N cycles (0: until SIGINT/SIGTERM)"
    )
    p.add_argument(
        "--progress-s", type=float, default=5.0, help="progress line period when not a terminal"
    )
    p.add_argument(
        "--no-bus", action="store_true", help="no Zenoh session: no odometry or laser"
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    if cfg.serial.use_emulator:
        raise ConfigError(
            args.config,
            "serial.port",
            f"is {cfg.serial.port!r}; sonard record needs a real serial port or pty path",
        )
    if args.cycles < 0:
        print("sonard record: error: --cycles: must be 0 or more", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        out = open(args.out, "w", encoding="utf-8", buffering=1)  # noqa: SIM115
    except OSError as e:
        print(f"sonard record: error: {args.out}: {e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    with out:
        out.write(json.dumps(header_record(
            {"kind": "record", "port": cfg.serial.port, "config": args.config}, cfg.sensors
        ), separators=(",", ":")) + "\n")
        return asyncio.run(
            _record(cfg, out, args.out, args.cycles, args.progress_s, not args.no_bus)
        )


class BusInputs:
    """The ``odom`` and ``laser`` input keys, kept on the host monotonic clock."""

    def __init__(self, period_s: float) -> None:
        self.period = period_s
        self.odom: list[tuple[float, Pose2]] = []  # the last two (receive time, pose)
        self.laser: tuple[float, LaserScan] | None = None
        self.validator = InputValidator()

    def on_odom(self, mono: float, pose: Pose2) -> None:
        self.odom = [*self.odom[-1:], (mono, pose)]

    def on_laser(self, mono: float, scan: LaserScan) -> None:
        self.laser = (mono, scan)

    def attach(self, cycle: Cycle) -> Cycle:
        """The cycle with the odometry at its time and a fresh laser scan (class doc)."""
        kw: dict[str, Any] = {}
        if self.odom:
            t1, p1 = self.odom[-1]
            pose = p1
            if len(self.odom) == 2 and self.odom[0][0] < cycle.t < t1:
                t0, p0 = self.odom[0]
                f = (cycle.t - t0) / (t1 - t0)
                pose = Pose2(
                    p0.x + f * (p1.x - p0.x),
                    p0.y + f * (p1.y - p0.y),
                    wrap_angle(p0.theta + f * wrap_angle(p1.theta - p0.theta)),
                )
            kw["odom"] = pose
        if self.laser is not None and cycle.laser is None:
            age = cycle.t - self.laser[0]
            if -self.period <= age <= self.period:
                kw["laser"] = self.laser[1]
        return dataclasses.replace(cycle, **kw) if kw else cycle

    async def run(self, session: Any, keys: Keys) -> None:
        async def odom() -> None:
            async with Subscription(session, keys.odom, maxsize=64) as sub:
                async for r in sub:
                    m = self.validator.odom(r.payload)
                    if m is not None:
                        self.on_odom(r.mono, m.pose)

        async def laser() -> None:
            async with Subscription(session, keys.laser, maxsize=8) as sub:
                async for r in sub:
                    m = self.validator.laser(r.payload)
                    if m is not None:
                        self.on_laser(r.mono, m.scan)

        await asyncio.gather(odom(), laser())


class _Progress:
    def __init__(self, src: SerialSource, period_s: float) -> None:
        self.src = src
        self.tty = sys.stderr.isatty()
        self.period = period_s
        self.count = 0
        self.skipped = 0
        self._last = time.monotonic()

    def line(self) -> str:
        c = self.src.counters
        st = self.src.state
        return (
            f"cycles {self.count}  errors {c.rejected} (crc {c.crc}, truncated {c.truncated})"
            f"  garbage {c.garbage_bytes} B  {st.status}  reconnects {st.reconnects}"
        )

    def on_state(self, st: LinkState) -> None:
        if not self.tty and st.status in ("connected", "disconnected"):
            extra = f": {st.last_error}" if st.status == "disconnected" and st.last_error else ""
            print(f"sonard record: {st.port} {st.status}{extra}", file=sys.stderr, flush=True)

    def update(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.tty:
            if force or now - self._last >= 0.1:
                print(f"\r{self.line()}\x1b[K", end="", file=sys.stderr, flush=True)
                self._last = now
        elif force or now - self._last >= self.period:
            print(f"sonard record: {self.line()}", file=sys.stderr, flush=True)
            self._last = now


async def _record(
    cfg: SonardConfig, out: IO[str], name: str, limit: int, period: float, bus: bool
) -> int:
    loop = asyncio.get_running_loop()
    inputs = BusInputs(cfg.daemon.cycle_period_s)
    session = open_session(cfg.zenoh) if bus else None
    src = SerialSource.from_config(cfg)
    prog = _Progress(src, period)
    src.on_state = prog.on_state
    n_sensors = cfg.sensors.sensor_count
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)

    async def ticker() -> None:
        while True:
            await asyncio.sleep(0.1 if prog.tty else period)
            prog.update()

    async def consume() -> None:
        async for cycle in src:
            if cycle.sensor_ok.shape[0] != n_sensors:
                prog.skipped += 1  # another ring than configured: not readable with this config
                continue
            out.write(cycle_to_json(inputs.attach(cycle)) + "\n")
            prog.count += 1
            prog.update()
            if limit and prog.count >= limit:
                return

    src.start()
    listen = (
        loop.create_task(inputs.run(session, Keys(cfg.daemon.robot_id)), name="sonard-record-bus")
        if session is not None
        else None
    )
    tick = loop.create_task(ticker(), name="sonard-record-progress")
    work = loop.create_task(consume(), name="sonard-record-consume")
    waiter = loop.create_task(stop.wait(), name="sonard-record-signal")
    try:
        await asyncio.wait([work, waiter], return_when=asyncio.FIRST_COMPLETED)
    finally:
        tasks = [tick, work, waiter] + ([listen] if listen is not None else [])
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await src.stop()
        if session is not None:
            session.close()  # type: ignore[no-untyped-call]
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(Exception):
                loop.remove_signal_handler(sig)
        out.flush()
    prog.update(force=True)
    if prog.tty:
        print(file=sys.stderr)
    msg = f"sonard record: wrote {prog.count} cycles to {name}"
    if session is not None:
        acc, rej = inputs.validator.accepted, inputs.validator.rejected
        msg += (
            f"; bus inputs: odom {acc['odom']} ({rej['odom']} rejected), laser {acc['laser']} "
            f"({rej['laser']} rejected)"
        )
    if prog.skipped:
        msg += f"; skipped {prog.skipped} frames with a sensor count other than {n_sensors}"
    print(msg, file=sys.stderr)
    return 0
