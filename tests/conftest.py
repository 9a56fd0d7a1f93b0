"""Shared fixtures: paths to shipped files, free loopback ports, the real-data folder."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = ROOT / "config"



def _real_data_dir() -> Path:
    """``$SONARD_REAL_DATA``, else ``shared/`` beside the clone (CI), else the workplace copy."""
    env = os.environ.get("SONARD_REAL_DATA")
    if env:
        return Path(env)
    beside = ROOT.parent / "shared" / "data" / "real"
    if beside.is_dir():
        return beside
    return Path("/work/shared/data/real")


REAL_DATA = _real_data_dir()


def run_sonard(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """``python -m sonard ARGS`` as a user would type it, from the repository root."""
    return subprocess.run(
        [sys.executable, "-m", "sonard", *map(str, args)],
        capture_output=True, text=True, timeout=120, cwd=ROOT, check=False,
    )


def jsonl_records(path: Path) -> list[dict]:
    """The cycles (or results) of a JSON Lines file; a cycle file's header record left out."""
    recs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in recs if "header" not in r]


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now (one per test)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def port() -> int:
    return free_tcp_port()


@pytest.fixture
def xr4000_config() -> Path:
    return CONFIG_DIR / "xr4000.toml"


@pytest.fixture
def real_data() -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real recordings not present at {REAL_DATA}")
    return REAL_DATA


def numpy_is_libm() -> bool:
    """numpy's float64 sin, cos and arctan2 equal the C library's (math.*): the compiled
    kernels (PSC, echo geometry) then give numpy's results bit for bit."""
    x = np.random.default_rng(3).uniform(-7.0, 7.0, 2000)
    y = np.roll(x, 1)
    return bool(
        np.array_equal(np.sin(x), [math.sin(v) for v in x])
        and np.array_equal(np.cos(x), [math.cos(v) for v in x])
        and np.array_equal(np.arctan2(y, x), [math.atan2(a, b) for a, b in zip(y, x, strict=True)])
    )
