"""The coupled SLAM's landmark records: what the filter's state does not hold of a target
(:class:`Landmark`), a target marginalised out of the state (:class:`StoredTarget`), and the
vectorised neighbour tests over many segments (distances, the ``similar`` pre-filter)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sonard.config.mapping import MappingConfig
from sonard.geometry.lines import Line
from sonard.landmarks.segments import MapLine

try:  # the compiled distances (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler: the numpy reference runs
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Landmark:
    """What the state does not hold of a target: its identity, extent and history."""

    id: int
    ends: FloatArray  # observed end points (world), the outermost per side (fusion.outermost)
    extent: FloatArray  # (2, 2): the two of them robust_extent chose when ``ends`` last changed
    observations: int
    methods: frozenset[str]
    first_t: float
    last_t: float


@dataclass(frozen=True, slots=True)
class StoredTarget:
    """A target marginalised out of the state: its line, marginal covariance and bookkeeping."""

    mark: Landmark
    rho: float
    theta: float
    cov: FloatArray
    seg: FloatArray = field(init=False)  # the chosen extent projected onto the line, (2, 2)
    line: MapLine = field(init=False)  # the target as a map segment

    def __post_init__(self) -> None:
        seg = Line(self.rho, self.theta).project(self.mark.extent)
        lm = self.mark
        object.__setattr__(self, "seg", seg)
        object.__setattr__(self, "line", MapLine(
            id=lm.id, rho=self.rho, theta=self.theta, cov=self.cov,
            p1=(float(seg[0, 0]), float(seg[0, 1])), p2=(float(seg[1, 0]), float(seg[1, 1])),
            observations=lm.observations, methods=lm.methods, first_t=lm.first_t,
            last_t=lm.last_t, ext=lm.ends))


def segment_distances(pos: FloatArray, seg: FloatArray) -> FloatArray:
    """Distance of the point ``pos`` (2,) to the segments ``seg`` (n, 2, 2): by
    ``_laserc.segment_distances`` when the kernel is built (the same operations, the same
    figures to the bit; tests/landmarks/test_transform_kernel.py), else
    :func:`_segment_distances_numpy`."""
    if _laserc is None:
        return _segment_distances_numpy(pos, seg)
    out = np.empty(seg.shape[0])
    _laserc.segment_distances(np.ascontiguousarray(pos, dtype=np.float64),
                              np.ascontiguousarray(seg, dtype=np.float64), out)
    return out


def _segment_distances_numpy(pos: FloatArray, seg: FloatArray) -> FloatArray:
    """:func:`segment_distances` in numpy (the reference and the fallback)."""
    a, b = seg[:, 0], seg[:, 1]
    ab = b - a
    ll = np.einsum("ij,ij->i", ab, ab)
    u = np.einsum("ij,ij->i", pos - a, ab) / np.where(ll > 0.0, ll, 1.0)
    foot = a + np.clip(np.where(ll > 0.0, u, 0.0), 0.0, 1.0)[:, None] * ab
    return np.asarray(np.hypot(foot[:, 0] - pos[0], foot[:, 1] - pos[1]), dtype=np.float64)


Geometry = tuple[FloatArray, FloatArray, FloatArray]  # ρ (n,), θ (n,), end points (n, 2, 2)
_SLACK = 1e-9  # similar_mask's bounds widened by this (m, and in cos Δθ)


def concat(a: Geometry, b: Geometry) -> Geometry:
    return (np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]]),
            np.concatenate([a[2], b[2]]))


def geometry_of(lines: Sequence[MapLine]) -> Geometry:
    return (np.array([m.rho for m in lines], dtype=np.float64),
            np.array([m.theta for m in lines], dtype=np.float64),
            np.array([[m.p1, m.p2] for m in lines], dtype=np.float64).reshape(-1, 2, 2))


def may_be_similar(a: Sequence[MapLine], b: Sequence[MapLine],
                    cfg: MappingConfig) -> NDArray[np.bool_]:
    """(len a, len b): pairs that can pass ``similar`` (:func:`similar_mask`)."""
    return similar_mask(geometry_of(a), geometry_of(b), cfg)


def normals(theta: FloatArray) -> FloatArray:
    """The unit normals (cos θ, sin θ) of lines, (2, n)."""
    return np.stack([np.cos(theta), np.sin(theta)])


def parallel_mask(n_a: FloatArray, n_b: FloatArray, cfg: MappingConfig) -> NDArray[np.bool_]:
    """(len a, len b): the angle bound of :func:`similar_mask` alone, from the lines' normals
    (:func:`normals`): |cos Δθ| > cos 3θs, widened by ``_SLACK`` (every pair when 3θs ≥ π/2)."""
    lim = 3.0 * cfg.theta_step_rad
    if lim >= 0.5 * math.pi:  # every pair is within 3 θs of parallel (mod π)
        return np.ones((n_a.shape[1], n_b.shape[1]), dtype=np.bool_)
    return np.asarray(np.abs(n_a.T @ n_b) > math.cos(lim) - _SLACK, dtype=np.bool_)


def similar_mask(ga: Geometry, gb: Geometry, cfg: MappingConfig) -> NDArray[np.bool_]:
    """(len a, len b): pairs that can pass ``similar`` — a cheap vectorised necessary test:
    nearly parallel and facing the same way (< 3 θs), b's midpoint within ds of a's line,
    and b within dp of a's extent along a's line.

    Only a pre-filter (every pair it lets through is tested by ``similar`` itself, in the
    callers' order), so it is written for speed: the angle test as |cos Δθ| > cos 3θs
    (min(|Δθ|, π − |Δθ|) < 3θs, Δθ wrapped, for 3θs < π/2), the offsets and positions
    along a's line as products with a's normals and directions; each bound is widened by
    ``_SLACK`` so that rounding never drops a pair the element-wise form keeps.
    """
    rho_a, th_a, ends_a = ga
    _, th_b, ends_b = gb
    na, nb = th_a.shape[0], th_b.shape[0]
    if na == 0 or nb == 0:
        return np.zeros((na, nb), dtype=np.bool_)
    n_a = normals(th_a)  # (2, na): a's normals
    c_a, s_a = n_a[0], n_a[1]
    d_a = np.stack([-s_a, c_a])  # (2, na): a's directions
    out = parallel_mask(n_a, normals(th_b), cfg)
    mid = 0.5 * (ends_b[:, 0] + ends_b[:, 1])  # (nb, 2)
    out &= np.abs(n_a.T @ mid.T - rho_a[:, None]) < cfg.rho_step_m + _SLACK
    ua0 = -ends_a[:, 0, 0] * s_a + ends_a[:, 0, 1] * c_a  # (na,): a's ends along a
    ua1 = -ends_a[:, 1, 0] * s_a + ends_a[:, 1, 1] * c_a
    ub0, ub1 = d_a.T @ ends_b[:, 0].T, d_a.T @ ends_b[:, 1].T  # (na, nb)
    lo_a, hi_a = np.minimum(ua0, ua1)[:, None], np.maximum(ua0, ua1)[:, None]
    gap = np.maximum(np.minimum(ub0, ub1) - hi_a, lo_a - np.maximum(ub0, ub1))
    out &= gap <= cfg.max_gap_m + _SLACK
    return out
