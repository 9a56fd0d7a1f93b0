"""Only the daemon speaks for the robot (issue 17): in deployment mode (``sonard run
--unix-socket``, as the systemd unit starts it) the daemon listens only on a Unix socket of
mode 0660, and opens no IP endpoint. A second local user outside the daemon's group cannot
connect (so cannot publish on ``sonard/<robot_id>/**`` or call ``pose/reset``) nor take the
endpoint first; a member of the group (the robot's controller) can. Real users (useradd),
real processes, real Zenoh sessions."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("useradd") is None,
    reason="needs root and useradd to create a second local user",
)

FOE, ALLY = "sonardtf", "sonardta"

# a child that imports what it needs, then becomes USER (no supplementary groups but its
# own), then tries Zenoh; exit 0 = it did what it tried, 3 = refused
CLIENT = r"""
import json, os, pwd, sys, threading, time  # noqa: E401 - all before the drop
import zenoh
user, mode, endpoint, robot = sys.argv[1:5]
u = pwd.getpwnam(user)
os.setgroups(os.getgrouplist(u.pw_name, u.pw_gid)); os.setgid(u.pw_gid); os.setuid(u.pw_uid)
c = zenoh.Config()
c.insert_json5("scouting/multicast/enabled", "false")
if mode == "listen":
    c.insert_json5("listen/endpoints", json.dumps([endpoint]))
else:
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
try:
    s = zenoh.open(c)
except Exception as e:
    print("REFUSED", e); sys.exit(3)
if mode == "listen":
    print("LISTENING"); s.close(); sys.exit(0)
got = []
sub = s.declare_subscriber(f"sonard/{robot}/status", lambda smp: got.append(1))
s.put(f"sonard/{robot}/safety/stop", b'{"reason": "fake"}')
replies = list(s.get(f"sonard/{robot}/pose/reset?x_m=0;y_m=0;theta_rad=0", timeout=5.0))
end = time.monotonic() + 10
while not got and time.monotonic() < end:
    time.sleep(0.05)
print("CONNECTED", len(got), len(replies)); s.close()
sys.exit(0 if got else 4)
"""


def run(cmd: list[str]) -> None:
    subprocess.run(cmd, check=False, capture_output=True)


@pytest.fixture(scope="module")
def users() -> Iterator[None]:
    for name in (FOE, ALLY):
        run(["userdel", name])
    # the daemon runs as root here, so its socket's group is root (gid 0): the ally is in it
    subprocess.run(["useradd", "-M", "-N", "-s", "/usr/sbin/nologin", FOE], check=True)
    subprocess.run(["useradd", "-M", "-N", "-G", "root", "-s", "/usr/sbin/nologin", ALLY],
                   check=True)
    try:
        yield
    finally:
        for name in (FOE, ALLY):
            run(["userdel", name])


def as_user(
    user: str, mode: str, endpoint: str, robot: str = "acl"
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", CLIENT, user, mode, endpoint, robot],
        capture_output=True, text=True, timeout=60, check=False,
    )


def listening_tcp_inodes(pid: int) -> set[str]:
    socks = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                socks.add(target[8:-1])
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in socks:  # LISTEN
                out.add(f[9])
    return out


def test_foreign_user_is_refused_a_group_member_is_served(users: None) -> None:
    base = Path(tempfile.mkdtemp(prefix="sonard-acl-", dir="/tmp"))
    try:
        # worst case: the socket in a world-traversable directory; its mode alone keeps the
        # foreign user out
        base.chmod(0o755)
        sock = base / "zenoh.sock"
        cfg = base / "sonard.toml"
        cfg.write_text(
            f'[daemon]\nrobot_id = "acl"\nfault_db = "{base / "f.sqlite3"}"\n'
            'status_period_s = 0.5\nstatus_log_period_s = 0\n[serial]\nport = "emulator"\n'
        )
        d = subprocess.Popen(
            [sys.executable, "-m", "sonard", "run", "--config", str(cfg), "--unix-socket",
             str(sock)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )
        try:
            end = time.monotonic() + 60
            while not (sock.exists() and (sock.stat().st_mode & 0o777) == 0o660):
                assert d.poll() is None, d.communicate()[1]
                assert time.monotonic() < end
                time.sleep(0.05)
            endpoint = f"unixsock-stream/{sock}"
            foe = as_user(FOE, "connect", endpoint)
            assert foe.returncode == 3, (foe.stdout, foe.stderr)
            assert "REFUSED" in foe.stdout
            ally = as_user(ALLY, "connect", endpoint)
            assert ally.returncode == 0, (ally.stdout, ally.stderr)
            assert "CONNECTED" in ally.stdout
            assert listening_tcp_inodes(d.pid) == set()  # no IP endpoint at all
        finally:
            d.terminate()
            _, err = d.communicate(timeout=30)
        assert d.returncode == 0, err
    finally:
        shutil.rmtree(base, ignore_errors=True)


def test_foreign_user_cannot_take_the_endpoint_first(users: None) -> None:
    base = Path(tempfile.mkdtemp(prefix="sonard-acl-", dir="/tmp"))
    try:
        base.chmod(0o755)
        run_dir = base / "run"  # as the unit's RuntimeDirectory: 0750, the service's
        run_dir.mkdir(mode=0o750)
        run_dir.chmod(0o750)
        foe = as_user(FOE, "listen", f"unixsock-stream/{run_dir / 'zenoh.sock'}")
        assert foe.returncode == 3, (foe.stdout, foe.stderr)
        assert not (run_dir / "zenoh.sock").exists()
    finally:
        shutil.rmtree(base, ignore_errors=True)
