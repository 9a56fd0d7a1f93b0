"""The compiled corner-phantom rules (sonard/extraction/_laserc.c, ``corner_flags``) against
the numpy reference (``corners._corner_flags_numpy``): the same phantoms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.landmarks import corners
from sonard.landmarks.corners import CornerRule, WallArrays, corner_phantoms_among
from sonard.landmarks.segments import MapLine

pytestmark = pytest.mark.skipif(corners._kernels is None, reason="kernel not built")


def _line(seg: np.ndarray) -> tuple[float, float]:
    """(ρ, θ) of the line through a segment (normal form)."""
    d = seg[1] - seg[0]
    th = math.atan2(d[0], -d[1])
    rho = seg[0, 0] * math.cos(th) + seg[0, 1] * math.sin(th)
    return (rho, th) if rho >= 0.0 else (-rho, th + math.pi)


def _scene(rng: np.random.Generator) -> WallArrays:
    """Rooms of walls meeting at corners near 90°, short segments across the corners
    (phantoms and not), short ones crossing a wall, and clutter; all jittered."""
    segs = []
    for _ in range(int(rng.integers(1, 5))):
        c = rng.uniform(-5.0, 5.0, 2)
        a = rng.uniform(0.0, math.pi)
        b = a + math.pi / 2 + rng.normal(0.0, 0.3)
        u = np.array([math.cos(a), math.sin(a)])
        v = np.array([math.cos(b), math.sin(b)])
        segs += [[c + rng.uniform(-0.2, 0.1) * u, c + rng.uniform(1.0, 4.0) * u],
                 [c + rng.uniform(-0.2, 0.1) * v, c + rng.uniform(1.0, 4.0) * v]]
        for _ in range(int(rng.integers(1, 4))):  # across the corner, about 45° to both
            m = c + rng.uniform(0.0, 0.4) * (u + v) + rng.normal(0.0, 0.05, 2)
            w = (u - v) / np.linalg.norm(u - v)
            w = w + rng.normal(0.0, 0.3, 2)
            h = rng.uniform(0.05, 0.35) * w / np.linalg.norm(w)
            segs.append([m - h, m + h])
        if rng.random() < 0.5:  # one crossing a wall
            m = c + rng.uniform(0.5, 2.0) * u
            w = np.array([math.cos(a + 0.8), math.sin(a + 0.8)]) * rng.uniform(0.1, 0.3)
            segs.append([m - w, m + w])
    for _ in range(int(rng.integers(0, 10))):
        a = rng.uniform(-6.0, 6.0, 2)
        segs.append([a, a + rng.uniform(-1.0, 1.0, 2)])
    seg = np.asarray(segs, dtype=np.float64)
    lines = np.array([_line(s) for s in seg])
    d = seg[:, 1] - seg[:, 0]
    ids = np.arange(seg.shape[0], dtype=np.int64)
    if rng.random() < 0.3:
        ids[-1] = ids[0]  # a repeated id: a segment is never its own wall
    return WallArrays(ids, lines[:, 1].copy(), lines[:, 0].copy(), seg, np.hypot(d[:, 0], d[:, 1]))


@pytest.mark.parametrize("seed", range(6))
def test_compiled_corner_rules_are_the_numpy_rules(seed: int,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(seed)
    flagged = 0
    for _ in range(30):
        walls = _scene(rng)
        n = walls.ids.size
        rule = CornerRule(max_length_m=float(rng.choice([0.6, 0.9])),
                          line_tol_m=float(rng.choice([0.05, 0.12])))
        exempt = (rng.random(n) < 0.1).tolist()
        is_wall = None if rng.random() < 0.5 else rng.random(n) < 0.8
        got = corner_phantoms_among(walls, exempt, rule, is_wall)
        with monkeypatch.context() as m:
            m.setattr(corners, "_kernels", None)
            want = corner_phantoms_among(walls, exempt, rule, is_wall)
        assert got == want
        flagged += len(want)
    assert flagged >= 20  # the scenes have phantoms: not a comparison of empty lists


@pytest.mark.parametrize("seed", range(4))
def test_one_candidate_by_the_kernel_is_the_numpy_test(seed: int) -> None:
    """is_corner_phantom_among of a segment that is not among the walls (a pool candidate):
    ``_phantom_compiled`` gives ``_phantom``'s answer."""
    rng = np.random.default_rng(100 + seed)
    found = 0
    for _ in range(30):
        walls = _scene(rng)
        rule = CornerRule()
        for k in np.flatnonzero(walls.length <= rule.max_length_m).tolist():
            sg = walls.seg[k]
            s = MapLine(id=-1, rho=float(walls.rho[k]), theta=float(walls.theta[k]),
                        cov=np.eye(2), p1=(float(sg[0, 0]), float(sg[0, 1])),
                        p2=(float(sg[1, 0]), float(sg[1, 1])), observations=2,
                        methods=frozenset({"laser"}), first_t=0.0, last_t=1.0)
            want = corners._phantom(s, walls, rule)
            assert corners._phantom_compiled(s, walls, rule) == want
            found += want
    assert found >= 10
