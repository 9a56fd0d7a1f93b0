"""The compiled PSC kernel (sonard/extraction/_pscc.c) gives the numpy code's lines, bit for bit.

``extract_psc`` with the kernel is one call (``_pscc.extract``: arcs, votes, sparse filter,
labelling, cluster statistics, misfits, refinement, split rounds, the member fit and the corner
rules); without it, the numpy reference (``_run_numpy``, ``fit_lines``, ``corner_phantoms``).
The kernel repeats the numpy code's operations in the same order (the fit's and the
refinement's sums as ``np.bincount`` and numpy's pairwise sum add, no BLAS), so on the
simulated office every line — ρ, θ, covariance, end points, paths — must be the same double.
Its trigonometry is the C library's, which is what numpy uses for float64 on x86-64 without
AVX-512 (checked below); where numpy's own SIMD routines differ from it by an ulp, the lines
may differ by as much, and the comparison allows 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest

from sonard.config.extraction import ExtractionConfig
from sonard.config.load import load_config
from sonard.extraction import echo_set, psc
from sonard.extraction.echoes import EchoSet
from sonard.extraction.types import ExtractedLine
from sonard.geometry.ring import SensorRing
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator
from tests.conftest import numpy_is_libm

# the compiled kernels call libm; bit-identity needs numpy's ufuncs to be libm too
EXACT = numpy_is_libm()


def _cycles(later: bool) -> tuple[SensorRing, list[EchoSet]]:
    """Office locations (noise seed 2) and 30 cycles of the office drive (seed 4)."""
    cfg = load_config(None)
    ecfg = cfg.extraction.model_copy(update={"later_echoes": later})
    sim = Simulator(cfg, "office", noise=True, seed=2, path="locations", cycles_per_location=1)
    sets = [echo_set(sim.cycle(k).cycle, sim.ring, ecfg)
            for k in range(len(sim.scenario.locations))]
    drive = Simulator(cfg, load_scenario(cfg.sim.scenario), seed=4, path="drive")
    sets += [echo_set(drive.cycle(k).cycle, drive.ring, ecfg) for k in range(0, 90, 3)]
    return sim.ring, sets


@pytest.fixture(scope="module")
def office() -> tuple[SensorRing, list[EchoSet]]:
    return _cycles(later=False)


def _same(a: list[ExtractedLine], b: list[ExtractedLine]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.paths == y.paths
        got = [x.line.rho, x.line.theta, *x.p1, *x.p2, *x.cov.ravel()]
        want = [y.line.rho, y.line.theta, *y.p1, *y.p2, *y.cov.ravel()]
        if EXACT:
            assert got == want
        else:
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)


def test_compiled_kernel_is_built() -> None:
    """setup.py builds the kernel (optional only so that an install without a compiler works),
    and it is the one of this source (with the whole chain, ``extract``)."""
    assert psc._pscc is not None, (
        "sonard.extraction._pscc is not built: pip install -e . (or pip wheel .) "
        "with a C compiler"
    )
    assert hasattr(psc._pscc, "extract"), "a stale _pscc build: pip install -e . again"


CONFIGS = [
    {},
    {"weighting": "none"},
    {"covariance": "centre", "corner_one_wall": False},
    {"max_residual_m": 0.0},
    {"refine_rounds": 0, "split_rounds": 1},
    {"threshold": 0.5, "min_paths": 2},
    {"corner_radius_m": 0.3},
    {"fit_rounds": 4, "covariance": "fit"},  # the member fit: kernel and fit_lines
    {"fit_prior_deg": 2.0, "fit_sigma_rel": 0.004, "fit_keep_k": 0.0},
    {"fit_rounds": 0},  # the text's centres
    {"max_residual_deg": 0.0},  # the fixed misfit tolerance
    {"max_residual_deg": 20.0},  # the lever-arm tolerance decides on the ring too
]


@pytest.mark.parametrize("update", CONFIGS, ids=[",".join(u) or "default" for u in CONFIGS])
def test_compiled_kernel_gives_the_numpy_lines(
    office: tuple[SensorRing, list[EchoSet]], update: dict[str, object],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    ring, sets = office
    cfg = ExtractionConfig().psc.model_copy(update=update)
    fast = [psc.extract_psc(e, ring, cfg) for e in sets]
    monkeypatch.setattr(psc, "_pscc", None)
    slow = [psc.extract_psc(e, ring, cfg) for e in sets]
    assert sum(len(v) for v in slow) > len(sets)  # lines to compare
    for a, b in zip(fast, slow, strict=True):
        _same(a, b)


def test_compiled_kernel_with_later_echoes(monkeypatch: pytest.MonkeyPatch) -> None:
    """All echoes of a path (several per path: distinct paths counted per cluster)."""
    ring, sets = _cycles(later=True)
    assert any(bool((e.rank > 0).any()) for e in sets)
    cfg = ExtractionConfig().psc
    fast = [psc.extract_psc(e, ring, cfg) for e in sets[:25]]
    monkeypatch.setattr(psc, "_pscc", None)
    for e, a in zip(sets[:25], fast, strict=True):
        _same(a, psc.extract_psc(e, ring, cfg))


def test_compiled_kernel_gives_the_numpy_stages(
    office: tuple[SensorRing, list[EchoSet]], monkeypatch: pytest.MonkeyPatch
) -> None:
    """psc_stages: the same arc points and potential lines, grids A and B, cluster labels and
    point membership."""
    ring, sets = office
    cfg = ExtractionConfig().psc
    fast = [psc.psc_stages(e, ring, cfg) for e in sets[:20]]
    monkeypatch.setattr(psc, "_pscc", None)
    for e, a in zip(sets[:20], fast, strict=True):
        b = psc.psc_stages(e, ring, cfg)
        for got, want in ((a.arcs.points, b.arcs.points), (a.arcs.rho, b.arcs.rho),
                          (a.arcs.theta, b.arcs.theta)):
            if EXACT:
                assert np.array_equal(got, want)
            else:
                np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)
        assert np.array_equal(a.grid_a, b.grid_a)
        assert np.array_equal(a.grid_b, b.grid_b)  # sums in the same order
        assert np.array_equal(a.labels, b.labels)
        assert np.array_equal(a.point_cluster, b.point_cluster)
        _same(list(a.lines), list(b.lines))


def _moved(a: list[ExtractedLine], b: list[ExtractedLine]) -> int:
    """Lines of a that are not in b (same paths, another ρ, θ or end point)."""
    return sum(1 for x, y in zip(a, b, strict=False)
               if (x.line, x.p1, x.p2) != (y.line, y.p1, y.p2))


def test_the_comparison_reaches_the_fit_and_the_refinement(
    office: tuple[SensorRing, list[EchoSet]],
) -> None:
    """On these cycles the member fit moves lines and the refinement of misfitting clusters
    changes some: the comparisons above hold for both, not only for plain centres."""
    ring, sets = office
    cfg = ExtractionConfig().psc
    base = [psc.extract_psc(e, ring, cfg) for e in sets]
    no_fit = cfg.model_copy(update={"fit_rounds": 0})
    moved = [_moved(a, psc.extract_psc(e, ring, no_fit)) for e, a in zip(sets, base, strict=True)]
    assert sum(moved) >= 10
    # the lever-arm tolerance (item 15): at 20° it exceeds 0.02 m for ring clusters
    wide = cfg.model_copy(update={"max_residual_deg": 20.0})
    assert any([(x.line, x.paths) for x in a] !=
               [(x.line, x.paths) for x in psc.extract_psc(e, ring, wide)]
               for e, a in zip(sets, base, strict=True))
    no_refine = cfg.model_copy(update={"refine_rounds": 0})
    assert any([(x.line, x.paths) for x in a] !=
               [(x.line, x.paths) for x in psc.extract_psc(e, ring, no_refine)]
               for e, a in zip(sets, base, strict=True))


def test_member_fit_of_the_kernel_equals_fit_lines(
    office: tuple[SensorRing, list[EchoSet]], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The fit on its own: the kernel's lines equal fit_lines (numpy) applied to the kernel's
    unfitted lines, with the corner rules off and the fit's covariance reported."""
    ring, sets = office
    cfg = ExtractionConfig().psc.model_copy(update={"corner_radius_m": 0.0,
                                                    "covariance": "fit"})
    centres = cfg.model_copy(update={"fit_rounds": 0})
    fast = [psc.extract_psc(e, ring, cfg) for e in sets]
    unfitted = [tuple(psc.extract_psc(e, ring, centres)) for e in sets]
    monkeypatch.setattr(psc, "_pscc", None)
    for e, a, u in zip(sets, fast, unfitted, strict=True):
        _same(a, list(psc.fit_lines(u, e, ring, cfg)))


