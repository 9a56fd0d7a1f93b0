"""The fault assessment's numeric hot spots in C (``sonard/faults/_faultsc.c``), with the numpy
code as reference and fallback (issues 11/13).

Only parts that encode no decision: the simulation model's local part (which segments and
corners of the model are within reach, :func:`sonard.faults.model.nearby`), the closest pair
of line elements of every overlap (eq. 7.2, :meth:`ArcElements.delta_rho`) and the echo
matching of the reciprocity test (:func:`sonard.faults.evidence._matched`); and the
per-cycle passes of the evidence and the decision (branches fcost4, fcost5: Dr, the step-1
and step-2 categories, the verdicts, the LLR, the ratios, the tracker, the reciprocity and
time-base passes, the confidences of 7.3–7.5 around their exponentials). Each function
gives the reference's result bit for bit (tests/faults/test_kernels.py); without the
compiled module (no compiler at install time) it runs the reference.

:func:`nearby` also keeps its last results: while the same elements of the same model are
within reach it returns the same local :class:`Environment` object, so the simulator's
per-environment tables (``sonard.sim.acoustics._env_tables``) are not rebuilt every cycle.
Pure (the memo is a cache of values that depend on the arguments only).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from sonard.geometry.ring import SensorRing
from sonard.sim.environment import Environment

try:  # the compiled kernels (sonard/faults/_faultsc.c, built by setup.py; optional)
    from sonard.faults import _faultsc
except ImportError:  # pragma: no cover - no compiler at install time: the numpy code runs
    _faultsc = None  # type: ignore[assignment]

if TYPE_CHECKING:
    from sonard.cycles.model import Cycle
    from sonard.faults.confidence import ArcElements, PairReadings, StepResults
    from sonard.faults.diagnosis import SensorTracker
    from sonard.faults.evidence import CycleEvidence
    from sonard.faults.rows import AssessmentRows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

MEMO_SIZE = 8  # local models kept (the prior map or SLAM model, what may be heard, …)
_memo: list[tuple[Environment, bytes, bytes, Environment]] = []


def compiled() -> bool:
    """Whether the compiled kernels are in use."""
    return _faultsc is not None


def nearby(env: Environment, xy: FloatArray, radius: float) -> Environment:
    """:func:`sonard.faults.model.nearby`: the segments and corners of ``env`` within
    ``radius`` of ``xy``; the same object as last time when nothing changed."""
    if _faultsc is None or env.segment_count == 0:
        from sonard.faults.model import nearby as reference  # model imports this module

        return reference(env, xy, radius)
    keep = np.empty(env.segment_count, dtype=np.bool_)
    ck = np.empty(env.corner_count, dtype=np.bool_)
    c, f64 = np.ascontiguousarray, np.float64
    kept = _faultsc.within(
        float(xy[0]), float(xy[1]), c(env.p1, f64), c(env.p2, f64), c(env.corners, f64),
        c(env.corner_segments, np.int64), float(radius), keep, ck,
    )
    if kept == env.segment_count:
        return env
    kb, cb = keep.tobytes(), ck.tobytes()
    for i, (e, k, cc, local) in enumerate(_memo):
        if e is env and k == kb and cc == cb:
            if i:
                _memo.insert(0, _memo.pop(i))
            return local
    new = np.full(env.segment_count, -1, dtype=np.int64)
    new[keep] = np.arange(kept)
    local = Environment(
        env.p1[keep], env.p2[keep], env.laser_visible[keep], env.sonar_visible[keep],
        env.reflectivity[keep], env.corners[ck].reshape(-1, 2), env.corner_bisector[ck],
        env.corner_half_opening[ck], new[env.corner_segments[ck]].reshape(-1, 2),
        env.corner_reflectivity[ck],
    )
    _memo.insert(0, (env, kb, cb, local))
    del _memo[MEMO_SIZE:]
    return local


def delta_rho(arcs: ArcElements, dist: FloatArray, sigma_rho: float) -> FloatArray:
    """:meth:`ArcElements.delta_rho`: (Rn,) Δρ of the closest pair of line elements."""
    if _faultsc is None or arcs.dc.shape[1] == 0:
        return arcs.delta_rho(dist, sigma_rho)
    arrays, ordered = _arc_tables(arcs)
    out = np.empty(arcs.row_u.shape[0])
    _faultsc.delta_rho(
        np.ascontiguousarray(dist, np.float64), *arrays, 0.25 / (sigma_rho * sigma_rho),
        ordered, out,
    )
    return out


_ArcArrays = tuple[IntArray, IntArray, FloatArray, FloatArray, IntArray, BoolArray]
_arcs: list[tuple[ArcElements, _ArcArrays, bool]] = []


def _arc_tables(arcs: ArcElements) -> tuple[_ArcArrays, bool]:
    """The kernel's arrays of ``arcs`` (C-contiguous) and whether its candidates ascend in θ
    with finite offsets (the kernel's early stop), kept for the last ones seen (the same
    object: ArcElements is built once per ring)."""
    for a, arrays, ordered in _arcs:
        if a is arcs:
            return arrays, ordered
    c, i64, f64 = np.ascontiguousarray, np.int64, np.float64
    th = c(arcs.theta_term, f64)
    ordered = bool(np.all(np.isfinite(arcs.dc)) and np.all(th[:, 1:] >= th[:, :-1]))
    arrays = (c(arcs.u_ref, i64), c(arcs.u_test, i64), c(arcs.dc, f64), th,
              c(arcs.row_u, i64), c(arcs.row_flip, np.bool_))
    _arcs.insert(0, (arcs, arrays, ordered))
    del _arcs[MEMO_SIZE:]
    return arrays, ordered


def matched(x: FloatArray, y: FloatArray, tol: float) -> BoolArray:
    """:func:`sonard.faults.evidence._matched`: (Q, E) whether each echo of ``x`` has one in
    ``y`` (same row) within ``tol``."""
    if _faultsc is None:
        from sonard.faults.evidence import _matched  # evidence imports this module

        return _matched(x, y, tol)
    out = np.empty(x.shape, dtype=np.bool_)
    c = np.ascontiguousarray
    _faultsc.matched(
        x.shape[0], x.shape[1], y.shape[1], c(x, np.float64), c(y, np.float64), float(tol), out
    )
    return out


def point_segment_distance(pt: FloatArray, p1: FloatArray, p2: FloatArray) -> FloatArray:
    """:func:`sonard.faults.model._point_segment_distance`: distance of ``pt`` to each
    segment p1 → p2."""
    if _faultsc is None:
        from sonard.faults.model import _point_segment_distance  # model imports this module

        return _point_segment_distance(pt, p1, p2)
    out = np.empty(p1.shape[0])
    c = np.ascontiguousarray
    _faultsc.segment_distance(float(pt[0]), float(pt[1]), c(p1, np.float64), c(p2, np.float64),
                              out)
    return out


def supporters(paths: Sequence[Sequence[int]], n: int) -> list[int]:
    """The sensors 0 … n−1 named in a line's (tx, rx) ``paths``, sorted, each once."""
    if _faultsc is None:
        return sorted({int(a) for pth in paths for a in pth if 0 <= int(a) < n})
    return _faultsc.supporters(paths, n)


