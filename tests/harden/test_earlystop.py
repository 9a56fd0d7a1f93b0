"""A stop during ``sonard run``'s start-up is kept even when Python drops its exception."""

from __future__ import annotations

import subprocess
import sys

# A SIGTERM that lands inside a weak-reference callback (as importlib's module-lock clean-up
# is): the handler's SystemExit is printed as "Exception ignored" and dropped, and the
# interpreter runs on. The stop must still be on record for the next check point.
CALLBACK = "def callback(ref):\n    os.kill(os.getpid(), signal.SIGTERM)\n" \
    "    for _ in range(1000):\n        pass\n"


def _stop_in_callback(filename: str) -> str:
    """The script: a SIGTERM sent from a weak-reference callback whose code says it is from
    ``filename``, then the check point."""
    return f"""
import os, signal, weakref
from sonard import earlystop
earlystop.install()
class Target: pass
target = Target()
ns = {{"os": os, "signal": signal}}
exec(compile({CALLBACK!r}, {filename!r}, "exec"), ns)
ref = weakref.ref(target, ns["callback"])
del target
print("ran on after the stop; requested =", earlystop.requested(), flush=True)
earlystop.raise_if_requested()
print("ran past the check point", flush=True)
"""


DROPPED_STOP = _stop_in_callback("<string>")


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


# A SIGTERM that lands inside an extension module's initialisation: CPython turns the
# handler's SystemExit into "ImportError: initialization failed" (seen with scipy.signal under
# load, exit 1 with a traceback). The stop is on record, so the command exits 0 as a stop does.
STOP_IN_EXTENSION_INIT = """
import os, signal, sys
import sonard.cli as cli
from sonard import earlystop
earlystop.install()
def main():
    try:  # as the interpreter does around an extension module's init function
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):
            pass
    except SystemExit as e:
        raise ImportError("initialization failed") from e
    return 0 if {stop} else 3
if not {stop}:
    def main():
        raise ImportError("initialization failed")
cli.main = main
cli.entry()
"""


def test_a_stop_that_broke_an_import_during_start_up_exits_0_without_a_traceback() -> None:
    done = subprocess.run([sys.executable, "-c", STOP_IN_EXTENSION_INIT.format(stop=True)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert "stopped during start-up (ImportError: initialization failed)" in done.stderr


def test_an_import_that_fails_without_a_stop_is_still_an_error() -> None:
    done = subprocess.run([sys.executable, "-c", STOP_IN_EXTENSION_INIT.format(stop=False)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert "ImportError: initialization failed" in done.stderr


# The same callback as importlib's own frozen code runs it (its module-lock clean-up is
# ``_get_module_lock.<locals>.cb`` in "<frozen importlib._bootstrap>"): the handler only
# records the stop there, so nothing is printed, and the next check point exits.
IN_IMPORTLIB = _stop_in_callback("<frozen importlib._bootstrap>")


def test_a_stop_inside_importlib_is_recorded_quietly_and_exits_at_the_next_check_point() -> None:
    done = subprocess.run(
        [sys.executable, "-c", IN_IMPORTLIB], capture_output=True, text=True, timeout=60
    )
    assert "Traceback" not in done.stderr
    assert "Exception ignored" not in done.stderr
    assert done.stdout.splitlines() == ["ran on after the stop; requested = True"]
    assert done.returncode == 0
