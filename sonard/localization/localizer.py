"""Self-localization by multi-target tracking (dissertation 5.3) and the SLAM side of 5.4.

Each cycle: predict the pose from the odometry motion (5.41, 5.43), match the extracted
lines against the targets detectable from the predicted pose (5.3.1), update with all matches
stacked (5.47–5.49). With a prior map the targets carry no covariance; in SLAM mode they do,
and the decoupled strategy of 5.4 is: call :meth:`Localizer.step` against the current map
first, then let the map builder add the lines at the returned pose.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import replace
from itertools import chain

import numpy as np
from numpy.typing import NDArray

from sonard.config.localization import LocalizationConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.localization import plant
from sonard.localization.ekf import PoseEKF
from sonard.localization.matching import (
    Match,
    Stacked,
    corner_refused,
    jointly_compatible_stacked,
    match_lines,
    stack,
)
from sonard.localization.measurement import (
    Predicted,
    TargetArrays,
    predict_targets,
    residual,
)
from sonard.localization.motion import deskew, deskew_all, mean_of
from sonard.localization.relocalise import (
    Relocalised,
    Relocaliser,
    corner_lines,
    distinct,
    echo_agreement,
)
from sonard.localization.types import PoseEstimate
from sonard.mapping.types import MapTarget
from sonard.sim.acoustics import Radiation
from sonard.sim.environment import Environment

FloatArray = NDArray[np.float64]
TargetsProvider = Callable[[], Sequence[MapTarget]]
# weight of a new echo test in the lost test's reference once it has 20 (about 20 s at 4 Hz)
REF_EMA = 0.05
REF_MIN = 6  # echo tests in the reference before it lowers the lost threshold
REF_DELAY = 3  # echo tests a test waits (no lost meanwhile) before it joins the reference


def initial_covariance(cfg: LocalizationConfig) -> FloatArray:
    return np.diag(np.square(np.asarray(cfg.initial_std, dtype=np.float64)))


def calibration_std(cfg: LocalizationConfig) -> FloatArray:
    """Prior σ of the odometry corrections (s, r, b)."""
    return np.array(
        [cfg.odom_scale_std, cfg.odom_rot_scale_std, cfg.odom_heading_bias_std_rad_per_m]
    )


def corrected_motion(u: FloatArray, c: FloatArray) -> FloatArray:
    """u' = ((1+s)Δx, (1+s)Δy, (1+r)Δθ + b·d), d = |(Δx, Δy)|, for c = (s, r, b)."""
    ux, uy, ut = float(u[0]), float(u[1]), float(u[2])
    return np.array(_corrected(ux, uy, ut, math.hypot(ux, uy), float(c[0]), float(c[1]),
                               float(c[2])))


def _corrected(
    ux: float, uy: float, ut: float, d: float, s: float, r: float, b: float
) -> tuple[float, float, float]:
    """:func:`corrected_motion` on floats (d = |(Δx, Δy)|)."""
    return (ux * (1.0 + s), uy * (1.0 + s), ut * (1.0 + r) + b * d)


