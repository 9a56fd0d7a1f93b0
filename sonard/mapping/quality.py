"""How well a built line map matches a true one (the SLAM bench's mapping score, issue 6).

A true wall point counts as mapped when a built segment runs past it within ``tol_m`` of it
and within ``tol_deg`` of the wall's direction; a built point is spurious when no true wall
passes within ``tol_m`` of it at a direction within ``tol_deg``. Lengths are measured by
sampling every ``step_m``.

With viewpoints (the true sensor positions along the drive, optionally with their axes and
half detection angles) and the sensing ``reach_m``, the score also gives the *observable*
true length and the part of it mapped. A true wall point q is observable when

1. a viewpoint lies on q's perpendicular (its foot on the wall within half the step between
   consecutive viewpoints of q) — a specular echo returns along the wall normal;
2. that viewpoint is within ``reach_m`` of q (the sonar range) and faces it (q within the
   sensor's detection angle, when axes are given);
3. the perpendicular from q to the viewpoint crosses no other true wall (line of sight; this
   also leaves out the far faces of closed objects).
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
    observable_length_m: float | None = None  # with positions: true length observable
    mapped_observable_m: float | None = None  # of which mapped

    @property
    def mapped_share_observable(self) -> float | None:
        """Mapped share of the observable true length (None without positions)."""
        if self.observable_length_m is None or self.mapped_observable_m is None:
            return None
        if self.observable_length_m <= 0.0:
            return 0.0
        return self.mapped_observable_m / self.observable_length_m

    @property
    def mapped_share(self) -> float:
        return self.mapped_length_m / self.true_length_m if self.true_length_m > 0 else 0.0

    @property
    def spurious_share(self) -> float:
        """Spurious length over built length."""
        return self.spurious_length_m / self.built_length_m if self.built_length_m > 0 else 0.0

    def as_dict(self) -> dict[str, float | None]:
        return {
            "true_length_m": self.true_length_m, "mapped_length_m": self.mapped_length_m,
            "mapped_share": self.mapped_share, "built_length_m": self.built_length_m,
            "spurious_length_m": self.spurious_length_m, "spurious_share": self.spurious_share,
            "observable_length_m": self.observable_length_m,
            "mapped_observable_m": self.mapped_observable_m,
            "mapped_share_observable": self.mapped_share_observable,
        }


def _arrays(segs: Sequence[MapSegment] | LineMap) -> FloatArray:
    ss = segs.segments if isinstance(segs, LineMap) else segs
    return np.array([[s.p1, s.p2] for s in ss], dtype=np.float64).reshape(-1, 2, 2)


def _samples(ends: FloatArray, step: float) -> tuple[FloatArray, FloatArray, FloatArray,
                                                   NDArray[np.intp]]:
    """Points along segments, each point's weight (length), its segment's direction and index."""
    pts, w, dirs, owner = [], [], [], []
    for k, (a, b) in enumerate(ends):
        d = b - a
        length = float(np.hypot(*d))
        if length <= 0.0:
            continue
        n = max(1, math.ceil(length / step))
        f = (np.arange(n) + 0.5) / n
        pts.append(a + f[:, None] * d)
        w.append(np.full(n, length / n))
        dirs.append(np.broadcast_to(d / length, (n, 2)))
        owner.append(np.full(n, k, dtype=np.intp))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0, dtype=np.intp)
    return np.concatenate(pts), np.concatenate(w), np.concatenate(dirs), np.concatenate(owner)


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


def _crosses(q: FloatArray, r: FloatArray, ends: FloatArray, skip: NDArray[np.intp],
             eps_m: float) -> NDArray[np.bool_]:
    """Whether the segment q→r (each row) crosses a segment of ``ends`` other than ``skip``.

    Crossings within ``eps_m`` of q (walls meeting at q's own corner) do not count.
    """
    if q.shape[0] == 0 or ends.shape[0] == 0:
        return np.zeros(q.shape[0], dtype=np.bool_)
    a, e = ends[:, 0][None], (ends[:, 1] - ends[:, 0])[None]  # (1, S, 2)
    qq, d = q[:, None], (r - q)[:, None]  # (P, 1, 2)
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    w = a - qq
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den  # along q→r
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den  # along the wall
    length = np.hypot(*(r - q).T)[:, None]
    hit = (np.abs(den) > 1e-12) & (u >= 0.0) & (u <= 1.0) & (t * length > eps_m) & (t <= 1.0)
    hit &= np.arange(ends.shape[0])[None] != skip[:, None]
    return np.asarray(np.any(hit, axis=1))


def observable(truth: Sequence[MapSegment] | LineMap, viewpoints: FloatArray, reach_m: float,
               step_m: float = 0.01, headings: FloatArray | None = None,
               half_width: FloatArray | float | None = None,
               along_tol_m: float | None = None) -> tuple[FloatArray, FloatArray,
                                                          NDArray[np.bool_]]:
    """True wall samples (points, weights) and whether each is observable (module doc).

    ``viewpoints`` (n × 2, world) are sensor (or robot) positions; with ``headings`` and
    ``half_width`` a viewpoint only sees points within ``half_width`` of its axis. A point is
    on a viewpoint's perpendicular when the viewpoint's foot on the wall is within
    ``along_tol_m`` of it (default: half the largest step between consecutive viewpoints).
    """
    t = _arrays(truth)
    tp, tw, td, owner = _samples(t, step_m)
    pos = np.asarray(viewpoints, dtype=np.float64).reshape(-1, 2)
    ok = np.zeros(tp.shape[0], dtype=np.bool_)
    if pos.shape[0] == 0 or tp.shape[0] == 0:
        return tp, tw, ok
    if along_tol_m is None:
        steps = np.hypot(*np.diff(pos, axis=0).T) if pos.shape[0] > 1 else np.zeros(1)
        along_tol_m = 0.5 * float(steps.max())
    tol = max(along_tol_m, 0.5 * step_m)
    hw = None if half_width is None else np.broadcast_to(
        np.asarray(half_width, dtype=np.float64), (pos.shape[0],))
    head = None if headings is None else np.asarray(headings, dtype=np.float64)
    for k in range(t.shape[0]):
        idx = np.flatnonzero(owner == k)
        if idx.size == 0:
            continue
        a, d = t[k, 0], td[idx[0]]
        n = np.array([-d[1], d[0]])
        s_q = (tp[idx] - a) @ d
        a_v, o_v = (pos - a) @ d, (pos - a) @ n  # every sample of the wall is on its line
        pre = np.flatnonzero((np.abs(o_v) <= reach_m) & (np.abs(o_v) > 0.0)
                             & (a_v >= s_q.min() - tol) & (a_v <= s_q.max() + tol))
        if pre.size == 0:
            continue
        pre = pre[np.argsort(a_v[pre], kind="stable")]
        av = a_v[pre]
        lo = np.searchsorted(av, s_q - tol, side="left")
        hi = np.searchsorted(av, s_q + tol, side="right")
        cnt = hi - lo
        if int(cnt.sum()) == 0:
            continue
        iq = np.repeat(np.arange(idx.size), cnt)
        iv = pre[np.repeat(lo, cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt,
                                                                           cnt)]
        q = tp[idx[iq]]
        if head is not None and hw is not None:
            rel = q - pos[iv]  # viewpoint → q
            dev = np.abs((np.arctan2(rel[:, 1], rel[:, 0]) - head[iv] + math.pi)
                         % (2 * math.pi) - math.pi)
            keep = dev <= hw[iv]
            iq, iv, q = iq[keep], iv[keep], q[keep]
        if iq.size == 0:
            continue
        foot = q + o_v[iv][:, None] * n  # the viewpoint moved onto q's normal
        seen = ~_crosses(q, foot, t, np.full(iq.size, k), 0.5 * step_m + 1e-9)
        ok[idx[iq[seen]]] = True
    return tp, tw, ok


def map_quality(built: Sequence[MapSegment] | LineMap, truth: Sequence[MapSegment] | LineMap,
                tol_m: float = 0.05, tol_deg: float = 3.0, step_m: float = 0.01,
                positions: FloatArray | None = None, reach_m: float = 2.0,
                headings: FloatArray | None = None, half_width: FloatArray | float | None = None,
                along_tol_m: float | None = None) -> MapQuality:
    """Mapped share of the true walls and spurious built length (see the module doc).

    With ``positions`` (viewpoints, n × 2, see :func:`observable`) also the observable length
    and the part of it mapped.
    """
    b, t = _arrays(built), _arrays(truth)
    cos_tol = math.cos(math.radians(tol_deg))
    tp, tw, td, _ = _samples(t, step_m)
    bp, bw, bd, _ = _samples(b, step_m)
    mapped = _near(tp, td, b, tol_m, cos_tol)
    good = _near(bp, bd, t, tol_m, cos_tol)
    obs_len = mapped_obs = None
    if positions is not None:
        _, _, seen = observable(truth, positions, reach_m, step_m, headings, half_width,
                                along_tol_m)
        obs_len = float(tw[seen].sum())
        mapped_obs = float(tw[seen & mapped].sum())
    return MapQuality(
        true_length_m=float(tw.sum()), mapped_length_m=float(tw[mapped].sum()),
        built_length_m=float(bw.sum()), spurious_length_m=float(bw[~good].sum()),
        observable_length_m=obs_len, mapped_observable_m=mapped_obs,
    )
