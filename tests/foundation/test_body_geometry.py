"""Body geometries whose corners turn faster than the cone is wide (issue 14): pairs whose
cones never overlap are left out of the path set, not refused."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sonard.config.load import load_config, parse_config
from sonard.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_wheelchair_body_passes_check_config_with_three_neighbours() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "sonard", "check-config", "config/wheelchair.toml"],
        capture_output=True, text=True, timeout=60, cwd=ROOT, check=False,
    )
    assert r.returncode == 0, r.stderr
    assert "18 sensors" in r.stdout
    assert "neighbour pairs left out (cones never overlap): 0-15" in r.stdout


def test_left_out_pairs_are_exactly_those_without_overlap() -> None:
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    assert cfg.sensors.neighbors == 3
    ring = cfg.sensors.ring()
    head = np.degrees(ring.headings)
    paths = ring.paths
    cross = ~paths.is_direct
    diff = np.abs((head[paths.tx] - head[paths.rx] + 180.0) % 360.0 - 180.0)
    assert np.all(diff[cross] < 60.0)  # every kept cross path sees an overlap
    assert np.all(paths.half_width > 0.0)
    for a, b in ring.disjoint_pairs():
        d = abs((head[a] - head[b] + 180.0) % 360.0 - 180.0)
        assert d >= 60.0 - 1e-9
        assert paths.index[a, b] == -1
        assert paths.index[b, a] == -1
    # every pair on a flat face (same heading) up to 3 apart is a path, both ways
    n = ring.count
    for i in range(n):
        for d in (1, 2, 3):
            j = (i + d) % n
            if head[i] == head[j]:
                assert paths.index[i, j] >= 0
                assert paths.index[j, i] >= 0
    # every sensor keeps its direct path and takes part in some cross path
    assert set(paths.tx[cross].tolist()) == set(range(n))


def test_uniform_ring_keeps_every_configured_pair() -> None:
    ring = load_config(ROOT / "config" / "xr4000.toml").sensors.ring()
    assert ring.disjoint_pairs() == []
    assert ring.paths.count == 168
    assert ring.neighbor_pairs() == ring.configured_pairs()


def test_maid_uses_three_neighbours() -> None:
    ring = load_config(ROOT / "config" / "maid.toml").sensors.ring()
    assert ring.neighbors == 3
    assert ring.disjoint_pairs()  # its corners turn 67.5° over three sensors
    assert ring.paths.count > 24 + 2 * 24 * 2  # more cross paths than with neighbors = 2


def test_a_ring_where_no_pair_overlaps_is_refused() -> None:
    with pytest.raises(ConfigError, match="never overlap, not one pair"):
        parse_config({"sensors": {"count": 8, "spacing_deg": 45.0, "cone_deg": 40.0,
                                  "neighbors": 1}}, "narrow.toml")
