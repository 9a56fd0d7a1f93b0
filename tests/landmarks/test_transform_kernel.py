"""The compiled transform of segments to the world frame (``_laserc.lines_to_world``) against
its numpy reference (``transform._world_rows_numpy``): the same rows (on the build machine to
the bit: the kernel forms numpy's stacked 2 × 2 and 2 × 3 products as OpenBLAS's kernel does;
held here within rounding)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.landmarks import transform
from sonard.landmarks.transform import segment_to_world, segments_to_world

pytestmark = pytest.mark.skipif(transform._laserc is None, reason="kernel not built")


def _batch(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    lr = np.stack([rng.normal(size=n) * 3.0, rng.uniform(-4.0, 4.0, n)], axis=1)
    ps = np.stack([rng.normal(size=n) * 5.0, rng.normal(size=n) * 5.0,
                   rng.uniform(-4.0, 4.0, n)], axis=1)
    a = rng.normal(size=(n, 2, 2))
    cov = a @ a.transpose(0, 2, 1) * 10.0 ** rng.uniform(-6.0, -1.0)
    ends = rng.normal(size=(n, 2, 2)) * 3.0
    b = rng.normal(size=(3, 3))
    return lr, ps, cov, ends, b @ b.T * 10.0 ** rng.uniform(-6.0, -1.0)


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_rows_are_the_numpy_rows(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(300):
        lr, ps, cov, ends, pc = _batch(rng, int(rng.integers(1, 30)))
        floor = (float(rng.uniform(0.0, 0.05)), float(rng.uniform(0.0, 0.05)))
        want = transform._world_rows_numpy(lr, ps, cov, ends, pc, floor)
        got = np.empty_like(want)
        transform._laserc.lines_to_world(lr, ps, cov, ends, pc, floor[0], floor[1], got)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)



def test_many_segments_at_once_are_each_segment_alone() -> None:
    """segments_to_world (the kernel) against segment_to_world line by line (numpy), with a
    segment whose covariance is not finite left out."""
    rng = np.random.default_rng(7)
    lines, poses = [], []
    for k in range(12):
        line = Line.normalized(float(rng.uniform(0.2, 4.0)), float(rng.uniform(-math.pi, math.pi)))
        cov = np.diag([1e-4, 1e-4]) if k != 5 else np.array([[np.nan, 0.0], [0.0, 1e-4]])
        lines.append(ExtractedLine("laser", line, cov, (0.5, 1.0), (1.5, -0.5)))
        poses.append(Pose2(*rng.normal(size=3).tolist()))
    pc = np.diag([1e-3, 2e-3, 1e-4])
    got = segments_to_world(lines, poses, pc, (0.01, 0.01))
    for k, (ln, pose) in enumerate(zip(lines, poses, strict=True)):
        want = segment_to_world(ln, pose, pc, (0.01, 0.01))
        if k == 5:
            assert got[k] is None
            assert want is None
            continue
        g = got[k]
        assert g is not None
        assert want is not None
        assert g[0].rho == pytest.approx(want[0].rho, abs=1e-12)
        assert g[0].theta == pytest.approx(want[0].theta, abs=1e-12)
        np.testing.assert_allclose(g[1], want[1], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(g[2], want[2], rtol=0.0, atol=1e-12)


def test_the_compiled_distances_are_the_numpy_distances() -> None:
    """``_laserc.segment_distances`` against ``bookkeeping._segment_distances_numpy``: equal
    (the same operations), with zero-length segments and feet at both ends and between."""
    from sonard.landmarks import bookkeeping

    rng = np.random.default_rng(11)
    for _ in range(500):
        n = int(rng.integers(0, 60))
        seg = rng.normal(size=(n, 2, 2)) * float(rng.uniform(0.1, 30.0))
        if n:
            seg[:: 4, 1] = seg[:: 4, 0]  # points
        pos = rng.normal(size=2) * 10.0
        want = bookkeeping._segment_distances_numpy(pos, seg)
        np.testing.assert_array_equal(bookkeeping.segment_distances(pos, seg), want)
