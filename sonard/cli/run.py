"""``sonard run [--config FILE]``: the daemon (interfaces.md 7).

Without ``[serial] port`` (or with ``port = "emulator"``) the built-in DSP board emulator
drives the office scenario through a pseudo-terminal, so the whole system runs on any
machine. Exit 0 after SIGTERM/SIGINT, 2 on bad configuration or when Zenoh cannot be opened.
"""

from __future__ import annotations

import argparse
from typing import Any

from sonard.config.load import load_config


def add_parser(sub: Any) -> None:
    p = sub.add_parser("run", help="run the daemon (embedded emulator when no port is set)")
    p.add_argument("--config", help="configuration file (TOML); default: built-in defaults")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    from sonard.daemon.logs import setup_logging
    from sonard.daemon.service import run_daemon

    setup_logging(cfg.daemon.log_level)
    return run_daemon(cfg)
