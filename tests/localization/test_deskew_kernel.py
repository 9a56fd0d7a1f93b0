"""The compiled deskew (``_laserc.deskew_lines``) against :func:`motion.deskew` line by line:
the same lines on random and replayed inputs — to the bit where numpy's small products are
OpenBLAS's fused forms the kernel copies (probed: :func:`_blas_as_kernel`; this machine's
Haswell kernel), else within rounding — and every count from Python checked before use."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from sonard.config.model import SonardConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.localization import localizer as localizer_module
from sonard.localization import motion
from sonard.pipeline import CycleProcessor
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

pytestmark = pytest.mark.skipif(motion._laserc is None, reason="no compiled kernel")


def _blas_as_kernel() -> bool:
    """Whether numpy's (K, 2) @ (2,) product is fma(o0, v0, o1·v1) here (the kernel's form),
    with fma emulated exactly (Fraction arithmetic, rounded once)."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        o, v = rng.normal(size=(5, 2)), rng.normal(size=2)
        got = o @ v
        for i in range(5):
            want = float(Fraction(o[i, 0]) * Fraction(v[0]) + Fraction(o[i, 1] * v[1]))
            if got[i] != want:
                return False
    return True


BITWISE = _blas_as_kernel()


def _key(lines: list[ExtractedLine]) -> np.ndarray:
    return np.array([(ln.line.rho, ln.line.theta, *ln.p1, *ln.p2) for ln in lines])


def _both(monkeypatch: pytest.MonkeyPatch, *args: object) -> tuple[np.ndarray, np.ndarray]:
    compiled = motion.deskew_all(*args)  # type: ignore[arg-type]
    with monkeypatch.context() as mp:
        mp.setattr(motion, "_laserc", None)
        ref = motion.deskew_all(*args)  # type: ignore[arg-type]
    return _key(compiled), _key(ref)


def _same(got: np.ndarray, ref: np.ndarray) -> bool:
    if BITWISE:
        return got.shape == ref.shape and got.tobytes() == ref.tobytes()
    return got.shape == ref.shape and bool(np.allclose(got, ref, rtol=1e-12, atol=1e-12))


def test_random_inputs_give_the_same_lines(monkeypatch: pytest.MonkeyPatch) -> None:
    """Lines of 1–60 paths, origins spread over the ring or within the minimum spread,
    driving, turning and at rest."""
    rng = np.random.default_rng(11)
    for trial in range(600):
        lines, origins, taus = [], [], []
        for _ in range(int(rng.integers(1, 6))):
            k = int(rng.integers(1, 61)) if trial % 5 else int(rng.integers(1, 4))
            scale = 0.3 if trial % 4 else 0.002  # some within MIN_SPREAD_M
            origins.append(rng.normal(0.0, scale, (k, 2)))
            taus.append(rng.integers(0, 8, k) * 0.02 + rng.normal(0.0, 1e-3, k) * (trial % 2))
            th = float(rng.uniform(-math.pi, math.pi))
            e = rng.normal(0.0, 1.0, 4)
            lines.append(ExtractedLine(
                "tr", Line.normalized(float(rng.uniform(0.2, 4.0)), th), np.eye(2) * 1e-4,
                (float(e[0]), float(e[1])), (float(e[2]), float(e[3])),
                tuple((int(a), int(a)) for a in rng.integers(0, 24, k))))
        v = rng.normal(0.0, 0.3, 2) * (trial % 3 != 0)
        omega = float(rng.normal(0.0, 0.5)) * (trial % 7 != 0)
        got, ref = _both(monkeypatch, lines, np.concatenate(origins), np.concatenate(taus), v,
                         omega)
        assert _same(got, ref)


def test_replayed_inputs_give_the_same_lines(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every call of the office drive with the prior map (first 120 cycles)."""
    cfg = SonardConfig()
    sc = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, sc, seed=1, path="drive")
    calls: list[tuple[object, ...]] = []
    original = localizer_module.deskew_all

    def record(*args: object) -> list[ExtractedLine]:
        calls.append(args)
        return original(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(localizer_module, "deskew_all", record)
    proc = CycleProcessor(cfg, sc.map)
    for k in range(120):
        proc.process(sim.cycle(k).cycle)
    assert len(calls) > 100
    for args in calls:
        got, ref = _both(monkeypatch, *args)
        assert _same(got, ref)


def test_counts_are_checked() -> None:
    """Counts that do not add up to the rows handed over (or of a line without paths) raise
    instead of reading past the arrays."""
    assert motion._laserc is not None
    lines, origins, taus = np.zeros((2, 6)), np.zeros((4, 2)), np.zeros(4)
    out = np.zeros((2, 6))
    for counts in ([2, 3], [4, 0], [5, -1], [1, 1]):
        with pytest.raises(ValueError, match="counts"):
            motion._laserc.deskew_lines(lines, np.array(counts, dtype=np.int64), origins, taus,
                                        np.zeros(3), out)
    with pytest.raises(ValueError, match="elements"):
        motion._laserc.deskew_lines(lines, np.array([2, 2], dtype=np.int64), origins[:3],
                                    taus, np.zeros(3), out)
    motion._laserc.deskew_lines(lines, np.array([2, 2], dtype=np.int64), origins, taus,
                                np.zeros(3), out)


def test_a_line_of_more_paths_than_the_kernel_takes_is_deskewed_in_numpy(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    k = motion.KERNEL_MAX_PATHS + 1
    rng = np.random.default_rng(2)
    line = ExtractedLine("tr", Line.normalized(1.0, 0.3), np.eye(2) * 1e-4, (1.0, -0.2),
                         (1.0, 0.2), tuple((0, 0) for _ in range(k)))
    got, ref = _both(monkeypatch, [line], rng.normal(0.0, 0.3, (k, 2)), np.full(k, 0.02),
                     np.array([0.2, 0.0]), 0.1)
    assert got.tobytes() == ref.tobytes()