def none_of(flags: BoolArray, others: IntArray) -> BoolArray:
    """(R,) rows of ``others`` (R, C; −1: no sensor) none of whose sensors is flagged:
    ``~(flags[oth] & valid).any(axis=1)``."""
    if _faultsc is None or others.shape[1] == 0:
        valid = others >= 0
        oth = np.where(valid, others, 0)
        return np.asarray(~(flags[oth] & valid).any(axis=1), dtype=np.bool_)
    out = np.empty(others.shape[0], dtype=np.bool_)
    c = np.ascontiguousarray
    _faultsc.none_of(others.shape[1], c(flags, np.bool_), c(others, np.int64), out)
    return out


def max_of(values: FloatArray, others: IntArray, fill: float) -> FloatArray:
    """(R,) the largest value of each row's sensors (``fill`` for −1, no sensor):
    ``np.where(valid, values[oth], fill).max(axis=1)``."""
    if _faultsc is None or others.shape[1] == 0:
        valid = others >= 0
        oth = np.where(valid, others, 0)
        return np.asarray(np.where(valid, values[oth], fill).max(axis=1), dtype=np.float64)
    out = np.empty(others.shape[0])
    c = np.ascontiguousarray
    _faultsc.max_of(others.shape[1], c(values, np.float64), c(others, np.int64), float(fill), out)
    return out


