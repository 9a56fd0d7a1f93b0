"""The systemd unit as shipped: ``sonard run`` under the unit's own system-call filter.

``tools/unit_sandbox.py`` applies the unit's seccomp directives (SystemCallFilter and the
others systemd builds with seccomp) through libseccomp and execs the daemon, so a filter that
kills the daemon (``Bad system call``, status 159) fails here. In CI (``CI`` set) a missing
libseccomp or systemd-analyze is a failure, not a skip.
"""

from __future__ import annotations

import ctypes.util
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "sonard.service"
SANDBOX = [sys.executable, str(ROOT / "tools" / "unit_sandbox.py"), str(UNIT)]
SONARD = str(Path(sys.executable).parent / "sonard")


def _need(ok: bool, what: str) -> None:
    if not ok:
        if os.environ.get("CI"):
            pytest.fail(f"{what} missing in CI (.ci/run installs it)")
        pytest.skip(f"{what} not available")


@pytest.fixture
def sandbox() -> list[str]:
    _need(ctypes.util.find_library("seccomp") is not None, "libseccomp")
    _need(shutil.which("systemd-analyze") is not None, "systemd-analyze")
    return SANDBOX


def unit_values(key: str) -> list[str]:
    return [
        line.split("=", 1)[1].strip()
        for line in UNIT.read_text().splitlines()
        if line.startswith(f"{key}=")
    ]


def test_the_filter_is_enforced(sandbox: list[str]) -> None:
    """Control: a call of the denied @resources set (sched_setaffinity) is killed."""
    code = "import os; os.sched_setaffinity(0, os.sched_getaffinity(0)); print('alive')"
    p = subprocess.run([*sandbox, "--", sys.executable, "-c", code], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == -signal.SIGSYS, (p.returncode, p.stderr)
    assert "alive" not in p.stdout
    # W+X memory is refused (MemoryDenyWriteExecute), not killed
    code = (
        "import mmap; "
        "mmap.mmap(-1, 4096, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)"
    )
    p = subprocess.run([*sandbox, "--", sys.executable, "-c", code], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 1, p.stderr
    assert "PermissionError" in p.stderr
    # a netlink socket is refused (RestrictAddressFamilies)
    code = "import socket; socket.socket(socket.AF_NETLINK, socket.SOCK_RAW)"
    p = subprocess.run([*sandbox, "--", sys.executable, "-c", code], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 1, p.stderr
    assert "Address family not supported" in p.stderr


def test_daemon_runs_10_s_on_the_emulator_under_the_units_filter(
    sandbox: list[str], tmp_path: Path, port: int
) -> None:
    cfg = tmp_path / "sonard.toml"
    cfg.write_text(
        f'[daemon]\nfault_db = "{tmp_path / "faults.sqlite3"}"\nstatus_log_period_s = 1.0\n'
        f'[serial]\nport = "emulator"\n'
        f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n'
    )
    log = tmp_path / "stderr.log"
    with log.open("w") as f:
        p = subprocess.Popen(
            [*sandbox, "--list", "--", SONARD, "run", "--config", str(cfg)],
            stdout=subprocess.DEVNULL, stderr=f, text=True,
        )
    # start-up (imports) can take long on a loaded machine: 10 s from the first cycle on
    end = time.monotonic() + 90.0
    while time.monotonic() < end and p.poll() is None:
        if "first cycle processed" in log.read_text():
            break
        time.sleep(0.2)
    end = time.monotonic() + 10.0
    while time.monotonic() < end and p.poll() is None:
        time.sleep(0.2)
    alive = p.poll() is None
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=20)
    err = log.read_text()
    assert alive, f"the daemon died under the unit's filter (status {p.returncode}):\n{err}"
    assert p.returncode == 0, err
    assert "applied SystemCallFilter" in err
    assert "applied MemoryDenyWriteExecute" in err
    assert "first cycle processed" in err
    # the start line names the fault decisions' time base beside the cycle period
    assert re.search(r'msg="sonard started" .*cycle_period_s=0\.25 .*fault_evidence_period_s=0\.25',
                     err), err
    m = re.search(r'msg="sonard stopped" processed=(\d+)', err)
    assert m is not None, err
    assert int(m.group(1)) >= 10, err  # 10 s at 4 Hz: about 40


def test_security_rating_ok_or_better() -> None:
    _need(shutil.which("systemd-analyze") is not None, "systemd-analyze")
    p = subprocess.run(
        ["systemd-analyze", "security", "--offline=yes", "--no-pager", str(UNIT)],
        capture_output=True, text=True, timeout=60,
    )
    m = re.search(r"Overall exposure level for \S+: ([\d.]+) (\w+)", p.stdout + p.stderr)
    assert m is not None, p.stdout + p.stderr
    assert m.group(2) in ("OK", "SAFE"), m.group(0)
    assert float(m.group(1)) <= 2.0


def test_documentation_and_exec_start_point_at_the_installed_venv() -> None:
    """Documentation= names files the wheel installs into the venv that ExecStart runs."""
    (exec_start,) = unit_values("ExecStart")
    venv = Path(exec_start.split()[0]).parent.parent
    docs = " ".join(unit_values("Documentation")).split()
    assert docs
    pyproject = (ROOT / "pyproject.toml").read_text()
    for uri in docs:
        assert uri.startswith("file://"), uri
        path = Path(uri.removeprefix("file://"))
        rel = path.relative_to(venv)  # inside the venv's prefix
        assert rel.parts[:3] == ("share", "doc", "sonard"), rel
        assert (ROOT / "docs" / path.name).exists() or (ROOT / path.name).exists()
        assert path.name in pyproject  # listed in [tool.setuptools.data-files]


def test_sandbox_tool_refuses_a_missing_unit(tmp_path: Path) -> None:
    p = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "unit_sandbox.py"), str(tmp_path / "x"), "--",
         "true"], capture_output=True, text=True, timeout=30,
    )
    assert p.returncode == 2
    assert "No such file" in p.stderr


def test_sandbox_follows_systemds_list_rules(sandbox: list[str]) -> None:
    """The first entry decides allow or deny list; later entries add or (``~``) remove."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("unit_sandbox", ROOT / "tools" /
                                                  "unit_sandbox.py")
    assert spec is not None
    assert spec.loader is not None
    us = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(us)
    groups = us.syscall_groups()
    allow, names = us.allowed_syscalls(["@system-service", "~@privileged @resources", "mbind"],
                                       groups)
    assert allow
    assert "mbind" in names
    assert "sched_setaffinity" not in names
    assert "execve" in names  # @default is implied by an allow list
    allow, names = us.allowed_syscalls(["~@mount", "~@reboot"], groups)
    assert not allow
    assert {"mount", "reboot"} <= names

    def denied(*values: str) -> set[int]:
        f = dict((n, r) for n, _, r in us.build_filters(
            [("RestrictAddressFamilies", v) for v in values]))
        return {cmp[0][2] for _, _, cmp in f["RestrictAddressFamilies"]}

    import socket

    assert socket.AF_NETLINK in denied("AF_UNIX AF_INET", "AF_INET6")
    assert socket.AF_INET6 not in denied("AF_UNIX AF_INET", "AF_INET6")
    assert denied("~AF_PACKET") == {socket.AF_PACKET}
