"""``sonard run`` and ``sonard watch`` as an operator runs them (real subprocesses)."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
import tty
from pathlib import Path

from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig

SONARD = [sys.executable, "-m", "sonard"]


def test_run_bad_config_exits_2_naming_the_key(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[daemon]\ncycle_period = 0.25\n")
    p = subprocess.run(
        [*SONARD, "run", "--config", str(cfg)], capture_output=True, text=True, timeout=30
    )
    assert p.returncode == 2
    assert "daemon.cycle_period" in p.stderr
    assert "unknown key" in p.stderr


def test_run_exits_1_when_the_zenoh_endpoint_is_in_use(tmp_path: Path, port: int) -> None:
    """Another process holding the endpoint is the environment, not the configuration: exit 1
    (the unit restarts the service), never 2 (RestartPreventExitStatus would keep it down)."""
    blocker = open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    try:
        cfg = tmp_path / "c.toml"
        cfg.write_text(
            f'[daemon]\nfault_db = "{tmp_path / "f.db"}"\n[serial]\nport = "emulator"\n'
            f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n'
        )
        p = subprocess.run(
            [*SONARD, "run", "--config", str(cfg)], capture_output=True, text=True, timeout=30
        )
        assert p.returncode == 1, p.stderr
        assert "cannot open a Zenoh session" in p.stderr
        assert "in use" in p.stderr
        assert "Traceback" not in p.stderr
    finally:
        blocker.close()


def test_embedded_emulator_live_status_watch_and_fallback_db(tmp_path: Path, port: int) -> None:
    """No serial port: the built-in emulator; a terminal gets a live status line; the fault
    database falls back to $STATE_DIRECTORY when the configured directory is not writable."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[daemon]\nfault_db = "/proc/sonard-not-writable/faults.sqlite3"\nrobot_id = "cli"\n'
        f'status_period_s = 0.25\n[serial]\nport = "emulator"\n'
        f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n'
    )
    state = tmp_path / "state"
    master, slave = os.openpty()
    tty.setraw(slave)
    env = {**os.environ, "STATE_DIRECTORY": str(state)}
    proc = subprocess.Popen(
        [*SONARD, "run", "--config", str(cfg)],
        stdout=slave,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    os.close(slave)
    try:
        screen = b""
        end = time.monotonic() + 20
        while time.monotonic() < end and b"pose (+" not in screen:
            r, _, _ = select.select([master], [], [], 0.5)
            if r:
                screen += os.read(master, 65536)
        text = screen.decode("utf-8", "replace")
        assert "\r\x1b[Ksonard " in text  # redrawn in place
        assert "Hz" in text
        assert "link up" in text
        w = subprocess.run(
            [
                *SONARD,
                "watch",
                "pose",
                "confidence",
                "--robot-id",
                "cli",
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "-n",
                "4",
            ],
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert w.returncode == 0, w.stderr
        lines = w.stdout.splitlines()
        assert len(lines) == 4
        name, _, body = lines[0].partition(" ")
        assert name in ("pose", "confidence")
        assert "seq" in json.loads(body)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(5) == 0
        assert proc.stderr is not None
        err = proc.stderr.read()
        assert "not writable" in err
        assert (state / "faults.sqlite3").is_file()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