def body_radius(ring: SensorRing) -> float:
    """The largest distance of a sensor from the robot's centre (``ring.positions`` is built
    from the mounts on every access: kept per ring)."""
    for r, mounts, v in _bodies:
        if r is ring and mounts is ring.mounts:
            return v
    v = float(np.max(np.hypot(*ring.positions.T)))
    _bodies.insert(0, (ring, ring.mounts, v))
    del _bodies[MEMO_SIZE:]
    return v


_bodies: list[tuple[SensorRing, tuple[object, ...], float]] = []


def any_by(index: IntArray, value: BoolArray, n: int) -> BoolArray:
    """:func:`sonard.faults.evidence._any_by`: per bin of ``index`` (0…n−1) whether any of
    its ``value`` is true."""
    if _faultsc is None:
        from sonard.faults.evidence import _any_by  # evidence imports this module

        return _any_by(index, value, n)
    out = np.empty(n, dtype=np.bool_)
    c = np.ascontiguousarray
    _faultsc.any_by(c(index, np.int64), c(value, np.bool_), out)
    return out


def gap(
    heard: BoolArray, distance: FloatArray, direct_pair: IntArray, quiet: BoolArray,
    model_quiet: BoolArray | None, sensor: IntArray, left: IntArray, right: IntArray,
    outer_l: IntArray, outer_r: IntArray, gap_max: float, gap_tol: float, tol3: float,
) -> BoolArray:
    """:func:`sonard.faults.evidence._gap_numpy`: (N,) the gap signature per sensor."""
    if _faultsc is None:
        from sonard.faults.evidence import _gap_numpy  # evidence imports this module

        return _gap_numpy(heard, distance, direct_pair, quiet, model_quiet, sensor, left,
                          right, outer_l, outer_r, gap_max, gap_tol, tol3)
    out = np.empty(direct_pair.shape[0], dtype=np.bool_)
    c, i64, b = np.ascontiguousarray, np.int64, np.bool_
    _faultsc.gap(c(heard, b), c(distance, np.float64), c(direct_pair, i64), c(quiet, b),
                 None if model_quiet is None else c(model_quiet, b), c(sensor, i64),
                 c(left, i64), c(right, i64), c(outer_l, i64), c(outer_r, i64),
                 float(gap_max), float(gap_tol), float(tol3), out)
    return out


def path_lengths(cycle: Cycle, ring: SensorRing) -> tuple[FloatArray, BoolArray]:
    """:func:`sonard.faults.confidence.path_lengths`: (P,) first-echo acoustic length of
    every ring path (NaN: none) and whether it was listened to."""
    tof = cycle.tof_us
    if _faultsc is None or tof.ndim != 2 or tof.shape[1] == 0:
        from sonard.faults.confidence import path_lengths as reference

        return reference(cycle, ring)
    out = np.empty(ring.paths.count)
    listened = np.empty(ring.paths.count, dtype=np.bool_)
    _lengths(cycle.tx, cycle.rx, tof, ring, True, out, listened)
    return out, listened


def all_lengths(tx: IntArray, rx: IntArray, tof_us: FloatArray, ring: SensorRing) -> FloatArray:
    """:func:`sonard.faults.evidence.all_lengths`: (P, MAX_ECHOES) acoustic length of every
    echo of every ring path (NaN: none or not listened)."""
    if _faultsc is None or tof_us.ndim != 2 or tof_us.shape[1] == 0:
        from sonard.faults.evidence import all_lengths as reference

        return reference(tx, rx, tof_us, ring)
    out = np.empty((ring.paths.count, tof_us.shape[1]))
    listened = np.empty(ring.paths.count, dtype=np.bool_)
    _lengths(tx, rx, tof_us, ring, False, out, listened)
    return out