def test_kernel_drops_the_lines_numpy_drops_as_not_tangent(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The wheelchair at the harsh level (corridor seeds 4 and 5), where tangent_to_members
    drops lines and the lever-arm tolerance exceeds 0.02 m: kernel and numpy lines equal."""
    from pathlib import Path

    from sonard.sim.noise import HARSH

    root = Path(__file__).resolve().parents[2]
    cfg = load_config(root / "config" / "wheelchair.toml")
    cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update=HARSH)})
    sets: list[EchoSet] = []
    ring = None
    for seed in (4, 5):
        sim = Simulator(cfg, "corridor", noise=True, seed=seed, path="locations",
                        cycles_per_location=1)
        ring = sim.ring
        sets += [echo_set(sim.cycle(k).cycle, sim.ring, cfg.extraction) for k in range(17)]
    assert ring is not None
    pc = cfg.extraction.psc
    fast = [psc.extract_psc(e, ring, pc) for e in sets]
    monkeypatch.setattr(psc, "_pscc", None)
    for e, a in zip(sets, fast, strict=True):
        _same(a, psc.extract_psc(e, ring, pc))
    monkeypatch.setattr(psc, "tangent_to_members", lambda lines, *_: lines)
    assert sum(len(psc.extract_psc(e, ring, pc)) for e in sets) > sum(len(a) for a in fast)
