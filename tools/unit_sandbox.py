#!/usr/bin/env python3
"""Run a command under a systemd unit's kernel-side sandbox, without systemd.

    python tools/unit_sandbox.py systemd/sonard.service -- sonard run --config FILE

The directives that systemd implements with seccomp (and prctl) are read from the unit's
``[Service]`` section and applied to this process through libseccomp (``libseccomp.so.2``, via
ctypes), then the command is exec'ed, so it runs under the same filter it gets on the robot:

- ``SystemCallFilter=`` (allow list + ``~`` removals, the implicit ``@default``; the groups are
  expanded by ``systemd-analyze syscall-filter`` of the installed systemd), action
  ``SystemCallErrorNumber=`` or, unset, kill the process (``Bad system call``, status 159)
- ``SystemCallArchitectures=native`` (libseccomp kills other architectures by default)
- ``MemoryDenyWriteExecute=``, ``RestrictAddressFamilies=``, ``RestrictNamespaces=``,
  ``LockPersonality=``, ``RestrictRealtime=``, ``RestrictSUIDSGID=`` (EPERM/EAFNOSUPPORT rules,
  as systemd's seccomp-util.c builds them, one filter each)
- ``NoNewPrivileges=`` (always set by libseccomp), ``CapabilityBoundingSet=`` (dropped with
  PR_CAPBSET_DROP; as root the command then has no capabilities), ``UMask=``,
  ``Environment=``
- ``User=``/``Group=`` when started as root: the command runs as that user's uid (``nobody``
  where the user does not exist) inside a user namespace that maps it to root, so it behaves
  as an unprivileged process (e.g. SQLite makes no ``fchown`` calls) while it can still read
  a root-only interpreter; files it creates belong to root outside

File-system and cgroup directives (ProtectSystem, PrivateTmp, DevicePolicy, User, …) need
systemd's namespaces and are not emulated; ``--list`` prints what is applied and what is not.
Exit status: the command's (``exec``), 2 on a unit this tool cannot read.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import os
import shlex
import socket
import subprocess
import sys
from pathlib import Path

SCMP_ACT_KILL_PROCESS = 0x80000000
SCMP_ACT_ALLOW = 0x7FFF0000
SCMP_CMP_NE = 1
SCMP_CMP_EQ = 4
SCMP_CMP_MASKED_EQ = 7


def SCMP_ACT_ERRNO(e: int) -> int:  # noqa: N802 - the C macro's name
    return 0x00050000 | (e & 0xFFFF)


class ArgCmp(ctypes.Structure):
    _fields_ = [
        ("arg", ctypes.c_uint),
        ("op", ctypes.c_int),
        ("datum_a", ctypes.c_uint64),
        ("datum_b", ctypes.c_uint64),
    ]


APPLIED = (
    "SystemCallFilter", "SystemCallErrorNumber", "SystemCallArchitectures",
    "MemoryDenyWriteExecute", "RestrictAddressFamilies", "RestrictNamespaces",
    "LockPersonality", "RestrictRealtime", "RestrictSUIDSGID", "NoNewPrivileges",
    "CapabilityBoundingSet", "AmbientCapabilities", "UMask", "Environment", "User", "Group",
)


def read_service(unit: Path) -> list[tuple[str, str]]:
    """(key, value) of the ``[Service]`` section in file order (repeated keys kept)."""
    out: list[tuple[str, str]] = []
    section = ""
    for raw in unit.read_text().splitlines():
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        if section == "Service" and "=" in line:
            k, v = line.split("=", 1)
            out.append((k.strip(), v.strip()))
    return out


def syscall_groups() -> dict[str, list[str]]:
    """The installed systemd's groups: ``@name`` → members (syscalls and ``@groups``)."""
    text = subprocess.run(
        ["systemd-analyze", "syscall-filter", "--no-pager"],
        check=True, capture_output=True, text=True,
    ).stdout
    groups: dict[str, list[str]] = {}
    cur: list[str] | None = None
    for line in text.splitlines():
        if line.startswith("@"):
            cur = groups.setdefault(line.strip(), [])
        elif not line.strip() or not line.startswith(" "):
            cur = None  # the trailing "unlisted" section is not a group
        elif cur is not None and not line.strip().startswith("#"):
            cur.append(line.strip())
    return groups


