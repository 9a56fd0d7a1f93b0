"""Opening a Zenoh session from the ``[zenoh]`` section (interfaces.md 1b).

Defaults: peer mode, the configured listen/connect endpoints, multicast scouting off, so that
nothing leaves loopback unless configured; a peer that stops reading is disconnected after
0.5 s rather than stalling the daemon's publications. ``config_file`` (a full Zenoh JSON5 file: TLS,
access control) is the base when given; ``mode`` and the endpoints of ``[zenoh]`` are then
applied over it.
"""

from __future__ import annotations

import json

import zenoh

from sonard.config.daemon import ZenohConfig
from sonard.errors import ConfigError


def zenoh_config(zcfg: ZenohConfig) -> zenoh.Config:
    """The :class:`zenoh.Config` for ``zcfg``; raises :class:`ConfigError` on a bad file/key."""
    if zcfg.config_file:
        try:
            conf = zenoh.Config.from_file(zcfg.config_file)
        except Exception as e:  # zenoh raises ZError (or OSError) for a bad file
            raise ConfigError(zcfg.config_file, "zenoh.config_file", str(e)) from None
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
            raise ConfigError("[zenoh]", name, str(e)) from None
    return conf


def open_session(zcfg: ZenohConfig) -> zenoh.Session:
    """Open a session; a failure (bad endpoint, port in use) raises :class:`ConfigError`."""
    conf = zenoh_config(zcfg)
    try:
        return zenoh.open(conf)
    except Exception as e:
        where = ", ".join(zcfg.listen) or "(no listen endpoint)"
        raise ConfigError(
            zcfg.config_file or "[zenoh]", "zenoh", f"cannot open a Zenoh session on {where}: {e}"
        ) from None