def _lengths(
    tx: IntArray, rx: IntArray, tof: FloatArray, ring: SensorRing, first: bool,
    out: FloatArray, listened: BoolArray,
) -> None:
    c, i64 = np.ascontiguousarray, np.int64
    _faultsc.lengths(
        tof.shape[0], tof.shape[1], c(tx, i64), c(rx, i64), c(tof, np.float64),
        c(ring.paths.index, i64), ring.speed_of_sound * 1e-6, first, out, listened,
    )


_quiet: list[tuple[AssessmentRows, PairReadings, float, BoolArray]] = []


def quiet_sensors(rows: AssessmentRows, real: PairReadings, dmax: float) -> BoolArray:
    """:func:`sonard.faults.evidence.quiet_sensors`, kept for the last readings (the
    assessment asks twice a cycle: the neighbour model, the evidence). Read-only."""
    if _quiet:
        r, p, d, q = _quiet[0]
        if r is rows and p is real and d == dmax:
            return q
    if _faultsc is None:
        from sonard.faults.evidence import quiet_sensors as reference

        q = reference(rows, real, dmax)
    else:
        from sonard.faults.evidence import RANGE_EPS_M

        q = np.empty(rows.count, dtype=np.bool_)
        c = np.ascontiguousarray
        _faultsc.quiet(rows.count, c(rows.pair_a, np.int64), c(rows.pair_b, np.int64),
                       c(real.status, np.int64), c(real.distance, np.float64),
                       dmax - RANGE_EPS_M, q)
    q.flags.writeable = False
    _quiet[:] = [(rows, real, dmax, q)]
    return q


def verdicts(
    n: int, nop: int, op: IntArray, src: IntArray, cats: IntArray, others: IntArray,
    declared: BoolArray, corr_nb: BoolArray, quiet_nb: BoolArray, owner_op: IntArray,
    quiet_op: BoolArray, lost_op: BoolArray, gap_strong_op: BoolArray, excused_le: BoolArray,
    excused_x: BoolArray, *, has_sim: bool, confirmed: bool, model_evidence: bool,
    slam_quiet: bool,
) -> tuple[IntArray, IntArray, IntArray, IntArray, IntArray, IntArray]:
    """:func:`sonard.faults.evidence._verdicts_numpy`: the evidence rows' two verdict passes
    and the explaining away between them in one call — (informative, bad, (N, NCAT)
    categories, bad against the model, pairs the model disagrees with) per sensor and the
    verdict per (owner, pair) (0 none or good, 1 bad, 2 bad as against the model)."""
    if _faultsc is None or others.shape[1] == 0 or n == 0:
        from sonard.faults.evidence import _verdicts_numpy  # evidence imports this module

        return _verdicts_numpy(
            n, nop, op, src, cats, others, declared, corr_nb, quiet_nb, owner_op, quiet_op,
            lost_op, gap_strong_op, excused_le, excused_x, has_sim=has_sim,
            confirmed=confirmed, model_evidence=model_evidence, slam_quiet=slam_quiet,
        )
    ni = np.empty(n, dtype=np.int64)
    nb = np.empty(n, dtype=np.int64)
    cats_out = np.empty((n, 6), dtype=np.int64)
    nbm = np.empty(n, dtype=np.int64)
    dis = np.empty(n, dtype=np.int64)
    keep = np.empty(op.shape[0], dtype=np.bool_)
    verdict = np.empty(nop, dtype=np.int64)
    flags = (1 if has_sim else 0) | (2 if confirmed else 0) | (4 if model_evidence else 0) | (
        8 if slam_quiet else 0
    )
    c, i64, b = np.ascontiguousarray, np.int64, np.bool_
    _faultsc.verdicts(
        n, nop, others.shape[1], flags, c(op, i64), c(src, i64), c(cats, i64), c(others, i64),
        c(declared, b), c(corr_nb, b), c(quiet_nb, b), c(owner_op, i64), c(quiet_op, b),
        c(lost_op, b), c(gap_strong_op, b), c(excused_le, b), c(excused_x, b), ni, nb,
        cats_out, nbm, dis, keep, verdict,
    )
    return ni, nb, cats_out, nbm, dis, verdict