def expand(names: list[str], groups: dict[str, list[str]]) -> set[str]:
    out: set[str] = set()
    for n in names:
        if n.startswith("@"):
            if n not in groups:
                raise SystemExit(f"unit_sandbox: unknown syscall group {n}")
            out |= expand(groups[n], groups)
        else:
            out.add(n.split(":", 1)[0])
    return out


def allowed_syscalls(entries: list[str], groups: dict[str, list[str]]) -> tuple[bool, set[str]]:
    """systemd's rule: the first entry decides allow- or deny-list; an allow list starts from
    ``@default``; later ``~`` entries remove from an allow list (add to a deny list)."""
    allow_list: bool | None = None
    names: set[str] = set()
    for value in entries:
        if value == "":
            allow_list, names = None, set()
            continue
        invert = value.startswith("~")
        words = value.lstrip("~").split()
        if allow_list is None:
            allow_list = not invert
            if allow_list:
                names = expand(["@default"], groups)
        if allow_list != invert:
            names |= expand(words, groups)
        else:
            names -= expand(words, groups)
    return bool(allow_list), names


Rule = tuple[int, str, list[tuple[int, int, int, int]]]  # action, syscall, comparisons


class Seccomp:
    def __init__(self) -> None:
        path = ctypes.util.find_library("seccomp") or "libseccomp.so.2"
        self.lib = ctypes.CDLL(path, use_errno=True)
        self.lib.seccomp_init.restype = ctypes.c_void_p
        self.lib.seccomp_init.argtypes = [ctypes.c_uint32]
        self.lib.seccomp_rule_add_array.argtypes = [
            ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint, ctypes.POINTER(ArgCmp)]
        self.lib.seccomp_load.argtypes = [ctypes.c_void_p]
        self.lib.seccomp_release.argtypes = [ctypes.c_void_p]
        self.lib.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]

    def nr(self, name: str) -> int:
        return int(self.lib.seccomp_syscall_resolve_name(name.encode()))

    def load(self, default: int, rules: list[Rule]) -> int:
        """One filter: ``rules`` are (action, syscall, [(arg, op, a, b), …]); returns how many
        rules the kernel got (names unknown on this architecture are skipped)."""
        ctx = self.lib.seccomp_init(default)
        if not ctx:
            raise OSError("seccomp_init failed")
        n = 0
        try:
            for action, name, cmps in rules:
                nr = self.nr(name)
                if nr < 0:
                    continue
                arr = (ArgCmp * max(1, len(cmps)))(*[ArgCmp(*c) for c in cmps])
                rc = self.lib.seccomp_rule_add_array(ctx, action, nr, len(cmps), arr)
                if rc == 0:
                    n += 1
                elif rc != -errno.EACCES:  # a pseudo-syscall libseccomp refuses: skip it
                    raise OSError(-rc, f"seccomp_rule_add {name}: {os.strerror(-rc)}")
            rc = self.lib.seccomp_load(ctx)
            if rc != 0:
                raise OSError(-rc, f"seccomp_load: {os.strerror(-rc)}")
        finally:
            self.lib.seccomp_release(ctx)
        return n


def _yes(v: str) -> bool:
    return v.lower() in ("1", "yes", "true", "on")


CLONE_NS = {
    "cgroup": 0x02000000, "ipc": 0x08000000, "net": 0x40000000, "mnt": 0x00020000,
    "pid": 0x20000000, "user": 0x10000000, "uts": 0x04000000,
}


