"""How well a built line map matches a true one (the SLAM bench's mapping score, issue 6).

A true wall point counts as mapped when a built segment runs past it within ``tol_m`` of it
and within ``tol_deg`` of the wall's direction; a built point is spurious when no true wall
passes within ``tol_m`` of it at a direction within ``tol_deg``. Lengths are measured by
sampling every ``step_m``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.maps.model import LineMap, MapSegment

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class MapQuality:
    true_length_m: float
    mapped_length_m: float
    built_length_m: float
    spurious_length_m: float

    @property
    def mapped_share(self) -> float:
        return self.mapped_length_m / self.true_length_m if self.true_length_m > 0 else 0.0

    @property
    def spurious_share(self) -> float:
        """Spurious length over built length."""
        return self.spurious_length_m / self.built_length_m if self.built_length_m > 0 else 0.0

    def as_dict(self) -> dict[str, float]:
        return {
            "true_length_m": self.true_length_m, "mapped_length_m": self.mapped_length_m,
            "mapped_share": self.mapped_share, "built_length_m": self.built_length_m,
            "spurious_length_m": self.spurious_length_m, "spurious_share": self.spurious_share,
        }


def _arrays(segs: Sequence[MapSegment] | LineMap) -> FloatArray:
    ss = segs.segments if isinstance(segs, LineMap) else segs
    return np.array([[s.p1, s.p2] for s in ss], dtype=np.float64).reshape(-1, 2, 2)


def _samples(ends: FloatArray, step: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Points along segments, each point's weight (length) and its segment's direction."""
    pts, w, dirs = [], [], []
    for a, b in ends:
        d = b - a
        length = float(np.hypot(*d))
        if length <= 0.0:
            continue
        n = max(1, math.ceil(length / step))
        f = (np.arange(n) + 0.5) / n
        pts.append(a + f[:, None] * d)
        w.append(np.full(n, length / n))
        dirs.append(np.broadcast_to(d / length, (n, 2)))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2))
    return np.concatenate(pts), np.concatenate(w), np.concatenate(dirs)


def _near(points: FloatArray, pdirs: FloatArray, ends: FloatArray, tol_m: float,
          cos_tol: float) -> NDArray[np.bool_]:
    """Whether each point lies within ``tol_m`` of a segment of similar direction."""
    if ends.shape[0] == 0 or points.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=np.bool_)
    a = ends[:, 0][None]  # (1, S, 2)
    d = (ends[:, 1] - ends[:, 0])[None]
    ll = np.maximum(np.sum(d * d, axis=-1), 1e-18)
    p = points[:, None]  # (P, 1, 2)
    u = np.clip(np.sum((p - a) * d, axis=-1) / ll, 0.0, 1.0)
    foot = a + u[..., None] * d
    dist = np.hypot(*(p - foot).transpose(2, 0, 1))
    sd = d / np.sqrt(ll)[..., None]
    par = np.abs(np.sum(pdirs[:, None] * sd, axis=-1)) >= cos_tol
    return np.asarray(np.any((dist <= tol_m) & par, axis=1))


def map_quality(built: Sequence[MapSegment] | LineMap, truth: Sequence[MapSegment] | LineMap,
                tol_m: float = 0.05, tol_deg: float = 3.0, step_m: float = 0.01) -> MapQuality:
    """Mapped share of the true walls and spurious built length (see the module doc)."""
    b, t = _arrays(built), _arrays(truth)
    cos_tol = math.cos(math.radians(tol_deg))
    tp, tw, td = _samples(t, step_m)
    bp, bw, bd = _samples(b, step_m)
    mapped = _near(tp, td, b, tol_m, cos_tol)
    good = _near(bp, bd, t, tol_m, cos_tol)
    return MapQuality(
        true_length_m=float(tw.sum()), mapped_length_m=float(tw[mapped].sum()),
        built_length_m=float(bw.sum()), spurious_length_m=float(bw[~good].sum()),
    )
