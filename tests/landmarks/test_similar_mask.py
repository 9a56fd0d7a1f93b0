"""The ``similar`` pre-filter (sonard.landmarks.bookkeeping.similar_mask): a necessary test.

Its callers (the coupled SLAM's new-target pass and same-wall fusion) run Song & Tang's
``similar`` only on the pairs it lets through, so it must never drop a pair that ``similar``
accepts, nor one that the element-wise reading of its three bounds keeps.
"""

from __future__ import annotations

import math

import numpy as np

from sonard.config.mapping import MappingConfig
from sonard.landmarks.bookkeeping import Geometry, similar_mask
from sonard.landmarks.segments import MapLine, similar


def _scene(rng: np.random.Generator, n: int) -> list[MapLine]:
    """Segments in a 10 m square, a third of them near copies of earlier ones."""
    out: list[MapLine] = []
    for k in range(n):
        if out and rng.random() < 0.35:
            src = out[int(rng.integers(len(out)))]
            th = src.theta + rng.normal(0.0, 0.08)
            mid = np.array(src.midpoint) + rng.normal(0.0, 0.15, 2)
        else:
            th = rng.uniform(-math.pi, math.pi)
            mid = rng.uniform(-10.0, 10.0, 2)
        d = np.array([-math.sin(th), math.cos(th)])
        half = 0.5 * rng.uniform(0.1, 3.0)
        p1, p2 = mid - half * d, mid + half * d
        rho = float(mid @ np.array([math.cos(th), math.sin(th)]))
        out.append(MapLine(id=k, rho=rho, theta=th, cov=np.diag([4e-4, 1e-3]),
                           p1=(float(p1[0]), float(p1[1])), p2=(float(p2[0]), float(p2[1])),
                           observations=1, methods=frozenset({"laser"}), first_t=0.0,
                           last_t=0.0))
    return out


def _geometry(lines: list[MapLine]) -> Geometry:
    return (np.array([m.rho for m in lines]), np.array([m.theta for m in lines]),
            np.array([[m.p1, m.p2] for m in lines]).reshape(-1, 2, 2))


def _elementwise(ga: Geometry, gb: Geometry, cfg: MappingConfig) -> np.ndarray:
    """The three bounds pair by pair, in scalars."""
    out = np.zeros((ga[0].size, gb[0].size), dtype=np.bool_)
    for i in range(ga[0].size):
        c, s = math.cos(ga[1][i]), math.sin(ga[1][i])
        ua = [-x * s + y * c for x, y in ga[2][i]]
        for j in range(gb[0].size):
            d = abs(math.remainder(ga[1][i] - gb[1][j], 2.0 * math.pi))
            mid = 0.5 * (gb[2][j][0] + gb[2][j][1])
            ub = [-x * s + y * c for x, y in gb[2][j]]
            gap = max(min(ub) - max(ua), min(ua) - max(ub))
            out[i, j] = (min(d, math.pi - d) < 3.0 * cfg.theta_step_rad
                         and abs(mid[0] * c + mid[1] * s - ga[0][i]) < cfg.rho_step_m
                         and gap <= cfg.max_gap_m)
    return out


def test_the_mask_keeps_every_pair_similar_accepts_and_the_elementwise_bounds_keep() -> None:
    cfg = MappingConfig()
    rng = np.random.default_rng(3)
    kept = 0
    for _ in range(20):
        a, b = _scene(rng, 40), _scene(rng, 25)
        b = b + [replace_ends(m, rng) for m in a[:10]]  # pieces of a's walls
        mask = similar_mask(_geometry(a), _geometry(b), cfg)
        want = _elementwise(_geometry(a), _geometry(b), cfg)
        assert mask.shape == (len(a), len(b))
        assert not (want & ~mask).any()
        for i, ma in enumerate(a):
            for j, mb in enumerate(b):
                assert mb.cov is not None
                ok = similar(ma, mb.line, mb.cov, np.array([mb.p1, mb.p2]), cfg.rho_step_m,
                             cfg.theta_step_rad, cfg.max_gap_m, cfg.merge_gate_chi2)
                if ok is not None:
                    kept += 1
                    assert mask[i, j]
        # a loose mask would let everything through: it still rejects most pairs
        assert mask.sum() <= 3 * max(int(want.sum()), 1)
    assert kept > 50


def replace_ends(m: MapLine, rng: np.random.Generator) -> MapLine:
    """A piece of ``m`` shifted along it (the gap bound matters), same line."""
    d = np.array([-math.sin(m.theta), math.cos(m.theta)])
    shift = rng.uniform(-2.0, 2.0) * d
    p1, p2 = np.array(m.p1) + shift, np.array(m.p2) + shift
    return MapLine(id=1000 + m.id, rho=m.rho, theta=m.theta, cov=m.cov,
                   p1=(float(p1[0]), float(p1[1])), p2=(float(p2[0]), float(p2[1])),
                   observations=1, methods=m.methods, first_t=0.0, last_t=0.0)


def test_an_empty_side_gives_an_empty_mask() -> None:
    cfg = MappingConfig()
    a = _geometry(_scene(np.random.default_rng(1), 3))
    empty: Geometry = (np.zeros(0), np.zeros(0), np.zeros((0, 2, 2)))
    assert similar_mask(a, empty, cfg).shape == (3, 0)
    assert similar_mask(empty, a, cfg).shape == (0, 3)
