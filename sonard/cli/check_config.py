"""``sonard check-config FILE``: validate a configuration and summarise the sensor geometry."""

from __future__ import annotations

import argparse
import math
from typing import Any

from sonard.config import load_config


def add_parser(sub: Any) -> None:
    p = sub.add_parser("check-config", help="validate a configuration file")
    p.add_argument("file", help="TOML configuration")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.file)
    ring = cfg.sensors.ring()
    paths = ring.paths
    direct = int(paths.is_direct.sum())
    widths = sorted({round(math.degrees(2 * w), 3) for w in paths.half_width}, reverse=True)
    print(f"{args.file}: ok")
    print(
        f"  {ring.count} sensors, {paths.count} echo paths ({direct} direct, "
        f"{paths.count - direct} cross), detection domains {', '.join(f'{w:g}°' for w in widths)}"
    )
    print(
        f"  speed of sound {ring.speed_of_sound:.2f} m/s at {cfg.sensors.temperature_c:g} °C, "
        f"range {ring.range_min:g}–{ring.range_max:g} m"
    )
    port = "built-in emulator" if cfg.serial.use_emulator else cfg.serial.port
    print(f"  serial: {port} at {cfg.serial.baudrate} bit/s; robot_id {cfg.daemon.robot_id}")
    return 0
