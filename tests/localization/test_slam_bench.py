"""tools/bench_pipeline.py on the CARMEN logs: the coupled SLAM's step in parts and the
figures in CPU time (skipped without the real-data folder)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import bench_pipeline  # noqa: E402


def test_the_carmen_run_reports_the_slam_step_in_parts_and_in_cpu_time() -> None:
    data = bench_pipeline.real_data_dir(None)
    if not all((data / n).is_file() for n in bench_pipeline.CARMEN_LOGS):
        pytest.skip(f"no CARMEN logs in {data}")
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "bench_pipeline.py"), "--laps", "0.05",
         "--slam-laps", "0.05", "--real-scans", "30", "--quiet"],
        capture_output=True, text=True, check=True, timeout=600,
    )
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert isinstance(out["slam_cpu_ms_p99_max"], float)
    assert out["slam_cpu_ms_p99_max"] > 0.0
    for log in bench_pipeline.CARMEN_LOGS:
        res = out["carmen"][log]
        assert res["scans"] == 30
        parts = {f"slam_{p}_cpu" for p in bench_pipeline.SLAM_PARTS.values()}
        assert parts <= set(res["stages"])
        step = res["stages"]["ekf_cpu"]["p50"]
        # the parts are disjoint calls within the step: their medians do not exceed it
        assert sum(res["stages"][k]["p50"] for k in parts) <= 1.05 * step + 0.05
        assert res["stages"]["slam_predict_cpu"]["p50"] > 0.0
        assert all(b["cpu_p99"] is not None for b in res["blocks"])