def tracker(t: SensorTracker, ev: CycleEvidence) -> tuple[list[int], list[int]]:
    """:meth:`sonard.faults.diagnosis.SensorTracker._update_numpy` after ``t.k`` was counted
    on and ``t.m_llr`` (the time-base evidence) computed: the rest of the cycle in one
    compiled call on ``t``'s arrays in place; (newly declared, reintegrated) sensors."""
    assert _faultsc is not None
    cfg = t.cfg
    c, i64, f64, b = np.ascontiguousarray, np.int64, np.float64, np.bool_
    recip = cfg.reciprocity and ev.recip_pairs is not None and ev.recip_extra is not None
    flags = (1 if recip else 0) | (2 if ev.covered_hold is not None else 0) | (
        4 if ev.covered_start is not None else 0
    )
    if t.h_llr.shape != (t.count,):
        t.h_llr = np.zeros(t.count)
    new, back = _faultsc.tracker(
        t.count, t.k, cfg.intermittent_window, t.keep, flags,
        (float(cfg.cycle_llr_max), float(cfg.cusum_drift), float(cfg.covered_spread_m),
         float(cfg.declare_llr), float(cfg.clear_llr), float(t.l_extra), float(t.l_same),
         float(cfg.intermittent_bad), float(cfg.covered_cycles)),
        t.s, t.r, t.h, t.m, t.declared, t.window, t.ep_cats, t.ep_cycles, t.ep_assessed,
        t.ep_dead_like, t.ep_direct, t.ep_ratios, t.ep_n_direct, t.ep_n_ratios, t.by_window,
        t.by_cover, t.by_recip, t.by_scale, t.cov_run, t.cov_d, t.h_llr,
        c(ev.llr, f64), c(ev.informative, i64), c(ev.need, i64), c(ev.bad, i64),
        c(ev.categories, i64), c(ev.own_heard, b), c(ev.own_expected, b), c(ev.direct_d, f64),
        c(ev.ratios, f64), c(ev.covered, b),
        None if ev.covered_hold is None else c(ev.covered_hold, b),
        None if ev.covered_start is None else c(ev.covered_start, b),
        c(ev.recip_pairs, i64) if recip else None, c(ev.recip_extra, i64) if recip else None,
        c(t.m_llr, f64),
    )
    return new, back


def sensor_llr(
    n: int, verdict_op: IntArray, op_cross: BoolArray, st_op: IntArray, avail_op: BoolArray,
    quiet: BoolArray, owner_op: IntArray, op_partner: IntArray, own_heard: BoolArray,
    ni2: IntArray, nb2: IntArray, nb_model: IntArray, l_silent_x: float, l_bad: float,
    l_good: float, cap: float, min_rows: int,
) -> tuple[FloatArray, IntArray, IntArray]:
    """:func:`sonard.faults.evidence._sensor_llr_numpy`: per sensor the cycle's capped
    log-likelihood ratio, the informative pairs it needs and its silent cross pairs."""
    if _faultsc is None or n == 0:
        from sonard.faults.evidence import _sensor_llr_numpy  # evidence imports this module

        return _sensor_llr_numpy(n, verdict_op, op_cross, st_op, avail_op, quiet, owner_op,
                                 op_partner, own_heard, ni2, nb2, nb_model, l_silent_x, l_bad,
                                 l_good, cap, min_rows)
    llr = np.empty(n)
    need = np.empty(n, dtype=np.int64)
    nbx = np.empty(n, dtype=np.int64)
    c, i64, b = np.ascontiguousarray, np.int64, np.bool_
    _faultsc.sensor_llr(
        n, int(min_rows), (float(l_silent_x), float(l_bad), float(l_good), float(cap)),
        c(verdict_op, i64), c(op_cross, b), c(st_op, i64), c(avail_op, b), c(quiet, b),
        c(owner_op, i64), c(op_partner, i64), c(own_heard, b), c(ni2, i64), c(nb2, i64),
        c(nb_model, i64), llr, need, nbx,
    )
    return llr, need, nbx


