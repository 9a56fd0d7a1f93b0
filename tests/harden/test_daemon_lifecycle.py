"""The daemon's edges (issue 17): SIGTERM at any moment of ``sonard run`` exits 0 (real
subprocesses); the input subscriptions' queue drops appear in ``status``."""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from sonard.bus.keys import Keys
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.daemon.status import status
from tests.conftest import free_tcp_port
from tests.daemon.test_service import Pty, make_cfg, matched_publisher, pty_pair, start

__all__ = ["pty_pair"]  # the fixture, re-used


def catches_sigterm(pid: int) -> bool:
    """Whether the process has a SIGTERM handler (``SigCgt`` in /proc/PID/status)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    cgt = next(int(ln.split()[1], 16) for ln in text.splitlines() if ln.startswith("SigCgt:"))
    return bool(cgt & (1 << (signal.SIGTERM - 1)))


def test_sigterm_at_any_moment_of_start_up_and_running_exits_0(tmp_path: Path) -> None:
    # The handler is the first thing sonard's code does (before numpy, zenoh, pydantic load);
    # from then on — imports, configuration, the fault database and session opening, the
    # warm-up, steady running — every moment exits 0, never -15. (Before it, only the
    # interpreter's own start-up runs; systemd counts a SIGTERM death it caused as clean.)
    delays = [0.0, 0.05, 0.15, 0.3, 0.5, 0.8, 1.2, 2.0, 4.0]
    procs = []
    for k, delay in enumerate(delays):
        cfg = tmp_path / f"c{k}.toml"
        cfg.write_text(
            f'[daemon]\nfault_db = "{tmp_path / f"f{k}.db"}"\nstatus_log_period_s = 0\n'
            f'[serial]\nport = "emulator"\n'
            f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_tcp_port()}"]\n'
        )
        log = (tmp_path / f"err{k}.log").open("w")  # a file, not a pipe nobody reads yet
        p = subprocess.Popen(
            [sys.executable, "-m", "sonard", "run", "--config", str(cfg)],
            stdout=subprocess.DEVNULL, stderr=log, text=True,
        )
        log.close()
        procs.append((delay, p, time.monotonic()))
    windows = []
    for _, p, t0 in procs:
        while not catches_sigterm(p.pid):
            assert p.poll() is None
            assert time.monotonic() - t0 < 30
            time.sleep(0.001)
        windows.append(time.monotonic() - t0)
    t_ready = time.monotonic()
    for delay, p, _ in sorted(procs, key=lambda x: x[0]):
        time.sleep(max(0.0, t_ready + delay - time.monotonic()))
        p.send_signal(signal.SIGTERM)
    for k, (delay, p, _) in enumerate(procs):
        try:
            p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGUSR1)  # every thread's stack into its log
            time.sleep(1.0)
            p.kill()
            p.wait()
            err = (tmp_path / f"err{k}.log").read_text()
            why = f"no exit 60 s after SIGTERM at {delay} s:\n{err[-12000:]}"
            raise AssertionError(why) from None
        err = (tmp_path / f"err{k}.log").read_text()
        assert p.returncode == 0, (delay, p.returncode, err[-2000:])
        assert "Traceback" not in err, (delay, err)
    print(f"SIGTERM handler in place {min(windows):.3f}..{max(windows):.3f} s after spawn")


async def test_input_queue_drops_are_in_status(tmp_path: Path, port: int, pty_pair: Pty) -> None:
    cfg = make_cfg(tmp_path, port, pty_pair.path)
    d, task = await start(cfg)
    client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    keys = Keys("t")
    try:
        for _ in range(100):
            if "laser" in d.st.subscriptions and "odom" in d.st.subscriptions:
                break
            await asyncio.sleep(0.05)
        laser = await matched_publisher(client, keys.laser)
        scan = json.dumps({"t": 1.0, "angle_min_rad": 0.0, "angle_increment_rad": 0.01,
                           "ranges_m": [1.0, 2.0]}).encode()
        # the event loop is busy (this coroutine does not yield) while 100 scans arrive: the
        # laser queue (8 deep) keeps the newest, the rest are dropped and counted
        for _ in range(100):
            laser.put(scan)
        time.sleep(1.0)  # noqa: ASYNC251 - blocking the loop on purpose: they all arrive
        await asyncio.sleep(0.5)
        rec = status(d.st, d.source)
        drops = rec["input_queue_drops"]
        assert set(drops) == {"odom", "laser"}
        assert drops["laser"] == d.st.subscriptions["laser"].dropped
        assert drops["laser"] > 0
        assert drops["laser"] + d.st.validator.accepted["laser"] == 100
        assert drops["odom"] == 0
        assert rec["bad_input"] == {"odom": 0, "laser": 0}
    finally:
        d.stop_event.set()
        assert await asyncio.wait_for(task, 5) == 0
        client.close()


# a daemon as `sonard run` has it (stop watchdog, logs on stderr), in a subprocess; the
# script after it changes one thing and ends by running it
DAEMON_SCRIPT = """
import asyncio, json, sys, time
from sonard.config.load import parse_config
from sonard.daemon.logs import setup_logging
from sonard.daemon.service import Daemon

