"""``[daemon]``, ``[serial]`` and ``[zenoh]`` (interfaces.md section 1b)."""

from __future__ import annotations

import re
from typing import Annotated, Literal

from pydantic import AfterValidator, Field

from sonard.config.base import Section


class DaemonConfig(Section):
    robot_id: Annotated[str, Field(
        min_length=1, pattern=r"^[A-Za-z0-9_\-]+$",
        description="robot name in the Zenoh keys sonard/<robot_id>/…")] = "robot"
    fault_db: str = "/var/lib/sonard/faults.sqlite3"  # SQLite fault log file (path)
    # sonard faults prune deletes entries older than this (days; 0: keep everything);
    # an entry of a still active fault is never pruned
    fault_retention_days: Annotated[float, Field(ge=0.0)] = 0.0  # prune age (days); 0 = keep all
    cycle_period_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.25  # measurement cycle period (s)
    status_period_s: Annotated[float, Field(gt=0.0)] = 1.0  # status record period (s)
    map_period_s: Annotated[float, Field(gt=0.0)] = 1.0  # map consolidate/publish period (s)
    publish_echoes: bool = True  # publish each cycle's echoes
    log_level: Literal["debug", "info", "warning", "error"] = "info"  # lowest level logged
    # a map file (interfaces.md 4) to localise against; empty: build the map (SLAM)
    prior_map: str = ""  # map file to localise against; "" = SLAM
    # backpressure: at most this many received, unprocessed cycles wait; older ones are dropped
    max_pending_cycles: Annotated[int, Field(ge=1)] = 4  # queued cycles; older dropped
    # plain status log line period when stdout is not a terminal (0: never)
    status_log_period_s: Annotated[float, Field(ge=0.0)] = 10.0  # log period, no tty (s); 0 = off
    # how often the link monitor checks for a lost link and error storms
    link_check_period_s: Annotated[float, Field(gt=0.0)] = 0.25  # link monitor check period (s)
    # a stop that has not finished after this long (a thread stuck in a library): every
    # thread's stack goes to stderr (the journal) and the process exits 1; below the unit's
    # TimeoutStopSec = 5 s, so the log says where it hung instead of systemd's SIGKILL
    stop_timeout_s: Annotated[float, Field(gt=0.0)] = 4.0  # stop watchdog: stacks, exit 1 (s)


class SerialConfig(Section):
    port: str = "emulator"  # serial device; "emulator" or "" = board emulator
    baudrate: Annotated[int, Field(gt=0)] = 115200  # serial line speed (baud)

    @property
    def use_emulator(self) -> bool:
        return self.port in ("", "emulator")


_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_OTHER_PROTOCOLS = ("unixsock-stream", "unixpipe", "serial", "vsock")
_HOST_PORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")


def check_endpoint(value: str) -> str:
    """A Zenoh locator ``PROTOCOL/ADDRESS:PORT`` (optionally ``?metadata`` / ``#config``)."""
    proto, sep, rest = value.partition("/")
    address = rest.split("?", 1)[0].split("#", 1)[0]
    example = "expected PROTOCOL/ADDRESS:PORT, e.g. tcp/127.0.0.1:7447"
    if not sep or proto not in _IP_PROTOCOLS + _OTHER_PROTOCOLS:
        known = ", ".join(_IP_PROTOCOLS + _OTHER_PROTOCOLS)
        raise ValueError(f"{value!r}: unknown protocol {proto!r} (known: {known}); {example}")
    if proto in _OTHER_PROTOCOLS:
        if not address:
            raise ValueError(f"{value!r}: no address after {proto}/")
        return value
    m = _HOST_PORT.match(address)
    if m is None:
        raise ValueError(f"{value!r}: not ADDRESS:PORT; {example}")
    if not 0 <= int(m.group(2)) <= 65535:
        raise ValueError(f"{value!r}: port {m.group(2)} out of range 0..65535")
    return value


Endpoint = Annotated[str, AfterValidator(check_endpoint)]


class ZenohConfig(Section):
    mode: Literal["peer", "client"] = "peer"  # Zenoh session mode
    listen: list[Endpoint] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:7447"], description="endpoints listened on")
    connect: list[Endpoint] = Field(default_factory=list)  # endpoints connected to
    config_file: str = ""  # Zenoh config file (JSON5); "" = none
    # deployment mode (the systemd unit's): listen only on this Unix socket, made 0660 (owner
    # and the daemon's group); `listen` is then not used and no IP endpoint is opened
    unix_socket: str = ""  # path of the daemon's only endpoint (mode 0660); "" = TCP listen
