"""sd_notify over a real unix datagram socket."""

from __future__ import annotations

import socket
from pathlib import Path

from sonard.daemon.notify import Notifier


def test_ready_watchdog_stopping_reach_the_socket(tmp_path: Path) -> None:
    path = str(tmp_path / "notify")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind(path)
    srv.settimeout(2.0)
    try:
        n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "10000000"})
        assert n.watchdog_s == 10.0
        n.ready("first cycle processed")
        n.ready()  # only once
        n.watchdog()
        n.watchdog()  # rate-limited: within half the interval
        n.stopping()
        got = [srv.recv(4096).decode() for _ in range(3)]
        assert got == ["READY=1\nSTATUS=first cycle processed", "WATCHDOG=1", "STOPPING=1"]
        n.close()
    finally:
        srv.close()


def test_abstract_socket_and_absent_socket() -> None:
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind("\0sonard-test-notify")
    srv.settimeout(2.0)
    try:
        n = Notifier({"NOTIFY_SOCKET": "@sonard-test-notify"})
        n.watchdog()
        assert srv.recv(100) == b"WATCHDOG=1"
    finally:
        srv.close()
    off = Notifier({})
    assert not off.enabled
    off.ready()
    assert off.sent == 0


def test_watchdog_pid_of_another_process_disables_watchdog() -> None:
    n = Notifier({"WATCHDOG_USEC": "1000", "WATCHDOG_PID": "1"})
    assert n.watchdog_s is None
