"""Sequential decision and diagnosis per sensor (dissertation 2.3.1–2.3.4, beyond 7.5).

:class:`SensorTracker` keeps, per sensor, the CUSUM of the cycles' evidence (declare), the
opposite CUSUM while declared (reintegrate), a window of the cycles' verdicts (intermittent
faults: dead in a fraction of the cycles) and the episode's signature for the diagnosis:

========================= ==============================================================
kind                      signature over the cycles since the evidence started
========================= ==============================================================
dead (blind, 2.3.2)       none of its paths heard anything while echoes were expected
covered                   only its direct path hears, a near constant short distance
miscalibrated             its cross pairs disagree by a constant ratio received/sent and
                          its direct reading by the same scale: scale = median ratio
hallucinating             its readings are early or heard where nothing is expected
squinting                 heard readings agree, but echoes are missing in some of its
                          paths and present where none is expected (the cone moved);
                          the offset is estimated by the assessor from the model
intermittent              dead-like in some cycles, healthy in the others
========================= ==============================================================

Pure numpy state; no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sonard.config.faults import FaultsConfig
from sonard.faults import kernels
from sonard.faults.events import SENSOR_KINDS
from sonard.faults.evidence import EARLY, ERR, EXTRA, LATE, MISSING, NCAT, OK, CycleEvidence

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

KINDS = SENSOR_KINDS
SCALE_MIN = 0.06  # |scale − 1| above this is a miscalibration


@dataclass(frozen=True, slots=True)
class Diagnosis:
    """The kind of a declared fault and its size (scale factor, heading offset, fraction)."""

    kind: str
    size: float | None = None
    unit: str = ""
    figures: dict[str, float] = field(default_factory=dict)


class SensorTracker:
    """CUSUM declare/reintegrate and the diagnosis signature of every sensor."""

    def __init__(self, count: int, cfg: FaultsConfig) -> None:
        self.cfg = cfg
        self.count = count
        self.s = np.zeros(count)  # evidence for a fault
        self.r = np.zeros(count)  # evidence of recovery (while declared)
        self.declared = np.zeros(count, dtype=np.bool_)
        self.window = np.zeros((cfg.intermittent_window, count), dtype=np.int8)  # 1 bad, -1 good
        self.k = 0
        # the episode of each sensor (since its evidence started): row counts per category,
        # cycles, assessed and dead-like cycles, and its recent direct readings and ratios
        # (ring of at most 2·keep entries, trimmed to the last keep when full)
        self.keep = 4 * cfg.intermittent_window
        self.ep_cats = np.zeros((count, NCAT), dtype=np.int64)
        self.ep_cycles = np.zeros(count, dtype=np.int64)
        self.ep_assessed = np.zeros(count, dtype=np.int64)
        self.ep_dead_like = np.zeros(count, dtype=np.int64)
        self.ep_direct = np.zeros((count, 2 * self.keep + 1))
        self.ep_ratios = np.zeros((count, 2 * self.keep + 1))
        self.ep_n_direct = np.zeros(count, dtype=np.int64)
        self.ep_n_ratios = np.zeros(count, dtype=np.int64)
        self.by_window = np.zeros(count, dtype=np.bool_)  # declared as intermittent
        self.cov_run = np.zeros(count, dtype=np.int64)  # cycles of the covered signature
        self.cov_d = np.full(count, np.nan)  # … and its ringing distance
        self.by_cover = np.zeros(count, dtype=np.bool_)  # declared as covered
        self.h = np.zeros(count)  # reciprocity evidence of hallucination (CUSUM)
        self.by_recip = np.zeros(count, dtype=np.bool_)  # declared as hallucinating by it
        self.h_llr = np.zeros(count)  # … this cycle's
        self.m = np.zeros(count)  # time-base evidence of miscalibration (CUSUM)
        self.by_scale = np.zeros(count, dtype=np.bool_)
        self.m_llr = np.zeros(count)
        self.off_hist = np.zeros((cfg.scale_window, count, count), dtype=np.int8)  # ±1 per partner
        self.off_any = np.zeros(cfg.scale_window, dtype=np.bool_)  # … any in that cycle
        self._no_off = np.zeros((count, count), dtype=np.int8)  # a cycle without any
        self.scale_seen: list[list[float]] = [[] for _ in range(count)]  # ratios while off
        self.l_off = np.log(cfg.scale_p_faulty / cfg.scale_p_healthy)
        self.l_on = np.log((1.0 - cfg.scale_p_faulty) / (1.0 - cfg.scale_p_healthy))
        self.l_extra = np.log(cfg.recip_p_faulty / cfg.recip_p_healthy)
        self.l_same = np.log((1.0 - cfg.recip_p_faulty) / (1.0 - cfg.recip_p_healthy))

    def update(self, ev: CycleEvidence) -> tuple[list[int], list[int]]:
        """Fold in one cycle; returns (newly declared, newly reintegrated) sensors.

        In the compiled kernel (``_faultsc.tracker``: :meth:`_update_numpy`'s operations in
        its order, on the tracker's arrays in place) when it is built; the numpy code is the
        reference and the fallback (tests/faults/test_kernels.py)."""
        if not kernels.compiled():
            return self._update_numpy(ev)
        self.k += 1
        self.m_llr = self._scale_llr(ev) if self.cfg.scale_test else np.zeros(self.count)
        return kernels.tracker(self, ev)

    def _update_numpy(self, ev: CycleEvidence) -> tuple[list[int], list[int]]:
        """:meth:`update` in numpy (the reference)."""
        cfg = self.cfg
        llr = ev.llr
        assessed = ev.informative >= ev.need
        strong = assessed & (llr >= 0.75 * cfg.cycle_llr_max)
        good = assessed & (llr < 0.0)
        self.window[self.k % cfg.intermittent_window] = np.where(strong, 1, np.where(good, -1, 0))
        self.k += 1
        # episode signatures (restart when the evidence for a fault has gone back to zero)
        restart = ~self.declared & (self.s <= 0.0) & (llr > 0.0)
        if restart.any():
            for arr in (self.ep_cats, self.ep_cycles, self.ep_assessed, self.ep_dead_like,
                        self.ep_n_direct, self.ep_n_ratios):
                arr[restart] = 0
        # … the diagnosis of a long-declared sensor is made: keep its episode as it was
        upd = (assessed | self.declared) & ~(self.declared & (self.ep_cycles >= self.keep))
        self.ep_cats[upd] += ev.categories[upd]
        self.ep_cycles += upd
        self.ep_assessed += upd & assessed
        self.ep_dead_like += upd & ~ev.own_heard & ev.own_expected
        # a healthy sensor's episode never restarts: keep its recent cycles only
        self._append(self.ep_direct, self.ep_n_direct, upd & np.isfinite(ev.direct_d),
                     ev.direct_d)
        self._append(self.ep_ratios, self.ep_n_ratios, upd & np.isfinite(ev.ratios), ev.ratios)
        # a cycle with too few informative pairs for a verdict but only agreeing ones (a
        # sensor hearing a single path as expected) is weak evidence of health: it decays
        # the CUSUM in proportion (else one silent cycle's evidence would wait for the next)
        weak_good = ~assessed & (ev.informative > 0) & (ev.bad == 0)
        decay = -cfg.cycle_llr_max * ev.informative / np.maximum(ev.need, 1)
        step = np.where(assessed, llr - cfg.cusum_drift, np.where(weak_good, decay, 0.0))
        self.s = np.where(self.declared, 0.0, np.maximum(0.0, self.s + step))
        # reciprocity (hallucinating): Bernoulli per compared cross pair, its own CUSUM
        h_llr = np.zeros(self.count)
        if cfg.reciprocity and ev.recip_pairs is not None and ev.recip_extra is not None:
            h_llr = ev.recip_extra * self.l_extra + (ev.recip_pairs - ev.recip_extra) * self.l_same
        self.h_llr = h_llr
        self.h = np.where(self.declared, 0.0, np.maximum(0.0, self.h + h_llr))
        m_llr = self._scale_llr(ev) if cfg.scale_test else np.zeros(self.count)
        self.m_llr = m_llr
        self.m = np.where(self.declared, 0.0, np.maximum(0.0, self.m + m_llr))
        # a sensor declared on it recovers on it too (its other rows may agree all along)
        rec = llr + np.where(self.declared & self.by_recip, h_llr, 0.0)
        rec += np.where(self.declared & self.by_scale, m_llr, 0.0)
        self.r = np.where(self.declared, np.maximum(0.0, self.r - rec), 0.0)
        bad_count = (self.window == 1).sum(axis=0)
        good_count = (self.window == -1).sum(axis=0)
        intermittent = (bad_count >= cfg.intermittent_bad) & (good_count >= 1)
        # covered: the signature (a near direct echo all its first-neighbour cross paths
        # miss) at a constant distance in covered_cycles consecutive cycles
        d = ev.direct_d
        with np.errstate(invalid="ignore"):
            same = np.abs(d - self.cov_d) <= cfg.covered_spread_m
        cont = ev.covered & (self.cov_run > 0) & same
        # a cycle whose ringing echo dropped out (its direct path silent) holds the run
        hold = ~ev.covered & ~np.isfinite(d) & (self.cov_run > 0)
        if ev.covered_hold is not None:  # … and one with a single spurious cross echo
            hold |= ~ev.covered & ev.covered_hold & (self.cov_run > 0) & same
        # … which may also start a run when the echo is on a partner's reception (with a
        # spurious cross echo in most cycles, noise × 2, the full signature is seen only every
        # few cycles); declaring still takes a full one
        start = ev.covered
        if ev.covered_start is not None:
            start = start | (ev.covered_start & (self.cov_run == 0))
        self.cov_run = np.where(
            cont, self.cov_run + 1, np.where(hold, self.cov_run, np.where(start, 1, 0))
        )
        self.cov_d = np.where(cont | hold, self.cov_d, np.where(start, d, np.nan))
        by_cover = self.cov_run >= cfg.covered_cycles
        by_cusum = self.s >= cfg.declare_llr
        by_recip = self.h >= cfg.declare_llr
        by_scale = self.m >= cfg.declare_llr
        new = ~self.declared & (by_cusum | intermittent | by_cover | by_recip | by_scale)
        # … with a good cycle between strongly bad ones (a sensor that went dead has its good
        # cycles before the bad ones): intermittent even when the CUSUM declares in the same
        # cycle (two silent cycles on end suffice for it since the silent cross pairs). Only
        # a newly declared intermittent sensor reads it: not computed otherwise
        interleaved = self._interleaved(bad_count) if (new & intermittent).any() else intermittent
        self.by_cover = new & by_cover
        self.by_recip = np.where(new, by_recip & ~by_cover, self.by_recip)
        self.by_scale = np.where(new, by_scale & ~by_recip & ~by_cover, self.by_scale)
        self.by_window = (
            new & (~by_cusum | (intermittent & interleaved)) & ~by_cover & ~by_recip & ~by_scale
        )
        back = (
            self.declared & (self.r >= cfg.clear_llr) & (bad_count == 0) & ~ev.covered
            & ~(h_llr > 0.0)  # still hearing echoes its partners do not
            & ~(m_llr > 0.0)  # … or at another time base than theirs
        )
        self.declared = (self.declared | new) & ~back
        self.s[new | back] = 0.0
        self.r[new | back] = 0.0
        self.h[new | back] = 0.0
        self.m[new | back] = 0.0
        self.by_recip[back] = False
        self.by_scale[back] = False
        # a reintegrated sensor starts a new covered run: one held through its recovery (its
        # direct path silent all along) would declare it again in the next cycle
        self.cov_run[back] = 0
        self.cov_d[back] = np.nan
        if back.any():
            self.window[:, back] = 0
        return np.flatnonzero(new).tolist(), np.flatnonzero(back).tolist()

    def _interleaved(self, bad_count: NDArray[np.int64]) -> BoolArray:
        """(N,) a good cycle in the window between strongly bad ones."""
        w = np.roll(self.window, -(self.k % self.cfg.intermittent_window), axis=0)  # oldest first
        nb_before = np.cumsum(w == 1, axis=0)
        return np.asarray(((w == -1) & (nb_before > 0) & (nb_before < bad_count)).any(axis=0))

    def _scale_llr(self, ev: CycleEvidence) -> FloatArray:
        """The time-base test's evidence this cycle: a compared pair whose ratio is off
        counts against the sensor only if, within ``scale_window`` cycles, it was off the
        same way with another partner too (the partner of a miscalibrated sensor sees the
        inverse ratio on that one pair only)."""
        n = self.count
        if ev.scale_pairs is None or ev.scale_ratio is None:
            return np.zeros(n)
        q = ev.scale_ratio
        w = self.cfg.scale_window
        fin = np.isfinite(q)
        if fin.any():
            sign = np.where(fin, np.sign(np.nan_to_num(q, nan=1.0) - 1.0), 0.0)
            now = sign.astype(np.int8)
            self.off_any[self.k % w] = now.any()
        else:  # no ratio off this cycle (the usual case): nothing to sign
            now = self._no_off
            self.off_any[self.k % w] = False
        self.off_hist[self.k % w] = now
        if not self.off_any.any():  # no ratio off within the window: nothing against anyone
            bad = np.zeros(n, dtype=np.int64)
            good = np.maximum(ev.scale_pairs, 0)
            return np.asarray(bad * self.l_off + good * self.l_on, dtype=np.float64)
        hist = self.off_hist
        up = (hist == 1).any(axis=0)  # (N, N) partners off upwards within the window
        dn = (hist == -1).any(axis=0)
        n_up, n_dn = up.sum(axis=1), dn.sum(axis=1)
        cnt_up = np.where(n_up >= 2, (now == 1).sum(axis=1), 0)
        cnt_dn = np.where(n_dn >= 2, (now == -1).sum(axis=1), 0)
        bad = np.maximum(cnt_up, cnt_dn)
        good = np.maximum(ev.scale_pairs - (now != 0).sum(axis=1), 0)
        for i in np.flatnonzero(bad > 0).tolist():
            side = 1 if cnt_up[i] >= cnt_dn[i] else -1
            seen = self.scale_seen[i]
            seen.extend(float(v) for v in q[i][now[i] == side])
            del seen[: max(0, len(seen) - 4 * self.cfg.intermittent_window)]
        return np.asarray(bad * self.l_off + good * self.l_on, dtype=np.float64)

    def _append(self, buf: FloatArray, cnt: NDArray[np.int64], on: BoolArray,
                value: FloatArray) -> None:
        """Append ``value[i]`` to sensor i's ring ``buf`` where ``on``; a ring longer than
        2·keep keeps its last keep entries."""
        idx = np.flatnonzero(on)
        buf[idx, cnt[idx]] = value[idx]
        cnt[idx] += 1
        k = self.keep
        for i in np.flatnonzero(cnt > 2 * k).tolist():
            buf[i, :k] = buf[i, cnt[i] - k : cnt[i]].copy()
            cnt[i] = k

    def force(self, i: int) -> None:
        """Declare sensor i on evidence found elsewhere (the assessor's squint search)."""
        self.declared[i] = True
        self.s[i] = 0.0
        self.r[i] = 0.0

    def diagnose(self, i: int) -> Diagnosis:
        """The kind and size of sensor ``i``'s fault from its episode (2.3.1)."""
        c = self.ep_cats[i]
        cycles, dead_like = int(self.ep_cycles[i]), int(self.ep_dead_like[i])
        heard_rows = int(c[OK] + c[LATE] + c[EARLY] + c[EXTRA] + c[ERR])
        figures = {
            "rows_ok": float(c[OK]), "rows_late": float(c[LATE]), "rows_early": float(c[EARLY]),
            "rows_missing": float(c[MISSING]), "rows_extra": float(c[EXTRA]),
            "rows_error": float(c[ERR]), "cycles": float(cycles),
            "dead_like_cycles": float(dead_like),
        }
        w = self.window[:, i]
        bad, good = int((w == 1).sum()), int((w == -1).sum())
        if self.by_cover[i] or (self.cov_run[i] >= 1 and np.isfinite(self.cov_d[i])):
            # declared on the covered signature, or by the CUSUM (its silent cross pairs
            # are missing echoes) while the signature holds
            return Diagnosis("covered", round(float(self.cov_d[i]), 3), "m", figures)
        if self.by_recip[i]:
            # echoes on the directions it receives that the reverse directions lack
            return Diagnosis("hallucinating", None, "", figures)
        if self.by_scale[i] and self.scale_seen[i]:
            # its first echoes both ways differ by a constant ratio with several partners
            scale = float(np.median(self.scale_seen[i]))
            return Diagnosis("miscalibrated", round(scale, 4), "factor", figures)
        if self.by_window[i]:
            # bad cycles between good ones: the sustained evidence of a CUSUM was not there
            frac = bad / max(bad + good, 1)
            return Diagnosis("intermittent", round(frac, 3), "fraction", figures)
        if dead_like >= max(1, cycles - 1) and (heard_rows == 0 or cycles >= 3):
            # silent while echoes were expected in every cycle of the episode but one: a
            # stray echo in that one (noise × 2: a dead sensor's path hears a spurious echo
            # in ~2 % of cycles, and one agreeing with the map made it "squinting") is no
            # sign of life; a squinting sensor is told apart by the heading search
            return Diagnosis("dead", None, "", figures)
        d = self.ep_direct[i, : self.ep_n_direct[i]]
        if (
            d.size >= 2
            and float(np.median(d)) < self.cfg.covered_max_m
            and float(np.ptp(d)) < self.cfg.covered_spread_m
        ):
            return Diagnosis("covered", round(float(np.median(d)), 3), "m", figures)
        r = self.ep_ratios[i, : self.ep_n_ratios[i]]
        if r.size >= 2:
            scale = float(np.median(r))
            spread = float(np.median(np.abs(r - scale)))
            if abs(scale - 1.0) > SCALE_MIN and spread < 0.5 * abs(scale - 1.0):
                figures["scale_spread"] = spread
                return Diagnosis("miscalibrated", round(scale, 4), "factor", figures)
        if c[EARLY] + c[EXTRA] > c[LATE] + c[MISSING]:
            return Diagnosis("hallucinating", None, "", figures)
        if c[MISSING] > 0 and c[OK] + c[EXTRA] > 0 and c[EARLY] + c[LATE] <= c[OK]:
            return Diagnosis("squinting", None, "deg", figures)
        if heard_rows == 0:
            return Diagnosis("dead", None, "", figures)
        return Diagnosis("dead" if c[MISSING] >= heard_rows else "hallucinating", None, "", figures)