def ratios(
    n: int, length_ab: FloatArray, length_ba: FloatArray, x_pair: IntArray, x_owner: IntArray,
    x_owner_is_b: BoolArray, x_partner: IntArray, declared: BoolArray,
) -> FloatArray:
    """:func:`sonard.faults.evidence._ratios_numpy`: per sensor the median received /
    transmitted length ratio of its cross pairs heard both ways (NaN: none)."""
    if _faultsc is None or n == 0:
        from sonard.faults.evidence import _ratios_numpy  # evidence imports this module

        return _ratios_numpy(n, length_ab, length_ba, x_pair, x_owner, x_owner_is_b,
                             x_partner, declared)
    out = np.empty(n)
    c, i64, f64 = np.ascontiguousarray, np.int64, np.float64
    _faultsc.ratios(n, c(length_ab, f64), c(length_ba, f64), c(x_pair, i64), c(x_owner, i64),
                    c(x_owner_is_b, np.bool_), c(x_partner, i64), c(declared, np.bool_), out)
    return out


def recip(
    rows: AssessmentRows, lengths: FloatArray, listened: BoolArray, prev: FloatArray | None,
    declared: BoolArray, tol_m: float, persist_m: float,
) -> tuple[BoolArray, BoolArray, BoolArray, BoolArray, BoolArray, BoolArray, IntArray,
           IntArray]:
    """:func:`sonard.faults.evidence._recip_numpy`: the reciprocity test's pass over the
    cross pairs (the extra echoes of each direction, per sensor the pairs compared and the
    extra ones)."""
    from sonard.faults.evidence import _cross_pairs, _recip_numpy  # evidence imports this

    e = lengths.shape[1] if lengths.ndim == 2 else 0
    if _faultsc is None or e == 0 or (prev is not None and prev.shape != lengths.shape):
        return _recip_numpy(rows, lengths, listened, prev, declared, tol_m, persist_m)
    _, ab, ba, a, b, _ = _cross_pairs(rows)
    nq, n = ab.shape[0], rows.count
    c, f64 = np.ascontiguousarray, np.float64
    na, nb = np.empty((nq, e), dtype=np.bool_), np.empty((nq, e), dtype=np.bool_)
    flags = np.empty((4, nq), dtype=np.bool_)
    pairs, extra = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    _faultsc.recip(
        nq, e, lengths.shape[0], n, float(tol_m), float(persist_m), prev is not None,
        c(lengths, f64), c(listened, np.bool_), None if prev is None else c(prev, f64),
        c(declared, np.bool_), ab, ba, a, b, na, nb, flags[0], flags[1], flags[2], flags[3],
        pairs, extra,
    )
    return na, nb, flags[0], flags[1], flags[2], flags[3], pairs, extra


def time_base(
    rows: AssessmentRows, lengths: FloatArray, declared: BoolArray, tol_m: float, dev: float,
) -> tuple[IntArray, FloatArray]:
    """:func:`sonard.faults.evidence._time_base_numpy`: per sensor the cross pairs compared
    by their first echoes, per (sensor, partner) the received / sent ratio where it is off."""
    from sonard.faults.evidence import _cross_pairs, _time_base_numpy  # evidence imports this

    if _faultsc is None or lengths.ndim != 2 or lengths.shape[1] < 2:
        return _time_base_numpy(rows, lengths, declared, tol_m, dev)
    _, ab, ba, a, b, _ = _cross_pairs(rows)
    n = rows.count
    pairs = np.empty(n, dtype=np.int64)
    ratio = np.empty((n, n))
    _faultsc.time_base(
        ab.shape[0], lengths.shape[1], lengths.shape[0], n, float(tol_m), float(dev),
        np.ascontiguousarray(lengths, np.float64), np.ascontiguousarray(declared, np.bool_),
        ab, ba, a, b, pairs, ratio,
    )
    return pairs, ratio


