"""The wheelchair body (config/wheelchair.toml: 18 sensors, flat faces, neighbors = 3) in the
corridor: PSC and TR find both long walls from the middle of the corridor."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sonard.config.load import load_config
from sonard.extraction import echo_set
from sonard.extraction.psc import extract_psc
from sonard.extraction.tr import extract_tr
from sonard.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("method", ["psc", "tr"])
def test_both_corridor_walls_from_the_wheelchair(method: str) -> None:
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    sim = Simulator(cfg, "corridor", noise=True, seed=3, path="locations", cycles_per_location=1)
    found = 0
    for loc in (4, 6, 10):  # x = 2, 3, 5 m along the corridor's centre line, looking along it
        sc = sim.cycle(loc)
        echoes = echo_set(sc.cycle, sim.ring, cfg.extraction)
        lines = (extract_psc(echoes, sim.ring, cfg.extraction.psc) if method == "psc"
                 else extract_tr(echoes, sim.ring, cfg.extraction.tr))
        # the walls y = ±1 in the robot frame (heading 0, y = 0): ρ = 1, θ = ±90°
        for side in (1.0, -1.0):
            want = math.copysign(math.pi / 2, side)
            found += any(
                abs(ln.line.rho - 1.0) < 0.03
                and abs(math.remainder(ln.line.theta - want, 2 * math.pi)) < math.radians(3.0)
                for ln in lines
            )
    assert found >= 5, found