daemon = {"fault_db": sys.argv[1], "status_log_period_s": 0, **json.loads(sys.argv[3])}
cfg = parse_config({"daemon": daemon, "serial": {"port": "emulator"},
                    "zenoh": {"listen": [sys.argv[2]]}})
setup_logging("info")
"""


@contextlib.contextmanager
def daemon_script(
    tmp_path: Path, script: str, **daemon: object
) -> Iterator[tuple[subprocess.Popen[str], Path]]:
    """The daemon of DAEMON_SCRIPT + ``script`` running, and its stderr log; killed after."""
    log_path = tmp_path / "err.log"
    with log_path.open("w") as log:
        p = subprocess.Popen(
            [sys.executable, "-c", DAEMON_SCRIPT + script, str(tmp_path / "f.db"),
             f"tcp/127.0.0.1:{free_tcp_port()}", json.dumps(daemon)],
            stdout=subprocess.DEVNULL, stderr=log, text=True,
        )
    try:
        yield p, log_path
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def wait_in_log(p: subprocess.Popen[str], log_path: Path, text: str, within_s: float) -> None:
    end = time.monotonic() + within_s
    while text not in log_path.read_text():
        assert p.poll() is None, log_path.read_text()
        assert time.monotonic() < end, log_path.read_text()
        time.sleep(0.1)


def stop_and_time(p: subprocess.Popen[str], log_path: Path) -> tuple[int, float, str]:
    """SIGTERM once the first cycle is processed: (exit code, seconds to exit, stderr)."""
    wait_in_log(p, log_path, "first cycle processed", 60)
    p.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    code = p.wait(timeout=30)
    return code, time.monotonic() - t0, log_path.read_text()


STUCK_STOP = """
def stuck_in_a_library(self):  # as a teardown that never returns would
    time.sleep(120)

Daemon._close_resources = stuck_in_a_library
sys.exit(asyncio.run(Daemon(cfg, stop_watchdog=True).run()))
"""


def test_a_stop_stuck_in_teardown_ends_in_stop_timeout_with_every_stack(tmp_path: Path) -> None:
    # the unit gives a stop 5 s before SIGKILL; the watchdog ends it first and says where
    with daemon_script(tmp_path, STUCK_STOP, stop_timeout_s=1.0) as (p, log_path):
        code, took, err = stop_and_time(p, log_path)
    assert code == 1, err
    assert took >= 1.0, took  # not before the timeout
    assert "stuck_in_a_library" in err, err  # where it hung
    assert err.count("Thread 0x") >= 2, err  # every thread's stack


STALLED_LOOP = """
def blocking_call_on_the_loop():  # as a library call that never yields would
    print("stalling", file=sys.stderr, flush=True)
    time.sleep(6.0)

async def main():
    d = Daemon(cfg, stop_watchdog=True)
    task = asyncio.create_task(d.run())
    await d.started.wait()
    asyncio.get_running_loop().call_later(0.5, blocking_call_on_the_loop)
    return await task

