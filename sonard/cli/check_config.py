"""``sonard check-config FILE``: validate a configuration and summarise the sensor geometry."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from sonard.bus.session import zenoh_config
from sonard.cli.run import require_port
from sonard.config import load_config
from sonard.errors import ConfigError


def add_parser(sub: Any) -> None:
    p = sub.add_parser("check-config", help="validate a configuration file")
    p.add_argument("file", help="TOML configuration")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.file)
    zenoh_config(cfg.zenoh)  # the endpoints and a given zenoh.config_file, as run opens them
    warnings: list[str] = []
    try:
        require_port(cfg, args.file)
    except ConfigError as e:
        warnings.append(f"{e} (sonard run refuses this file; replay, sim and plot accept it)")
    ring = cfg.sensors.ring()
    paths = ring.paths
    direct = int(paths.is_direct.sum())
    widths = sorted({round(math.degrees(2 * w), 3) for w in paths.half_width}, reverse=True)
    print(f"{args.file}: ok")
    print(
        f"  {ring.count} sensors, {paths.count} echo paths ({direct} direct, "
        f"{paths.count - direct} cross), detection domains {', '.join(f'{w:g}°' for w in widths)}"
    )
    disjoint = ring.disjoint_pairs()
    if disjoint:
        configured = len({(min(a, b), max(a, b)) for a, b in ring.configured_pairs() if a != b})
        listed = ", ".join(f"{a}-{b}" for a, b in disjoint)
        print(
            f"  {len(disjoint)} of {configured} neighbour pairs left out (cones never "
            f"overlap): {listed}"
        )
    print(
        f"  speed of sound {ring.speed_of_sound:.2f} m/s at {cfg.sensors.temperature_c:g} °C, "
        f"range {ring.range_min:g}–{ring.range_max:g} m"
    )
    if cfg.serial.use_emulator and not warnings:
        warnings.append(
            f"{args.file}: serial.port: {cfg.serial.port!r}: the built-in DSP board emulator "
            "(SIMULATED cycles, source=emulator)"
        )
    port = "built-in emulator" if cfg.serial.use_emulator else cfg.serial.port
    if "port" not in cfg.serial.model_fields_set:
        port = "not set"
    print(f"  serial: {port} at {cfg.serial.baudrate} bit/s; robot_id {cfg.daemon.robot_id}")
    z = cfg.zenoh
    print(f"  zenoh: {z.mode}, listen {', '.join(z.listen) or '-'}, connect "
          f"{', '.join(z.connect) or '-'}" + (f", config_file {z.config_file}" if z.config_file
                                              else ""))
    for w in warnings:
        print(f"sonard check-config: warning: {w}", file=sys.stderr)
    return 0
