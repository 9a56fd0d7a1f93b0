"""``sonard emulate``: stream emulated DSP frames to a pty or serial device, odometry on Zenoh."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import signal
import sys
from typing import Any

from sonard.cli.sim import check_path
from sonard.config import load_config
from sonard.config.daemon import ZenohConfig
from sonard.emulator.board import BoardEmulator, EmulatedCycle
from sonard.emulator.stream import StreamStats, open_pty, stream
from sonard.errors import ConfigError, LinkError
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import load_scenario


def add_parser(sub: Any) -> None:
    p = sub.add_parser("emulate", help="emulate the DSP board on a pty or serial device")
    p.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    p.add_argument("--scenario", help="scenario name or file (default: config sim.scenario)")
    p.add_argument(
        "--path", metavar="NAME",
        help="path to follow: static, locations, drive (default) or another drive of the "
        "scenario (paths.drives, e.g. tour for office)",
    )
    p.add_argument("--rate", type=float, help="frames per second (default 1/cycle_period_s)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--pty", action="store_true", help="create a pseudo-terminal (default)")
    out.add_argument("--port", help="serial device to write to")
    p.add_argument("--noise", choices=["on", "off"], help="measurement noise (default: config)")
    p.add_argument("--seed", type=int, help="random seed (default: config sim.seed)")
    p.add_argument(
        "--fault", action="append", default=[], metavar="SENSOR:KIND[:PARAM]|link:KIND[:PARAM]",
        help="inject a sensor or link fault (garbage, crc, drop, disconnect); repeatable",
    )
    p.add_argument("--laser", action="store_true", help="publish a simulated laser scan")
    p.add_argument("--cycles", type=int, help="stop after N cycles (default: run until killed)")
    p.add_argument("--no-zenoh", action="store_true", help="do not publish odometry on Zenoh")
    p.add_argument(
        "--connect",
        dest="zenoh_connect",
        help="comma-separated endpoints to connect to (default: the config's zenoh.listen "
        "and zenoh.connect, where the daemon listens); the emulator itself listens nowhere",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    try:
        faults = FaultSet.parse([*cfg.sim.faults, *args.fault], cfg.sensors.sensor_count)
    except ValueError as e:
        raise ConfigError("--fault", "fault", str(e)) from None
    rate = args.rate if args.rate is not None else 1.0 / cfg.daemon.cycle_period_s
    if rate <= 0.0:
        raise ConfigError("--rate", "rate", f"{rate} is not positive")
    scenario = load_scenario(args.scenario or cfg.sim.scenario)
    check_path(scenario, args.path)
    noise = None if args.noise is None else args.noise == "on"
    emu = BoardEmulator(
        cfg, scenario, noise, faults, args.seed, path=args.path, laser=args.laser
    )
    slave_fd = None
    if args.port:
        try:
            import serial  # pyserial, via pyserial-asyncio

            dev = serial.Serial(args.port, cfg.serial.baudrate, timeout=0, write_timeout=0)
        except Exception as e:
            raise LinkError(f"{args.port}: cannot open: {e}") from None
        fd = dev.fileno()
        where = args.port
    else:
        fd, slave_fd, where = open_pty()
    print(where, flush=True)
    print(
        f"sonard emulate: {scenario.name} ({emu.sim.path}) at {rate:g} Hz on {where}",
        file=sys.stderr, flush=True,
    )
    session = None
    pubs: dict[str, Any] = {}
    if not args.no_zenoh:
        from sonard.bus.keys import Keys
        from sonard.bus.session import open_session

        connect = (
            [e for e in args.zenoh_connect.split(",") if e]
            if args.zenoh_connect is not None
            else [*cfg.zenoh.listen, *cfg.zenoh.connect]
        )
        zc = ZenohConfig(mode="peer", listen=[], connect=connect, config_file="")
        session = open_session(zc)
        keys = Keys(cfg.daemon.robot_id)
        pubs["odom"] = session.declare_publisher(keys.key("odom"))
        if args.laser:
            pubs["laser"] = session.declare_publisher(keys.key("laser"))

    def on_cycle(ec: EmulatedCycle) -> None:
        if "odom" in pubs:
            msg = {"t": ec.cycle.t, "x_m": ec.odom.x, "y_m": ec.odom.y, "theta_rad": ec.odom.theta}
            pubs["odom"].put(json.dumps(msg).encode())
        if "laser" in pubs and ec.laser is not None:
            ranges = [None if r != r else float(r) for r in ec.laser.ranges]
            msg2 = {"t": ec.cycle.t, "angle_min_rad": ec.laser.angle_min,
                    "angle_increment_rad": ec.laser.angle_increment, "ranges_m": ranges}
            pubs["laser"].put(json.dumps(msg2).encode())

    async def main() -> StreamStats:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError):
                loop.add_signal_handler(sig, stop.set)
        return await stream(emu, fd, rate, stop, on_cycle, max_cycles=args.cycles)

    try:
        st = asyncio.run(main())
    finally:
        for pub in pubs.values():
            pub.undeclare()
        if session is not None:
            session.close()  # type: ignore[no-untyped-call]
        if slave_fd is not None:
            os.close(slave_fd)
            os.close(fd)
    print(
        f"sonard emulate: {st.cycles} cycles, {st.frames_sent} frames, {st.bytes_sent} bytes, "
        f"{st.frames_dropped} dropped, {st.silent_cycles} silent",
        file=sys.stderr,
    )
    return 0
