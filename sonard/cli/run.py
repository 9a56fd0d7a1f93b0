"""``sonard run [--config FILE]``: the daemon (interfaces.md 7).

No silent simulation: a configuration file must name ``serial.port`` (the DSP board's device,
or ``"emulator"``); a file without it exits 2 naming the key. The built-in DSP board emulator
(office scenario through a pseudo-terminal) runs only with ``port = "emulator"`` or with no
configuration at all (the demo of ``make run``), and then says so in a warning, in ``status``
(level WARN) and in every record (``"source": "emulator"``). Exit 0 after SIGTERM/SIGINT (at
any moment, start-up included), 2 on bad configuration, 1 when the environment fails (a Zenoh
endpoint another process holds).
"""

from __future__ import annotations

import argparse
from typing import Any

from sonard import earlystop
from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.errors import ConfigError

PORT_HINT = 'not set: give the DSP board\'s device (e.g. "/dev/sonar") or "emulator"'


def require_port(cfg: SonardConfig, file: str) -> None:
    """A configuration file for the daemon names its serial port (no silent simulation)."""
    if "port" not in cfg.serial.model_fields_set or not cfg.serial.port:
        raise ConfigError(file, "serial.port", PORT_HINT)


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "run",
        help="run the daemon",
        description=(
            "Run the perception daemon: read cycles from serial.port, publish lines, pose, "
            "confidence, faults and status on Zenoh. Without --config the built-in DSP board "
            "emulator runs (simulated, source=emulator)."
        ),
        epilog=(
            "examples:\n"
            "  sonard run                                   # demo on the built-in emulator\n"
            "  sonard run --config /etc/sonard/sonard.toml  # the robot (serial.port set)\n"
            "  sonard run --config /etc/sonard/sonard.toml --unix-socket /run/sonard/zenoh.sock"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--config",
        help='configuration file (TOML) with serial.port (a device or "emulator"); '
        "default: the built-in emulator demo",
    )
    p.add_argument(
        "--unix-socket",
        metavar="PATH",
        help="deployment mode: listen only on this Unix socket (mode 0660), no TCP "
        "(sets zenoh.unix_socket; the systemd unit passes %%t/sonard/zenoh.sock)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    earlystop.raise_if_requested()  # a stop while the command line's imports ran
    cfg = load_config(args.config)
    if args.config is not None:
        require_port(cfg, args.config)
    if getattr(args, "unix_socket", None):
        cfg = cfg.model_copy(
            update={"zenoh": cfg.zenoh.model_copy(update={"unix_socket": args.unix_socket})}
        )
    from sonard.daemon.logs import setup_logging
    from sonard.daemon.service import run_daemon

    earlystop.raise_if_requested()
    setup_logging(cfg.daemon.log_level)
    return run_daemon(cfg)