def build_filters(service: list[tuple[str, str]]) -> list[tuple[str, int, list]]:  # type: ignore[type-arg]
    """(name, default action, rules) per filter."""
    cfg: dict[str, list[str]] = {}
    for k, v in service:
        cfg.setdefault(k, []).append(v)
    last = {k: v[-1] for k, v in cfg.items()}
    filters: list[tuple[str, int, list]] = []  # type: ignore[type-arg]
    eperm = SCMP_ACT_ERRNO(errno.EPERM)
    if "SystemCallFilter" in cfg:
        groups = syscall_groups()
        allow_list, names = allowed_syscalls(cfg["SystemCallFilter"], groups)
        en = last.get("SystemCallErrorNumber", "")
        deny = SCMP_ACT_ERRNO(getattr(errno, en)) if en else SCMP_ACT_KILL_PROCESS
        if allow_list:
            filters.append(("SystemCallFilter", deny, [(SCMP_ACT_ALLOW, s, []) for s in names]))
        else:
            filters.append(("SystemCallFilter", SCMP_ACT_ALLOW, [(deny, s, []) for s in names]))
    if _yes(last.get("MemoryDenyWriteExecute", "no")):
        wx = 0x2 | 0x4  # PROT_WRITE | PROT_EXEC
        filters.append(("MemoryDenyWriteExecute", SCMP_ACT_ALLOW, [
            (eperm, "mmap", [(2, SCMP_CMP_MASKED_EQ, wx, wx)]),
            (eperm, "mprotect", [(2, SCMP_CMP_MASKED_EQ, 0x4, 0x4)]),
            (eperm, "pkey_mprotect", [(2, SCMP_CMP_MASKED_EQ, 0x4, 0x4)]),
            (eperm, "shmat", [(2, SCMP_CMP_MASKED_EQ, 0o100000, 0o100000)]),  # SHM_EXEC
        ]))
    if "RestrictAddressFamilies" in cfg:
        # an allow list ("AF_UNIX AF_INET"), a deny list ("~AF_PACKET") or "none"
        allowed: set[int] = set(range(46))
        started = False  # the first entry decides: allow list, or everything but
        for v in cfg["RestrictAddressFamilies"]:
            if v == "":
                allowed, started = set(range(46)), False
                continue
            invert = v.startswith("~")
            if not started and not invert:
                allowed = set()
            started = True
            fams = {getattr(socket, f) for f in v.lstrip("~").split() if f != "none"}
            allowed = allowed - fams if invert else allowed | fams
        filters.append(("RestrictAddressFamilies", SCMP_ACT_ALLOW, [
            (SCMP_ACT_ERRNO(errno.EAFNOSUPPORT), "socket", [(0, SCMP_CMP_EQ, f, 0)])
            for f in range(46) if f not in allowed
        ]))
    ns = last.get("RestrictNamespaces", "no")
    if ns.lower() not in ("no", "false", "0", "off", ""):
        listed = set(ns.lstrip("~").split())
        if _yes(ns):
            blocked = list(CLONE_NS.values())
        elif ns.startswith("~"):
            blocked = [f for n, f in CLONE_NS.items() if n in listed]
        else:
            blocked = [f for n, f in CLONE_NS.items() if n not in listed]
        rules: list = [(SCMP_ACT_ERRNO(errno.ENOSYS), "clone3", [])]  # type: ignore[type-arg]
        for f in blocked:
            rules += [
                (eperm, "unshare", [(0, SCMP_CMP_MASKED_EQ, f, f)]),
                (eperm, "clone", [(0, SCMP_CMP_MASKED_EQ, f, f)]),
                (eperm, "setns", [(1, SCMP_CMP_MASKED_EQ, f, f)]),
            ]
        filters.append(("RestrictNamespaces", SCMP_ACT_ALLOW, rules))
    if _yes(last.get("LockPersonality", "no")):
        # as systemd: personality() with anything but the current one (PER_LINUX) fails
        filters.append(("LockPersonality", SCMP_ACT_ALLOW, [
            (eperm, "personality", [(0, SCMP_CMP_NE, 0, 0)]),
        ]))
    if _yes(last.get("RestrictRealtime", "no")):
        filters.append(("RestrictRealtime", SCMP_ACT_ALLOW, [
            (eperm, "sched_setscheduler", [(1, SCMP_CMP_EQ, p, 0)]) for p in (1, 2, 6)
        ]))
    if _yes(last.get("RestrictSUIDSGID", "no")):
        rules = []
        for bit in (0o4000, 0o2000):
            rules += [
                (eperm, "chmod", [(1, SCMP_CMP_MASKED_EQ, bit, bit)]),
                (eperm, "fchmod", [(1, SCMP_CMP_MASKED_EQ, bit, bit)]),
                (eperm, "fchmodat", [(2, SCMP_CMP_MASKED_EQ, bit, bit)]),
            ]
        filters.append(("RestrictSUIDSGID", SCMP_ACT_ALLOW, rules))
    return filters


