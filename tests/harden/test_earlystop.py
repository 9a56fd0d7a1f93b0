"""A stop during ``sonard run``'s start-up is kept even when Python drops its exception."""

from __future__ import annotations

import subprocess
import sys

# A SIGTERM that lands inside a weak-reference callback (as importlib's module-lock clean-up
# is): the handler's SystemExit is printed as "Exception ignored" and dropped, and the
# interpreter runs on. The stop must still be on record for the next check point.
DROPPED_STOP = """
import os, signal, weakref
from sonard import earlystop
earlystop.install()
class Target: pass
target = Target()
def callback(ref):
    os.kill(os.getpid(), signal.SIGTERM)
    for _ in range(1000):
        pass
ref = weakref.ref(target, callback)
del target
print("ran on after the stop; requested =", earlystop.requested(), flush=True)
earlystop.raise_if_requested()
print("ran past the check point", flush=True)
"""


def test_a_stop_whose_exception_python_dropped_still_exits_0_at_the_next_check_point() -> None:
    done = subprocess.run(
        [sys.executable, "-c", DROPPED_STOP], capture_output=True, text=True, timeout=60
    )
    assert "Exception ignored" in done.stderr  # the case itself: the SystemExit was dropped
    assert done.stdout.splitlines() == ["ran on after the stop; requested = True"]
    assert done.returncode == 0


def test_without_a_stop_the_check_points_let_start_up_go_on() -> None:
    code = (
        "from sonard import earlystop\n"
        "earlystop.install()\n"
        "earlystop.raise_if_requested()\n"
        "print(earlystop.requested())\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "False"
    assert done.returncode == 0
