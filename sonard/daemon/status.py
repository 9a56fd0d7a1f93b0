"""The status task (``daemon.status_period_s``): the ``status`` record on Zenoh, sd_notify
``STATUS=``, and the operator's terminal line (or a log line when not on a terminal).

``level`` is the health at a glance, with ROS diagnostics' levels (docs/zenoh.md):
``STALE`` no cycle processed for ``STALE_PERIODS`` cycle periods (or none yet); ``ERROR`` the
link is down or a critical fault is active; ``WARN`` a warning fault is active, cycles missed
their deadline or were dropped in the last ``RECENT_S`` seconds, the pose is lost, bad input
arrived recently, the filter has no odometry (:func:`missing_odometry`), or the cycles are
simulated (the emulator); else ``OK``. ``reasons`` says why, one short text per cause, worst
first.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from typing import Any

import numpy as np

from sonard.daemon.state import CycleSource, DaemonState, odom_max_age_s

log = logging.getLogger("sonard.daemon")

LEVELS = ("OK", "WARN", "ERROR", "STALE")  # diagnostic_msgs/DiagnosticStatus 0..3
STALE_PERIODS = 4.0
RECENT_S = 10.0


def health(st: DaemonState, s: dict[str, Any], now: float) -> tuple[str, list[str]]:
    """(level, reasons) of a status record ``s`` at monotonic time ``now``."""
    found: list[tuple[int, str]] = []
    last = st.last_cycle_mono
    stale_s = STALE_PERIODS * st.period
    if last is None:
        found.append((3, "no cycle processed yet"))
    elif now - last > stale_s:
        found.append((3, f"no cycle processed for {now - last:.1f} s"))
    link = s["link"]
    if not link["up"]:
        state = link.get("state")
        cause = state.get("last_error") if isinstance(state, dict) else ""
        found.append((2, f"serial link down: {cause}" if cause else "serial link down"))
    for f in s["active_faults"]:
        sensors = ",".join(map(str, f["sensors"]))
        text = f"{f['kind']}" + (f" (sensors {sensors})" if sensors else "")
        found.append((2 if f["severity"] == "critical" else 1, f"{f['severity']} fault {text}"))
    misses = sum(1 for m in st.miss_marks if now - m <= RECENT_S)
    if misses:
        found.append((1, f"{misses} cycles over the deadline in {RECENT_S:g} s"))
    drops = sum(n for m, n in st.drop_marks if now - m <= RECENT_S)
    if drops:
        found.append((1, f"{drops} cycles dropped (backlog) in {RECENT_S:g} s"))
    missing = missing_odometry(st, now)
    if missing is not None:
        found.append((1, missing))
    pose = s.get("pose")
    if isinstance(pose, dict) and pose.get("lost"):
        found.append((1, "pose lost"))
    if st.source_kind == "emulator":
        found.append((1, "simulated cycles (built-in emulator), not the robot's sensors"))
    if not found:
        return "OK", []
    found.sort(key=lambda f: -f[0])
    return LEVELS[found[0][0]], [r for _, r in found]


def missing_odometry(st: DaemonState, now: float) -> str | None:
    """Why the localising filter has no odometry at monotonic time ``now`` (None: it has, or
    nothing localises yet): it then predicts a random walk, and the map being built is no
    fault model (docs/faults.md)."""
    proc = st.processor
    if proc is None or proc.localizer is None or st.last_cycle_mono is None:
        return None
    t_odom = st.odom_history.newest_mono
    if t_odom is None:
        return f"no odometry received on {st.keys.odom}"
    if now - t_odom > odom_max_age_s(st.period):
        return f"no odometry for {now - t_odom:.1f} s on {st.keys.odom}"
    return None


def status(st: DaemonState, source: CycleSource | None = None) -> dict[str, Any]:
    now = time.monotonic()
    marks = [m for m in st.rate_marks if now - m <= 5.0]
    rate = (
        (len(marks) - 1) / (marks[-1] - marks[0])
        if len(marks) > 1 and marks[-1] > marks[0]
        else 0.0
    )
    rec = st.last_record or {}
    link: dict[str, Any] = {"up": st.monitor.link_up}
    ls = st.monitor.stats
    link.update(
        frames=ls.frames,
        late=ls.late,
        lost_cycles=ls.lost_cycles,
        duplicates=ls.duplicates,
        out_of_order=ls.out_of_order,
        links_lost=ls.links_lost,
    )
    if source is not None:
        with contextlib.suppress(Exception):
            link["decoder"] = source.counters.as_dict()
        with contextlib.suppress(Exception):
            s = source.state
            link["state"] = s.as_dict() if hasattr(s, "as_dict") else str(s)
    record: dict[str, Any] = {
        "t": time.time(),
        "t_mono": now,
        "source": st.source_kind,
        "level": "OK",
        "reasons": [],
        "uptime_s": round(now - st.started_mono, 3),
        "seq": rec.get("seq"),
        "rate_hz": round(rate, 3),
        "cycles": {
            "received": st.counters.received,
            "processed": st.counters.processed,
            "dropped": st.counters.dropped_backlog,
            "deadline_misses": st.counters.deadline_misses,
        },
        "latency_ms": st.latency_ms.summary(),
        "processing_ms": st.processing_ms.summary(),
        "stages_ms": {
            "queue": st.queue_ms.summary(),
            "return": st.return_ms.summary(),
            "publish": st.publish_ms.summary(),
            "chain_cpu": st.chain_cpu_ms.summary(),
            "gc": st.gc.summary(),
        },
        "link": link,
        "faulty": st.processor.assessor.declared if st.processor is not None else [],
        "active_faults": [
            {"severity": e.severity, "kind": e.kind, "sensors": list(e.sensors)}
            for e in st.active.values()
        ],
        "fault_entries": st.counters.fault_entries,
        "lines": len(rec.get("lines") or []),
        "pose": rec.get("pose"),
        "map_segments": len(st.map_snapshot.get("segments", [])),
        "localization": localization_status(st),
        "bad_input": dict(st.validator.rejected),
        "bad_input_kinds": dict(st.validator.kinds),
        # input messages dropped because the subscriber's bounded queue was full (oldest first)
        "input_queue_drops": {k: sub.dropped for k, sub in st.subscriptions.items()},
    }
    record["level"], record["reasons"] = health(st, record, now)
    return record


def localization_status(st: DaemonState) -> dict[str, Any] | None:
    """The filter's mode and its odometry calibration (a drifting wheel shows here)."""
    proc = st.processor
    if proc is None or proc.localizer is None:
        return None
    mode = f"{proc.cfg.localization.slam}_slam" if proc.slam else "prior_map"
    cal = proc.localizer.calibration  # a tuple read at once; the worker replaces the state
    odom = (
        None
        if len(cal) != 3
        else {"trans_scale": cal[0], "rot_scale": cal[1], "heading_drift_rad_per_m": cal[2]}
    )
    return {"mode": mode, "odom_calibration": odom}


