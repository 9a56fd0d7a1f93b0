"""Benchmark of the daemon as deployed: ``sonard run`` as a subprocess on a pty.

For each run the emulator prepares the frames of the run beforehand (so that simulating
does not compete with the daemon for the CPU during the measurement); this process writes them
to a pty at the given rate and a Zenoh session here publishes each cycle's odometry and
subscribes to ``pose`` and ``status``. Measured:

* latency from a frame's last byte written to the pty until its pose arrives here (p50, p99;
  CLOCK_MONOTONIC is system-wide, so both ends use the same clock);
* the daemon's CPU time per cycle and share of one core (``/proc/<pid>/stat``), its RSS;
* cycles dropped (poses missing here, and the daemon's own ``dropped`` counter) and deadline
  misses (the daemon's counter; the deadline is one cycle period);
* a soak: an hour-equivalent of 4 Hz cycles (14 400) at an accelerated rate with the RSS
  sampled every second; memory is flat when the growth after warm-up stays small.

Every run is SLAM (no prior map: the coupled SLAM of ``localization.slam``) on the emulator's
office tour with the fault assessment, as ``sonard run`` without ``daemon.prior_map``.

Goals (issue #7): p99 ≤ 20 ms and CPU ≤ 5 % of a core at 4 Hz, no drops at 40 Hz, flat
memory; (issue #13) the 10-minute 40 Hz soak in SLAM without deadline misses. Prints a table,
then one line of JSON.

    python tools/bench_daemon.py [--quick] [--seconds S] [--soak-cycles N | --soak-minutes M]
                                 [--soak-rate HZ] [--runs 4hz,40hz,soak]

The issue #13 soak alone (10 minutes at 40 Hz, ~3 minutes of frame preparation first):

    python tools/bench_daemon.py --runs soak --soak-minutes 10 --soak-rate 40
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from sonard.bus.keys import Keys
from sonard.bus.pubsub import Subscription
from sonard.bus.session import open_session
from sonard.config.daemon import ZenohConfig
from sonard.config.load import load_config
from sonard.emulator import BoardEmulator, open_pty

TICK = os.sysconf("SC_CLK_TCK")
LOG = os.environ.get("SONARD_BENCH_LOG", "")  # the daemons' stderr, for debugging
PAGE = os.sysconf("SC_PAGE_SIZE")


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / TICK


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds per thread name (``sonard-pipeline_0`` is the pipeline thread)."""
    out: dict[str, float] = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                head, rest = f.read().rsplit(")", 1)
        except OSError:
            continue
        name = head.split("(", 1)[1]
        parts = rest.split()
        out[name] = out.get(name, 0.0) + (int(parts[11]) + int(parts[12])) / TICK
    return out


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * PAGE / 2**20


def stop_fields(path: Path, start: int) -> dict[str, str]:
    """The plain ``key=value`` fields of the daemon's ``sonard stopped`` log line."""
    out: dict[str, str] = {}
    with open(path, errors="replace") as f:
        f.seek(start)
        for line in f:
            if 'msg="sonard stopped"' in line:
                out = dict(kv.split("=", 1) for kv in line.split() if "=" in kv and '"' not in kv)
    return out


def by_minute(
    rows: list[tuple[int, float, float, float]], rate: float
) -> list[dict[str, float]]:
    """Per minute of cycles (in arrival order): the median faults, ekf and total chain ms."""
    n = max(1, int(round(60.0 * rate)))
    out = []
    for k in range(0, len(rows), n):
        a = np.array([r[1:] for r in rows[k : k + n]])
        p = np.median(a, axis=0)
        out.append({"minute": k // n, "faults": round(float(p[0]), 2),
                    "ekf": round(float(p[1]), 2), "total": round(float(p[2]), 2)})
    return out


def prepared(cfg: Any, cycles: int) -> list[tuple[int, bytes, bytes]]:
    """(seq, frame, odom payload) of ``cycles`` emulated cycles, computed before the run."""
    em = BoardEmulator(cfg)
    out = []
    for _ in range(cycles):
        ec = em.next()
        o = ec.odom
        odom = json.dumps({"t": ec.cycle.t, "x_m": o.x, "y_m": o.y, "theta_rad": o.theta})
        out.append((ec.cycle.seq % 65536, ec.frame, odom.encode()))
    return out


RT_PRIORITY = 0  # --rt-priority: SCHED_RR for the feeder and the daemon during a run


def set_rt(priority: int) -> None:
    """SCHED_RR at ``priority`` for this process (inherited by the daemon started next), or
    back to SCHED_OTHER with 0: timings undisturbed by other load on a shared machine."""
    if priority > 0:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
    else:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