def not_applied(service: list[tuple[str, str]]) -> list[str]:
    return sorted({k for k, _ in service} & HARDENING - set(APPLIED))


HARDENING = {
    "ProtectSystem", "ProtectHome", "PrivateTmp", "PrivateDevices", "PrivateUsers",
    "PrivateNetwork", "ProtectKernelTunables", "ProtectKernelModules", "ProtectKernelLogs",
    "ProtectControlGroups", "ProtectClock", "ProtectHostname", "ProtectProc", "ProcSubset",
    "DevicePolicy", "DeviceAllow", "User", "Group", "SupplementaryGroups", "RemoveIPC",
    "IPAddressDeny", "IPAddressAllow", "MemoryMax", "TasksMax", "ReadWritePaths",
    *APPLIED,
}


def apply(service: list[tuple[str, str]]) -> list[str]:
    """Apply the unit's sandbox to this process; a line per applied directive."""
    done: list[str] = []
    cfg = dict(service)
    for k, v in service:
        if k == "Environment":
            for word in shlex.split(v):
                name, _, value = word.partition("=")
                os.environ[name] = value
            done.append(f"Environment={v}")
    if "UMask" in cfg:
        os.umask(int(cfg["UMask"], 8))
        done.append(f"UMask={cfg['UMask']}")
    if "CapabilityBoundingSet" in cfg and cfg["CapabilityBoundingSet"].strip() == "":
        libc = ctypes.CDLL(None, use_errno=True)
        last_cap = int(Path("/proc/sys/kernel/cap_last_cap").read_text())
        dropped = sum(libc.prctl(24, cap, 0, 0, 0) == 0 for cap in range(last_cap + 1))
        done.append(f"CapabilityBoundingSet= (dropped {dropped} capabilities)")
    sc = Seccomp()
    # the system-call filter last: loading a filter is itself a system call it may deny
    filters = sorted(build_filters(service), key=lambda f: f[0] == "SystemCallFilter")
    for name, default, rules in filters:
        n = sc.load(default, rules)
        done.append(f"{name} ({n} rules)")
    return done


_AS_USER = "UNIT_SANDBOX_USER"


def _ids(user: str, group: str) -> tuple[int, int]:
    import grp
    import pwd

    try:
        pw = pwd.getpwnam(user)
        uid, gid = pw.pw_uid, pw.pw_gid
    except KeyError:
        uid = gid = 65534  # nobody
    with contextlib.suppress(KeyError):
        if group:
            gid = grp.getgrnam(group).gr_gid
    return uid, gid


def main(argv: list[str]) -> int:
    if "--" not in argv or len(argv) < 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    k = argv.index("--")
    opts, cmd = argv[:k], argv[k + 1:]
    unit = Path(opts[0])
    try:
        service = read_service(unit)
    except OSError as e:
        print(f"unit_sandbox: {unit}: {e.strerror}", file=sys.stderr)
        return 2
    user = dict(service).get("User", "root")
    if os.geteuid() == 0 and user not in ("root", "0") and not os.environ.get(_AS_USER):
        os.environ[_AS_USER] = user
        uid, gid = _ids(user, dict(service).get("Group", ""))
        os.execvp("unshare", [
            "unshare", "--user", f"--map-user={uid}", f"--map-group={gid}", "--",
            sys.executable, __file__, *argv,
        ])
    done = apply(service)
    if os.environ.get(_AS_USER):
        done.insert(0, f"User={os.environ[_AS_USER]} (as uid {os.geteuid()} in a user namespace)")
    if "--list" in opts:
        for line in done:
            print(f"unit_sandbox: applied {line}", file=sys.stderr)
        print(f"unit_sandbox: not emulated {' '.join(not_applied(service))}", file=sys.stderr)
    if not cmd:
        return 0
    os.execvp(cmd[0], cmd)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
