"""``sonard record --config FILE --out CYCLES.jsonl [--cycles N]``: serial port → recorded cycles.

Decodes the DSP frames arriving on ``[serial] port`` and writes every intact one as a line of
the recorded-cycle file (interfaces.md section 3), ``t`` = host monotonic arrival time (s).
N = 0 records until SIGINT/SIGTERM, then flushes and exits 0. The port reconnects like the
daemon's. A live counter goes to stderr when it is a terminal, otherwise a line per state
change and every ``--progress-s`` seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import sys
import time
from typing import IO, Any

from sonard.acquisition.serial_source import LinkState, SerialSource
from sonard.config import load_config
from sonard.config.model import SonardConfig
from sonard.cycles.jsonl import cycle_to_json
from sonard.errors import ConfigError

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
        return asyncio.run(_record(cfg, out, args.out, args.cycles, args.progress_s))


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


async def _record(cfg: SonardConfig, out: IO[str], name: str, limit: int, period: float) -> int:
    loop = asyncio.get_running_loop()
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
            out.write(cycle_to_json(cycle) + "\n")
            prog.count += 1
            prog.update()
            if limit and prog.count >= limit:
                return

    src.start()
    tick = loop.create_task(ticker(), name="sonard-record-progress")
    work = loop.create_task(consume(), name="sonard-record-consume")
    waiter = loop.create_task(stop.wait(), name="sonard-record-signal")
    try:
        await asyncio.wait([work, waiter], return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in (tick, work, waiter):
            t.cancel()
        await asyncio.gather(tick, work, waiter, return_exceptions=True)
        await src.stop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(Exception):
                loop.remove_signal_handler(sig)
        out.flush()
    prog.update(force=True)
    if prog.tty:
        print(file=sys.stderr)
    msg = f"sonard record: wrote {prog.count} cycles to {name}"
    if prog.skipped:
        msg += f"; skipped {prog.skipped} frames with a sensor count other than {n_sensors}"
    print(msg, file=sys.stderr)
    return 0