def err_code(
    rows: AssessmentRows, ring: SensorRing, real: PairReadings, recv: IntArray,
    sim_path: FloatArray, dmax: float, agree: float, is_err: BoolArray,
) -> FloatArray:
    """:func:`sonard.faults.evidence._err_code_numpy`: the error-code test against the
    model (``is_err`` in place), the received and clipped distances returned."""
    from sonard.faults.evidence import _err_code_numpy  # evidence imports this module

    if _faultsc is None or not (is_err.flags.c_contiguous and is_err.dtype == np.bool_):
        return _err_code_numpy(rows, ring, real, recv, sim_path, dmax, agree, is_err)
    c, i64, f64 = np.ascontiguousarray, np.int64, np.float64
    got = np.empty(rows.sim_pair.shape[0])
    _faultsc.err_code(
        rows.sim_pair.shape[0], real.length_ab.shape[0], ring.paths.count,
        float(ring.speed_of_sound), float(dmax), float(agree), c(rows.sim_pair, i64),
        c(rows.sim_owner, i64), c(rows.pair_b, i64), c(real.length_ab, f64),
        c(real.length_ba, f64), c(recv, i64), c(ring.paths.half_separation, f64),
        c(sim_path, f64), is_err, got,
    )
    return got


def confidences(
    rows: AssessmentRows, arcs: ArcElements, real: PairReadings, sim: FloatArray | None,
    alpha: float, sigma_rho: float,
) -> StepResults:
    """:func:`sonard.faults.confidence._confidences_numpy`: cs, cn, co and tf of 7.3–7.5,
    the rows and sums in C, the exponentials of f (eq. 7.1) numpy's."""
    from sonard.faults.confidence import StepResults, _confidences_numpy

    if _faultsc is None:
        return _confidences_numpy(rows, arcs, real, sim, alpha, sigma_rho)
    c, i64, f64 = np.ascontiguousarray, np.int64, np.float64
    n, nq = rows.count, real.status.shape[0]
    rs, rn = rows.sim_pair.shape[0], arcs.rows_test.shape[0]
    status = c(real.status, i64)
    has_sim = sim is not None
    dist = np.empty(nq)
    sim_x, arg_s = (np.empty(rs), np.empty(rs)) if has_sim else (None, None)
    _faultsc.conf_rows(nq, rs, float(alpha), has_sim, status, c(real.distance, f64),
                       None if sim is None else c(sim, f64), c(rows.sim_pair, i64), dist,
                       sim_x, arg_s)
    nb = delta_rho(arcs, dist, sigma_rho)
    valid, nb_x, arg_n = np.empty(rn, dtype=np.bool_), np.empty(rn), np.empty(rn)
    _faultsc.conf_nb(nq, rn, float(alpha), status, c(nb, f64), c(arcs.rows_test, i64),
                     c(arcs.rows_ref, i64), valid, nb_x, arg_n)
    l1, l2, tf = rows.weights(has_sim)
    cs = np.empty(n) if has_sim else None
    cn, co = np.empty(n), np.empty(n)
    _faultsc.conf_sums(
        n, rs, rn, has_sim, sim_x, None if arg_s is None else np.exp(arg_s),
        c(rows.sim_owner, i64), c(rows.ms, i64), valid, np.exp(arg_n), c(arcs.rows_owner, i64),
        c(rows.mn, i64), c(l1, f64), c(l2, f64), cs, cn, co,
    )
    return StepResults(cs, cn, co, tf, sim_x, nb_x)


