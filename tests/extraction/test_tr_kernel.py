"""The compiled TR window fit (``_pscc.tr_fit``) gives :func:`tr.fit_windows_numpy`'s fits, bit
for bit (issue 13: TR's cost was the batched numpy fit of the windows), and the compiled list
(``_pscc.tr_rows``: reciprocity, order, windows, search, fusion, covariance, end points) gives
:func:`tr._extract_rows_numpy`'s lines, every field.

The kernel repeats the numpy code's operations in the same order (prefix sums as np.cumsum,
the eigenbasis of S, Newton on the quartic's largest root, both candidates, validity, the
valid-side minimum, the half-plane check); its trigonometry is the C library's, which numpy
uses for float64 on x86-64 without AVX-512 (``numpy_is_libm``); where it is not, the
comparison allows 1e-12.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.extraction import TRConfig
from sonard.config.load import load_config
from sonard.config.sim import SimConfig
from sonard.extraction import echo_set, tr, tr_echo_set
from sonard.extraction.echoes import EchoSet
from sonard.extraction.types import ExtractedLine
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.sim.noise import HARSH
from sonard.sim.simulator import Simulator
from tests.conftest import numpy_is_libm

EXACT = numpy_is_libm()


def _equal(a: np.ndarray, b: np.ndarray) -> None:
    if EXACT:
        np.testing.assert_array_equal(a, b)  # NaN where NaN, else the same double
    else:
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12)


def test_tr_kernel_is_built() -> None:
    assert tr._pscc is not None, "_pscc is not built: pip install -e . with a C compiler"
    assert hasattr(tr._pscc, "tr_fit"), "a stale _pscc build: pip install -e . again"
    assert hasattr(tr._pscc, "tr_rows"), "a stale _pscc build: pip install -e . again"


@pytest.mark.parametrize("valid_side", [True, False])
def test_kernel_fits_every_window_as_numpy(valid_side: bool) -> None:
    """Random ring-like circle lists, every window of 3 … 12 of them: the same ρ, θ, F,
    validity and sums (valid and invalid windows, both candidates, the valid-side minimum)."""
    rng = np.random.default_rng(7)
    cfg = TRConfig(valid_side=valid_side)
    n = 60
    ang = np.sort(rng.uniform(-math.pi, math.pi, n))
    centres = 0.25 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    block = np.arange(n) // 10  # six walls, each heard by ten consecutive circles
    normal = np.array([ang[block == k].mean() for k in range(6)])[block]
    rho = rng.uniform(0.6, 2.0, 6)[block]
    radii = rho - (centres[:, 0] * np.cos(normal) + centres[:, 1] * np.sin(normal))
    radii += rng.normal(0.0, 0.005, n)
    radii[rng.random(n) < 0.1] *= rng.uniform(0.5, 1.5)  # outliers
    radii[rng.random(n) < 0.05] = 0.0  # rmin 0: invalid
    start = np.repeat(np.arange(n - 12), 10).astype(np.int64)
    length = np.tile(np.arange(3, 13), n - 12).astype(np.int64)
    mid = np.array([ang[s : s + ln].mean() for s, ln in zip(start, length, strict=True)])
    lo = mid - rng.uniform(0.0, 0.5, start.shape[0])
    hi = mid + rng.uniform(-0.1, 0.5, start.shape[0])
    rmin = np.array([radii[s : s + ln].min() for s, ln in zip(start, length, strict=True)])
    got = tr.fit_windows(centres, radii, start, length, lo, hi, rmin, cfg)
    want = tr.fit_windows_numpy(centres, radii, start, length, lo, hi, rmin, cfg)
    assert 0 < int(want.valid.sum()) < want.valid.shape[0]  # both kinds are compared
    np.testing.assert_array_equal(got.valid, want.valid)
    for f in ("rho", "theta", "sse", "sums"):
        _equal(getattr(got, f), getattr(want, f))


def _same(a: list[ExtractedLine], b: list[ExtractedLine]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.paths == y.paths
        assert (x.method, x.pseudo, x.second_echo, x.refit) == (
            y.method, y.pseudo, y.second_echo, y.refit)
        _equal(np.array([x.line.rho, x.line.theta, *x.p1, *x.p2, *x.cov.ravel()]),
               np.array([y.line.rho, y.line.theta, *y.p1, *y.p2, *y.cov.ravel()]))


@pytest.fixture(scope="module")
def cycles() -> list[tuple[SensorRing, EchoSet, TRConfig]]:
    """Office locations at the default and the harsh level (seed 3), the wheelchair's corridor
    at the harsh level."""
    out = []
    for path, sim_extra in ((None, {}), (None, HARSH), ("config/wheelchair.toml", HARSH)):
        base = load_config(path)
        cfg = base.model_copy(update={"sim": SimConfig(**{**base.sim.model_dump(),
                                                            **sim_extra})})
        sim = Simulator(cfg, cfg.sim.scenario, noise=True, seed=3,
                        path="locations", cycles_per_location=1)
        for k in range(len(sim.scenario.locations)):
            c = sim.cycle(k).cycle
            es = tr_echo_set(c, sim.ring, cfg.extraction, echo_set(c, sim.ring, cfg.extraction))
            out.append((sim.ring, es, cfg.extraction.tr))
    return out


def test_extract_tr_with_the_kernel_gives_the_numpy_lines(
    cycles: list[tuple[SensorRing, EchoSet, TRConfig]], monkeypatch: pytest.MonkeyPatch
) -> None:
    with_kernel = [tr.extract_tr(es, ring, cfg) for ring, es, cfg in cycles]
    monkeypatch.setattr(tr, "_pscc", None)
    plain = [tr.extract_tr(es, ring, cfg) for ring, es, cfg in cycles]
    assert sum(len(x) for x in plain) > 2 * len(cycles)  # lines to compare
    for a, b in zip(with_kernel, plain, strict=True):
        _same(a, b)


# TR settings the compiled list must follow as the numpy one does
VARIANTS = [
    {"window_unit": "path"},
    {"reciprocity_m": 0.0},
    {"valid_side": False, "outlier_k": 0.0},
    {"min_sensors": 2, "min_window": 3},
    {"min_sensors": 8, "min_window": 10, "domain_tol_deg": 6.0},
    {"rmse_max_m": 0.005, "outlier_k": 1.0},  # many invalid windows, refits
    {"second_echo_pass": False, "corner_radius_m": 0.0},
]


def _open(ring: SensorRing) -> SensorRing:
    return SensorRing(mounts=ring.mounts, cone=ring.cone, neighbors=ring.neighbors,
                      closed=False, range_min=ring.range_min, range_max=ring.range_max,
                      speed_of_sound=ring.speed_of_sound)


def _both(monkeypatch: pytest.MonkeyPatch, runs: list[tuple[SensorRing, EchoSet, TRConfig]],
          ) -> int:
    with_kernel = [tr.extract_tr(es, ring, cfg) for ring, es, cfg in runs]
    with monkeypatch.context() as m:
        m.setattr(tr, "_pscc", None)
        plain = [tr.extract_tr(es, ring, cfg) for ring, es, cfg in runs]
    for a, b in zip(with_kernel, plain, strict=True):
        _same(a, b)
    return sum(len(x) for x in plain)


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_compiled_list_follows_the_settings(
    cycles: list[tuple[SensorRing, EchoSet, TRConfig]], variant: dict[str, object],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    runs = [(ring, es, cfg.model_copy(update=variant)) for ring, es, cfg in cycles]
    assert _both(monkeypatch, runs) >= 10  # lines to compare


def test_the_compiled_list_on_an_open_ring(
    cycles: list[tuple[SensorRing, EchoSet, TRConfig]], monkeypatch: pytest.MonkeyPatch
) -> None:
    runs = [(_open(ring), es, cfg) for ring, es, cfg in cycles]
    assert _both(monkeypatch, runs) > len(cycles)


def test_the_compiled_list_of_stacked_cycles(
    cycles: list[tuple[SensorRing, EchoSet, TRConfig]], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Stacked cycles repeat every path (equal sort keys: the stable order decides) and hold
    long windows with outlying readings (the refit)."""
    runs = []
    for k in range(0, len(cycles) - 2, 3):
        ring, _, cfg = cycles[k]
        if any(c[0] is not ring for c in cycles[k : k + 3]):
            continue
        sets = [c[1] for c in cycles[k : k + 3]]
        runs.append((ring, tr.stack_echoes(sets), cfg))
        # turned frames: axes off the ring's 15° steps and across ±π (the sort key's rounding)
        frames = [Pose2(0.01 * j, -0.02 * j, 0.0137 * j + 0.5 * k) for j in range(3)]
        runs.append((ring, tr.stack_echoes(sets, frames), cfg))
    assert runs
    assert _both(monkeypatch, runs) > len(runs)


def test_the_compiled_second_list_has_the_numpy_rows(
    cycles: list[tuple[SensorRing, EchoSet, TRConfig]],
) -> None:
    """``_pscc.tr_second`` against :func:`tr._second_layer_numpy`: the same rows in the same
    order for random sets of used rows (none, some, repeated, all first echoes)."""
    rng = np.random.default_rng(5)
    later = 0
    for _, es, _ in cycles:
        first = np.flatnonzero(es.rank == 0)
        later += int((es.rank > 0).sum())
        for used in (first[:0], rng.choice(first, first.size // 3),
                     np.repeat(first[::4], 2), first):
            got = tr._second_layer(es, first, used)
            want = tr._second_layer_numpy(es, first, used)
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)
    assert later > 0  # second echoes to place
