"""The rows of the two-step fault detection (dissertation 7.3, 7.4) for any sensor geometry.

Step 1 (7.3) compares every echo path with the simulation model. The text's 4 × 24 matrix has
one column per sensor and one row per neighbour order k = 0 (direct), 1, 2, 3: element (k, i)
is the pair {i, i + k}, its two directions averaged. Here the same is a flat list of *pairs*
(unordered sensor pairs a ≤ b of one path each way); the 7 × 24 expansion gives sensor i every
pair it takes part in: ms_i = 1 + 2·neighbors on a closed ring (7 for 3 neighbours), fewer at
the ends of an open row.

Step 2 (7.4) compares overlapping echo paths. The text lists, for each sensor S_i, the
overlaps of its direct path and of its cross paths with the 1st and 2nd neighbours (51 on the
24-ring). The rule behind that list (derived from it, the text gives only the list):

* every pair has a detection domain: the overlap of both cones, an angular interval about
  the (virtual) sensor's axis (``EchoPaths.axis``/``half_width``: 60°, 45°, 30°, 15° wide);
* a pair P of S_i overlaps a pair Q ≠ P when their domains share an interval of positive
  width (touching domains do not overlap) and Q's neighbour order is not below P's (so a
  direct path lists direct and cross paths, a 1st-neighbour cross path lists cross paths
  only, …). On the 24-ring this reproduces the text's list exactly: 21 + 11 + 11 + 4 + 4 = 51
  (the 3rd-neighbour paths, 15° wide, overlap no other 3rd-neighbour path, so they list none);
* the rows whose reference Q involves S_i itself are removed (independent references only):
  mn_i = 15 + 7 + 7 + 3 + 3 = 35.

Both counts follow from the configured geometry (N, neighbours, open/closed, explicit
mounts), so the weights λ1 = ms/(ms + mn), λ2 = mn/(ms + mn) and tf = 1/(ms + mn) of 7.5 do
too, per sensor. Pure, computed once per ring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.ring import SensorRing

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

OVERLAP_EPS_RAD = 1e-6  # domains sharing less than this only touch


def _order(ring: SensorRing, a: int, b: int) -> int:
    d = abs(a - b)
    return min(d, ring.count - d) if ring.closed else d


@dataclass(frozen=True, slots=True)
class AssessmentRows:
    """Pairs (step 1) and overlaps (step 2) of a ring, with each sensor's rows."""

    count: int
    pair_a: IntArray  # (Q,) lower sensor of each pair (periphery order)
    pair_b: IntArray  # (Q,) the other sensor (= pair_a for a direct path)
    pair_order: IntArray  # (Q,) neighbour order k (0 direct)
    pair_ab: IntArray  # (Q,) path index a → b
    pair_ba: IntArray  # (Q,) path index b → a (= pair_ab for a direct path)
    sim_owner: IntArray  # (Rs,) sensor of each step-1 row (7 × N expansion, flattened)
    sim_pair: IntArray  # (Rs,) its pair
    ov_test: IntArray  # (Rn,) step-2 row: the pair of the sensor under test
    ov_ref: IntArray  # (Rn,) the overlapping reference pair
    ov_owner: IntArray  # (Rn,) the sensor under test
    ov_independent: BoolArray  # (Rn,) the reference does not involve the owner
    ms: IntArray  # (N,) step-1 rows per sensor (7)
    mn_all: IntArray  # (N,) overlaps per sensor (51)
    mn: IntArray  # (N,) independent overlaps per sensor (35)

    @property
    def pair_count(self) -> int:
        return int(self.pair_a.shape[0])

    @staticmethod
    def from_ring(ring: SensorRing) -> AssessmentRows:
        paths = ring.paths
        n = ring.count
        pa: list[int] = []
        pb: list[int] = []
        for t, r in zip(paths.tx.tolist(), paths.rx.tolist(), strict=True):
            a, b = min(t, r), max(t, r)
            if paths.index[b, a] < 0 or paths.index[a, b] < 0:
                continue  # a one-way path (not produced by neighbor_pairs) has no pair
            if (a, b) not in zip(pa, pb, strict=True):
                pa.append(a)
                pb.append(b)
        pair_a = np.array(pa, dtype=np.int64)
        pair_b = np.array(pb, dtype=np.int64)
        order = np.array([_order(ring, a, b) for a, b in zip(pa, pb, strict=True)], np.int64)
        ab = paths.index[pair_a, pair_b].astype(np.int64)
        ba = paths.index[pair_b, pair_a].astype(np.int64)
        q = pair_a.shape[0]
        # step 1: each sensor's pairs
        so: list[int] = []
        sp: list[int] = []
        for i in range(n):
            for k in range(q):
                if pa[k] == i or pb[k] == i:
                    so.append(i)
                    sp.append(k)
        # step 2: domain overlaps (angular intervals about each pair's axis)
        axis = paths.axis[ab]
        half = paths.half_width[ab]
        diff = np.abs((axis[:, None] - axis[None, :] + np.pi) % (2.0 * np.pi) - np.pi)
        shared = half[:, None] + half[None, :] - diff
        overl = (shared > OVERLAP_EPS_RAD) & (order[None, :] >= order[:, None])
        np.fill_diagonal(overl, False)
        ot: list[int] = []
        orf: list[int] = []
        oo: list[int] = []
        oi: list[bool] = []
        for i in range(n):
            for k in range(q):
                if pa[k] != i and pb[k] != i:
                    continue
                for m in np.flatnonzero(overl[k]).tolist():
                    ot.append(k)
                    orf.append(m)
                    oo.append(i)
                    oi.append(pa[m] != i and pb[m] != i)
        sim_owner = np.array(so, dtype=np.int64)
        ov_owner = np.array(oo, dtype=np.int64)
        ov_ind = np.array(oi, dtype=np.bool_)
        return AssessmentRows(
            count=n,
            pair_a=pair_a,
            pair_b=pair_b,
            pair_order=order,
            pair_ab=ab,
            pair_ba=ba,
            sim_owner=sim_owner,
            sim_pair=np.array(sp, dtype=np.int64),
            ov_test=np.array(ot, dtype=np.int64),
            ov_ref=np.array(orf, dtype=np.int64),
            ov_owner=ov_owner,
            ov_independent=ov_ind,
            ms=np.bincount(sim_owner, minlength=n).astype(np.int64),
            mn_all=np.bincount(ov_owner, minlength=n).astype(np.int64),
            mn=np.bincount(ov_owner[ov_ind], minlength=n).astype(np.int64),
        )

    def weights(self, with_model: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
        """λ1, λ2 (eqs. 7.4, 7.5) and tf (eq. 7.6) per sensor; without a model λ1 = 0 and
        tf = 1/mn (7.5: "the first step … can be completely omitted"). Kept per rows
        (a ring's are fixed; read-only)."""
        key = (id(self), with_model)
        hit = _WEIGHTS.get(key)
        if hit is not None and hit[0] is self:
            return hit[1]
        ms = self.ms.astype(np.float64) if with_model else np.zeros(self.count)
        mn = self.mn.astype(np.float64)
        tot = np.maximum(ms + mn, 1.0)
        out = (ms / tot, mn / tot, 1.0 / tot)
        for a in out:
            a.flags.writeable = False
        if len(_WEIGHTS) >= 16:
            _WEIGHTS.clear()
        _WEIGHTS[key] = (self, out)
        return out


_WEIGHTS: dict[tuple[int, bool], tuple[AssessmentRows, tuple[FloatArray, FloatArray,
                                                          FloatArray]]] = {}
