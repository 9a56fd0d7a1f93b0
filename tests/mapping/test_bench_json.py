"""The localization bench's last line states what its SLAM shares are relative to."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "tools" / "bench_localization.py"


def test_bench_reports_observable_and_total_shares() -> None:
    out = subprocess.run(  # noqa: S603 - our own script
        [sys.executable, str(BENCH), "--pipeline", "--quiet", "--loops", "0.25"],
        capture_output=True, text=True, timeout=100, check=True,
    )
    d = json.loads(out.stdout.strip().splitlines()[-1])
    slam = d["slam"]
    assert isinstance(d["goals_met"], bool)
    assert isinstance(d["slam_goals_met"], bool)
    assert set(slam["shares_relative_to"]) == {"mapped_share", "mapped_share_total",
                                               "spurious_share"}
    assert 0.0 < slam["observable_m"] < slam["true_m"]
    assert slam["mapped_share"] * slam["observable_m"] == pytest.approx(
        slam["mapped_m"], abs=2e-3)
    assert slam["mapped_share_total"] * slam["true_m"] == pytest.approx(
        slam["mapped_total_m"], abs=2e-3)
    assert slam["mapped_total_m"] >= slam["mapped_m"]
    assert d["slam_goals_met"] == (slam["mapped_share"] >= 0.8
                                   and slam["spurious_share"] <= 0.1)
    assert d["slam_goals_met_total"] == (slam["mapped_share_total"] >= 0.8
                                         and slam["spurious_share"] <= 0.1)