async def run_once(
    rate: float, cycles: int, workdir: Path, sample_memory: bool = False
) -> dict[str, Any]:
    port = free_port()
    link = workdir / f"tty-{rate:g}"
    cfg_file = workdir / f"sonard-{rate:g}.toml"
    cfg_file.write_text(
        f"""
[daemon]
robot_id = "bench"
fault_db = "{workdir / f"faults-{rate:g}.sqlite3"}"
cycle_period_s = {1.0 / rate}
status_period_s = 1.0
status_log_period_s = 0.0
publish_echoes = true
[serial]
port = "{link}"
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
[acquisition]
reconnect_initial_s = 0.05
reconnect_max_s = 0.2
link_lost_s = 10.0
"""
    )
    cfg = load_config(cfg_file)
    keys = Keys("bench")
    master, slave, path = open_pty()
    with contextlib.suppress(FileNotFoundError):
        link.unlink()
    link.symlink_to(path)
    frames = prepared(cfg, cycles)
    if RT_PRIORITY:
        set_rt(RT_PRIORITY)
    err_path = Path(LOG) if LOG else workdir / f"daemon-{rate:g}.log"
    err_start = err_path.stat().st_size if err_path.exists() else 0
    err = open(err_path, "a")  # noqa: ASYNC230, SIM115 - closed below
    proc = subprocess.Popen(  # noqa: ASYNC220
        [sys.executable, "-m", "sonard", "run", "--config", str(cfg_file)],
        stdout=subprocess.DEVNULL,
        stderr=err,
    )
    written: dict[int, float] = {}
    latency: dict[int, float] = {}
    statuses: list[dict[str, Any]] = []
    rss: list[tuple[float, float]] = []
    stage_ms: dict[str, list[float]] = {}
    stage_seq: list[tuple[int, float, float, float]] = []  # (seq, faults, ekf, total) ms
    client = None
    try:
        for _ in range(100):
            try:
                client = open_session(ZenohConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"]))
                break
            except Exception:
                await asyncio.sleep(0.1)
        assert client is not None, "daemon did not come up"
        sess = client

        async def feed() -> None:
            """Write the prepared frames at ``rate``: the simulation cost stays out of the
            measurement, the timestamp is taken right after the frame's last byte went out."""
            loop = asyncio.get_running_loop()
            next_t = loop.time()
            for seq, frame, odom in frames:
                odom_pub.put(odom)  # the robot base's odometry of this cycle
                view = memoryview(frame)
                while view:
                    try:
                        view = view[os.write(master, view) :]
                    except BlockingIOError:
                        await asyncio.sleep(0.0005)
                written[seq] = time.monotonic()
                next_t += 1.0 / rate
                await asyncio.sleep(max(0.0, next_t - loop.time()))

        async with (
            Subscription(client, keys.pose, maxsize=100_000) as poses,
            Subscription(client, keys.status, maxsize=10_000) as status,
            Subscription(client, keys.confidence, maxsize=100_000) as confidence,
        ):
            # Zenoh needs a moment (longer while the daemon starts up) before our
            # subscriptions reach its publishers: start once a status record got through
            first = await status.get(15.0)
            statuses.append(json.loads(first.payload))
            # … and a put before the daemon's odometry subscriber matches is dropped
            odom_pub = sess.declare_publisher(keys.odom)
            for _ in range(200):
                if odom_pub.matching_status.matching:
                    break
                await asyncio.sleep(0.05)
            else:
                raise AssertionError("the daemon's odometry subscriber did not match in 10 s")
            await asyncio.sleep(0.5)
            t0 = time.monotonic()
            c0 = cpu_s(proc.pid)
            th0 = thread_cpu_s(proc.pid)

            async def pose_reader() -> None:
                async for r in poses:
                    seq = int(json.loads(r.payload)["seq"])
                    w = written.get(seq)
                    if w is not None and seq not in latency:
                        latency[seq] = r.mono - w

            async def stage_reader() -> None:
                """The chain's own stage times of every cycle (``confidence.timing_ms``)."""
                async for r in confidence:
                    rec = json.loads(r.payload)
                    tm = rec.get("timing_ms") or {}
                    for k in ("extract", "ekf", "map", "faults", "total"):
                        if k in tm:
                            stage_ms.setdefault(k, []).append(float(tm[k]))
                    if "total" in tm:
                        stage_seq.append((int(rec["seq"]), float(tm.get("faults", 0.0)),
                                          float(tm.get("ekf", 0.0)), float(tm["total"])))

            async def status_reader() -> None:
                async for r in status:
                    statuses.append(json.loads(r.payload))

            async def memory() -> None:
                while True:
                    rss.append((time.monotonic() - t0, rss_mb(proc.pid)))
                    await asyncio.sleep(1.0)

            tasks = [
                asyncio.create_task(f())
                for f in (pose_reader, status_reader, stage_reader, memory)
            ]
            await feed()
            await asyncio.sleep(1.5)  # the last poses and a status arrive
            c1 = cpu_s(proc.pid)
            th1 = thread_cpu_s(proc.pid)
            t1 = time.monotonic()
            for t in tasks:
                t.cancel()
    finally:
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
        os.close(master)
        os.close(slave)
        err.close()
        if RT_PRIORITY:
            set_rt(0)
    # the daemon's own account at its stop: collector pauses (docs/daemon.md)
    stopped = stop_fields(err_path, err_start)
    warm = 10
    lat_ms = np.array([1e3 * v for s, v in sorted(latency.items()) if s >= warm])
    got = {s for s in latency if s >= warm}
    expected = set(range(warm, cycles))
    last = statuses[-1] if statuses else {}
    out: dict[str, Any] = {
        "rate_hz": rate,
        "cycles": cycles,
        "latency_p50_ms": round(float(np.percentile(lat_ms, 50)), 3) if lat_ms.size else None,
        "latency_p99_ms": round(float(np.percentile(lat_ms, 99)), 3) if lat_ms.size else None,
        "latency_max_ms": round(float(lat_ms.max()), 3) if lat_ms.size else None,
        "cpu_ms_per_cycle": round(1e3 * (c1 - c0) / max(1, cycles), 3),
        "cpu_share": round((c1 - c0) / (t1 - t0), 4),
        "cpu_ms_per_cycle_pipeline": round(
            1e3
            * sum(v - th0.get(k, 0.0) for k, v in th1.items() if k.startswith("sonard-pipelin"))
            / max(1, cycles),
            3,
        ),
        "rss_mb": round(rss[-1][1], 1) if rss else None,
        "missing_poses": len(expected - got),
        "missing_first": sorted(expected - got)[:10],
        "link": {k: v for k, v in last.get("link", {}).items() if k != "state"},
        "received": last.get("cycles", {}).get("received"),
        "dropped": last.get("cycles", {}).get("dropped"),
        "deadline_misses": last.get("cycles", {}).get("deadline_misses"),
        "processing_p99_ms": last.get("processing_ms", {}).get("p99"),
        "processing_p50_ms": last.get("processing_ms", {}).get("p50"),
        "stages_ms": last.get("stages_ms"),
        "chain_stages_ms": {
            k: {
                "p50": round(float(np.percentile(v, 50)), 3),
                "p99": round(float(np.percentile(v, 99)), 3),
                "max": round(float(np.max(v)), 3),
            }
            for k, v in stage_ms.items()
            if v
        },
        # growth over the run: the chain's median per minute of cycles (seq is mod 65536)
        "chain_p50_ms_by_minute": by_minute(stage_seq, rate),
        "faulty": last.get("faulty"),
        "fault_entries": last.get("fault_entries"),
        "map_segments": last.get("map_segments"),
        "gc_collections": stopped.get("gc_collections"),
        "gc_longest_ms": float(stopped["gc_longest_ms"]) if "gc_longest_ms" in stopped else None,
        "localization_mode": (last.get("localization") or {}).get("mode"),
        "cpu_ms_per_cycle_by_thread": {
            k: round(1e3 * (v - th0.get(k, 0.0)) / max(1, cycles), 3)
            for k, v in sorted(th1.items())
            if v - th0.get(k, 0.0) > 0.0
        },
    }
    if sample_memory and len(rss) > 10:
        a = np.array(rss)
        k = max(1, len(a) // 10)
        base = float(np.median(a[k : 2 * k, 1]))
        end = float(np.median(a[-k:, 1]))
        slope = np.polyfit(a[k:, 0], a[k:, 1], 1)[0] * 3600.0 if len(a) > 2 * k else 0.0
        out.update(
            rss_start_mb=round(base, 1),
            rss_end_mb=round(end, 1),
            rss_growth_mb=round(end - base, 2),
            rss_slope_mb_per_h=round(float(slope), 2),
            rss_samples=len(a),
        )
    return out


async def main(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="sonard-bench-") as d:
        work = Path(d)
        if "4hz" in args.runs:  # p99 needs samples: at least a minute at 4 Hz
            out["4hz"] = await run_once(4.0, int(4 * max(args.seconds, 60.0)), work)
        if "40hz" in args.runs:
            out["40hz"] = await run_once(40.0, int(40 * args.seconds), work)
        if "soak" in args.runs:
            out["soak"] = await run_once(
                args.soak_rate, args.soak_cycles, work, sample_memory=True
            )
    return out


COLS = (
    "rate_hz",
    "cycles",
    "latency_p50_ms",
    "latency_p99_ms",
    "latency_max_ms",
    "processing_p50_ms",
    "processing_p99_ms",
    "cpu_ms_per_cycle",
    "cpu_share",
    "rss_mb",
    "missing_poses",
    "dropped",
    "deadline_misses",
    "map_segments",
)


def cli() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=30.0, help="length of the 4 and 40 Hz runs")
    p.add_argument("--soak-cycles", type=int, default=14_400, help="one hour at 4 Hz")
    p.add_argument(
        "--soak-minutes", type=float, default=None,
        help="soak length in minutes at --soak-rate (instead of --soak-cycles)",
    )
    p.add_argument("--soak-rate", type=float, default=40.0)
    p.add_argument(
        "--runs", default="4hz,40hz,soak",
        help="comma-separated subset of 4hz, 40hz, soak (default: all three)",
    )
    p.add_argument(
        "--rt-priority", type=int, default=0,
        help="run the feeder and the daemon at SCHED_RR priority N (root or CAP_SYS_NICE): "
        "A/B timings on a machine shared with other work (the frames are prepared at normal "
        "priority)",
    )
    p.add_argument("--quick", action="store_true", help="10 s runs, a 2 000-cycle soak")
    args = p.parse_args()
    global RT_PRIORITY
    RT_PRIORITY = args.rt_priority
    if args.quick:
        args.seconds, args.soak_cycles = 10.0, 2000  # (the 4 Hz run stays a minute)
    if args.soak_minutes is not None:
        args.soak_cycles = int(round(60.0 * args.soak_minutes * args.soak_rate))
    args.runs = {r.strip() for r in args.runs.split(",") if r.strip()}
    unknown = args.runs - {"4hz", "40hz", "soak"}
    if unknown or not args.runs:
        p.error(f"--runs: unknown {', '.join(sorted(unknown)) or '(none given)'}")
    res = asyncio.run(main(args))
    print(f"{'run':<6}" + "".join(f"{c:>18}" for c in COLS))
    for name, r in res.items():
        print(f"{name:<6}" + "".join(f"{str(r.get(c)):>18}" for c in COLS))
    for name, r in res.items():
        print(
            f"{name}: daemon stages (p50/p99 ms) "
            + ", ".join(
                f"{k} {v.get('p50')}/{v.get('p99')} max {v.get('max')}"
                for k, v in (r.get("stages_ms") or {}).items()
            )
            + f"; CPU ms per cycle by thread {r.get('cpu_ms_per_cycle_by_thread')}"
        )
        print(
            f"{name}: chain stages (p50/p99 ms) "
            + ", ".join(
                f"{k} {v['p50']}/{v['p99']} max {v['max']}"
                for k, v in (r.get("chain_stages_ms") or {}).items()
            )
            + f"; gc collections (gen 0,1,2) {r.get('gc_collections')}, "
            f"longest {r.get('gc_longest_ms')} ms"
        )
    for name, r in res.items():
        if len(r.get("chain_p50_ms_by_minute") or []) > 1:
            print(
                f"{name}: chain median per minute (faults/ekf/total ms) "
                + ", ".join(
                    f"{m['minute']}: {m['faults']}/{m['ekf']}/{m['total']}"
                    for m in r["chain_p50_ms_by_minute"]
                )
            )
    s = res.get("soak", {})
    if s:
        print(
            f"soak memory: start {s.get('rss_start_mb')} MB, end {s.get('rss_end_mb')} MB, "
            f"growth {s.get('rss_growth_mb')} MB, slope {s.get('rss_slope_mb_per_h')} MB/h; "
            f"map {s.get('map_segments')} segments ({s.get('localization_mode')})"
        )
    goals: dict[str, bool] = {}
    r4, r40 = res.get("4hz"), res.get("40hz")
    if r4 is not None:
        goals["p99_le_20ms_at_4hz"] = (
            r4["latency_p99_ms"] is not None and r4["latency_p99_ms"] <= 20.0
        )
        goals["cpu_le_5pct_at_4hz"] = r4["cpu_share"] <= 0.05
    if r40 is not None:
        goals["no_drops_at_40hz"] = r40["missing_poses"] == 0 and r40["dropped"] == 0
    if s:
        goals["flat_memory"] = s.get("rss_growth_mb") is not None and s["rss_growth_mb"] < 20.0
        if s.get("rate_hz") == 40.0:
            goals["soak_40hz_no_deadline_misses"] = s.get("deadline_misses") == 0
            goals["soak_40hz_no_drops"] = s["missing_poses"] == 0 and s.get("dropped") == 0
    print("goals: " + ", ".join(f"{k}={'ok' if v else 'MISSED'}" for k, v in goals.items()))
    print(json.dumps({"bench": "daemon", **res, "goals": goals}))


if __name__ == "__main__":
    cli()