sys.exit(asyncio.run(main()))
"""


def test_a_stalled_event_loop_writes_every_stack_and_the_daemon_goes_on(tmp_path: Path) -> None:
    with daemon_script(tmp_path, STALLED_LOOP) as (p, log_path):
        wait_in_log(p, log_path, "Timeout (0:00:04)!", 90)
        time.sleep(3.0)  # the stall ends; the daemon carries on
        assert p.poll() is None, log_path.read_text()
        p.send_signal(signal.SIGTERM)
        code = p.wait(timeout=30)
    err = log_path.read_text()
    assert code == 0, err
    assert "blocking_call_on_the_loop" in err, err  # the stack says where the loop stood


STALLED_START = """
import sonard.daemon.service as service

real_odom_in = service.inputs.odom_in

async def declaring_that_blocks(st):  # as a Zenoh declaration stuck on the loop would
    print("stalling", file=sys.stderr, flush=True)
    time.sleep(6.0)
    await real_odom_in(st)

service.inputs.odom_in = declaring_that_blocks
sys.exit(asyncio.run(Daemon(cfg, stop_watchdog=True).run()))
"""


def test_a_loop_stalled_in_a_task_start_is_dumped_too(tmp_path: Path) -> None:
    # the hang seen once: the loop blocked while the tasks started, before the watch ran
    with daemon_script(tmp_path, STALLED_START) as (p, log_path):
        wait_in_log(p, log_path, "Timeout (0:00:04)!", 90)
        wait_in_log(p, log_path, "first cycle processed", 60)  # and then it goes on
        p.send_signal(signal.SIGTERM)
        code = p.wait(timeout=30)
    err = log_path.read_text()
    assert code == 0, err
    assert "declaring_that_blocks" in err, err


STUCK_ODOM_TEARDOWN = """
import sonard.daemon.service as service

real_odom_in = service.inputs.odom_in

async def undeclaring_that_blocks(st):  # as a subscriber's teardown stuck on the loop would
    try:
        await real_odom_in(st)
    finally:
        print("stuck in teardown", file=sys.stderr, flush=True)
        time.sleep(120)

service.inputs.odom_in = undeclaring_that_blocks
"""
RUN = "sys.exit(asyncio.run(Daemon(cfg, stop_watchdog=True).run()))\n"
STUCK_TASK_END = STUCK_ODOM_TEARDOWN + RUN


def test_a_task_stuck_in_its_teardown_ends_the_stop_in_stop_timeout(tmp_path: Path) -> None:
    # the hang seen under load (no exit, nothing on stderr after SIGINT): a task that does not
    # end when the task group cancels it held the stop before the shutdown's own watchdog
    with daemon_script(tmp_path, STUCK_TASK_END, stop_timeout_s=1.0) as (p, log_path):
        code, took, err = stop_and_time(p, log_path)
    assert "stuck in teardown" in err, err
    assert code == 1, err
    assert 1.0 <= took < 20, took
    assert "undeclaring_that_blocks" in err, err  # the stack says where it stood


FAILED_TASK_STUCK_TEARDOWN = STUCK_ODOM_TEARDOWN + """
async def failing(st):
    await asyncio.sleep(2.0)
    raise RuntimeError("a task fails")

service.inputs.laser_in = failing
""" + RUN


def test_a_failed_task_with_another_stuck_in_teardown_ends_in_stop_timeout(
    tmp_path: Path,
) -> None:
    # a task failure ends the group as a stop does: the watchdog must be armed before the
    # other tasks' teardown, not only in the shutdown after the group
    with daemon_script(tmp_path, FAILED_TASK_STUCK_TEARDOWN, stop_timeout_s=1.0) as (p, log):
        wait_in_log(p, log, "stuck in teardown", 90)
        t0 = time.monotonic()
        code = p.wait(timeout=30)
        took = time.monotonic() - t0
    err = log.read_text()
    assert code == 1, err
    assert took < 10, took
    assert "Timeout (0:00:01)!" in err, err
    assert "undeclaring_that_blocks" in err, err
