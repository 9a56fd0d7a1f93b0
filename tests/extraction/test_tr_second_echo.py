"""TR's second-echo pass (docs/extraction-tr.md section 12): a near return on some paths (a
rough wall's diffuse echo, crosstalk) hides the wall behind it from the first-echo list."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonard.config.extraction import ExtractionConfig, TRConfig
from sonard.config.load import load_config
from sonard.cycles.model import Cycle
from sonard.extraction import extract
from sonard.extraction.echoes import EchoSet
from sonard.extraction.tr import extract_tr
from sonard.geometry.ring import SensorRing

ROOT = Path(__file__).resolve().parents[2]
WALL = (1.2, 0.0)  # ρ, θ: a wall 1.2 m ahead, normal on sensor 0's axis
NEAR_M = 0.6  # the near return's acoustic path


@pytest.fixture(scope="module")
def ring() -> SensorRing:
    return load_config(ROOT / "config" / "xr4000.toml").sensors.ring()


def _cycle(ring: SensorRing, hidden: set[int]) -> Cycle:
    """Every path hearing the wall (exact mirror geometry); paths of the ``hidden`` sensors
    hear a near return first and the wall second."""
    pos, head = ring.positions, ring.headings
    n = np.array([math.cos(WALL[1]), math.sin(WALL[1])])
    c = ring.speed_of_sound
    recs: list[tuple[int, int, list[float]]] = []
    for tx, rx in zip(ring.paths.tx.tolist(), ring.paths.rx.tolist(), strict=True):
        dt, dr = WALL[0] - pos[tx] @ n, WALL[0] - pos[rx] @ n
        mirror = pos[rx] + 2.0 * dr * n
        q = pos[tx] + (mirror - pos[tx]) * dt / (dt + dr)
        ok = all(abs(math.remainder(math.atan2(*(q - pos[s])[::-1]) - head[s], 2 * math.pi))
                 <= 0.5 * ring.cone for s in (tx, rx))
        tofs = [float(np.linalg.norm(mirror - pos[tx])) / c * 1e6] if ok else []
        if tofs and (tx in hidden or rx in hidden):
            tofs.insert(0, NEAR_M / c * 1e6)
        recs.append((tx, rx, tofs))
    return Cycle.from_echo_lists(0, 0.0, recs, ring.count)


def _wall_lines(lines: list) -> list:  # type: ignore[type-arg]
    return [ln for ln in lines if abs(ln.line.rho - WALL[0]) < 0.01
            and abs(math.remainder(ln.line.theta - WALL[1], 2 * math.pi)) < math.radians(1.0)]


def test_second_echoes_recover_a_wall_hidden_behind_near_returns(ring: SensorRing) -> None:
    cyc = _cycle(ring, hidden={0, 1})
    later = EchoSet.from_cycle(cyc, ring, later_echoes=True)
    first_only = _wall_lines(extract_tr(later, ring, TRConfig(second_echo_pass=False)))
    assert first_only == []  # the near returns cut the list in the middle of the wall
    found = _wall_lines(extract_tr(later, ring, TRConfig()))
    assert len(found) == 1
    assert (0, 0) in found[0].paths  # the hidden sensor's second echo is a reading
    # nothing to recover: the pass adds nothing and changes nothing
    clean = EchoSet.from_cycle(_cycle(ring, hidden=set()), ring, later_echoes=True)
    assert [(ln.line, ln.paths) for ln in extract_tr(clean, ring, TRConfig())] == [
        (ln.line, ln.paths) for ln in extract_tr(clean, ring, TRConfig(second_echo_pass=False))]


def test_the_dispatcher_gives_tr_the_later_echoes_and_psc_the_first(ring: SensorRing) -> None:
    cyc = _cycle(ring, hidden={0, 1})
    cfg = ExtractionConfig(methods=["tr"])
    assert not cfg.later_echoes
    assert len(_wall_lines(extract(cyc, ring, cfg))) == 1
    off = cfg.model_copy(update={"tr": TRConfig(second_echo_pass=False)})
    assert _wall_lines(extract(cyc, ring, off)) == []
    # a first-echo set: the pass has nothing to work on
    firsts = EchoSet.from_cycle(cyc, ring)
    assert _wall_lines(extract_tr(firsts, ring, TRConfig())) == []


def test_lines_of_the_second_pass_are_flagged_and_start_no_map_target(ring: SensorRing) -> None:
    """The pass's lines carry ``second_echo`` (a map starts no target from them,
    docs/mapping.md), the first run's do not; the flag is not written into the record."""
    later = EchoSet.from_cycle(_cycle(ring, hidden={0, 1}), ring, later_echoes=True)
    [found] = _wall_lines(extract_tr(later, ring, TRConfig()))
    assert found.second_echo
    assert not found.seeds_map
    assert "second_echo" not in found.as_record()
    clean = EchoSet.from_cycle(_cycle(ring, hidden=set()), ring, later_echoes=True)
    lines = extract_tr(clean, ring, TRConfig())
    assert lines
    assert not any(ln.second_echo for ln in lines)
