"""As an operator runs it (real subprocesses, real Zenoh on loopback): no silent simulation,
causes in the log and in ``status``, one clock on the bus, the health level."""

from __future__ import annotations

import json
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import time
import tty
from pathlib import Path
from typing import Any

import pytest

from sonard.bus.keys import Keys
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig

SONARD = [sys.executable, "-m", "sonard"]


def sonard(*args: str, timeout: float = 60, **kw: Any) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SONARD, *args], capture_output=True, text=True, timeout=timeout,
                          **kw)


def write_cfg(tmp_path: Path, port: int, serial: str | None, extra: str = "") -> Path:
    cfg = tmp_path / "sonard.toml"
    text = (
        f'[daemon]\nrobot_id = "op"\nfault_db = "{tmp_path / "faults.sqlite3"}"\n'
        "status_period_s = 0.25\n"
        f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n'
    )
    if serial is not None:
        text += f'[serial]\nport = "{serial}"\n'
    cfg.write_text(text + extra)
    return cfg


def collect(port: int, names: set[str], until: float, want: int = 2) -> dict[str, list[Any]]:
    """Samples of the robot "op"'s keys until each name has ``want`` or the deadline."""
    keys = Keys("op")
    got: dict[str, list[Any]] = {}
    end = time.monotonic() + until
    # the daemon's listener first (its start-up takes seconds on a loaded machine; a session
    # opened before it would wait out Zenoh's growing reconnect delay)
    while time.monotonic() < end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            break
        except OSError:
            time.sleep(0.1)
    s = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
    sub = s.declare_subscriber(keys.all)
    try:
        while time.monotonic() < end and any(len(got.get(n, [])) < want for n in names):
            r = sub.try_recv()
            if r is None:
                time.sleep(0.02)
                continue
            name = keys.name_of(str(r.key_expr))
            got.setdefault(name, []).append(json.loads(r.payload.to_bytes()))
    finally:
        sub.undeclare()
        s.close()  # type: ignore[no-untyped-call]
    return got


def stop(p: subprocess.Popen[str]) -> str:
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=15)
    assert p.returncode == 0, err
    return err


# -- no silent simulation ------------------------------------------------------------------


def test_run_with_a_config_without_serial_port_exits_2_naming_the_key(tmp_path: Path,
                                                                    port: int) -> None:
    cfg = write_cfg(tmp_path, port, None)
    t0 = time.monotonic()
    p = sonard("run", "--config", str(cfg))
    assert p.returncode == 2
    assert f"{cfg}: serial.port: not set" in p.stderr
    assert '"emulator"' in p.stderr  # says how to ask for the emulator
    assert time.monotonic() - t0 < 30  # at once: before Zenoh or the pipeline start


def test_check_config_warns_about_a_replay_only_file_and_the_emulator(tmp_path: Path,
                                                                     port: int) -> None:
    p = sonard("check-config", str(write_cfg(tmp_path, port, None)))
    assert p.returncode == 0, p.stderr
    assert "warning" in p.stderr
    assert "serial.port: not set" in p.stderr
    assert "sonard run refuses this file" in p.stderr
    p = sonard("check-config", str(write_cfg(tmp_path, port, "emulator")))
    assert p.returncode == 0
    assert "SIMULATED" in p.stderr


def test_emulator_is_said_everywhere_with_one_clock(tmp_path: Path, port: int) -> None:
    """serial.port = "emulator": a warning, status WARN with the reason, ``source`` and the
    UTC wall-clock ``t`` (with ``t_mono``) in status, pose, lines, confidence, echoes; the
    terminal line shows level and source."""
    cfg = write_cfg(tmp_path, port, "emulator")
    master, slave = os.openpty()
    tty.setraw(slave)
    p = subprocess.Popen([*SONARD, "run", "--config", str(cfg)], stdout=slave,
                         stderr=subprocess.PIPE, text=True)
    os.close(slave)
    try:
        names = {"status", "pose", "lines", "confidence", "echoes"}
        got = collect(port, names, until=30.0, want=3)
        w = sonard("watch", "status", "-n", "1", "--robot-id", "op", "--connect",
                   f"tcp/127.0.0.1:{port}")
        assert w.returncode == 0, w.stderr
        assert w.stdout.startswith("status {")
        assert '"source":"emulator"' in w.stdout
        assert '"level":"WARN"' in w.stdout
        screen = b""
        end = time.monotonic() + 5
        while time.monotonic() < end and b"emulator" not in screen:
            r, _, _ = select.select([master], [], [], 0.3)
            if r:
                screen += os.read(master, 65536)
    finally:
        err = stop(p)
        os.close(master)
    assert "SIMULATED cycles" in err
    assert re.search(r"level=warning .*SIMULATED", err)
    now = time.time()
    for name in names:
        assert name in got, (name, sorted(got))
        for rec in got[name]:
            assert rec["source"] == "emulator", (name, rec)
            assert abs(rec["t"] - now) < 60, (name, rec["t"])  # wall clock, not monotonic
            assert "t_mono" in rec
            assert abs(rec["t_mono"] - time.monotonic()) < 60
    status = got["status"][-1]
    assert status["level"] == "WARN"
    assert any("emulator" in r for r in status["reasons"])
    line = screen.decode("utf-8", "replace")
    assert "sonard WARN" in line
    assert "emulator" in line


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare") or not shutil.which("ip"),
                    reason="needs root, unshare and ip for a private loopback")
