"""The systemd unit's resource and isolation additions (issue 17) shown not to break the
daemon: MemoryMax and TasksMax against what ``sonard run`` really uses, no IP socket at all in
the unit's deployment mode (so IPAddressDeny=any costs nothing), and PrivateUsers keeping the
serial device reachable through a group that is not mapped into the user namespace."""

from __future__ import annotations

import grp
import os
import pwd
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT

UNIT = ROOT / "systemd" / "sonard.service"


def unit_value(key: str) -> str:
    (v,) = [ln.split("=", 1)[1].strip() for ln in UNIT.read_text().splitlines()
            if ln.startswith(f"{key}=")]
    return v


def size_bytes(v: str) -> int:
    m = re.fullmatch(r"(\d+)([KMG]?)", v)
    assert m, v
    return int(m.group(1)) * {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30}[m.group(2)]


def proc_status(pid: int) -> dict[str, str]:
    out = {}
    for ln in Path(f"/proc/{pid}/status").read_text().splitlines():
        k, _, v = ln.partition(":")
        out[k] = v.strip()
    return out


def ip_sockets(pid: int) -> int:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            t = os.readlink(fd)
        except OSError:
            continue
        if t.startswith("socket:["):
            inodes.add(t[8:-1])
    n = 0
    for table in ("tcp", "tcp6", "udp", "udp6", "raw", "raw6"):
        for ln in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            n += ln.split()[9] in inodes
    return n


def test_unit_declares_the_strict_additions() -> None:
    text = UNIT.read_text()
    for line in ("IPAddressDeny=any", "IPAddressAllow=localhost", "PrivateUsers=yes",
                 "RuntimeDirectory=sonard", "RuntimeDirectoryMode=0750"):
        assert f"\n{line}\n" in text, line
    assert "--unix-socket %t/sonard/zenoh.sock" in unit_value("ExecStart")
    assert size_bytes(unit_value("MemoryMax")) > 0
    assert int(unit_value("TasksMax")) > 0


def test_daemon_stays_well_inside_memory_and_tasks_max_and_opens_no_ip_socket(
    tmp_path: Path,
) -> None:
    mem_max = size_bytes(unit_value("MemoryMax"))
    tasks_max = int(unit_value("TasksMax"))
    cfg = tmp_path / "sonard.toml"
    cfg.write_text(f'[daemon]\nfault_db = "{tmp_path / "f.sqlite3"}"\nstatus_log_period_s = 0\n'
                   '[serial]\nport = "emulator"\n')
    log = (tmp_path / "err.log").open("w")
    p = subprocess.Popen(
        [sys.executable, "-m", "sonard", "run", "--config", str(cfg),
         "--unix-socket", str(tmp_path / "zenoh.sock")],
        stdout=subprocess.DEVNULL, stderr=log,
    )
    log.close()
    peak_rss = peak_threads = 0
    first = None
    try:
        end = time.monotonic() + 90
        while time.monotonic() < end:
            assert p.poll() is None, (tmp_path / "err.log").read_text()
            st = proc_status(p.pid)
            peak_rss = max(peak_rss, int(st["VmHWM"].split()[0]) * 1024)
            peak_threads = max(peak_threads, int(st["Threads"]))
            if first is None and "first cycle processed" in (tmp_path / "err.log").read_text():
                first = time.monotonic()
            if first is not None and time.monotonic() - first > 8.0:
                break
            time.sleep(0.25)
        assert first is not None, (tmp_path / "err.log").read_text()
        assert ip_sockets(p.pid) == 0  # deployment mode: nothing for IPAddressDeny to cut
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=30)
    assert p.returncode == 0
    print(f"peak RSS {peak_rss / 2**20:.0f} MiB of MemoryMax {mem_max / 2**20:.0f} MiB, "
          f"peak threads {peak_threads} of TasksMax {tasks_max}")
    assert 2 * peak_rss < mem_max
    assert 2 * peak_threads < tasks_max


@pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("useradd") is None,
    reason="needs root and useradd (a service user in a user namespace)",
)
def test_private_users_keeps_the_serial_device_reachable_through_dialout() -> None:
    """PrivateUsers=yes maps only the service's user and group into its user namespace; the
    device's group (dialout, from SupplementaryGroups) shows as nobody inside, yet the kernel
    still grants the access: the open uses the real group ids."""
    user = "sonardtu"
    subprocess.run(["userdel", user], capture_output=True, check=False)
    subprocess.run(["useradd", "-M", "-N", "-s", "/usr/sbin/nologin", user], check=True)
    d = Path(tempfile.mkdtemp(dir="/tmp"))
    try:
        d.chmod(0o755)
        dev = d / "ttyUSB9"
        dev.write_bytes(b"")
        group = grp.getgrnam("dialout").gr_gid
        os.chown(dev, 0, group)
        dev.chmod(0o660)
        u = pwd.getpwnam(user)
        code = (
            "import ctypes, os, sys\n"
            f"os.setgroups([{group}]); os.setgid({u.pw_gid}); os.setuid({u.pw_uid})\n"
            "libc = ctypes.CDLL(None, use_errno=True)\n"
            "libc.prctl(4, 1, 0, 0, 0)\n"  # PR_SET_DUMPABLE: write our own id maps
            "assert libc.unshare(0x10000000) == 0, ctypes.get_errno()\n"  # CLONE_NEWUSER
            f"open('/proc/self/uid_map', 'w').write('{u.pw_uid} {u.pw_uid} 1')\n"
            "open('/proc/self/setgroups', 'w').write('deny')\n"
            f"open('/proc/self/gid_map', 'w').write('{u.pw_gid} {u.pw_gid} 1')\n"
            f"assert {group} not in os.getgroups(), os.getgroups()\n"
            f"open({str(dev)!r}, 'r+b').close()\n"
            "print('opened')\n"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=30, check=False)
        assert r.returncode == 0, r.stderr
        assert "opened" in r.stdout
    finally:
        shutil.rmtree(d, ignore_errors=True)
        subprocess.run(["userdel", user], capture_output=True, check=False)
