"""Opening a Zenoh session from the ``[zenoh]`` section (interfaces.md 1b).

Defaults: peer mode, the configured listen/connect endpoints, multicast scouting off, so that
nothing leaves loopback unless configured; a peer that stops reading is disconnected after
0.5 s rather than stalling the daemon's publications. ``config_file`` (a full Zenoh JSON5 file: TLS,
access control) is the base when given; ``mode`` and the endpoints of ``[zenoh]`` are then
applied over it.
"""

from __future__ import annotations

import json
import os
import re

import zenoh

from sonard.config.daemon import ZenohConfig
from sonard.errors import ConfigError

_RUST_WHERE = re.compile(r"\s+at \S+\.rs:\d+\.?$")


def _plain(e: Exception) -> str:
    """Zenoh's error text without the Rust source location it appends."""
    return _RUST_WHERE.sub("", str(e))


def zenoh_config(zcfg: ZenohConfig) -> zenoh.Config:
    """The :class:`zenoh.Config` for ``zcfg``; raises :class:`ConfigError` on a bad file/key."""
    if zcfg.config_file:
        if not os.access(zcfg.config_file, os.R_OK):
            reason = "no such file" if not os.path.exists(zcfg.config_file) else "not readable"
            raise ConfigError(zcfg.config_file, "zenoh.config_file", reason)
        try:
            conf = zenoh.Config.from_file(zcfg.config_file)
        except Exception as e:  # zenoh raises ZError (or OSError) for a bad file
            raise ConfigError(zcfg.config_file, "zenoh.config_file", _plain(e)) from None
    else:
        conf = zenoh.Config()
        conf.insert_json5("scouting/multicast/enabled", "false")
        # BLOCK publications (results, faults) wait at most this long for a peer that does not
        # read before its link is closed (Zenoh's default is 5 s, longer than the watchdog)
        conf.insert_json5(
            "transport/link/tx/queue/congestion_control/block/wait_before_close", "500000"
        )
    for key, value, name in (
        ("mode", zcfg.mode, "zenoh.mode"),
        ("listen/endpoints", zcfg.listen, "zenoh.listen"),
        ("connect/endpoints", zcfg.connect, "zenoh.connect"),
    ):
        try:
            conf.insert_json5(key, json.dumps(value))
        except Exception as e:
            raise ConfigError("[zenoh]", name, _plain(e)) from None
    return conf


def open_session(zcfg: ZenohConfig) -> zenoh.Session:
    """Open a session; a failure (bad endpoint, port in use) raises :class:`ConfigError`."""
    conf = zenoh_config(zcfg)
    try:
        return zenoh.open(conf)
    except Exception as e:
        where = ", ".join(zcfg.listen) or "(no listen endpoint)"
        raise ConfigError(
            zcfg.config_file or "[zenoh]",
            "zenoh",
            f"cannot open a Zenoh session on {where}: {_plain(e)}",
        ) from None