def pair_readings(
    rows: AssessmentRows, ring: SensorRing, length: FloatArray, listened: BoolArray,
    consistency_m: float,
) -> PairReadings:
    """:func:`sonard.faults.confidence.pair_readings` (no masked paths): Dr of 7.3."""
    from sonard.faults.confidence import PairReadings
    from sonard.faults.confidence import pair_readings as reference

    if _faultsc is None:
        return reference(rows, ring, length, listened, consistency_m)
    q = rows.pair_count
    d, st, la, lb = np.empty(q), np.empty(q, dtype=np.int64), np.empty(q), np.empty(q)
    c, i64 = np.ascontiguousarray, np.int64
    _faultsc.pair_readings(
        c(length, np.float64), c(listened, np.bool_), c(rows.pair_ab, i64), c(rows.pair_ba, i64),
        c(ring.paths.half_separation, np.float64), float(consistency_m), float(ring.range_max),
        d, st, la, lb,
    )
    return PairReadings(d, st, la, lb)


def step1(
    sp: IntArray, heard: BoolArray, status: IntArray, distance: FloatArray, sim: FloatArray,
    sure: FloatArray | None, dmax_eps: float, agree: float, expect_max: float, complete: bool,
) -> tuple[IntArray, BoolArray, BoolArray]:
    """:func:`sonard.faults.evidence._step1_numpy`: the step-1 rows' categories before
    what may be heard, whether the model expects an echo and whether the pair heard one."""
    if _faultsc is None:
        from sonard.faults.evidence import _step1_numpy  # evidence imports this module

        return _step1_numpy(sp, heard, status, distance, sim, sure, dmax_eps, agree,
                            expect_max, complete)
    nop = sp.shape[0]
    cat = np.empty(nop, dtype=np.int64)
    exp, h = np.empty(nop, dtype=np.bool_), np.empty(nop, dtype=np.bool_)
    c, f64 = np.ascontiguousarray, np.float64
    _faultsc.step1(c(sp, np.int64), c(heard, np.bool_), c(status, np.int64), c(distance, f64),
                   c(sim, f64), None if sure is None else c(sure, f64), float(dmax_eps),
                   float(agree), float(expect_max), bool(complete), cat, exp, h)
    return cat, exp, h


def step2(
    heard: BoolArray, status: IntArray, distance: FloatArray, sim: FloatArray | None,
    dmax_eps: float, agree: float, memory: int, complete: bool, agreed_age: IntArray,
    agreed_d: FloatArray, rows_test: IntArray, rows_ref: IntArray, nb_x: FloatArray,
    avail_nb: BoolArray,
) -> tuple[BoolArray, bool, IntArray, BoolArray, BoolArray]:
    """:func:`sonard.faults.evidence._step2_numpy`: (model agreed lately per pair, the
    surveyed map confirmed, step-2 row categories, rows whose reference confirms the
    model, rows whose reference is silent as the model predicts); ``agreed_age`` and
    ``agreed_d`` updated in place."""
    if (_faultsc is None or agreed_age.dtype != np.int64 or agreed_d.dtype != np.float64
            or not agreed_age.flags.c_contiguous or not agreed_d.flags.c_contiguous):
        from sonard.faults.evidence import _step2_numpy  # evidence imports this module

        return _step2_numpy(heard, status, distance, sim, dmax_eps, agree, memory, complete,
                            agreed_age, agreed_d, rows_test, rows_ref, nb_x, avail_nb)
    rn = rows_test.shape[0]
    lately = np.empty(heard.shape[0], dtype=np.bool_)
    cat = np.empty(rn, dtype=np.int64)
    corr, quiet = np.empty(rn, dtype=np.bool_), np.empty(rn, dtype=np.bool_)
    c, f64, i64, b = np.ascontiguousarray, np.float64, np.int64, np.bool_
    confirmed = _faultsc.step2(
        c(heard, b), c(status, i64), c(distance, f64), None if sim is None else c(sim, f64),
        float(dmax_eps), float(agree), int(memory), bool(complete), agreed_age, agreed_d,
        c(rows_test, i64), c(rows_ref, i64), c(nb_x, f64), c(avail_nb, b), lately, cat, corr,
        quiet,
    )
    return lately, confirmed, cat, corr, quiet
