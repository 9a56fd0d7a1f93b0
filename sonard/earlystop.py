"""A stop (SIGTERM / SIGINT) that arrives while ``sonard run`` is still starting.

The daemon's own handlers are installed on its event loop; before that, numpy, zenoh and the
configuration load. Raising ``SystemExit`` from a signal handler is not enough there: when the
signal lands while importlib runs a weak-reference callback (its module-lock clean-up), Python
prints "Exception ignored in ..." and drops the exception, and the daemon would run on after
the stop. So the handler first records the stop, then raises (not while importlib's own frozen code
runs: there it only records, and the next check point exits); the start-up checks the record
at each step (``raise_if_requested``) and the daemon sets its stop event from it once its loop
handlers are in place (``requested``). Only the standard library: this loads first of all.
"""

from __future__ import annotations

import signal
from types import FrameType

_requested = False


def _on_signal(signum: int, frame: FrameType | None) -> None:
    global _requested
    _requested = True
    if frame is not None and frame.f_code.co_filename.startswith("<frozen importlib"):
        # inside importlib's own machinery (its module-lock weakref callback drops the
        # exception and prints "Exception ignored … Traceback"): the next check point exits
        return
    raise SystemExit(0)


def install() -> None:
    """Record SIGTERM / SIGINT from now on (until the daemon's loop takes them over)."""
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)


def requested() -> bool:
    """A stop arrived during start-up (even one whose ``SystemExit`` Python dropped)."""
    return _requested


def raise_if_requested() -> None:
    """A check point of the start-up: exit 0 as a stop does, if one arrived."""
    if _requested:
        raise SystemExit(0)
