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

Goals (issue #7): p99 ≤ 20 ms and CPU ≤ 5 % of a core at 4 Hz, no drops at 40 Hz, flat
memory. Prints a table, then one line of JSON.

    python tools/bench_daemon.py [--quick] [--seconds S] [--soak-cycles N] [--soak-rate HZ]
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
    proc = subprocess.Popen(  # noqa: ASYNC220
        [sys.executable, "-m", "sonard", "run", "--config", str(cfg_file)],
        stdout=subprocess.DEVNULL,
        stderr=open(LOG, "a") if LOG else subprocess.DEVNULL,  # noqa: ASYNC230, SIM115
    )
    written: dict[int, float] = {}
    latency: dict[int, float] = {}
    statuses: list[dict[str, Any]] = []
    rss: list[tuple[float, float]] = []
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
                sess.put(keys.odom, odom)  # the robot base's odometry of this cycle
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
        ):
            # Zenoh needs a moment (longer while the daemon starts up) before our
            # subscriptions reach its publishers: start once a status record got through
            first = await status.get(15.0)
            statuses.append(json.loads(first.payload))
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

            async def status_reader() -> None:
                async for r in status:
                    statuses.append(json.loads(r.payload))

            async def memory() -> None:
                while True:
                    rss.append((time.monotonic() - t0, rss_mb(proc.pid)))
                    await asyncio.sleep(1.0)

            tasks = [asyncio.create_task(f()) for f in (pose_reader, status_reader, memory)]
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
    with tempfile.TemporaryDirectory(prefix="sonard-bench-") as d:
        work = Path(d)
        # p99 needs samples: at least a minute at 4 Hz
        r4 = await run_once(4.0, int(4 * max(args.seconds, 60.0)), work)
        r40 = await run_once(40.0, int(40 * args.seconds), work)
        soak = await run_once(args.soak_rate, args.soak_cycles, work, sample_memory=True)
    return {"4hz": r4, "40hz": r40, "soak": soak}


def cli() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=30.0, help="length of the 4 and 40 Hz runs")
    p.add_argument("--soak-cycles", type=int, default=14_400, help="one hour at 4 Hz")
    p.add_argument("--soak-rate", type=float, default=40.0)
    p.add_argument("--quick", action="store_true", help="10 s runs, a 2 000-cycle soak")
    args = p.parse_args()
    if args.quick:
        args.seconds, args.soak_cycles = 10.0, 2000  # (the 4 Hz run stays a minute)
    res = asyncio.run(main(args))
    cols = (
        "rate_hz",
        "cycles",
        "latency_p50_ms",
        "latency_p99_ms",
        "latency_max_ms",
        "cpu_ms_per_cycle",
        "cpu_share",
        "rss_mb",
        "missing_poses",
        "dropped",
        "deadline_misses",
    )
    print(f"{'run':<6}" + "".join(f"{c:>17}" for c in cols))
    for name, r in res.items():
        print(f"{name:<6}" + "".join(f"{str(r.get(c)):>17}" for c in cols))
    s = res["soak"]
    print(
        f"soak memory: start {s.get('rss_start_mb')} MB, end {s.get('rss_end_mb')} MB, "
        f"growth {s.get('rss_growth_mb')} MB, slope {s.get('rss_slope_mb_per_h')} MB/h"
    )
    r4, r40 = res["4hz"], res["40hz"]
    goals = {
        "p99_le_20ms_at_4hz": r4["latency_p99_ms"] is not None and r4["latency_p99_ms"] <= 20.0,
        "cpu_le_5pct_at_4hz": r4["cpu_share"] <= 0.05,
        "no_drops_at_40hz": r40["missing_poses"] == 0 and r40["dropped"] == 0,
        "flat_memory": s.get("rss_growth_mb") is not None and s["rss_growth_mb"] < 20.0,
    }
    print("goals: " + ", ".join(f"{k}={'ok' if v else 'MISSED'}" for k, v in goals.items()))
    print(json.dumps({"bench": "daemon", **res, "goals": goals}))


if __name__ == "__main__":
    cli()
