"""Simulation-based (7.3) and neighbourhood-based (7.4) confidences of one cycle.

Both steps look at first echoes only. A pair's reading (the text's 4 × N matrix Dr) is the
average acoustic length of its two directions when they agree within ``consistency_m``,
converted into a distance about the (virtual) sensor with eq. 4.94 and confined to d_max; a
path that heard nothing reads d_max (Fig. 7.5); two directions that disagree give the error
code (``ERROR``), as does one that heard while the other did not.

Step 1: Δs = Dr − Ds, Cs = f(Δs) with f(x) = exp(−(x/α)²) (eq. 7.1), an error code has
confidence 0; expanded to each sensor's ms rows and averaged: cs.

Step 2: every pair's arc is np equidistant points over its detection domain; each point is a
line element tangent to the arc (ρ, θ) — the potential reflecting surface of 4.3.1. For each
overlap (independent rows only, 7.4) the two elements with the least statistical distance
(eq. 7.2, d = (ρ2 − ρ1)²/(σρ1 + σρ2)² + (θ2 − θ1)²/(σθ1 + σθ2)², the text's garbled formula
read as the sum of both normalised squares) give Δρ, Cn = f(Δρ), averaged over mn rows: cn.
σθ is an arc's point spacing, σρ ``sigma_rho_m``. Only Δρ depends on the readings, so the
θ part and the arc offsets are computed once.

Pure, vectorised: (overlaps × np × np) once per cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.cycles.model import Cycle
from sonard.faults import kernels
from sonard.faults.rows import AssessmentRows
from sonard.geometry.ring import SensorRing
from sonard.geometry.sound import cross_circle_radius

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

# pair status
HEARD = 0
SILENT = 1  # listened, no echo: reads d_max
ERROR = 2  # the two directions disagree (the text's error code)
UNHEARD = 3  # not in this cycle (neither direction listened)
CANDIDATE_SIGMA = 1.5  # step 2 compares element pairs within this many σθ of the closest


def f_conf(x: FloatArray, alpha: float) -> FloatArray:
    """f(x) = exp(−(x/α)²), eq. 7.1."""
    return np.asarray(np.exp(-np.square(x / alpha)), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class PairReadings:
    """One cycle's first echoes per pair (the text's Dr), status per pair."""

    distance: FloatArray  # (Q,) m, d_max when silent, NaN for ERROR/UNHEARD
    status: IntArray  # (Q,)
    length_ab: FloatArray  # (Q,) acoustic length a → b (NaN: none)
    length_ba: FloatArray  # (Q,)


def path_lengths(cycle: Cycle, ring: SensorRing) -> tuple[FloatArray, BoolArray]:
    """(P,) first-echo acoustic length c·t of every ring path (NaN: none) and whether the
    path was listened to in ``cycle`` at all."""
    ids = ring.paths.lookup(cycle.tx, cycle.rx)
    ok = ids >= 0
    length = np.full(ring.paths.count, np.nan)
    listened = np.zeros(ring.paths.count, dtype=np.bool_)
    first = cycle.tof_us[ok, 0] * (ring.speed_of_sound * 1e-6)
    length[ids[ok]] = first
    listened[ids[ok]] = True
    return length, listened


def pair_readings(
    rows: AssessmentRows,
    ring: SensorRing,
    length: FloatArray,
    listened: BoolArray,
    consistency_m: float,
    masked_paths: BoolArray | None = None,
) -> PairReadings:
    """Dr of 7.3: both directions averaged when consistent, the error code when not."""
    la = length[rows.pair_ab]
    lb = length[rows.pair_ba]
    sa = listened[rows.pair_ab]
    sb = listened[rows.pair_ba]
    if masked_paths is not None:
        sa = sa & ~masked_paths[rows.pair_ab]
        sb = sb & ~masked_paths[rows.pair_ba]
    la = np.where(sa, la, np.nan)
    lb = np.where(sb, lb, np.nan)
    ha = np.isfinite(la)
    hb = np.isfinite(lb)
    both = sa & sb
    with np.errstate(invalid="ignore"):
        agree = ha & hb & (np.abs(la - lb) <= consistency_m)
    mean = np.where(agree, 0.5 * (la + lb), np.where(ha & ~sb, la, np.where(hb & ~sa, lb, np.nan)))
    status = np.full(rows.pair_count, ERROR, dtype=np.int64)
    status[np.isfinite(mean)] = HEARD
    status[(both & ~ha & ~hb) | (sa & ~sb & ~ha) | (sb & ~sa & ~hb)] = SILENT
    status[~sa & ~sb] = UNHEARD
    half_sep = ring.paths.half_separation[rows.pair_ab]
    d = np.minimum(cross_circle_radius(mean, half_sep), ring.range_max)
    d = np.where(status == SILENT, ring.range_max, np.where(status == HEARD, d, np.nan))
    # a path shorter than the sensor separation has no ellipse: the error code
    bad = (status == HEARD) & ~np.isfinite(d)
    status[bad] = ERROR
    return PairReadings(np.asarray(d, np.float64), status, la, lb)


def simulated_pairs(rows: AssessmentRows, ring: SensorRing, sim_path_d: FloatArray) -> FloatArray:
    """Ds of 7.3: the model's distance per pair (both directions identical), d_max if none."""
    d = sim_path_d[rows.pair_ab]
    return np.asarray(np.where(np.isfinite(d), np.minimum(d, ring.range_max), ring.range_max))