class Localizer:
    """The per-cycle pose filter; pure (no I/O), one instance per robot."""

    def __init__(
        self,
        cfg: LocalizationConfig,
        targets_provider: TargetsProvider | None = None,
        *,
        ring: SensorRing | None = None,
        fire_offsets_s: Sequence[float] | None = None,
        environment: Environment | None = None,
    ) -> None:
        """``ring``: the sensor ring; with it each line is also deskewed for the translation
        while the groups fire (:mod:`sonard.localization.motion`) and the number of groups is
        the ring's 2·neighbors + 2. ``fire_offsets_s[s]``: firing time of sensor s after the
        cycle start (default: (s mod groups)·``firing_slot_s``). ``environment``: the prior
        map's walls (reflectivities) for the relocalisation's echo model."""
        self.cfg = cfg
        self._provider = targets_provider
        self._environment = environment
        self._ring = ring
        if fire_offsets_s is not None:
            self._fire: FloatArray | None = np.asarray(fire_offsets_s, dtype=np.float64)
        elif ring is not None:
            groups = max(1, min(ring.count, 2 * ring.neighbors + 2))
            self._fire = (np.arange(ring.count) % groups).astype(np.float64) * cfg.firing_slot_s
        else:
            self._fire = None
        self._last_u = np.zeros(3)
        self._last_dt = 0.0
        self._jumped = False  # the last prediction was a jump (:meth:`_predict`)
        # this cycle's motion prior was measured against the last scans (scan matching,
        # :class:`~sonard.localization.slam.CoupledSlam`), not dead reckoning on the wheels
        self._held = False
        # odometry calibration c = (s, r, b) after the pose: translation and rotation scale
        # corrections and a heading drift per metre, u' = ((1+s)Δx, (1+s)Δy, (1+r)Δθ + b·d)
        self._nc = 3 if cfg.odom_calibration else 0
        self._o = 3 + self._nc  # size of the pose and calibration block
        x0 = np.concatenate([np.asarray(cfg.initial_pose, dtype=np.float64), np.zeros(self._nc)])
        p0 = np.zeros((self._o, self._o))
        p0[:3, :3] = initial_covariance(cfg)
        p0[3:, 3:] = np.diag(np.square(calibration_std(cfg)[: self._nc]))
        self._ekf = PoseEKF(x0, p0, cfg.eig_floor)
        # with the systematic part in the state only the random part of the odometry error
        # is process noise: the variances of the motion-proportional terms scaled by
        # _calibrated_noise_scale() (their σ's by its square root)
        k = math.sqrt(self._calibrated_noise_scale()) if self._nc else 1.0
        self._plant_cfg = cfg.model_copy(update={
            "trans_noise_frac": k * cfg.trans_noise_frac,
            "rot_noise_frac": k * cfg.rot_noise_frac,
            "heading_noise_rad_per_m": k * cfg.heading_noise_rad_per_m,
        })
        self._last_odom: Pose2 | None = None
        self._last_t: float | None = None
        self._starve_since: float | None = None  # first cycle of the current unmatched run
        self._p_matched = initial_covariance(cfg)  # pose covariance after the last match
        self._unheld = False  # an unmatched cycle since the last match was not held
        self._nis_ema = 0.0
        # (lines given to the last step, their deskewed versions): the map gets the same ones
        self._deskew_cache: tuple[tuple[ExtractedLine, ...], list[ExtractedLine]] = ((), [])
        self.last_matches: list[Match] = []
        self._reloc: Relocaliser | None = None
        self._ranges: FloatArray | None = None
        self._agreement = 1.0  # smoothed echo agreement at the pose (lost test)
        # the agreement of this run while localised (mean, then a slow EMA): the reference
        # of the lost test; kept over resets (it belongs to the ring and the room, not the pose)
        self._agree_ref = 0.0
        self._agree_var = 0.0  # … and the variance of one test about it
        self._agree_ref_n = 0  # tests in it (the first one sets it: weight 1)
        self._agree_pending: deque[float] = deque()  # passed tests waiting for REF_DELAY more
        # the tests not yet in the reference when a test raised lost while localised: they
        # join it if the relocalisation then finds the pose the filter had (a false lost)
        self._agree_suspect: list[float] = []
        self._checks = 0
        self._direct = replace(ring, neighbors=0) if ring is not None else None
        # every sensor's firing offset (the echo test's, each lost_echo_every cycles)
        self._fire_direct = self._fire_offsets(np.arange(ring.count if ring is not None else 0))
        self._radiation = (
            Radiation.for_cone(0.5 * ring.cone) if ring is not None and environment is not None
            else None
        )
        self.last_relocalised: Relocalised | None = None  # the last relocalisation's result
        if cfg.relocalise_at_start:
            self.relocalise()

    def give_ranges(self, ranges: FloatArray | None) -> None:
        """The coming cycle's first direct echo per sensor (m, NaN: none;
        :func:`~sonard.localization.relocalise.direct_ranges`), for the relocalisation's echo
        score; used by the next :meth:`step` only."""
        self._ranges = ranges

    @property
    def relocalising(self) -> bool:
        """Whether a global localisation is running (:meth:`relocalise`)."""
        return self._reloc is not None

    @property
    def relocalisation_cycles(self) -> int:
        """Cycles the running relocalisation has taken (0: none running)."""
        return self._reloc.cycles if self._reloc is not None else 0

    def relocalise(self) -> None:
        """Forget the pose and find it again from the map (relocalise.py) in the next cycles;
        until then every estimate is ``lost``. An explicit :meth:`reset` ends it."""
        ring = self._ring
        direct = self._direct
        clearance = 0.2 if ring is None else 0.8 * float(
            min(math.hypot(m.x, m.y) for m in ring.mounts)
        )
        fire = self._fire_direct if ring is not None else None
        self._reloc = Relocaliser(self.cfg, clearance, ring=direct, fire_offsets_s=fire,
                                  environment=self._environment)

    def _calibrated_noise_scale(self) -> float:
        return self.cfg.odom_calibrated_noise_scale

    @property
    def pose(self) -> Pose2:
        x = self._ekf.x
        return Pose2(float(x[0]), float(x[1]), float(x[2]))

    @property
    def cov(self) -> FloatArray:
        """The 3×3 pose covariance."""
        out: FloatArray = self._ekf.p[:3, :3].copy()
        return out

    @property
    def calibration(self) -> tuple[float, ...]:
        """The estimated odometry corrections (s, r, b); empty without calibration."""
        return tuple(float(v) for v in self._ekf.x[3 : self._o])

    def reset(self, pose: Pose2, cov: FloatArray | None = None) -> None:
        """Restart the pose at ``pose`` (covariance from ``initial_std`` when None); the states
        after it (calibration, SLAM targets) stay, uncorrelated with the new pose."""
        p3 = initial_covariance(self.cfg) if cov is None else np.asarray(cov, dtype=np.float64)
        if p3.shape != (3, 3):
            raise ValueError(f"pose covariance must be 3×3, got {p3.shape}")
        rest_x, rest_p = self._ekf.x[3:].copy(), self._ekf.p[3:, 3:].copy()
        n = 3 + rest_x.shape[0]
        p = np.zeros((n, n))
        p[:3, :3] = p3
        p[3:, 3:] = rest_p
        self._ekf = PoseEKF(np.concatenate([pose.as_array(), rest_x]), p, self.cfg.eig_floor)
        self._reloc = None
        self._agreement = 1.0
        self._starve_since = None
        self._unheld = False
        self._p_matched = p3.copy()
        self._nis_ema = 0.0
        self.last_matches = []

    def _predict(self, t: float, odom: Pose2 | None) -> None:
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        x = self._ekf.x[:3]
        self._last_u = np.zeros(3)
        self._last_dt = dt
        self._jumped = False
        self._held = False
        if odom is not None and self._last_odom is not None:
            u = plant.control_from_odometry(self._last_odom, odom)
            d = math.hypot(u[0], u[1])
            if d <= self.cfg.max_odom_step_m:
                used = self._predict_motion(u)
                # a jump (faster than the robot drives) happened between the cycles, not
                # during this one: no velocity to deskew the lines with
                self._jumped = dt <= 0.0 or (
                    d > self.cfg.max_speed_m_s * dt
                    or abs(float(u[2])) > self.cfg.max_turn_rate_rad_s * dt
                )
                if not self._jumped:
                    self._last_u = used
            else:  # an odometry reset: no usable motion
                self._ekf.predict(x, np.eye(3), plant.idle_noise(dt, self.cfg))
        elif self._last_t is not None:
            self._ekf.predict(x, np.eye(3), plant.idle_noise(dt, self.cfg))
        if odom is not None:
            self._last_odom = odom

    def _predict_motion(self, u: FloatArray) -> FloatArray:
        """Prediction by the plant model for the odometry motion ``u`` corrected by the
        calibration; ∂f/∂c by central differences. Returns the motion used."""
        nc = self._nc
        x3 = self._ekf.x[:3].copy()
        if nc == 0:
            pr = plant.predict(x3, u, self.cfg)
            self._ekf.predict(pr.x, pr.f_x, pr.q)
            return u
        c = self._ekf.x[3 : self._o].copy()
        u_c = corrected_motion(u, c)
        pr = plant.predict(x3, u_c, self._plant_cfg)
        # ∂f/∂c by central differences of step c ± eps·e_i, on floats (the figures of the
        # arrays: c ± (0, …, eps, …, 0) elementwise)
        eps = 1e-6
        step = plant.transition_step(self.cfg)
        px, py, pt = float(x3[0]), float(x3[1]), float(x3[2])
        ux, uy, ut = float(u[0]), float(u[1]), float(u[2])
        d = math.hypot(ux, uy)
        cl = c.tolist()
        cols = []
        for i in range(nc):
            ch = [v + (eps if j == i else 0.0) for j, v in enumerate(cl)]
            cl_ = [v - (eps if j == i else 0.0) for j, v in enumerate(cl)]
            hi = step(px, py, pt, *_corrected(ux, uy, ut, d, ch[0], ch[1], ch[2]))
            lo = step(px, py, pt, *_corrected(ux, uy, ut, d, cl_[0], cl_[1], cl_[2]))
            cols.append((
                (hi[0] - lo[0]) / (2.0 * eps),
                (hi[1] - lo[1]) / (2.0 * eps),
                wrap_angle(hi[2] - lo[2]) / (2.0 * eps),
            ))
        a = np.eye(self._o)
        a[:3, :3] = pr.f_x
        a[:3, 3:] = np.array(cols).T
        q = np.zeros((self._o, self._o))
        q[:3, :3] = pr.q
        walk = self.cfg.odom_calibration_walk_per_m
        q[3:, 3:] = np.eye(nc) * (walk * walk * math.hypot(float(u[0]), float(u[1])))
        self._ekf.predict(np.concatenate([pr.x, c]), a, q)
        return u_c

    def _fire_offsets(self, sensors: NDArray[np.int64]) -> NDArray[np.float64]:
        """When each of ``sensors`` fired after the cycle start (s): the ring's firing offsets
        (0 for a sensor it does not have), else its group's slot."""
        fire = self._fire
        if fire is not None:
            if fire.size == 0:
                return np.zeros(sensors.shape, dtype=np.float64)
            inside = (sensors >= 0) & (sensors < fire.shape[0])
            at = np.where(inside, sensors, 0)
            return np.where(inside, fire[at], 0.0).astype(np.float64)
        return ((sensors % self.cfg.firing_groups) * self.cfg.firing_slot_s).astype(np.float64)

    def _tau(self, ln: ExtractedLine) -> float:
        tx = np.array(ln.paths, dtype=np.int64).reshape(-1, 2)[:, 0]
        return float(np.mean(self._fire_offsets(tx)))

    def measurement_shifts(self, lines: Sequence[ExtractedLine]) -> list[Pose2]:
        """Per line, the motion from the cycle start to the mean firing time of its echoes.

        The motion of the last cycle (odometry) stands in for the current velocity; lines
        without echo paths (laser) are taken at the cycle start. Zero for all lines when the
        ring is known: :meth:`deskewed` has moved them to the cycle start already.
        """
        zero = Pose2(0.0, 0.0, 0.0)
        if self._ring is not None or self._last_dt <= 0.0 or not np.any(self._last_u):
            return [zero] * len(lines)
        u = self._last_u
        out = []
        for ln in lines:
            f = self._tau(ln) / self._last_dt if ln.paths else 0.0
            out.append(Pose2(f * float(u[0]), f * float(u[1]), f * float(u[2])))
        return out

    def deskewed(self, lines: Sequence[ExtractedLine]) -> list[ExtractedLine]:
        """Lines as seen from the pose at the cycle start (needs the ring's path origins).

        Each echo is moved back by the translation until its group fired
        (:func:`~sonard.localization.motion.deskew`), the line then turned by the rotation
        until the mean firing time of its echoes. The velocity is the last odometry motion
        (set by :meth:`step`), so call this after :meth:`step` of the same cycle — the
        pipeline hands these lines to the map builder (decoupled SLAM, 5.4).
        """
        cached_in, cached_out = self._deskew_cache
        if len(cached_in) == len(lines) and all(
            a is b for a, b in zip(cached_in, lines, strict=True)
        ):
            return list(cached_out)  # the lines step() already corrected this cycle
        ring = self._ring
        if ring is None or self._last_dt <= 0.0 or not np.any(self._last_u):
            return list(lines)
        v = self._last_u[:2] / self._last_dt
        omega = float(self._last_u[2]) / self._last_dt
        # every line's echo paths looked up at once; per line its rows of them
        flat = list(chain.from_iterable(ln.paths for ln in lines))
        if not flat:
            return list(lines)
        txrx = np.array(flat, dtype=np.int64).reshape(-1, 2)
        table, fire = ring.paths.index, self._fire
        if (fire is not None and int(txrx.min()) >= 0
                and int(txrx.max()) < min(table.shape[0], fire.shape[0])):
            # every sensor on the ring and in the firing table: EchoPaths.lookup's and
            # _fire_offsets' in-range case, the tables read directly
            ids = table[txrx[:, 0], txrx[:, 1]]
            taus_all = fire[txrx[:, 0]]
        else:
            ids = ring.paths.lookup(txrx[:, 0], txrx[:, 1])
            taus_all = self._fire_offsets(txrx[:, 0])
        ok = ids >= 0
        every = bool(ok.all())
        origins_all = ring.paths.origin[ids if every else np.where(ok, ids, 0)]
        if every:  # each line with paths has its rows of origins_all and taus_all, in order
            moved = iter(deskew_all([ln for ln in lines if ln.paths], origins_all, taus_all,
                                    v, omega))
            return [next(moved) if ln.paths else ln for ln in lines]
        out = []
        end = 0
        for ln in lines:
            if not ln.paths:
                out.append(ln)
                continue
            start, end = end, end + len(ln.paths)
            if every:
                taus, origins = taus_all[start:end], origins_all[start:end]
            else:
                ok_l = ok[start:end]
                if not ok_l.any():
                    out.append(ln)
                    continue
                taus, origins = taus_all[start:end][ok_l], origins_all[start:end][ok_l]
            out.append(deskew(ln, origins, taus, v, omega * mean_of(taus)))
        return out

    def step(
        self,
        t: float,
        odom: Pose2 | None,
        lines: Sequence[ExtractedLine],
        targets: Sequence[MapTarget] | None = None,
    ) -> PoseEstimate:
        """One cycle: prediction from ``odom``, matching of ``lines``, update.

        ``targets`` defaults to the provider given at construction (none: prediction only).
        While relocalising (:meth:`relocalise`, or lost with ``relocalise_when_lost``) the
        lines go to the relocaliser instead; the estimate is ``lost`` until it succeeds.
        """
        lines = self._begin(t, odom, lines)
        if targets is None:
            targets = self._provider() if self._provider is not None else ()
        ranges, self._ranges = self._ranges, None
        if self._reloc is not None:
            return self._relocalise_step(odom, lines, targets, ranges)
        est = self._track(t, lines, targets)
        if ranges is not None and self._echo_check(ranges, not est.lost):
            est = replace(est, lost=True)
        if est.lost and self.cfg.relocalise_when_lost and targets and all(
            tg.cov is None for tg in targets
        ):
            # against a prior map only; this cycle's lines and echoes are the first evidence
            # of the relocalisation (they were seen where the robot is now)
            self.relocalise()
            kept = self.last_matches
            out = self._relocalise_step(odom, lines, targets, ranges)
            if out.lost:
                self.last_matches = kept
                return est
            return out
        return est

    def _echo_check(self, ranges: FloatArray, localised: bool) -> bool:
        """Every ``lost_echo_every`` cycles: the direct echoes against the simulation model at
        the estimated pose (7.3's f, mean over the sensors), smoothed; True (lost) when the
        smoothed agreement is below the threshold. A pose that matched walls but is in the
        wrong place (a kidnapped robot locked onto similar walls) fails here.

        The threshold is ``lost_echo_agreement``, lowered (down to ``lost_echo_floor``) to
        ``lost_echo_sigmas`` standard deviations of a test below the mean agreement this run
        showed in tests that passed while ``localised`` (not lost), each one joining it
        REF_DELAY tests later if no lost came meanwhile:
        rough walls, dropouts and crosstalk make a noisy ring agree less at the right pose (0.74
        median on the harsh office tour against 0.99 at the default noise), and a fixed
        threshold then raised lost on a pose within a centimetre. A kidnap drops the agreement
        within a few tests, faster than the reference follows, and those tests fail.
        """
        env, ring = self._environment, self._direct
        if env is None or ring is None or self.cfg.lost_echo_agreement <= 0.0:
            return False
        self._checks += 1
        if self._checks % self.cfg.lost_echo_every == 0:
            fire = self._fire_direct
            vel = self._last_u / self._last_dt if self._last_dt > 0.0 else np.zeros(3)
            a = float(np.mean(echo_agreement(ring, env, self.pose, ranges, fire, vel,
                                             self._radiation)))
            self._agreement = 0.5 * (self._agreement + a)
            lost = self._agreement < self._echo_threshold()
            # the reference learns from tests that passed by themselves (not the smoothed
            # value, which lags), and only REF_DELAY tests later, when no lost came since: the
            # first tests after a kidnap, the filter still locked onto similar walls, must not
            # drag it down before the test catches the kidnap
            if localised and lost:
                self._agree_suspect = [*self._agree_pending, a]
            if not localised or lost:
                self._agree_pending.clear()
            elif a >= self._echo_threshold():
                self._agree_pending.append(a)
                if len(self._agree_pending) > REF_DELAY:
                    self._learn_agreement(self._agree_pending.popleft())
            return lost
        return self._agreement < self._echo_threshold()

    def _learn_agreement(self, a: float) -> None:
        """One test into the reference: the mean of the first 1/REF_EMA, then an exponential
        average (and the variance about it)."""
        self._agree_ref_n += 1
        w = max(1.0 / self._agree_ref_n, REF_EMA)
        self._agree_var = (1.0 - w) * (self._agree_var + w * (a - self._agree_ref) ** 2)
        self._agree_ref = (1.0 - w) * self._agree_ref + w * a

    def _echo_threshold(self) -> float:
        top = self.cfg.lost_echo_agreement
        if self._agree_ref_n < REF_MIN:
            return top
        low = self._agree_ref - self.cfg.lost_echo_sigmas * math.sqrt(self._agree_var)
        return min(top, max(self.cfg.lost_echo_floor, low))

    def _relocalise_step(
        self,
        odom: Pose2 | None,
        lines: Sequence[ExtractedLine],
        targets: Sequence[MapTarget],
        ranges: FloatArray | None,
    ) -> PoseEstimate:
        reloc = self._reloc
        assert reloc is not None
        vel = self._last_u / self._last_dt if self._last_dt > 0.0 else None  # 0 after a jump
        found = reloc.step(odom, lines, TargetArrays.from_targets(targets), ranges, vel) if (
            targets
        ) else None
        self.last_matches = []
        if found is None:
            return PoseEstimate(self.pose, self.cov, lost=True)
        suspect, self._agree_suspect = self._agree_suspect, []
        # self.pose: the lost pose, dead-reckoned since
        if suspect and not distinct(found.pose, self.pose, self.cfg):
            # the lines and echoes found the pose the filter had: the lost was false, and the
            # tests that raised it were taken at the right pose — they belong in the reference
            # (without them it learns only the tests that passed, and a body and room that
            # agree less than lost_echo_agreement from the start never learn at all)
            for a in suspect:
                self._learn_agreement(a)
        self.reset(found.pose, found.cov)
        self.last_relocalised = found
        return PoseEstimate(self.pose, self.cov, lost=False)

    def _track(
        self, t: float, lines: Sequence[ExtractedLine], targets: Sequence[MapTarget]
    ) -> PoseEstimate:
        """Matching against ``targets`` and the update (5.3)."""
        matches: list[Match] = []
        nis = 0.0
        if lines and targets:
            ta = TargetArrays.from_targets(targets)
            shifts = self.measurement_shifts(lines)
            pose, cov = self.pose, self.cov
            pred = predict_targets(ta, pose)  # for the corner rule and the matching alike
            refused = self._corner_refused(lines, targets, ta, pose, pred)
            matches = match_lines(lines, ta, pose, cov, self.cfg, shifts, refused, pred)
            # the joint test's stacked matches and innovation go on to the update
            matches, st = jointly_compatible_stacked(matches, cov, self.cfg)
            if self._jumped and matches:
                # after a jump the gates were as wide as the jump's uncertainty: update with
                # what matched, then gate the remaining lines again at the corrected pose
                nis = self._update(matches, st)
                rest = [i for i in range(len(lines)) if i not in {m.line_index for m in matches}]
                taken = {m.target_index for m in matches}
                rest_lines = [lines[i] for i in rest]
                pose, cov = self.pose, self.cov
                pred = predict_targets(ta, pose)
                more = match_lines(rest_lines, ta, pose, cov, self.cfg,
                                   [shifts[i] for i in rest],
                                   self._corner_refused(rest_lines, targets, ta, pose, pred),
                                   pred)
                more, st_more = jointly_compatible_stacked(
                    [replace(m, line_index=rest[m.line_index]) for m in more
                     if m.target_index not in taken],
                    cov, self.cfg,
                )
                if more:
                    nis += self._update(more, st_more)
                return self._conclude(t, matches + more, True, lines, nis=nis, updated=True)
            return self._conclude(t, matches, True, lines, stacked=st)
        return self._conclude(t, matches, bool(targets), lines)

    def _corner_refused(
        self,
        lines: Sequence[ExtractedLine],
        targets: Sequence[MapTarget],
        ta: TargetArrays,
        pose: Pose2,
        pred: Predicted,
    ) -> NDArray[np.bool_] | None:
        """The (line, target) pairs a concave corner of the prior map refuses at ``pose``
        (:func:`~sonard.localization.matching.corner_refused`; ``pred``: the targets predicted
        there): with a prior map (its environment and the targets' ids, the map's segment
        indices) and the ring only."""
        env, ring = self._environment, self._ring
        if env is None or ring is None or env.corner_count == 0 or not lines:
            return None
        if not ta.stationary:  # some target has a covariance: not a prior map
            return None
        return corner_refused(lines, [tg.id for tg in targets], pred.z[:, 1], env, ring, pose)

    def _begin(
        self, t: float, odom: Pose2 | None, lines: Sequence[ExtractedLine]
    ) -> list[ExtractedLine]:
        """Prediction to ``t``; returns ``lines`` moved to the cycle start (:meth:`deskewed`)."""
        self._predict(t, odom)
        self._deskew_cache = ((), [])
        given = tuple(lines)
        out = self.deskewed(given)
        self._deskew_cache = (given, list(out))
        self._last_t = t
        return out

    def _update(self, matches: Sequence[Match], st: Stacked | None = None) -> float:
        """One stacked update with ``matches`` (5.47–5.49; ``st``: them stacked already, with
        their innovation); returns its NIS."""
        if st is None:
            z, zp, h, r = stack(matches)
            nu = None
        else:
            z, zp, h, r, nu = st.z, st.z_pred, st.h, st.r, st.nu
        n = self._ekf.x.shape[0]
        if h.shape[1] < n:  # pose-only Jacobians: the other states are not measured
            full = np.zeros((h.shape[0], n))
            full[:, : h.shape[1]] = h
            h = full
        return self._ekf.update(z, zp, h, r, residual, nu).nis

    def _drift_within_bounds(self) -> bool:
        """Whether the pose σ grown since the last match (or reset) is within
        ``lost_held_position_sigma_m`` and ``lost_held_heading_sigma_rad``."""
        d = np.diag(self._ekf.p[:3, :3] - self._p_matched)
        pos = math.sqrt(max(float(d[0] + d[1]), 0.0))
        head = math.sqrt(max(float(d[2]), 0.0))
        return (pos <= self.cfg.lost_held_position_sigma_m
                and head <= self.cfg.lost_held_heading_sigma_rad)

    def _unexplained(self, lines: Sequence[ExtractedLine]) -> bool:
        """Whether some line is neither a pseudo line nor, with a prior map, the phantom of
        one of its concave corners at the pose (:func:`corner_lines`): facing a corner the
        ring sees a short line across the bearing to it (7.2) that matches no wall — a
        wheelchair turning in a room's corner saw nothing else for 5 s and was lost at a
        pose 2 cm off."""
        real = [ln for ln in lines if not ln.pseudo]
        if not real or self._environment is None or self._environment.corner_count == 0:
            return bool(real)
        z = np.array([[ln.line.rho, ln.line.theta] for ln in real])
        p = np.array([[self.pose.x, self.pose.y, self.pose.theta]])
        corner = corner_lines(p, z, self._environment, self.cfg.reloc_rho_tol_m,
                              self.cfg.reloc_angle_tol_rad)
        return not bool(corner.all())

    def _conclude(
        self,
        t: float,
        matches: list[Match],
        any_targets: bool,
        lines: Sequence[ExtractedLine],
        *,
        nis: float = 0.0,
        updated: bool = False,
        stacked: Stacked | None = None,
    ) -> PoseEstimate:
        """The update with ``matches`` (5.47–5.49, unless ``updated`` already with the NIS
        ``nis``; ``stacked``: the matches stacked by the joint test) and the lost test."""
        if matches:
            if not updated:
                nis = self._update(matches, stacked)
            a = self.cfg.nis_smoothing
            self._nis_ema = (1.0 - a) * self._nis_ema + a * nis / (2 * len(matches))
            self._starve_since = None
            self._unheld = False
            self._p_matched = self._ekf.p[:3, :3].copy()
        elif any_targets and self._unexplained(lines):
            # lines and targets but no match; cycles without either neither count nor reset
            # (an empty SLAM map or a featureless stretch is dead reckoning, not lost)
            if self._held and not self._unheld and self._drift_within_bounds():
                # the motion was measured against the last scans, not dead reckoned: the
                # pose is as good as its covariance says; the clock pauses
                if self._starve_since is not None:
                    self._starve_since += self._last_dt
            else:
                # dead reckoning (or the σ grew beyond the bounds): the clock runs, and keeps
                # running until a match — an alignment after a refused one may be to a scan
                # of the place the robot was carried to, not to where the map is
                self._unheld = True
                if self._starve_since is None:
                    self._starve_since = t
        self.last_matches = matches

        since = self._starve_since
        starved = since is not None and t - since >= self.cfg.lost_after_s
        lost = starved or self._nis_ema > self.cfg.lost_nis_per_dof
        return PoseEstimate(self.pose, self.cov, lost=lost, matched=len(matches), nis=nis)