def test_run_without_any_config_is_the_emulator_demo_with_a_warning(tmp_path: Path) -> None:
    """``sonard run`` alone (``make run``): the emulator, said in a warning. In its own network
    namespace so the default endpoint tcp/127.0.0.1:7447 cannot clash."""
    inner = f"ip link set lo up && exec {sys.executable} -m sonard run"
    log = tmp_path / "stderr.log"
    with log.open("w") as f:
        p = subprocess.Popen(["unshare", "--net", "sh", "-c", inner], cwd=tmp_path,
                             stdout=subprocess.DEVNULL, stderr=f, text=True,
                             env={**os.environ, "STATE_DIRECTORY": str(tmp_path)})
    try:
        end = time.monotonic() + 40
        while time.monotonic() < end and p.poll() is None:
            if "first cycle processed" in log.read_text():
                break
            time.sleep(0.2)
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)  # the daemon, through unshare's exec
        p.wait(timeout=20)
    assert p.returncode == 0
    err = log.read_text()
    assert "SIMULATED cycles" in err
    assert "first cycle processed" in err


# -- causes in the log -----------------------------------------------------------------------


def test_serial_open_failure_logged_once_with_cause_and_in_status(tmp_path: Path,
                                                                  port: int) -> None:
    dev = tmp_path / "no-such-dir" / "ttySONAR"
    cfg = write_cfg(tmp_path, port, str(dev), "[acquisition]\nlink_lost_s = 0.5\n")
    p = subprocess.Popen([*SONARD, "run", "--config", str(cfg)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    try:
        got = collect(port, {"status"}, until=25.0, want=3)
        time.sleep(1.5)  # several more failed opens (backoff 0.1, 0.2, 0.4 … s)
    finally:
        err = stop(p)
    opens = [ln for ln in err.splitlines() if "cannot open" in ln]
    assert len(opens) == 1, err  # once per change of cause
    assert str(dev) in opens[0]
    assert "No such file or directory" in opens[0]
    status = got["status"][-1]
    assert status["level"] in ("ERROR", "STALE")
    assert any(str(dev) in r and "No such file or directory" in r for r in status["reasons"])
    assert "No such file or directory" in status["link"]["state"]["last_error"]
    # the critical fault entry (link lost → safety stop) is logged at level error
    assert re.search(r"level=error .*fault critical: link_lost", err), err


def test_bad_zenoh_endpoint_or_config_file_exits_2_naming_the_key(tmp_path: Path) -> None:
    cfg = tmp_path / "z.toml"
    cfg.write_text('[serial]\nport = "emulator"\n[zenoh]\nlisten = ["tcp/127.0.0.1"]\n')
    for cmd in ("check-config", "run"):
        args = [cmd, str(cfg)] if cmd == "check-config" else [cmd, "--config", str(cfg)]
        p = sonard(*args)
        assert p.returncode == 2, (cmd, p.stderr)
        assert "zenoh.listen[0]" in p.stderr
        assert "PROTOCOL/ADDRESS:PORT" in p.stderr
        assert ".rs:" not in p.stderr  # no raw Rust location
    cfg.write_text('[zenoh]\nconnect = ["tpc/127.0.0.1:7447"]\n')
    p = sonard("check-config", str(cfg))
    assert p.returncode == 2
    assert "zenoh.connect[0]" in p.stderr
    assert "unknown protocol 'tpc'" in p.stderr
    missing = tmp_path / "zenoh.json5"
    cfg.write_text(f'[zenoh]\nconfig_file = "{missing}"\n')
    p = sonard("check-config", str(cfg))
    assert p.returncode == 2
    assert f"{missing}: zenoh.config_file: no such file" in p.stderr
    missing.write_text("{ mode: 'peer', listen: [ }")
    p = sonard("check-config", str(cfg))
    assert p.returncode == 2
    assert "zenoh.config_file" in p.stderr


# -- one clock: replay keeps the recorded times ----------------------------------------------


def test_replay_keeps_the_recorded_times_and_says_replay(tmp_path: Path) -> None:
    cycles = tmp_path / "c.jsonl"
    out = tmp_path / "r.jsonl"
    p = sonard("sim", "--scenario", "office", "--cycles", "6", "--out", str(cycles))
    assert p.returncode == 0, p.stderr
    p = sonard("replay", str(cycles), "--config", str(Path(__file__).parents[2] / "config" /
               "xr4000.toml"), "--out", str(out), "--quiet")
    assert p.returncode == 0, p.stderr
    recorded = [json.loads(ln)["t"] for ln in cycles.read_text().splitlines()]
    results = [json.loads(ln) for ln in out.read_text().splitlines()]
    assert [r["t"] for r in results] == recorded
    assert {r["source"] for r in results} == {"replay"}


def test_shipped_configs_name_their_serial_port() -> None:
    """``make run CONFIG=config/maid.toml`` (README) runs: every shipped file names the port."""
    for name in ("maid.toml", "xr4000.toml"):
        p = sonard("check-config", str(Path(__file__).parents[2] / "config" / name))
        assert p.returncode == 0, p.stderr
        assert "not set" not in p.stderr
        assert "SIMULATED" in p.stderr  # both are the emulator demo