@dataclass(frozen=True, slots=True)
class ArcElements:
    """The static part of step 2 for the independent overlaps (unique unordered ones)."""

    u_test: IntArray  # (U,) pair under test of each unique overlap
    u_ref: IntArray  # (U,)
    row_u: IntArray  # (Rn,) unique overlap of each independent row
    row_flip: BoolArray  # (Rn,) the row is (ref, test) of its unique overlap: Δρ negated
    dc: FloatArray  # (U, K) arc offset difference c_ref − c_test of the candidate pairs
    theta_term: FloatArray  # (U, K) (Δθ)²/(σθ1 + σθ2)² (inf: padding)
    rows_owner: IntArray  # (Rn,)
    rows_test: IntArray  # (Rn,)
    rows_ref: IntArray  # (Rn,)

    @staticmethod
    def build(rows: AssessmentRows, ring: SensorRing, n_points: int) -> ArcElements:
        ind = rows.ov_independent
        t = rows.ov_test[ind]
        r = rows.ov_ref[ind]
        lo = np.minimum(t, r)
        hi = np.maximum(t, r)
        key = lo * rows.pair_count + hi
        uniq, inv = np.unique(key, return_inverse=True)
        ut = uniq // rows.pair_count
        ur = uniq % rows.pair_count
        paths = ring.paths
        ab = rows.pair_ab
        axis = paths.axis[ab]
        half = paths.half_width[ab]
        frac = np.linspace(-1.0, 1.0, n_points) if n_points > 1 else np.zeros(1)
        phi = axis[:, None] + half[:, None] * frac[None, :]  # (Q, np)
        org = paths.origin[ab]
        c = org[:, 0:1] * np.cos(phi) + org[:, 1:2] * np.sin(phi)  # ρ = r + o·n
        sig_t = np.maximum(2.0 * half / max(n_points - 1, 1), 1e-3)
        dth = (phi[ur][:, None, :] - phi[ut][:, :, None] + np.pi) % (2.0 * np.pi) - np.pi
        st = (sig_t[ut] + sig_t[ur])[:, None, None]
        theta = np.square(dth / st).reshape(uniq.shape[0], -1)
        dc = (c[ur][:, None, :] - c[ut][:, :, None]).reshape(uniq.shape[0], -1)
        # only the element pairs closest in θ can be the closest pair (eq. 7.2): the others
        # differ by more than CANDIDATE_SIGMA σθ, which no ρ agreement within reach makes up
        keep = theta <= theta.min(axis=1, keepdims=True) + CANDIDATE_SIGMA**2
        k = int(keep.sum(axis=1).max()) if keep.size else 0
        order = np.argsort(np.where(keep, theta, np.inf), axis=1, kind="stable")[:, :k]
        return ArcElements(
            u_test=ut,
            u_ref=ur,
            row_u=inv.astype(np.int64).reshape(-1),
            row_flip=t != lo,
            dc=np.take_along_axis(dc, order, axis=1),
            theta_term=np.where(
                np.take_along_axis(keep, order, axis=1),
                np.take_along_axis(theta, order, axis=1), np.inf,
            ),
            rows_owner=rows.ov_owner[ind],
            rows_test=t,
            rows_ref=r,
        )

    def delta_rho(self, dist: FloatArray, sigma_rho: float) -> FloatArray:
        """(Rn,) Δρ = ρ_test − ρ_ref of the closest pair of line elements of each row."""
        dr = dist[self.u_ref] - dist[self.u_test]  # (U,)
        drho = dr[:, None] + self.dc  # ρ_ref − ρ_test per candidate element pair
        d = np.square(drho) * (0.25 / (sigma_rho * sigma_rho)) + self.theta_term
        k = np.argmin(d, axis=1)
        best = -np.take_along_axis(drho, k[:, None], axis=1)[:, 0]
        out = best[self.row_u]
        return np.asarray(np.where(self.row_flip, -out, out), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class StepResults:
    """The figures of 7.3–7.5 for one cycle and the rows behind them."""

    cs: FloatArray | None  # (N,) or None without a model
    cn: FloatArray  # (N,)
    co: FloatArray  # (N,)
    tf: FloatArray  # (N,)
    sim_x: FloatArray | None  # (Rs,) Dr − Ds per step-1 row (NaN: error / unheard)
    nb_x: FloatArray  # (Rn,) Δρ per independent step-2 row (NaN: error / unheard)


def confidences(
    rows: AssessmentRows,
    arcs: ArcElements,
    real: PairReadings,
    sim: FloatArray | None,
    alpha: float,
    sigma_rho: float,
) -> StepResults:
    """cs (7.3), cn (7.4), co and tf (7.5, eqs. 7.3–7.6) exactly as the text defines them;
    the steps around the exponentials in the compiled kernel when it is built
    (:func:`sonard.faults.kernels.confidences`, this code the reference)."""
    if kernels.compiled():
        return kernels.confidences(rows, arcs, real, sim, alpha, sigma_rho)
    return _confidences_numpy(rows, arcs, real, sim, alpha, sigma_rho)


def _confidences_numpy(
    rows: AssessmentRows,
    arcs: ArcElements,
    real: PairReadings,
    sim: FloatArray | None,
    alpha: float,
    sigma_rho: float,
) -> StepResults:
    """:func:`confidences` in numpy (the reference and the fallback)."""
    n = rows.count
    ok = real.status <= SILENT
    sim_x: FloatArray | None = None
    cs: FloatArray | None = None
    if sim is not None:
        dx = np.where(ok, real.distance - sim, np.nan)
        sim_x = dx[rows.sim_pair]
        fs = np.where(np.isfinite(sim_x), f_conf(np.where(np.isnan(sim_x), 0.0, sim_x), alpha), 0.0)
        cs = np.bincount(rows.sim_owner, fs, minlength=n) / np.maximum(rows.ms, 1)
    dist = np.where(ok, real.distance, 0.0)
    nb = kernels.delta_rho(arcs, dist, sigma_rho)
    valid = ok[arcs.rows_test] & ok[arcs.rows_ref]
    nb_x = np.where(valid, nb, np.nan)
    fn = np.where(valid, f_conf(np.where(np.isnan(nb_x), 0.0, nb_x), alpha), 0.0)
    cn = np.bincount(arcs.rows_owner, fn, minlength=n) / np.maximum(rows.mn, 1)
    l1, l2, tf = rows.weights(cs is not None)
    co = l2 * cn if cs is None else l1 * cs + l2 * cn
    return StepResults(cs, cn, np.asarray(co, np.float64), tf, sim_x, nb_x)