def status_line(s: dict[str, Any]) -> str:
    pose = s.get("pose")
    ptxt = (
        f"({pose['x_m']:+.2f}, {pose['y_m']:+.2f}, {np.degrees(pose['theta_rad']):+.0f}°)"
        + (" LOST" if pose.get("lost") else "")
        if pose
        else "(none)"
    )
    lat = s["latency_ms"]
    ltxt = f"{lat['p50']:.1f}/{lat['p99']:.1f} ms" if lat["p50"] is not None else "-"
    link = "up" if s["link"]["up"] else "DOWN"
    level = s.get("level", "OK")
    why = f" ({s['reasons'][0]})" if level != "OK" and s.get("reasons") else ""
    return (
        f"sonard {level}{why}  {s.get('source', '?')}  {s['rate_hz']:4.1f} Hz  seq {s['seq']}"
        f"  link {link}  lines {s['lines']:2d}"
        f"  pose {ptxt}  map {s['map_segments']}  faults {len(s['active_faults'])}"
        f"  latency p50/p99 {ltxt}  dropped {s['cycles']['dropped']}"
        f"  late {s['cycles']['deadline_misses']}"
    )


def status_line_end(st: DaemonState) -> None:
    out = st.status_out
    if out is not None and out.isatty():
        with contextlib.suppress(Exception):
            out.write("\n")
            out.flush()


async def status_loop(st: DaemonState, source: CycleSource) -> None:
    every = st.cfg.daemon.status_period_s
    log_every = st.cfg.daemon.status_log_period_s
    last_log = time.monotonic()
    out = st.status_out
    tty = out is not None and out.isatty()
    odom_missing = False
    while True:
        await asyncio.sleep(every)
        s = status(st, source)
        missing = missing_odometry(st, time.monotonic())
        if (missing is not None) != odom_missing:  # said once per episode, in the journal
            odom_missing = missing is not None
            if missing is not None:
                log.warning("%s: the pose is predicted as a random walk and the map being "
                            "built is no fault model until it comes", missing)
            else:
                log.info("odometry arrives again on %s", st.keys.odom)
        assert st.pubs is not None
        st.pubs.put("status", s)
        line = status_line(s)
        st.notifier.status(line)
        if tty and out is not None:
            out.write("\r\x1b[K" + line)
            out.flush()
        elif log_every > 0 and time.monotonic() - last_log >= log_every:
            last_log = time.monotonic()
            log.info(line)
