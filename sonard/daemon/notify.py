"""systemd's sd_notify protocol over ``$NOTIFY_SOCKET`` (a unix datagram socket).

``READY=1`` after the first processed cycle, ``WATCHDOG=1`` from the processing path (so a hung
pipeline misses the watchdog and systemd restarts the service), ``STOPPING=1`` on shutdown,
``STATUS=…`` for ``systemctl status``. Without ``NOTIFY_SOCKET`` every call is a no-op.
"""

from __future__ import annotations

import logging
import os
import socket
import time

log = logging.getLogger("sonard.daemon")


class Notifier:
    """Sends sd_notify datagrams; watchdog pings are rate-limited to half the interval."""

    def __init__(self, env: dict[str, str] | None = None) -> None:
        e = dict(os.environ) if env is None else env
        addr = e.get("NOTIFY_SOCKET", "")
        if addr.startswith("@"):  # abstract namespace
            addr = "\0" + addr[1:]
        self.address = addr
        self._sock: socket.socket | None = None
        if addr:
            try:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                self._sock.setblocking(False)
            except OSError as ex:
                log.warning("sd_notify unavailable: %s", ex)
                self._sock = None
        usec = e.get("WATCHDOG_USEC", "")
        pid = e.get("WATCHDOG_PID", "")
        self.watchdog_s: float | None = None
        if usec.isdigit() and (not pid or pid == str(os.getpid())):
            self.watchdog_s = int(usec) / 1e6
        self._last_ping = -1e18
        self.ready_sent = False
        self.sent = 0

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def send(self, message: str) -> bool:
        if self._sock is None:
            return False
        try:
            self._sock.sendto(message.encode("utf-8"), self.address)
        except OSError as ex:
            log.debug("sd_notify %r failed: %s", message, ex)
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> None:
        if not self.ready_sent:
            self.ready_sent = True
            self.send("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self) -> None:
        """``WATCHDOG=1``, at most every half watchdog interval (every call if no interval)."""
        now = time.monotonic()
        every = self.watchdog_s / 2 if self.watchdog_s else 0.0
        if now - self._last_ping >= every:
            self._last_ping = now
            self.send("WATCHDOG=1")

    def status(self, text: str) -> None:
        self.send(f"STATUS={text}")

    def stopping(self) -> None:
        self.send("STOPPING=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
