"""Acquisition speed: decode frames of the XR4000 ring's 168 echo paths on one core.

Prints a table, then one line of JSON. Goal: decoder >= 5,000 frames/s (serial chunks).
"""

from __future__ import annotations

import json
import platform
import sys
import time

import numpy as np

from sonard.acquisition.frame import FrameDecoder, encode_frame
from sonard.acquisition.link_monitor import LinkMonitor
from sonard.acquisition.ring_buffer import RingBuffer
from sonard.config import load_config
from sonard.cycles.model import MAX_ECHOES, Cycle

GOAL_FPS = 5000.0


def make_cycles(count: int, seed: int = 0) -> list[Cycle]:
    ring = load_config(None).sensors.ring()
    paths = ring.paths
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        n = rng.integers(0, MAX_ECHOES + 1, paths.count)
        tof = np.sort(rng.uniform(1200, 12000, (paths.count, MAX_ECHOES)), axis=1)
        tof[np.arange(MAX_ECHOES)[None, :] >= n[:, None]] = np.nan
        out.append(
            Cycle(
                seq=k,
                t=0.25 * k,
                tx=paths.tx.astype(np.int64),
                rx=paths.rx.astype(np.int64),
                tof_us=tof,
                sensor_ok=np.ones(ring.count, dtype=bool),
                board_time_us=250_000 * k,
            )
        )
    return out


def timed(fn: object) -> float:
    t = time.perf_counter()
    fn()  # type: ignore[operator]
    return time.perf_counter() - t


def main() -> int:
    frames_n = 3000
    cycles = make_cycles(frames_n)
    enc_s = timed(lambda: [encode_frame(c) for c in cycles])
    frames = [encode_frame(c) for c in cycles]
    stream = b"".join(frames)
    rows = [("encode", frames_n, enc_s)]
    results: dict[str, float] = {}
    for name, chunk in (("decode chunks 4096 B", 4096), ("decode chunks 64 B", 64)):
        dec = FrameDecoder()
        pieces = [stream[i : i + chunk] for i in range(0, len(stream), chunk)]
        s = timed(lambda d=dec, p=pieces: [d.feed(x) for x in p])
        assert dec.counters.frames == frames_n, dec.counters
        rows.append((name, frames_n, s))
        results[name] = frames_n / s
    dec = FrameDecoder()
    s = timed(lambda: [dec.feed(f) for f in frames])
    rows.append(("decode frame by frame", frames_n, s))
    results["decode frame by frame"] = frames_n / s
    mon = LinkMonitor(24, 0.25)
    rb: RingBuffer[Cycle] = RingBuffer(64)
    s = timed(lambda: [(mon.on_cycle(c, c.t), rb.append(c)) for c in cycles])
    rows.append(("link monitor + ring buffer", frames_n, s))

    print(
        f"frame: {len(frames[0])} B avg {len(stream) / frames_n:.0f} B, 168 paths, "
        f"python {platform.python_version()}"
    )
    print(f"{'step':<28} {'frames':>7} {'seconds':>9} {'frames/s':>10}")
    for name, n, sec in rows:
        print(f"{name:<28} {n:>7} {sec:>9.3f} {n / sec:>10.0f}")
    fps = results["decode chunks 4096 B"]
    summary = {
        "bench": "acquisition",
        "paths": 168,
        "frame_bytes_avg": round(len(stream) / frames_n, 1),
        "decode_fps": round(fps),
        "decode_fps_64B_chunks": round(results["decode chunks 64 B"]),
        "encode_fps": round(frames_n / enc_s),
        "monitor_fps": round(frames_n / rows[-1][2]),
        "goal_fps": GOAL_FPS,
        "ok": fps >= GOAL_FPS,
    }
    print(json.dumps(summary))
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
