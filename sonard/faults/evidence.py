"""Deciding on evidence (beyond the text, docs/faults.md).

The text declares a sensor faulty when co < tf = 1/(ms + mn): one agreeing row clears it, and
rows where real and reference both read d_max agree trivially. Here every row is sorted first:

* step-1 row (pair vs model): informative when the pair heard an echo, the model expects one,
  or the two directions disagree (error code). Categories: ``ok`` (|Dr − Ds| ≤ agree_m),
  ``late``, ``early``, ``missing`` (expected, silent), ``extra`` (heard, none expected),
  ``error``.
* step-2 row (pair vs independent overlapping pair): informative only when both heard (the
  domains overlap only partly, so a silent vs a heard path says nothing) or the pair under
  test gives the error code; ``ok`` when |Δρ| ≤ agree_m.

Rows are not evidence about their owner when another sensor of the row (the partner of a
cross pair, the reference's sensors) is declared faulty (masking) or is clearly more suspect
this cycle (explaining away: a dead sensor's neighbours lose their shared cross paths, the
dead one is to blame). Paths of a neighbour order that the whole ring never hears (real
recordings without cross echoes) are not informative either.

Per sensor and cycle the informative rows give a Bernoulli log-likelihood ratio (healthy:
P(disagree) = p_healthy, faulty: p_faulty), capped per cycle because rows share paths; a
one-sided CUSUM declares at ``declare_llr``, the opposite CUSUM reintegrates at
``clear_llr``. A sensor without informative rows is ``unassessed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.config.faults import FaultsConfig
from sonard.faults import kernels
from sonard.faults.confidence import ERROR, HEARD, SILENT, UNHEARD, ArcElements, PairReadings
from sonard.faults.model import PossibleEchoes
from sonard.faults.rows import AssessmentRows
from sonard.geometry.ring import SensorRing
from sonard.geometry.sound import cross_circle_radius

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

# categories of a row
OK, LATE, EARLY, MISSING, EXTRA, ERR = range(6)
NCAT = 6
RANGE_EPS_M = 0.02  # a distance within this of d_max counts as "nothing heard"
COVERED_CLEAR_M = 0.3  # covered: nothing within this beyond its ringing (neighbours, model)
MODEL_MEMORY = 3  # cycles a neighbour's reading the model agreed with stays the modelled wall


def _others(rows: AssessmentRows, owner: IntArray, pairs: list[IntArray]) -> IntArray:
    cols = []
    for p in pairs:
        for s in (rows.pair_a[p], rows.pair_b[p]):
            cols.append(np.where(s == owner, -1, s))
    return np.stack(cols, axis=1).astype(np.int64)


def quiet_sensors(rows: AssessmentRows, real: PairReadings, dmax: float) -> BoolArray:
    """(N,) sensors that heard nothing on any of their (at least two) listened pairs this
    cycle — what a dead sensor looks like; an error code (one direction's spurious echo)
    does not count as heard."""
    n = rows.count
    listened = real.status != UNHEARD
    heard = (real.status == HEARD) & (real.distance < dmax - RANGE_EPS_M)  # NaN: False
    cross = rows.pair_a != rows.pair_b
    n_l = np.bincount(rows.pair_a, listened, minlength=n) + np.bincount(
        rows.pair_b, listened & cross, minlength=n
    )
    n_h = np.bincount(rows.pair_a, heard, minlength=n) + np.bincount(
        rows.pair_b, heard & cross, minlength=n
    )
    return np.asarray((n_l >= 2) & (n_h == 0), dtype=np.bool_)


@dataclass(frozen=True, slots=True)
class CycleEvidence:
    """What one cycle says about each sensor."""

    informative: IntArray  # (N,) informative rows counted
    bad: IntArray  # (N,)
    llr: FloatArray  # (N,) capped log-likelihood ratio faulty : healthy
    categories: IntArray  # (N, NCAT) counts per category
    own_heard: BoolArray  # (N,) any of its own pairs heard an echo
    own_expected: BoolArray  # (N,) the model or a neighbour expects it to hear one
    direct_d: FloatArray  # (N,) its direct reading (NaN: silent)
    ratios: FloatArray  # (N,) median received/transmitted length ratio over its cross pairs
    need: IntArray  # (N,) informative pairs needed for a verdict this cycle
    covered: BoolArray  # (N,) a near direct echo its available cross pairs all miss
    covered_hold: BoolArray | None = None  # (N,) the covered signature but one echo: held
    covered_start: BoolArray | None = None  # (N,) … that echo on a partner's reception: starts
    # reciprocity (hallucinating): its cross pairs compared both ways, and those where the
    # direction it received has echoes the other direction lacks (and none lacking)
    recip_pairs: IntArray | None = None
    recip_extra: IntArray | None = None
    # time base (miscalibrated): cross pairs whose first echoes both ways were compared, and
    # per (sensor, partner) the ratio received / sent where it is off by more than scale_dev
    scale_pairs: IntArray | None = None
    scale_ratio: FloatArray | None = None  # (N, N), NaN where not off
    # pairs the (confirmed) model disagrees with, good or bad (the squint search's trigger)
    model_dis: IntArray | None = None
    # a silent sensor's cross pairs silent both ways against the model while the partner
    # hears (each a verdict by itself)
    silent_cross: IntArray | None = None


def all_lengths(cycle_tx: IntArray, cycle_rx: IntArray, tof_us: FloatArray,
                ring: SensorRing) -> FloatArray:
    """(P, MAX_ECHOES) acoustic lengths c·t of every echo of every ring path (NaN: none or
    not listened)."""
    ids = ring.paths.lookup(cycle_tx, cycle_rx)
    ok = ids >= 0
    out = np.full((ring.paths.count, tof_us.shape[1]), np.nan)
    out[ids[ok]] = tof_us[ok] * (ring.speed_of_sound * 1e-6)
    return out


def _matched(x: FloatArray, y: FloatArray, tol: float) -> BoolArray:
    """(Q, E) whether each echo of ``x`` has one in ``y`` (same row) within ``tol``."""
    d = np.abs(x[:, :, None] - y[:, None, :])  # NaN where either has no echo: not near
    return np.asarray((d <= tol).any(axis=2), dtype=np.bool_)


_CROSS: list[tuple[AssessmentRows, tuple[IntArray, IntArray, IntArray, IntArray, IntArray,
                                          IntArray]]] = []


def _cross_pairs(rows: AssessmentRows) -> tuple[IntArray, IntArray, IntArray, IntArray, IntArray,
                                                IntArray]:
    """The cross pairs of ``rows`` (index, both directions' paths, both sensors, and the
    paths (Q, 2) ab, ba): a ring's are fixed, kept for the last rows asked (read-only)."""
    if _CROSS and _CROSS[0][0] is rows:
        return _CROSS[0][1]
    cross = np.flatnonzero(rows.pair_a != rows.pair_b)
    ab, ba = rows.pair_ab[cross], rows.pair_ba[cross]
    got = (cross, ab, ba, rows.pair_a[cross], rows.pair_b[cross], np.stack([ab, ba], axis=1))
    for a in got:
        a.flags.writeable = False
    _CROSS[:] = [(rows, got)]
    return got


def reciprocity(
    rows: AssessmentRows,
    lengths: FloatArray,
    listened: BoolArray,
    prev: FloatArray | None,
    declared: BoolArray,
    tol_m: float,
    persist_m: float,
    may: PossibleEchoes | None = None,
    half_separation: FloatArray | None = None,
    may_tol_m: float = 0.12,
) -> tuple[IntArray, IntArray]:
    """Per sensor: (cross pairs compared both ways, those whose direction received by the
    sensor holds echoes the other direction lacks while the other holds none it lacks).

    Sound paths are reciprocal (a → wall → b is b → wall → a), so both directions of a
    cross pair hear the same echoes, up to the noise and to the few cm the robot moves
    between the two firings. A sensor that hears echoes that are not there (hallucinating,
    2.3.2) adds them to every direction it *receives* only — its partners' receptions of its
    own pulses are clean — which no other fault does (a scaled time base moves every echo
    of the received direction: the other direction then lacks some too; a dead or covered
    sensor adds none). An echo lost in the other direction (a dropout) looks alike; an echo
    also heard on the same pair in the previous cycle (``prev``, within ``persist_m``) is
    such a real reflector and is not counted (a hallucinated one is new every cycle).
    Echoes beyond the last of a full list are not compared (the list is cut at
    MAX_ECHOES). Pairs with a declared partner are not compared. ``may`` (with the paths'
    ``half_separation``): an echo a healthy sensor may hear on that path (within
    ``may_tol_m`` as a distance: a group member's crosstalk, a rough wall's diffuse return
    whose speckle differs between the two directions' firings) is not extra."""
    n = rows.count
    _, ab, ba, a, b, _ = _cross_pairs(rows)
    na, nb, not_ua, not_ub, comp_a, comp_b, pairs, extra = kernels.recip(
        rows, lengths, listened, prev, declared, tol_m, persist_m
    )
    if may is not None and half_separation is not None:
        # only where it can matter: a sensor with one extra pair among its compared ones
        # gains no evidence (log(pf/ph) < the others' log((1−ph)/(1−pf)))
        suspect = extra >= 2
        if suspect.any():
            xa, xb = lengths[ab], lengths[ba]  # received by b, received by a
            for nx, x, path, rx in ((na, xa, ab, b), (nb, xb, ba, a)):
                at = np.flatnonzero(nx.any(axis=1) & suspect[rx])
                if at.size:
                    d = cross_circle_radius(x[at], half_separation[path[at]][:, None])
                    cand = may.at(path[at])
                    with np.errstate(invalid="ignore"):
                        hit = (np.abs(d[:, :, None] - cand[:, None, :]) <= may_tol_m).any(axis=2)
                    nx[at] &= ~hit
            extra_b = comp_b & na.any(axis=1) & not_ub
            extra_a = comp_a & nb.any(axis=1) & not_ua
            extra = (np.bincount(b, extra_b, minlength=n)
                     + np.bincount(a, extra_a, minlength=n)).astype(np.int64)
    return pairs, extra


def _recip_numpy(
    rows: AssessmentRows, lengths: FloatArray, listened: BoolArray, prev: FloatArray | None,
    declared: BoolArray, tol_m: float, persist_m: float,
) -> tuple[BoolArray, BoolArray, BoolArray, BoolArray, BoolArray, BoolArray, IntArray,
           IntArray]:
    """:func:`reciprocity`'s pass over the cross pairs before what may be heard (the
    reference of :func:`sonard.faults.kernels.recip`): per pair and echo the extra echoes of
    each direction (``na``, ``nb``), per pair no echo the other direction lacks
    (``not_ua``, ``not_ub``) and compared with the partner not declared (``comp_a``,
    ``comp_b``); per sensor the pairs compared and the extra ones."""
    n = rows.count
    _, ab, ba, a, b, abba = _cross_pairs(rows)
    xa, xb = lengths[ab], lengths[ba]  # received by b, received by a
    last = xa.shape[1] - 1
    lim = np.minimum(
        np.where(np.isfinite(xa[:, last]), xa[:, last], np.inf),
        np.where(np.isfinite(xb[:, last]), xb[:, last], np.inf),
    )[:, None] + tol_m
    fa, fb = np.isfinite(xa), np.isfinite(xb)
    with np.errstate(invalid="ignore"):
        ua = fa & ~kernels.matched(xa, xb, tol_m) & (xa <= lim)
        ub = fb & ~kernels.matched(xb, xa, tol_m) & (xb <= lim)
    na, nb = ua.copy(), ub.copy()
    if prev is not None:
        before = prev[abba].reshape(abba.shape[0], 2 * prev.shape[1])  # [prev[ab], prev[ba]]
        na &= ~kernels.matched(xa, before, persist_m)
        nb &= ~kernels.matched(xb, before, persist_m)
    comp = listened[ab] & listened[ba]
    comp_b, comp_a = comp & ~declared[a], comp & ~declared[b]  # the partner is not declared
    not_ub = np.asarray(~ub.any(axis=1), dtype=np.bool_)
    not_ua = np.asarray(~ua.any(axis=1), dtype=np.bool_)
    extra_b = comp_b & na.any(axis=1) & not_ub
    extra_a = comp_a & nb.any(axis=1) & not_ua
    pairs = np.bincount(a, comp_a, minlength=n) + np.bincount(b, comp_b, minlength=n)
    extra = np.bincount(b, extra_b, minlength=n) + np.bincount(a, extra_a, minlength=n)
    return (na, nb, not_ua, not_ub, comp_a, comp_b, pairs.astype(np.int64),
            extra.astype(np.int64))


def _sensor_llr_numpy(
    n: int, verdict_op: IntArray, op_cross: BoolArray, st_op: IntArray, avail_op: BoolArray,
    quiet: BoolArray, owner_op: IntArray, op_partner: IntArray, own_heard: BoolArray,
    ni2: IntArray, nb2: IntArray, nb_model: IntArray, l_silent_x: float, l_bad: float,
    l_good: float, cap: float, min_rows: int,
) -> tuple[FloatArray, IntArray, IntArray]:
    """:meth:`EvidenceRows.cycle`'s per-sensor log-likelihood ratio (the reference of
    :func:`sonard.faults.kernels.sensor_llr`): (llr capped, informative pairs needed, silent
    cross pairs)."""
    # a silent sensor's cross pair silent both ways, against the model (or the lines or
    # the gap) as strongly as a disagreement with it, while the partner hears this cycle
    # (it transmits and receives): beyond the text — a healthy sensor loses such an
    # echo only when both directions drop out, a dead one never hears it
    silent_x = (
        (verdict_op == 2) & op_cross & (st_op == SILENT) & quiet[owner_op]
        & own_heard[op_partner]
    )
    nbx = np.bincount(owner_op, silent_x, minlength=n).astype(np.int64)
    llr = (nbx * l_silent_x + (nb2 - nbx) * l_bad + (ni2 - nb2) * l_good)
    # a sensor with fewer listened pairs than min_rows (a ring without cross echoes)
    # needs only as many
    listened_pairs = (st_op != UNHEARD) & avail_op
    need = np.minimum(
        min_rows, np.bincount(owner_op, listened_pairs, minlength=n)
    ).astype(np.int64)
    need = np.maximum(need, 1)
    # the cap grows with the disagreeing pairs: min_rows bad pairs are one cap's worth,
    # so many strongly disagreeing pairs suffice in one cycle (7.5: one cycle suffices)
    # … but not the neighbourhood's lines alone (a partial model, whose predicted cross
    # paths hinge on the fitted line's angle) unless the pairs were heard last cycle:
    # one cap per cycle, so a sensor silent against them is declared after three
    # cycles, not after one dropout
    hi = cap * np.maximum(1.0, nb_model / max(min_rows, 1))
    # … and a silent cross pair is a verdict by itself, worth its double dropout — but the
    # silent cross pairs of one cycle only one pair's worth: they share the sensor's one
    # firing in that cycle (a covered sensor's ringing lost once looks dead for a cycle),
    # so it takes two cycles
    hi = np.where(nbx > 0, np.maximum(hi, l_silent_x), hi)
    need = np.where(nbx > 0, 1, need)
    llr = np.where(ni2 >= need, np.minimum(np.maximum(llr, -cap), hi), 0.0)
    return np.asarray(llr, np.float64), np.asarray(need, np.int64), nbx


def _ratios_numpy(
    n: int, length_ab: FloatArray, length_ba: FloatArray, x_pair: IntArray, x_owner: IntArray,
    x_owner_is_b: BoolArray, x_partner: IntArray, declared: BoolArray,
) -> FloatArray:
    """(N,) per sensor the median received / transmitted length ratio of its cross pairs
    heard both ways, masked partners giving none (NaN: none); the reference of
    :func:`sonard.faults.kernels.ratios`."""
    la = length_ab[x_pair]
    lb = length_ba[x_pair]
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(x_owner_is_b, la / lb, lb / la)
    okr = np.isfinite(ratio)
    # masked partners give no ratio
    okr &= ~declared[x_partner]
    ratios = np.full(n, np.nan)
    if okr.any():
        o = x_owner[okr]
        v = ratio[okr]
        order = np.lexsort((v, o))
        o, v = o[order], v[order]
        starts = np.searchsorted(o, np.arange(n), side="left")
        ends = np.searchsorted(o, np.arange(n), side="right")
        cnt = ends - starts
        has = cnt > 0
        mid = starts + np.maximum(cnt - 1, 0) // 2
        mid2 = starts + cnt // 2
        med = 0.5 * (v[np.minimum(mid, v.size - 1)] + v[np.minimum(mid2, v.size - 1)])
        ratios = np.where(has, med, np.nan)
    return np.asarray(ratios, np.float64)


def _by_difference(cat: IntArray, heard: BoolArray, x: FloatArray, agree: float) -> None:
    """``cat`` set in place where ``heard``: OK within ``agree`` of the reference, LATE
    beyond it, EARLY before it (``x``: real minus reference)."""
    with np.errstate(invalid="ignore"):
        cat[heard & (np.abs(x) <= agree)] = OK
        cat[heard & (x > agree)] = LATE
        cat[heard & (x < -agree)] = EARLY


def _step1_numpy(
    sp: IntArray, heard: BoolArray, st: IntArray, distance: FloatArray, sim: FloatArray,
    sure: FloatArray | None, dmax_eps: float, agree: float, expect_max: float, complete: bool,
) -> tuple[IntArray, BoolArray, BoolArray]:
    """:meth:`EvidenceRows.cycle`'s step-1 categories (7.3's rows sorted) before what may be
    heard: (category per (owner, pair) row, the model expects an echo, the pair heard one);
    the reference of :func:`sonard.faults.kernels.step1`."""
    exp = sim[sp] < dmax_eps
    h = heard[sp]
    s = st[sp]
    x = distance[sp] - sim[sp]
    cat = np.full(sp.shape, -1, dtype=np.int64)
    _by_difference(cat, h & exp, x, agree)
    # a missing echo only counts where the model's echo is well within reach (the
    # model's reflectivity and extent are uncertain near the range limit)
    sure_d = (sim if sure is None else sure)[sp]
    sure_exp = sure_d < expect_max
    sure_exp &= np.abs(sure_d - sim[sp]) <= agree
    cat[exp & sure_exp & (s == SILENT)] = MISSING
    cat[exp & sure_exp & (s == HEARD) & ~h] = MISSING
    cat[h & ~exp] = EXTRA if complete else -1  # an unmapped object
    return cat, np.asarray(exp, np.bool_), np.asarray(h, np.bool_)


def _step2_numpy(
    heard: BoolArray, st: IntArray, distance: FloatArray, sim: FloatArray | None,
    dmax_eps: float, agree: float, memory: int, complete: bool, agreed_age: IntArray,
    agreed_d: FloatArray, t: IntArray, r: IntArray, nb_x: FloatArray, avail_nb: BoolArray,
) -> tuple[BoolArray, bool, IntArray, BoolArray, BoolArray]:
    """:meth:`EvidenceRows.cycle`'s model agreement per pair and step-2 rows (the reference
    of :func:`sonard.faults.kernels.step2`); ``agreed_age``, ``agreed_d`` updated in place."""
    # the model is confirmed where a pair hears what it predicts (for an unexpected echo:
    # where a pair is silent as predicted)
    model_ok = np.zeros(heard.shape[0], dtype=np.bool_)
    model_quiet = np.zeros(heard.shape[0], dtype=np.bool_)
    if sim is not None:
        model_quiet = (st == SILENT) & (sim >= dmax_eps)
        with np.errstate(invalid="ignore"):
            model_ok = heard & (sim < dmax_eps) & (np.abs(distance - sim) <= agree)
    # … or agreed within the last MODEL_MEMORY cycles with this same reading
    agreed_age += 1
    agreed_age[model_ok] = 0
    agreed_d[model_ok] = distance[model_ok]
    with np.errstate(invalid="ignore"):
        model_ok_lately = model_ok | (
            heard & (agreed_age < memory) & (np.abs(distance - agreed_d) <= agree)
        )
    # a surveyed (prior) map the ring confirms as a whole needs no local confirmation
    confirmed = False
    if sim is not None and complete:
        with np.errstate(invalid="ignore"):
            both = heard & (sim < dmax_eps)
        confirmed = bool(both.sum() >= 3 and model_ok.sum() >= 0.7 * both.sum())
    cat = np.full(t.shape, -1, dtype=np.int64)
    _by_difference(cat, heard[t] & heard[r], nb_x, agree)
    cat[~avail_nb] = -1
    corr_nb = model_ok[r] & avail_nb
    quiet_nb = model_quiet[r] & avail_nb
    return np.asarray(model_ok_lately, np.bool_), confirmed, cat, corr_nb, quiet_nb


def _possible(d: FloatArray, cand: FloatArray, tol: float) -> BoolArray:
    """(M,) whether each reading ``d`` is within ``tol`` of one of its (M, K) candidates
    (:func:`_matched` of one echo per row)."""
    return kernels.matched(np.asarray(d, np.float64)[:, None], cand, tol)[:, 0]


def _any_by(index: IntArray, value: BoolArray, n: int) -> BoolArray:
    """Per bin of ``index`` (0…n−1) whether any of its ``value`` is true."""
    return np.asarray(np.bincount(index, value, minlength=n) > 0, dtype=np.bool_)


def _err_code_numpy(
    rows: AssessmentRows, ring: SensorRing, real: PairReadings, recv: IntArray,
    sim_path: FloatArray, dmax: float, agree: float, is_err: BoolArray,
) -> FloatArray:
    """:meth:`EvidenceRows.cycle`'s error-code test against the model (the reference of
    :func:`sonard.faults.kernels.err_code`): per step-1 row the distance the owner received
    and the model's on that direction's path, both clipped to ``dmax``; ``is_err`` (in place)
    keeps the rows where they differ by more than ``agree``. Returns the clipped distances."""
    got = ring.distances(recv, real_len_to_tof(real, rows, rows.sim_pair, ring))
    want = np.where(np.isfinite(sim_path[recv]), np.minimum(sim_path[recv], dmax), dmax)
    got = np.where(np.isfinite(got), np.minimum(got, dmax), dmax)
    is_err &= np.abs(got - want) > agree
    return np.asarray(got, np.float64)


def real_len_to_tof(
    real: PairReadings, rows: AssessmentRows, sp: IntArray, ring: SensorRing
) -> FloatArray:
    """Time of flight (µs) of the direction each (owner, pair) received."""
    owner_is_b = rows.sim_owner == rows.pair_b[sp]
    length = np.where(owner_is_b, real.length_ab[sp], real.length_ba[sp])
    return np.asarray(length / ring.speed_of_sound * 1e6, dtype=np.float64)


Verdicts = tuple["IntArray", "IntArray", "IntArray", "IntArray", "IntArray", "IntArray"]


def _verdicts_numpy(
    n: int, nop: int, op: IntArray, src: IntArray, cats: IntArray, others: IntArray,
    declared: BoolArray, corr_nb: BoolArray, quiet_nb: BoolArray, owner_op: IntArray,
    quiet_op: BoolArray, lost_op: BoolArray, gap_strong_op: BoolArray, excused_le: BoolArray,
    excused_x: BoolArray, *, has_sim: bool, confirmed: bool, model_evidence: bool,
    slam_quiet: bool,
) -> Verdicts:
    """:meth:`EvidenceRows.cycle`'s per-sensor verdicts (the reference of
    :func:`sonard.faults.kernels.verdicts`): rows (op, src, cats, others; the last
    ``corr_nb.size`` are the overlaps) masked by ``declared``, sorted into per-(owner, pair)
    verdicts twice — the second time without the rows whose other sensors are clearly more
    suspect (explaining away). (informative, bad, (N, NCAT) categories, bad against the
    model, pairs the model disagrees with) per sensor, and per (owner, pair) its verdict
    (0 none or good, 1 bad, 2 bad as strongly as against the model)."""
    lead = np.zeros(op.shape[0] - corr_nb.shape[0], np.bool_)
    corr_row = np.concatenate([lead, corr_nb])
    quiet_row = np.concatenate([lead, quiet_nb])
    # masking: rows involving a declared-faulty other sensor say nothing about the owner
    keep: BoolArray = kernels.none_of(declared, others)

    def verdicts(
        keep_rows: BoolArray,
    ) -> tuple[IntArray, IntArray, IntArray, IntArray, IntArray, IntArray]:
        # per (owner, pair): the error code is bad; one agreeing independent overlap or
        # the model's agreement is good (7.5's reasoning: one agreeing reference
        # suffices); else the model's disagreement is bad
        kc = keep_rows & corr_row
        kq = keep_rows & quiet_row
        kr = keep_rows & (cats >= 0)
        cc = np.bincount(op[kr] * NCAT + cats[kr], minlength=nop * NCAT).reshape(nop, NCAT)
        srcs = np.bincount(op[kr] * 5 + src[kr], minlength=nop * 5).reshape(nop, 5)
        nb_ok = np.bincount(op[kr & (src == 2) & (cats == OK)], minlength=nop)
        sim_ok = np.bincount(op[kr & (src == 1) & (cats == OK)], minlength=nop)
        # the model's disagreement counts only where an independent overlapping pair
        # confirms the model (a wrong or incomplete model is not the sensor's fault)
        corroborated = (np.bincount(op[kc], minlength=nop) > 0) | confirmed
        quiet = (np.bincount(op[kq], minlength=nop) > 0) | confirmed
        sim_extra = np.bincount(op[kr & (src == 1) & (cats == EXTRA)], minlength=nop)
        sim_bad = np.where(corroborated, srcs[:, 1] - sim_ok - sim_extra, 0)
        sim_bad += np.where(quiet, sim_extra, 0)
        if not model_evidence:
            # a self-built model only confirms — except for a sensor that heard nothing
            # at all: its echoes missing where an independent pair confirms the model
            sim_miss = np.bincount(
                op[kr & (src == 1) & (cats == MISSING)], minlength=nop
            )
            sim_bad = np.where(
                corroborated & quiet_op & slam_quiet, sim_miss, 0
            )
        err = srcs[:, 0] > 0
        good = ~err & ((nb_ok > 0) | (sim_ok > 0))
        bad_n = ~good & ((srcs[:, 3] > 0) | (srcs[:, 4] > 0))
        bad_m = err | (~good & (sim_bad > 0))  # against the model or the error code
        bad_p = bad_m | bad_n
        # a pair the lines predict that was heard in the previous cycle is an echo lost
        # from one cycle to the next: as strong as the model's disagreement
        bad_m = bad_m | (bad_n & lost_op)
        # … and the gap signature held in two consecutive cycles (one cycle's may be a
        # dropout of its direct path next to a wall both neighbours hear)
        bad_m = bad_m | (~good & (srcs[:, 4] > 0) & gap_strong_op)
        # without a model the overlaps only confirm: neighbours legitimately disagree
        # (partly overlapping cones, specular surfaces: 16 % of a real ring's sensor
        # cycles looked faulty when their disagreement counted), so it is not evidence
        inf_p = good | bad_p
        ni = np.bincount(owner_op, inf_p, minlength=n).astype(np.int64)
        nb = np.bincount(owner_op, bad_p, minlength=n).astype(np.int64)
        nbm_ = np.bincount(owner_op, bad_m, minlength=n).astype(np.int64)
        # the model's confirmed disagreement, even where an agreeing overlap made the
        # pair good (a turned cone hears a real wall its neighbours hear too)
        k1 = keep_rows[nop: 2 * nop] if has_sim else np.zeros(nop, np.bool_)
        hint = (corroborated & excused_le & k1) | (quiet & excused_x & k1)
        dis = np.bincount(owner_op, ~err & (sim_ok == 0) & ((sim_bad > 0) | hint),
                          minlength=n)
        strength = np.where(bad_m, 2, np.where(bad_p, 1, 0)).astype(np.int64)
        return ni, nb, cc, nbm_, dis.astype(np.int64), strength

    ni, nb, _, _, _, _ = verdicts(keep)
    frac = np.where(ni > 0, nb / np.maximum(ni, 1), 0.0)
    frac = np.where(declared, 1.0, frac)
    # explain away rows whose other sensors are clearly more suspect this cycle
    row_owner = owner_op[op]
    of = kernels.max_of(frac, others, 0.0)
    keep &= ~((of > 0.5) & (of > frac[row_owner] + 0.2))
    ni2, nb2, cc, nb_model, model_dis, strength = verdicts(keep)
    cats_counted = np.bincount(
        (owner_op[:, None] * NCAT + np.arange(NCAT)[None, :]).ravel(), cc.ravel(),
        minlength=n * NCAT,
    ).reshape(n, NCAT).astype(np.int64)
    return ni2, nb2, cats_counted, nb_model, model_dis, strength


class EvidenceRows:
    """Static row bookkeeping of a ring for :meth:`cycle`."""

    def __init__(
        self, rows: AssessmentRows, arcs: ArcElements, cfg: FaultsConfig, ring: SensorRing
    ) -> None:
        self.ring = ring
        self.rows = rows
        self.arcs = arcs
        self.cfg = cfg
        n = rows.count
        so = _others(rows, rows.sim_owner, [rows.sim_pair])
        self.sim_others = np.concatenate([so, np.full_like(so, -1)], axis=1)
        self.nb_others = _others(rows, arcs.rows_owner, [arcs.rows_test, arcs.rows_ref])
        self.sim_order = rows.pair_order[rows.sim_pair]
        self.nb_order = np.maximum(rows.pair_order[arcs.rows_test], rows.pair_order[arcs.rows_ref])
        # (owner, pair) combination of each step-2 row: its index among the step-1 rows
        lut = np.full((rows.count, rows.pair_count), -1, dtype=np.int64)
        lut[rows.sim_owner, rows.sim_pair] = np.arange(rows.sim_pair.shape[0])
        self.nb_op = lut[arcs.rows_owner, arcs.rows_test]
        self.l_bad = math.log(cfg.p_faulty / cfg.p_healthy)
        self.l_good = math.log((1.0 - cfg.p_faulty) / (1.0 - cfg.p_healthy))
        self.l_silent_x = math.log(cfg.p_faulty / cfg.silent_cross_p_healthy)
        # per (owner, pair): a cross pair, and the owner's partner on it
        sp_a, sp_b = rows.pair_a[rows.sim_pair], rows.pair_b[rows.sim_pair]
        self.op_cross = sp_a != sp_b
        self.op_partner = np.where(sp_a == rows.sim_owner, sp_b, sp_a).astype(np.int64)
        self.n = n
        direct = rows.pair_a == rows.pair_b
        self.direct_pair = np.full(n, -1, dtype=np.int64)
        self.direct_pair[rows.pair_a[direct]] = np.flatnonzero(direct)
        # cross pairs per sensor: (owner, pair, sign) — ratio received by owner / sent by it
        cross = np.flatnonzero(~direct)
        self.x_owner = np.concatenate([rows.pair_a[cross], rows.pair_b[cross]])
        self.x_pair = np.concatenate([cross, cross])
        self.x_owner_is_b = np.concatenate(
            [np.zeros(cross.size, np.bool_), np.ones(cross.size, np.bool_)]
        )
        # … and the partner on it (whose declaration masks the ratio)
        self.x_partner = np.where(self.x_owner_is_b, rows.pair_a[self.x_pair],
                                  rows.pair_b[self.x_pair]).astype(np.int64)
        self.max_order = int(rows.pair_order.max()) if rows.pair_count else 0
        # per (owner, pair) the path of the direction the owner received
        self.recv_op = np.where(rows.sim_owner == rows.pair_b[rows.sim_pair],
                                rows.pair_ab[rows.sim_pair], rows.pair_ba[rows.sim_pair])
        # per pair: the reading the model last agreed with, and the cycles since (a wall at
        # the edge of a cone is in the model in one cycle, not in the next: the pose
        # estimate moves by millimetres)
        self.agreed_d = np.full(rows.pair_count, np.nan)
        self.agreed_age = np.full(rows.pair_count, 1 << 30, dtype=np.int64)
        # per pair the first echo lengths of both directions in the previous cycle
        self.prev_len = np.full((rows.pair_count, 2), np.nan)
        self._gap_static()
        self.gap_prev = np.zeros(n, dtype=np.bool_)  # the gap signature held last cycle
        # per pair the cycles since it was last heard (1: the previous cycle), per sensor the
        # cycles on end before this one in which it heard nothing on any pair
        self.heard_age = np.full(rows.pair_count, 1 << 30, dtype=np.int64)
        self.quiet_run = np.zeros(n, dtype=np.int64)
        # the rows' static part per set of row kinds present (_static_rows)
        self._rows_cache: dict[tuple[int, ...], tuple[IntArray, IntArray, IntArray]] = {}
        # the rows' constant index and source columns (never written to)
        nop = rows.sim_pair.shape[0]
        self._op_all = np.arange(nop)
        self._src = {k: np.full(m, k, dtype=np.int64) for k, m in
                     ((0, nop), (1, nop), (3, nop), (2, arcs.rows_test.shape[0]),
                      (4, self.gap_op.size))}
        self._none_op = np.zeros(0, np.int64)

    def _gap_static(self) -> None:
        """The gap signature's geometry (beyond the text, model-free): for sensor s between
        its periphery neighbours l and r, the bearings where a plane heard directly by both
        l and r can face — the intersection of their cones, [-15°, 15°] about s on the
        24-ring — and the (owner, pair) rows of s whose domain contains that interval (its
        direct path and its cross pairs with l and r): a plane both neighbours hear
        specularly faces s well inside those domains, at about their distance, and its
        foot points for l and s and r lie within a few cm of each other (no door fits
        between), so a healthy s hears it on each of those pairs."""
        rows, ring, n = self.rows, self.ring, self.n
        paths = ring.paths
        half = 0.5 * ring.cone
        heads = ring.headings
        lut = np.full((n, rows.pair_count), -1, dtype=np.int64)
        lut[rows.sim_owner, rows.sim_pair] = np.arange(rows.sim_pair.shape[0])
        pair_of = {(int(a), int(b)): q for q, (a, b) in enumerate(
            zip(rows.pair_a.tolist(), rows.pair_b.tolist(), strict=True))}
        sens, left, right, op, outer_l, outer_r = [], [], [], [], [], []
        for s in range(n):
            if ring.closed:
                lo_, hi_ = (s - 1) % n, (s + 1) % n
            elif 0 < s < n - 1:
                lo_, hi_ = s - 1, s + 1
            else:
                continue
            if ring.neighbors < 1 or len({lo_, s, hi_}) < 3:
                continue
            o_l = math.remainder(heads[lo_] - heads[s], 2.0 * math.pi)
            o_r = math.remainder(heads[hi_] - heads[s], 2.0 * math.pi)
            lo, hi = max(o_l, o_r) - half, min(o_l, o_r) + half
            if lo >= hi:
                continue
            for a, b in ((s, s), (min(lo_, s), max(lo_, s)), (min(s, hi_), max(s, hi_))):
                q = pair_of.get((a, b))
                if q is None:
                    continue
                ab = rows.pair_ab[q]
                ax = math.remainder(paths.axis[ab] - heads[s], 2.0 * math.pi)
                hw = paths.half_width[ab]
                if ax - hw <= lo + 1e-9 and hi <= ax + hw + 1e-9 and lut[s, q] >= 0:
                    sens.append(s)
                    left.append(lo_)
                    right.append(hi_)
                    op.append(int(lut[s, q]))
                    # the next sensors out (a convex edge pointing at s: its faces come nearer)
                    outer_l.append((lo_ - 1) % n if ring.closed else lo_ - 1)
                    outer_r.append((hi_ + 1) % n if ring.closed else hi_ + 1)
        self.gap_sensor = np.array(sens, dtype=np.int64)
        self.gap_left = np.array(left, dtype=np.int64)
        self.gap_right = np.array(right, dtype=np.int64)
        self.gap_op = np.array(op, dtype=np.int64)
        self.gap_outer_l = np.array(outer_l, dtype=np.int64)
        self.gap_outer_r = np.array(outer_r, dtype=np.int64)
        partner = np.where(
            rows.pair_a[rows.sim_pair[self.gap_op]] == self.gap_sensor,
            rows.pair_b[rows.sim_pair[self.gap_op]], rows.pair_a[rows.sim_pair[self.gap_op]],
        ) if self.gap_op.size else np.zeros(0, np.int64)
        partner = np.where(partner == self.gap_sensor, -1, partner)
        oth = np.stack(
            [partner, self.gap_left, self.gap_right, np.full_like(partner, -1)], axis=1
        ) if self.gap_op.size else np.zeros((0, 4), np.int64)
        # the partner (l or r) appears twice: once is enough for masking
        oth[:, 1] = np.where(oth[:, 1] == oth[:, 0], -1, oth[:, 1])
        oth[:, 2] = np.where(oth[:, 2] == oth[:, 0], -1, oth[:, 2])
        self.gap_others = oth.astype(np.int64)

    def _static_rows(
        self, parts_op: list[IntArray], parts_src: list[IntArray], parts_oth: list[IntArray]
    ) -> tuple[IntArray, IntArray, IntArray]:
        """The rows' (owner, pair), source and other sensors — the same for each set of row
        kinds present (model, neighbourhood's lines, gap): concatenated once per set."""
        key = tuple(int(a[0]) if a.size else -1 for a in parts_src)
        got = self._rows_cache.get(key)
        if got is None:
            got = (np.concatenate(parts_op), np.concatenate(parts_src),
                   np.ascontiguousarray(np.concatenate(parts_oth), dtype=np.int64))
            self._rows_cache[key] = got
        return got

    def _covered(
        self, real: PairReadings, sim: FloatArray | None, dmax: float, declared: BoolArray,
        available: BoolArray, direct_d: FloatArray, partner: IntArray,
        model_ok_lately: BoolArray, sure_confirmed: bool, may: PossibleEchoes | None,
    ) -> tuple[BoolArray, BoolArray, BoolArray]:
        """The covered signature of :meth:`cycle`: (full, held, may start a run) per sensor."""
        cfg, rows, n, st = self.cfg, self.rows, self.n, real.status
        dp = self.direct_pair
        dq = np.maximum(dp, 0)
        # covered (blocked membrane): a direct echo nearer than covered_max_m while all its
        # available cross pairs (both directions) are silent — a reflector that near in its
        # cone would be heard on the cross paths to the first neighbours too
        xs = self.x_pair
        x_av = available[rows.pair_order[xs]] & (st[xs] != UNHEARD) & ~declared[partner]
        x_silent = x_av & (st[xs] == SILENT)
        n_av = np.bincount(self.x_owner, x_av, minlength=n)
        n_silent = np.bincount(self.x_owner, x_silent, minlength=n)
        first = rows.pair_order[xs] == 1
        n_first = np.bincount(self.x_owner, x_silent & first, minlength=n)
        near = np.where(np.isnan(direct_d), dmax, direct_d)
        # one direction of one cross pair heard something (a spurious echo on a partner's
        # reception, or on its own): the signature neither holds nor fails — the run is held
        x_err = x_av & (st[xs] == ERROR)
        n_err = np.bincount(self.x_owner, x_err, minlength=n)
        n_first_err = np.bincount(self.x_owner, x_err & first, minlength=n)
        base = np.isfinite(direct_d) & (near < cfg.covered_max_m) & (n_av >= 2)
        covered = base & (n_silent == n_av) & (n_first >= 2)
        hold = base & (n_err == 1) & (n_silent + 1 == n_av) & (n_first + n_first_err >= 2)
        # … a run may start on one only when the echo is on a partner's reception of its pulse
        # (noise): a hallucinating sensor's extra echoes are on the directions it receives
        own_rx = np.where(self.x_owner_is_b, real.length_ab[xs], real.length_ba[xs])
        n_err_own = np.bincount(self.x_owner, x_err & np.isfinite(own_rx), minlength=n)
        start = hold & (n_err_own == 0)
        # … and nothing else there: the neighbours' direct paths hear nothing that near (an
        # oblique wall close by is heard directly but on no cross path), and the model, if
        # any, expects no echo that near. Where the model (map, SLAM or laser) predicts a
        # neighbour's direct reading, that reading is the modelled wall, not an object at the
        # sensor; and where it does (or a prior map the ring confirms), a modelled echo that
        # the near reading comes before by more than agree_m is not what the sensor hears — a
        # healthy one hears that wall and its reading would agree with the model
        clear = np.ones(n, np.bool_)
        local = np.zeros(n, np.bool_)
        sure_map = sim is not None and sure_confirmed
        idx = np.arange(n)
        for nb_i in (idx - 1, idx + 1):
            ok_nb = (nb_i >= 0) & (nb_i < n)
            if self.ring.closed:
                nb_i, ok_nb = nb_i % n, np.ones(n, np.bool_)
            nb_i = np.minimum(np.maximum(nb_i, 0), n - 1)
            near_nb = near[nb_i] < near + COVERED_CLEAR_M
            if sim is not None:
                explained = ok_nb & (dp[nb_i] >= 0) & model_ok_lately[dq[nb_i]]
                near_nb &= ~explained
                local |= explained
            clear &= ~ok_nb | ~near_nb
        if sim is not None:
            with np.errstate(invalid="ignore"):
                near_sim = sim[dq] < near + COVERED_CLEAR_M
                near_sim &= ~((sim[dq] - near > cfg.agree_m) & (local | sure_map))
            clear &= ~near_sim
        cand = np.flatnonzero((covered | hold | start) & clear & (dp >= 0))
        if may is not None and cand.size:
            # … nor where the model says a healthy sensor may hear that near echo (a wall at
            # its cone's edge: heard or not as the pose estimate moves by millimetres)
            clear[cand] &= ~_possible(near[cand], may.at(rows.pair_ab[dq[cand]]), cfg.agree_m)
        covered &= clear
        hold &= clear
        start &= clear
        return covered, hold, start

    def gap(
        self, real: PairReadings, dmax: float, quiet: BoolArray,
        model_quiet: BoolArray | None = None, heard: BoolArray | None = None,
    ) -> BoolArray:
        """(N,) the gap signature this cycle: s silent on every pair while both periphery
        neighbours hear a plane directly nearer than ``gap_max_m`` at distances within
        ``gap_tol_m`` of each other (one plane facing s), neither of the next sensors out
        nearer than its neighbour by ``gap_tol_m``/3 (the faces of a convex edge pointing
        at s come nearer outwards, one plane's recede), and — with a confirmed map — the
        map not predicting silence on s's direct path (an edge the map knows). ``heard``:
        the pairs heard nearer than d_max (computed here when not given); in the compiled
        kernel when it is built (:func:`_gap_numpy` the reference)."""
        cfg, n = self.cfg, self.n
        if not cfg.gap_evidence or self.gap_sensor.size == 0:
            return np.zeros(n, dtype=np.bool_)
        if not quiet[self.gap_sensor].any():  # the signature needs s silent on every pair
            return np.zeros(n, dtype=np.bool_)
        if heard is None:
            heard = (real.status == HEARD) & (real.distance < dmax - RANGE_EPS_M)
        return kernels.gap(
            heard, real.distance, self.direct_pair, quiet, model_quiet, self.gap_sensor,
            self.gap_left, self.gap_right, self.gap_outer_l, self.gap_outer_r, cfg.gap_max_m,
            cfg.gap_tol_m, cfg.gap_tol_m / 3.0,
        )

    def cycle(
        self,
        real: PairReadings,
        sim: FloatArray | None,
        nb_x: FloatArray,
        dmax: float,
        declared: BoolArray,
        available: BoolArray,
        model_complete: bool = True,
        sure: FloatArray | None = None,
        sim_path: FloatArray | None = None,
        nbm: FloatArray | None = None,
        nbm_sure: FloatArray | None = None,
        may: PossibleEchoes | None = None,
    ) -> CycleEvidence:
        """Sort this cycle's rows into per-(sensor, pair) verdicts; ``available[k]``: paths of
        neighbour order k are heard somewhere on the ring (else not informative); ``nbm``,
        ``nbm_sure``: per pair, the distance the other sensors' lines of this cycle predict
        (and with the narrowed cone), for the sensors silent on every pair (d_max: none);
        ``may``: per path the
        distances at which a healthy sensor may hear an echo in the model (a widened cone,
        diffuse returns of rough walls): a reading there is no evidence against it."""
        cfg = self.cfg
        rows, arcs, n = self.rows, self.arcs, self.n
        st = real.status
        heard = (st == HEARD) & (real.distance < dmax - RANGE_EPS_M)  # NaN: False
        sp = rows.sim_pair
        nop = sp.shape[0]  # (owner, pair) combinations = the step-1 rows
        expected_by = np.zeros(n, dtype=np.bool_)
        # the error code counts once per (owner, pair)
        st_sp = st[sp]
        avail_op = available[self.sim_order]
        is_err = (st_sp == ERROR) & avail_op
        if sim_path is not None:
            # the directions of a cross pair fire at different times: the model predicts
            # each direction at its transmitter's pose; the error code is the owner's only
            # when the direction it received disagrees with the model's prediction
            recv = self.recv_op
            got = kernels.err_code(rows, self.ring, real, recv, sim_path, dmax, cfg.agree_m,
                                   is_err)
        else:
            # no model: the error code is the owner's when the direction it received is the
            # silent one, or holds an echo this pair did not hear in the previous cycle (a
            # reflector heard before that one direction misses now — a dropout, a rough
            # wall's speckle — says nothing against the sensor that heard it)
            own = np.where(rows.sim_owner == rows.pair_b[sp], real.length_ab[sp],
                           real.length_ba[sp])
            seen = _possible(own, self.prev_len[sp], cfg.recip_persist_m)
            is_err &= ~(np.isfinite(own) & seen)
        prev = np.empty((real.length_ab.shape[0], 2))  # np.stack's columns, without its layers
        prev[:, 0], prev[:, 1] = real.length_ab, real.length_ba
        self.prev_len = prev
        parts_op = [self._op_all]
        parts_cat: list[IntArray] = [self._none_op]  # error codes, below (may clears)
        parts_oth = [self.sim_others]
        parts_src = [self._src[0]]
        excused_le = np.zeros(nop, np.bool_)
        excused_x = np.zeros(nop, np.bool_)
        if sim is not None:
            s = st_sp
            cat, exp, h = kernels.step1(
                sp, heard, st, real.distance, sim, sure, dmax - RANGE_EPS_M, cfg.agree_m,
                cfg.expect_max_m if model_complete else cfg.expect_max_slam_m, model_complete,
            )
            if may is not None and sim_path is not None:
                # an echo a healthy sensor may hear there (a wall at a cone's edge, a rough
                # wall's diffuse return) is neither agreement nor evidence against it, nor is
                # the error code of a direction that received such an echo (one simulation
                # of this cycle's doubtful paths)
                doubt = (h & (cat >= 0) & (cat != OK)).nonzero()[0]  # 1-D: flatnonzero
                ie = is_err.nonzero()[0]
                sd = sp[doubt]
                d_may = may.at(np.concatenate([recv[ie], rows.pair_ab[sd], rows.pair_ba[sd]]))
                dr = real.distance[sd]
                pos = _possible(np.concatenate([got[ie], dr, dr]), d_may, cfg.agree_m)
                is_err[ie[pos[: ie.size]]] = False
                nd = doubt.size
                exc = doubt[pos[ie.size: ie.size + nd] | pos[ie.size + nd:]]
                # … though still a hint for the squint search (a turned cone hears what a
                # wide one may: only the heading search can tell, and it decides)
                excused_le[exc] = (cat[exc] == LATE) | (cat[exc] == EARLY)
                excused_x[exc] = cat[exc] == EXTRA
                cat[exc] = -1
            cat[(s == ERROR) | (s == UNHEARD)] = -1
            cat[~avail_op] = -1
            parts_op.append(self._op_all)
            parts_cat.append(cat)
            parts_oth.append(self.sim_others)
            parts_src.append(self._src[1])
            expected_by |= kernels.any_by(rows.sim_owner, exp & avail_op, n)
        parts_cat[0] = np.where(is_err, ERR, -1)
        if nbm is not None:
            # the neighbourhood's lines (beyond the text): a sensor silent on every pair
            # misses echoes that lines confirmed by its neighbours predict well within reach;
            # only missing echoes count (the lines are a partial model)
            sure_n = nbm if nbm_sure is None else nbm_sure
            exp_n = (nbm[sp] < cfg.neighbour_expect_max_m) & (
                np.abs(sure_n[sp] - nbm[sp]) <= cfg.agree_m
            )
            if sim is not None and model_complete:
                # … not where a surveyed map predicts silence (as for the gap signature):
                # it has what the lines lack — an object nearer than the dead time that
                # hides the wall the neighbours hear (a wheelchair's front sensors at a
                # table edge, 0.20 m, then silent: declared dead on the lines alone)
                exp_n &= sim[sp] < dmax - RANGE_EPS_M
            cat = np.where(exp_n & (st_sp == SILENT) & avail_op, MISSING, -1)
            parts_op.append(self._op_all)
            parts_cat.append(cat.astype(np.int64))
            parts_oth.append(self.sim_others)
            parts_src.append(self._src[3])
            expected_by |= kernels.any_by(rows.sim_owner, cat == MISSING, n)
        # the gap signature (beyond the text, model-free): silent between two neighbours that
        # hear one plane facing it; counted on its pairs that plane must reach
        quiet_n = kernels.quiet_sensors(rows, real, dmax)
        model_quiet = None
        if sim is not None and model_complete:
            model_quiet = (self.direct_pair >= 0) & (
                sim[np.maximum(self.direct_pair, 0)] >= dmax - RANGE_EPS_M
            )
        gap = self.gap(real, dmax, quiet_n, model_quiet, heard)
        gap_strong = gap & self.gap_prev
        self.gap_prev = gap
        if self.gap_op.size:
            g_row = gap_strong[self.gap_sensor] & (st[sp[self.gap_op]] == SILENT) & available[0]
            parts_op.append(self.gap_op)
            parts_cat.append(np.where(g_row, MISSING, -1).astype(np.int64))
            parts_oth.append(self.gap_others)
            parts_src.append(self._src[4])
            expected_by |= kernels.any_by(self.gap_sensor, g_row, n)
        r = arcs.rows_ref
        model_ok_lately, confirmed, cat, corr_nb, quiet_nb = kernels.step2(
            heard, st, real.distance, sim, dmax - RANGE_EPS_M, cfg.agree_m, MODEL_MEMORY,
            model_complete, self.agreed_age, self.agreed_d, arcs.rows_test, r, nb_x,
            available[self.nb_order],
        )
        parts_op.append(self.nb_op)
        parts_cat.append(cat)
        parts_oth.append(self.nb_others)
        parts_src.append(self._src[2])
        op, src, others = self._static_rows(parts_op, parts_src, parts_oth)
        cats = np.concatenate(parts_cat)
        owner_op = rows.sim_owner
        # an echo lost: the pair heard in the previous cycle, or — by a sensor silent on every
        # pair since — in the last cycle it heard anything, at most neighbour_memory cycles
        # ago (it fell silent at once on every pair while the walls it heard remain)
        age = self.heard_age[sp]
        qrun = self.quiet_run[owner_op]
        lost_op = (st_sp == SILENT) & (
            (age == 1) | (quiet_n[owner_op] & (age <= qrun + 1) & (age <= cfg.neighbour_memory))
        )
        self.heard_age += 1
        self.heard_age[heard] = 1
        self.quiet_run = np.where(quiet_n, self.quiet_run + 1, 0)
        ni2, nb2, cats_counted, nb_model, model_dis, verdict_op = kernels.verdicts(
            n, nop, op, src, cats, others, declared, corr_nb, quiet_nb, owner_op,
            quiet_n[owner_op], lost_op, gap_strong[owner_op], excused_le, excused_x,
            has_sim=sim is not None, confirmed=confirmed,
            model_evidence=model_complete or cfg.slam_model_evidence,
            slam_quiet=cfg.slam_quiet_evidence,
        )
        ha = heard & available[rows.pair_order]
        own_heard = kernels.any_by(rows.pair_a, ha, n) | kernels.any_by(rows.pair_b, ha, n)
        # a silent sensor's cross pair silent both ways, against the model (or the lines or
        # the gap) as strongly as a disagreement with it, while the partner hears this cycle
        # (it transmits and receives): beyond the text — a healthy sensor loses such an
        # echo only when both directions drop out, a dead one never hears it
        llr, need, nbx = kernels.sensor_llr(
            n, verdict_op, self.op_cross, st_sp, avail_op, quiet_n, owner_op, self.op_partner,
            own_heard, ni2, nb2, nb_model, self.l_silent_x, self.l_bad, self.l_good,
            cfg.cycle_llr_max, cfg.min_rows,
        )
        # a neighbour expects an echo: an overlapping independent pair heard one
        expected_by |= kernels.any_by(arcs.rows_owner, heard[r] & available[self.nb_order], n)
        dp = self.direct_pair
        dq = np.maximum(dp, 0)
        direct_d = np.where((dp >= 0) & heard[dq], real.distance[dq], np.nan)
        # received/transmitted length ratio of the owner's cross pairs (both heard)
        partner = self.x_partner
        ratios = kernels.ratios(n, real.length_ab, real.length_ba, self.x_pair, self.x_owner,
                                self.x_owner_is_b, partner, declared)
        with np.errstate(invalid="ignore"):
            ringing = bool((direct_d < cfg.covered_max_m).any())  # NaN: False
        if not ringing:
            # no direct echo near enough to be a blocked membrane's: no signature
            covered = hold = start = np.zeros(n, np.bool_)
        else:
            covered, hold, start = self._covered(
                real, sim, dmax, declared, available, direct_d, partner, model_ok_lately,
                model_complete and confirmed, may,
            )
        return CycleEvidence(
            ni2, nb2, llr, cats_counted, own_heard, expected_by, direct_d, ratios, need,
            np.asarray(covered, dtype=np.bool_), covered_hold=np.asarray(hold, dtype=np.bool_),
            model_dis=model_dis, covered_start=np.asarray(start, dtype=np.bool_),
            silent_cross=nbx,
        )


def _gap_numpy(
    heard: BoolArray, distance: FloatArray, direct_pair: IntArray, quiet: BoolArray,
    model_quiet: BoolArray | None, sensor: IntArray, left: IntArray, right: IntArray,
    outer_l: IntArray, outer_r: IntArray, gap_max: float, gap_tol: float, tol3: float,
) -> BoolArray:
    """:meth:`EvidenceRows.gap` in numpy (the reference of
    :func:`sonard.faults.kernels.gap`): per gap row (sensor, neighbours, next ones out) the
    signature's tests on the direct pairs' distances heard (inf: none)."""
    n = direct_pair.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    dp = direct_pair
    dd = np.where((dp >= 0) & heard[np.maximum(dp, 0)], distance[np.maximum(dp, 0)], np.inf)
    s, lft, rgt = sensor, left, right
    dl, dr = dd[lft], dd[rgt]
    ok = quiet[s] & (dl < gap_max) & (dr < gap_max)
    if not ok.any():  # the tests below only narrow it
        return out
    with np.errstate(invalid="ignore"):
        ok &= np.abs(dl - dr) <= gap_tol
    ol, orr = outer_l, outer_r
    vl = (ol >= 0) & (ol < n)
    vr = (orr >= 0) & (orr < n)
    near_l = np.where(vl, dd[np.clip(ol, 0, n - 1)], np.inf) < dl - tol3
    near_r = np.where(vr, dd[np.clip(orr, 0, n - 1)], np.inf) < dr - tol3
    ok &= ~near_l & ~near_r
    if model_quiet is not None:
        ok &= ~model_quiet[s]
    out[s[ok]] = True
    return out


def time_base(
    rows: AssessmentRows,
    lengths: FloatArray,
    declared: BoolArray,
    tol_m: float,
    dev: float,
) -> tuple[IntArray, FloatArray]:
    """Per sensor the cross pairs whose first echoes were compared both ways, and per
    (sensor, partner) the ratio received / sent of the first echo where it is off by more
    than ``dev`` (and by more than ``tol_m``); NaN elsewhere.

    Reciprocity again: both directions of a cross pair measure the same path, so a sensor
    whose time base is off (miscalibrated, 2.3.2) reads every echo it receives scaled — the
    first echo it receives is ``scale`` × the one its partner receives from it, on every pair.
    A first echo lost in one direction makes the second echo look scaled: pairs where either
    direction's first echo matches the other's second are not compared."""
    return kernels.time_base(rows, lengths, declared, tol_m, dev)


def _time_base_numpy(
    rows: AssessmentRows,
    lengths: FloatArray,
    declared: BoolArray,
    tol_m: float,
    dev: float,
) -> tuple[IntArray, FloatArray]:
    """:func:`time_base` in numpy (the reference of :func:`sonard.faults.kernels.time_base`)."""
    n = rows.count
    _, ab, ba, a, b, _ = _cross_pairs(rows)
    xa, xb = lengths[ab], lengths[ba]  # received by b, received by a
    with np.errstate(invalid="ignore", divide="ignore"):
        drop = (np.abs(xa[:, 0] - xb[:, 1]) <= tol_m) | (np.abs(xb[:, 0] - xa[:, 1]) <= tol_m)
        comp = np.isfinite(xa[:, 0]) & np.isfinite(xb[:, 0]) & ~drop
        q = xa[:, 0] / xb[:, 0]  # received by b / sent by b
        off = comp & (np.abs(xa[:, 0] - xb[:, 0]) > tol_m) & (np.abs(q - 1.0) > dev)
    pairs = np.bincount(a, comp & ~declared[b], minlength=n) + np.bincount(
        b, comp & ~declared[a], minlength=n
    )
    ratio = np.full((n, n), np.nan)
    ratio[b[off], a[off]] = q[off]
    ratio[a[off], b[off]] = 1.0 / q[off]
    ratio[:, declared] = np.nan
    return pairs.astype(np.int64), ratio
