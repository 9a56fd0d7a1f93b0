"""Opening a Zenoh session from the ``[zenoh]`` section (interfaces.md 1b).

Defaults: peer mode, the configured listen/connect endpoints, multicast scouting off, so that
nothing leaves loopback unless configured; a peer that stops reading is disconnected after
0.5 s rather than stalling the daemon's publications. ``config_file`` (a full Zenoh JSON5 file: TLS,
access control) is the base when given; ``mode`` and the endpoints of ``[zenoh]`` are then
applied over it.

Deployment mode (``unix_socket``, on in the systemd unit): the session listens only on a Unix
socket, chmod 0660 after opening, in the unit's RuntimeDirectory (0750, owned by the service
user): a local user outside the daemon's group can neither connect (publish on
``sonard/<robot_id>/**``, query ``pose/reset``) nor create the endpoint first.
"""

from __future__ import annotations

import json
import os
import re

import zenoh

from sonard.config.daemon import ZenohConfig
from sonard.errors import ConfigError, EnvironmentalError

# Zenoh's message for a listener that cannot bind (os error 98 / 99): the machine's state (an
# endpoint another process holds, an address not up yet), not a configuration error
_ENVIRONMENTAL = ("Address already in use", "os error 98", "Cannot assign requested address",
                  "os error 99")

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
        ("listen/endpoints", listen_endpoints(zcfg), "zenoh.listen"),
        ("connect/endpoints", zcfg.connect, "zenoh.connect"),
    ):
        try:
            conf.insert_json5(key, json.dumps(value))
        except Exception as e:
            raise ConfigError("[zenoh]", name, _plain(e)) from None
    return conf


def listen_endpoints(zcfg: ZenohConfig) -> list[str]:
    """Where the session listens: only the Unix socket in deployment mode, else ``listen``."""
    if zcfg.unix_socket:
        return [f"unixsock-stream/{zcfg.unix_socket}"]
    return list(zcfg.listen)


def _restrict_socket(path: str) -> None:
    """The daemon's Unix socket: owner and group may connect, nobody else (connect(2) needs
    write permission on the socket file). Zenoh creates it with the process umask."""
    os.chmod(path, 0o660)


def open_session(zcfg: ZenohConfig) -> zenoh.Session:
    """Open a session; a bad endpoint raises :class:`ConfigError`, an endpoint in use (or an
    address not on this host yet) :class:`EnvironmentalError`."""
    conf = zenoh_config(zcfg)
    try:
        session = zenoh.open(conf)
    except Exception as e:
        where = ", ".join(listen_endpoints(zcfg)) or "(no listen endpoint)"
        if any(m in str(e) for m in _ENVIRONMENTAL):
            raise EnvironmentalError(
                f"cannot open a Zenoh session on {where}: the endpoint is in use or not "
                f"available on this host (another process holds it?): {_plain(e)}"
            ) from None
        raise ConfigError(
            zcfg.config_file or "[zenoh]",
            "zenoh",
            f"cannot open a Zenoh session on {where}: {_plain(e)}",
        ) from None
    if zcfg.unix_socket:
        try:
            _restrict_socket(zcfg.unix_socket)
        except OSError as e:
            session.close()  # type: ignore[no-untyped-call]
            raise EnvironmentalError(
                f"zenoh.unix_socket: cannot restrict {zcfg.unix_socket} to mode 0660: "
                f"{e.strerror or e}"
            ) from None
    return session
