"""The wheelchair body (config/wheelchair.toml: 18 sensors, flat faces, neighbors = 3) in the
corridor: PSC and TR find both long walls from the middle of the corridor."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sonard.config.extraction import PSCConfig
from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.extraction import echo_set
from sonard.extraction.psc import extract_psc
from sonard.extraction.tr import extract_tr
from sonard.extraction.types import ExtractedLine
from sonard.sim.noise import HARSH
from sonard.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[2]


def _sides_found(lines: list[ExtractedLine]) -> int:
    """How many of the corridor's walls y = ±1 m (robot frame: ρ = 1, θ = ±90°) a line matches
    within 3 cm and 3°."""
    found = 0
    for side in (1.0, -1.0):
        want = math.copysign(math.pi / 2, side)
        found += any(
            abs(ln.line.rho - 1.0) < 0.03
            and abs(math.remainder(ln.line.theta - want, 2 * math.pi)) < math.radians(3.0)
            for ln in lines
        )
    return found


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
        found += _sides_found(lines)
    assert found >= 5, found


def _side_walls_found(cfg: SonardConfig, psc_cfg: PSCConfig, seeds: tuple[int, ...]) -> int:
    """Corridor side walls (ρ = 1 m, θ = ±90° from the centre line) PSC finds within 3 cm
    and 3° at the 17 locations of each seed."""
    found = 0
    for seed in seeds:
        sim = Simulator(cfg, "corridor", noise=True, seed=seed, path="locations",
                        cycles_per_location=1)
        for loc in range(len(sim.scenario.locations)):
            sc = sim.cycle(loc)
            lines = extract_psc(echo_set(sc.cycle, sim.ring, cfg.extraction), sim.ring, psc_cfg)
            found += _sides_found(lines)
    return found


def test_harsh_side_walls_need_the_lever_arm_misfit_tolerance() -> None:
    """At the harsh level a side wall's echoes misfit the cluster centre by 1.5–3σ of the path
    noise (≈ 13 mm at a 2 m path); the fixed 0.02 m test (max_residual_deg = 0) splits or
    empties the cluster and the wall is lost. The side faces' sensors span 0.4–0.5 m along
    the wall, so the lever-arm tolerance admits those echoes (docs/extraction-psc.md item 15)."""
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update=HARSH)})
    fixed = cfg.extraction.psc.model_copy(update={"max_residual_deg": 0.0})
    with_arm = _side_walls_found(cfg, cfg.extraction.psc, (1, 2))
    without = _side_walls_found(cfg, fixed, (1, 2))
    assert with_arm >= 56, with_arm  # of 68 (2 seeds × 17 locations × 2 walls)
    assert with_arm >= without + 5, (with_arm, without)


def test_harsh_side_wall_lines_are_tangent_to_their_paths() -> None:
    """A side wall heard by four paths with one cross echo 5 cm long (its specular echo lost,
    a later return first) gives a cluster whose centre the refinement and the member fit do
    not bring to the wall (5–6° off, corridor seeds 4 and 5): its paths misfit the final line
    by 2–5 cm, beyond the line's tolerance, and ``tangent_to_members`` drops it. The side-wall
    lines left are within 3° on seeds 4 and 5 (docs/extraction-psc.md item 16)."""
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update=HARSH)})
    worst = 0.0
    for seed in (4, 5):
        sim = Simulator(cfg, "corridor", noise=True, seed=seed, path="locations",
                        cycles_per_location=1)
        for loc in range(len(sim.scenario.locations)):
            sc = sim.cycle(loc)
            for ln in extract_psc(echo_set(sc.cycle, sim.ring, cfg.extraction), sim.ring,
                                  cfg.extraction.psc):
                for side in (1.0, -1.0):
                    off = abs(math.remainder(ln.line.theta - math.copysign(math.pi / 2, side),
                                             2 * math.pi))
                    if abs(ln.line.rho - 1.0) < 0.1 and off < math.radians(10.0):
                        worst = max(worst, math.degrees(off))
    assert 0.0 < worst < 3.0, worst
