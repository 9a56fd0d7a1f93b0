"""``sonard faults list|show|tail``: read the fault protocol (for operators).

The database is ``--db PATH``, else ``daemon.fault_db`` of ``--config`` (with the same
fallback the daemon uses when that directory is not writable).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import signal
import sys
import time
from typing import Any

from sonard.config.load import load_config
from sonard.errors import ConfigError, SonardError
from sonard.faultlog.store import FaultEntry, FaultLog, open_readonly, resolve_fault_db
from sonard.faults.events import KINDS, SEVERITIES

_AGE = {"s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}


def parse_since(text: str, now: float | None = None) -> float:
    """``--since``: ISO time, epoch seconds, or an age (30s, 10m, 2h, 1d) → epoch seconds."""
    t = text.strip()
    now = time.time() if now is None else now
    if len(t) > 1 and t[-1] in _AGE:
        try:
            return now - float(t[:-1]) * _AGE[t[-1]]
        except ValueError:
            pass
    try:
        return float(t)
    except ValueError:
        pass
    try:
        d = dt.datetime.fromisoformat(t)
    except ValueError:
        raise SonardError(
            f"--since: {text!r} is not an ISO time, epoch seconds or an age like 10m"
        ) from None
    if d.tzinfo is None:
        d = d.replace(tzinfo=dt.UTC)
    return d.timestamp()


def add_parser(sub: Any) -> None:
    p = sub.add_parser("faults", help="read the fault protocol (list, show, tail)")
    p.set_defaults(handler=run, faults_cmd=None)
    sp = p.add_subparsers(dest="faults_cmd", metavar="ACTION")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--db", help="fault database (default: daemon.fault_db of --config)")
        q.add_argument("--config", help="sonard configuration file")
        q.add_argument("--json", action="store_true", help="one JSON record per line")

    ls = sp.add_parser("list", help="the newest entries, oldest first")
    common(ls)
    ls.add_argument("-n", "--limit", type=int, default=50)
    ls.add_argument("--severity", choices=SEVERITIES)
    ls.add_argument("--kind", help=f"one of {', '.join(KINDS)}")
    ls.add_argument("--sensor", type=int, help="entries naming this sensor (0-based)")
    ls.add_argument(
        "--since", help="ISO time (2026-05-01T12:00, UTC unless an offset is given), epoch "
        "seconds, or an age: 30s, 10m, 2h, 1d"
    )
    show = sp.add_parser("show", help="one entry with its evidence")
    common(show)
    show.add_argument("id", type=int)
    tail = sp.add_parser("tail", help="the last entries, then (--follow) new ones as they come")
    common(tail)
    tail.add_argument("-n", "--lines", type=int, default=10)
    tail.add_argument("-f", "--follow", action="store_true")
    tail.add_argument("--interval", type=float, default=0.2, help=argparse.SUPPRESS)
    _add_prune(sp)


def _add_prune(sp: Any) -> None:
    """``sonard faults prune``: retention (sonard/faultlog/retention.py)."""
    pr = sp.add_parser("prune", help="delete or archive entries older than the retention age")
    pr.add_argument("--db", help="fault database (default: daemon.fault_db of --config)")
    pr.add_argument("--config", help="sonard configuration file (daemon.fault_retention_days)")
    pr.add_argument("--older-than-days", type=float,
                    help="retention age (default: daemon.fault_retention_days of --config)")
    pr.add_argument("--archive", help="append the pruned entries to this JSON Lines file")
    pr.add_argument("--dry-run", action="store_true", help="count only, change nothing")
    pr.set_defaults(handler=_prune)


def _prune(args: argparse.Namespace) -> int:
    from sonard.faultlog.retention import prune

    cfg = load_config(args.config) if args.config else None
    days = args.older_than_days
    if days is None and cfg is not None and cfg.daemon.fault_retention_days > 0:
        days = cfg.daemon.fault_retention_days
    if days is None or days <= 0 or days != days:
        raise ConfigError(args.config or "--older-than-days", "daemon.fault_retention_days",
                          "no retention age: give --older-than-days D (> 0) or set the key")
    path = args.db or (resolve_fault_db(cfg.daemon.fault_db)[0] if cfg else None)
    if path is None:
        raise ConfigError("--db", "daemon.fault_db", "give --db or --config")
    r = prune(path, days * 86400.0, archive=args.archive, dry_run=args.dry_run)
    verb = "would prune" if args.dry_run else "pruned"
    print(f"{path}: {verb} {r.pruned} entries older than {days:g} days"
          + (f" (archived to {args.archive})" if args.archive and not args.dry_run else "")
          + f"; kept {r.held} old entries of active faults; {r.remaining} remain")
    return 0


def _iso(t: float) -> str:
    return dt.datetime.fromtimestamp(t, tz=dt.UTC).isoformat(timespec="milliseconds")


def format_entry(e: FaultEntry) -> str:
    sensors = ",".join(str(s) for s in e.sensors) or "-"
    return f"{e.id:>6}  {_iso(e.t)}  {e.severity:<8}  {e.kind:<18}  {sensors:<10}  {e.message}"


def _print(e: FaultEntry, as_json: bool) -> None:
    print(json.dumps(e.as_record()) if as_json else format_entry(e), flush=True)


def _open(args: argparse.Namespace) -> FaultLog:
    if args.db:
        return open_readonly(args.db)
    cfg = load_config(args.config)
    path, _ = resolve_fault_db(cfg.daemon.fault_db)
    return open_readonly(path)


def _stop(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    if args.faults_cmd is None:
        print("sonard faults: choose list, show or tail", file=sys.stderr)
        return 2
    since = None
    if args.faults_cmd == "list":
        if args.kind is not None and args.kind not in KINDS:
            raise SonardError(f"--kind: unknown kind {args.kind!r}; one of {', '.join(KINDS)}")
        if args.since is not None:
            since = parse_since(args.since)
        if args.sensor is not None and args.sensor < 0:
            raise SonardError(f"--sensor: {args.sensor} is not a sensor index (0-based)")
    log = _open(args)
    try:
        if args.faults_cmd == "list":
            entries = log.history(
                limit=args.limit, severity=args.severity, kind=args.kind,
                since_t=since, sensor=args.sensor,
            )
            for e in entries:
                _print(e, args.json)
        elif args.faults_cmd == "show":
            got = log.get(args.id)
            if got is None:
                raise ConfigError(str(log.path), "id", f"no fault-protocol entry {args.id}")
            if args.json:
                _print(got, True)
            else:
                rec = got.as_record()
                rec["time"] = _iso(got.t)
                evidence = rec.pop("evidence", {})
                for k, v in rec.items():
                    print(f"{k:>9}: {json.dumps(v) if isinstance(v, (list, dict)) else v}")
                print(" evidence:")
                assert isinstance(evidence, dict)
                for k, v in evidence.items():  # the diagnosis: kind, size, location, time
                    val = f"{v:.6g}" if isinstance(v, float) else str(v)
                    print(f"   {k:>18}: {val}")
        else:
            entries = log.history(limit=args.lines)
            for e in entries:
                _print(e, args.json)
            last = entries[-1].id if entries else 0
            if args.follow:
                signal.signal(signal.SIGTERM, _stop)
            while args.follow:
                time.sleep(args.interval)
                for e in log.after(last):
                    _print(e, args.json)
                    last = e.id
    except KeyboardInterrupt:
        pass
    finally:
        log.close()
    return 0
