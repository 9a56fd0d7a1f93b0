"""The fault assessment's compiled kernels (sonard/faults/_faultsc.c) give the numpy code's
results bit for bit, and the assessment runs the same without them (the numpy fallback).

The kernels only compute (no libm call other than hypot, which numpy's float64 hypot is,
and sqrt, correctly rounded in both), so every value must be the same double: the tests
compare with ``array_equal``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.config.sensors import MountConfig, SensorsConfig
from sonard.faults import confidence, evidence, kernels, model
from sonard.faults.assessor import FaultAssessor
from sonard.faults.confidence import ArcElements
from sonard.faults.rows import AssessmentRows
from sonard.geometry.ring import SensorRing
from sonard.pipeline import CycleProcessor
from sonard.sim.environment import Environment
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator


@pytest.fixture(scope="module")
def cfg() -> SonardConfig:
    return load_config(None)


def _rings(cfg: SonardConfig) -> list[SensorRing]:
    """The configured 24-ring and an 18-sensor body with explicit mounts, closed and open."""
    mounts = [
        MountConfig(
            x_m=0.5 * math.cos(math.radians(20 * k)), y_m=0.3 * math.sin(math.radians(20 * k)),
            heading_deg=20.0 * k,
        )
        for k in range(18)
    ]
    body = [
        SensorsConfig(mount=mounts, neighbors=2, cone_deg=60.0, closed=c).ring()
        for c in (True, False)
    ]
    return [cfg.sensors.ring(), *body]


def test_compiled_kernels_are_built() -> None:
    """setup.py builds the kernels (a compiler is present here and in CI)."""
    assert kernels.compiled()


@pytest.mark.parametrize("name", ["office", "rectangle", "corridor"])
def test_nearby_equals_numpy_and_is_kept(name: str) -> None:
    env = Environment.from_map(load_scenario(name).map)
    rng = np.random.default_rng(len(name))
    pts = np.concatenate([env.p1, env.p2])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    partial = 0
    for xy in rng.uniform(lo, hi, size=(40, 2)):
        for radius in (0.5, 3.0, 6.5, 1e3):
            got = kernels.nearby(env, xy, radius)
            want = model.nearby(env, xy, radius)
            assert got.segment_count == want.segment_count
            assert got.corner_count == want.corner_count
            for f in ("p1", "p2", "laser_visible", "sonar_visible", "reflectivity", "corners",
                      "corner_bisector", "corner_half_opening", "corner_segments",
                      "corner_reflectivity"):
                np.testing.assert_array_equal(getattr(got, f), getattr(want, f), err_msg=f)
            # the same elements within reach: the same local model object (kept tables)
            again = kernels.nearby(env, xy + 1e-9, radius)
            same = np.array_equal(
                kernels.point_segment_distance(xy + 1e-9, env.p1, env.p2) <= radius,
                model._point_segment_distance(xy, env.p1, env.p2) <= radius,
            )
            if same and env.corner_count == 0:
                assert again is got
            partial += 0 < got.segment_count < env.segment_count
            np.testing.assert_array_equal(
                kernels.point_segment_distance(xy, env.p1, env.p2),
                model._point_segment_distance(xy, env.p1, env.p2),
            )
    assert partial > 20  # the cases cut the model, not only take all or nothing


def test_nearby_of_the_same_place_is_the_same_object() -> None:
    env = Environment.from_map(load_scenario("office").map)
    xy = env.p1[0] + 0.2
    a = kernels.nearby(env, xy, 1.0)
    assert 0 < a.segment_count < env.segment_count
    assert kernels.nearby(env, xy.copy(), 1.0) is a
    assert kernels.nearby(env, xy, 1e3) is env  # everything within reach: the model itself
    other = Environment.from_map(load_scenario("office").map)  # equal, but another model
    assert kernels.nearby(other, xy, 1.0) is not a


def test_point_segment_distance_degenerate_segments() -> None:
    p1 = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, -1.0], [0.5, 0.5]])
    p2 = np.array([[0.0, 0.0], [3.0, 1.0], [2.0, 4.0], [0.5, 0.5 + 1e-170]])
    for pt in (np.zeros(2), np.array([2.0, 1.0]), np.array([-3.0, 7.5])):
        np.testing.assert_array_equal(
            kernels.point_segment_distance(pt, p1, p2), model._point_segment_distance(pt, p1, p2)
        )


def test_delta_rho_equals_numpy(cfg: SonardConfig) -> None:
    rng = np.random.default_rng(11)
    for ring in _rings(cfg):
        rows = AssessmentRows.from_ring(ring)
        for points in (1, 2, cfg.faults.arc_points):
            arcs = ArcElements.build(rows, ring, points)
            for trial in range(30):
                dist = rng.uniform(0.0, ring.range_max, rows.pair_count)
                dist[rng.random(rows.pair_count) < 0.3] = 0.0  # error / unheard pairs
                if trial % 3 == 0:  # readings that agree: the closest pairs decide
                    dist = np.full(rows.pair_count, rng.uniform(0.3, 3.0))
                for sigma in (cfg.faults.sigma_rho_m, 0.2):
                    np.testing.assert_array_equal(
                        kernels.delta_rho(arcs, dist, sigma), arcs.delta_rho(dist, sigma)
                    )


def test_delta_rho_without_the_early_stop(cfg: SonardConfig) -> None:
    """Candidates not in ascending θ (another ordering than ArcElements.build's): the full
    scan gives the reference too, first least pair and a NaN reading included."""
    ring = cfg.sensors.ring()
    rows = AssessmentRows.from_ring(ring)
    arcs = ArcElements.build(rows, ring, cfg.faults.arc_points)
    rng = np.random.default_rng(5)
    perm = rng.permuted(np.tile(np.arange(arcs.dc.shape[1]), (arcs.dc.shape[0], 1)), axis=1)
    shuffled = ArcElements(
        arcs.u_test, arcs.u_ref, arcs.row_u, arcs.row_flip,
        np.ascontiguousarray(np.take_along_axis(arcs.dc, perm, axis=1)),
        np.ascontiguousarray(np.take_along_axis(arcs.theta_term, perm, axis=1)),
        arcs.rows_owner, arcs.rows_test, arcs.rows_ref,
    )
    assert not kernels._arc_tables(shuffled)[1]
    assert kernels._arc_tables(arcs)[1]
    dist = rng.uniform(0.0, 3.0, rows.pair_count)
    dist[3] = np.nan
    for a in (arcs, shuffled):
        np.testing.assert_array_equal(
            kernels.delta_rho(a, dist, 0.02), a.delta_rho(dist, 0.02)
        )


def test_matched_equals_numpy() -> None:
    rng = np.random.default_rng(2)
    for q, e, f in ((0, 4, 8), (7, 4, 4), (50, 4, 8), (9, 1, 3)):
        x = np.round(rng.uniform(0.0, 5.0, (q, e)), 2)
        y = np.round(rng.uniform(0.0, 5.0, (q, f)), 2)
        x[rng.random(x.shape) < 0.3] = np.nan
        y[rng.random(y.shape) < 0.3] = np.nan
        if q:
            y[:, 0] = x[:, 0] + 0.01  # exactly at the tolerance, a float's width either side
        for tol in (0.0, 0.01, 0.1):
            np.testing.assert_array_equal(
                kernels.matched(x, y, tol), evidence._matched(x, y, tol)
            )


def test_supporters_of_a_line() -> None:
    paths: Any = ((3, 3), (3, 4), (4, 3), (23, 0), (np.int64(5), np.int64(4)), (-1, 2), (24, 1))
    want = sorted({int(a) for pth in paths for a in pth if 0 <= int(a) < 24})
    assert kernels.supporters(paths, 24) == want == [0, 1, 2, 3, 4, 5, 23]
    assert kernels.supporters((), 24) == []
    assert kernels.supporters([[2**70, 1]], 24) == [1]
    with pytest.raises(ValueError, match="invalid literal"):  # as int("a")
        kernels.supporters([(1, "a")], 24)


def test_rows_of_other_sensors() -> None:
    rng = np.random.default_rng(8)
    n = 24
    others = rng.integers(-1, n, (300, 4)).astype(np.int64)
    others[:10] = -1  # rows without any other sensor
    flags = rng.random(n) < 0.2
    values = np.where(rng.random(n) < 0.5, rng.random(n), 0.0)
    values[[2, 7]] = 1.0
    valid = others >= 0
    oth = np.where(valid, others, 0)
    np.testing.assert_array_equal(
        kernels.none_of(flags, others), ~(flags[oth] & valid).any(axis=1)
    )
    np.testing.assert_array_equal(
        kernels.max_of(values, others, 0.0), np.where(valid, values[oth], 0.0).max(axis=1)
    )
    values[5] = np.nan
    np.testing.assert_array_equal(
        kernels.max_of(values, others, -1.0), np.where(valid, values[oth], -1.0).max(axis=1)
    )
    with pytest.raises(IndexError):
        kernels.none_of(flags, np.full((2, 4), n, dtype=np.int64))


def test_any_by_equals_numpy() -> None:
    rng = np.random.default_rng(4)
    for m, n in ((0, 5), (40, 24), (840, 24), (30, 60)):
        index = rng.integers(0, n, m).astype(np.int64)
        value = rng.random(m) < 0.2
        np.testing.assert_array_equal(
            kernels.any_by(index, value, n), evidence._any_by(index, value, n)
        )
    with pytest.raises(ValueError, match="out of range"):
        kernels.any_by(np.array([0, 5]), np.array([True, True]), 5)


def test_lengths_of_a_cycle_equal_numpy(cfg: SonardConfig) -> None:
    """Every reception of a simulated cycle, plus receptions that are no ring path (a sensor
    outside the ring, a pair beyond the neighbours) and a path received twice."""
    ring = cfg.sensors.ring()
    scen = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, scen, faults=FaultSet.parse(["3:hallucinating"]), seed=2, path="drive")
    for k in range(6):
        cyc = sim.cycle(k).cycle
        tx = np.concatenate([cyc.tx, [0, 30, -1, 0, cyc.tx[0]]]).astype(np.int64)
        rx = np.concatenate([cyc.rx, [12, 1, 2, 0, cyc.rx[0]]]).astype(np.int64)
        tof = np.concatenate([cyc.tof_us, np.full((5, cyc.tof_us.shape[1]), 900.0 + k)])
        cyc = replace(cyc, tx=tx, rx=rx, tof_us=tof)
        got, got_l = kernels.path_lengths(cyc, ring)
        want, want_l = confidence.path_lengths(cyc, ring)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got_l, want_l)
        np.testing.assert_array_equal(
            kernels.all_lengths(tx, rx, tof, ring), evidence.all_lengths(tx, rx, tof, ring)
        )


def test_quiet_sensors_kept_for_the_same_readings(cfg: SonardConfig) -> None:
    ring = cfg.sensors.ring()
    rows = AssessmentRows.from_ring(ring)
    scen = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, scen, faults=FaultSet.parse(["7:dead"]), seed=2, path="drive")
    for k in range(3):
        length, listened = confidence.path_lengths(sim.cycle(k).cycle, ring)
        real = confidence.pair_readings(rows, ring, length, listened, cfg.faults.consistency_m)
        q = kernels.quiet_sensors(rows, real, ring.range_max)
        np.testing.assert_array_equal(q, evidence.quiet_sensors(rows, real, ring.range_max))
        assert q[7]
        assert kernels.quiet_sensors(rows, real, ring.range_max) is q
        assert not q.flags.writeable
        np.testing.assert_array_equal(
            kernels.quiet_sensors(rows, real, 1.0), evidence.quiet_sensors(rows, real, 1.0)
        )


def test_body_radius(cfg: SonardConfig) -> None:
    for ring in _rings(cfg):
        assert kernels.body_radius(ring) == float(np.max(np.hypot(*ring.positions.T)))


def _assessments(cfg: SonardConfig, prior: bool, spec: str, cycles: int) -> list[Any]:
    """Every cycle's confidence record, events and internal figures of the chain with a
    fault from cycle 4 on."""
    scen = load_scenario(cfg.sim.scenario)
    healthy = Simulator(cfg, scen, faults=FaultSet(), seed=3, path="drive")
    faulty = Simulator(cfg, scen, faults=FaultSet.parse([spec]), seed=3, path="drive")
    proc = CycleProcessor(cfg, scen.map if prior else None)
    out: list[Any] = []
    assessor: FaultAssessor = proc.assessor
    for k in range(cycles):
        sc = faulty.cycle(k) if k >= 4 else healthy.cycle(k)
        res = proc.process(sc.cycle, now=float(k))
        last = assessor.last
        assert last is not None
        out.append((res.confidence, [repr(e) for e in res.events], last.cn, last.cs, last.nb_x,
                    [(ln.p1, ln.p2) for ln in res.lines]))
    return out


@pytest.mark.parametrize(("prior", "spec"), [(True, "5:dead"), (False, "9:covered")])
def test_assessment_without_the_kernels_is_the_same(
    cfg: SonardConfig, prior: bool, spec: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The numpy fallback (no compiler at install time) runs and gives the same records,
    events and figures, cycle for cycle, with a prior map and in SLAM."""
    compiled = _assessments(cfg, prior, spec, 14)
    with monkeypatch.context() as m:
        m.setattr(kernels, "_faultsc", None)
        assert not kernels.compiled()
        reference = _assessments(cfg, prior, spec, 14)
    assert any(r[0]["faulty"] for r in compiled)  # the fault was found
    for a, b in zip(compiled, reference, strict=True):
        assert a[0] == b[0]
        assert a[1] == b[1]
        for x, y in zip(a[2:5], b[2:5], strict=True):
            np.testing.assert_array_equal(x, y)
        assert a[5] == b[5]


def _recorded_verdict_inputs(cfg: SonardConfig, prior: bool, spec: str) -> list[Any]:
    """The arguments of every kernels.verdicts call of a short faulty drive."""
    calls: list[Any] = []
    real = kernels.verdicts

    def record(*args: Any, **kw: Any) -> Any:
        calls.append((args, kw))
        return real(*args, **kw)

    scen = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, scen, faults=FaultSet.parse([spec]), seed=5, path="drive")
    proc = CycleProcessor(cfg, scen.map if prior else None)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(kernels, "verdicts", record)
        for k in range(12):
            proc.process(sim.cycle(k).cycle, now=float(k))
    return calls


@pytest.mark.parametrize(("prior", "spec"), [(True, "5:dead"), (False, "9:covered")])
def test_verdicts_equal_numpy_on_recorded_rows(cfg: SonardConfig, prior: bool, spec: str) -> None:
    """The compiled verdict passes give the numpy reference's counts on the rows of a drive,
    also with sensors declared (masking) and every flag flipped."""
    calls = _recorded_verdict_inputs(cfg, prior, spec)
    assert calls
    rng = np.random.default_rng(11)
    for args, kw in calls:
        variants = [(args, kw)]
        declared = np.asarray(rng.random(args[0]) < 0.15)
        variants.append(((*args[:6], declared, *args[7:]), kw))
        for flag in ("confirmed", "model_evidence", "slam_quiet"):
            variants.append((args, {**kw, flag: not kw[flag]}))
        for a, k in variants:
            got = kernels.verdicts(*a, **k)
            want = evidence._verdicts_numpy(*a, **k)
            for x, y in zip(got, want, strict=True):
                np.testing.assert_array_equal(x, y)
                assert x.dtype == y.dtype


def test_verdicts_equal_numpy_on_random_rows() -> None:
    """Random rows: every source, category and flag, suspects explained away."""
    rng = np.random.default_rng(12)
    for n, nop, rn in ((24, 120, 90), (8, 30, 0), (5, 12, 12)):
        nr = 2 * nop + rn + 7
        op = np.concatenate([np.arange(nop), np.arange(nop), rng.integers(0, nop, 7 + rn)])
        src = np.concatenate([np.zeros(nop, np.int64), np.ones(nop, np.int64),
                              rng.choice([3, 4], 7), np.full(rn, 2)]).astype(np.int64)
        cats = rng.integers(-1, 6, nr).astype(np.int64)
        others = rng.integers(-1, n, (nr, 4)).astype(np.int64)
        owner_op = rng.integers(0, n, nop).astype(np.int64)
        b = [np.asarray(rng.random(size) < p) for size, p in (
            (n, 0.1), (rn, 0.5), (rn, 0.3), (nop, 0.3), (nop, 0.3), (nop, 0.3), (nop, 0.2),
            (nop, 0.2))]
        for flags in range(16):
            kw = {"has_sim": bool(flags & 1), "confirmed": bool(flags & 2),
                  "model_evidence": bool(flags & 4), "slam_quiet": bool(flags & 8)}
            args = (n, nop, op, src, cats, others, *b[:3], owner_op, *b[3:])
            got = kernels.verdicts(*args, **kw)
            want = evidence._verdicts_numpy(*args, **kw)
            for x, y in zip(got, want, strict=True):
                np.testing.assert_array_equal(x, y)
    bad = np.full(3, 9, dtype=np.int64)
    z = np.zeros(3, np.bool_)
    with pytest.raises(ValueError, match="out of range"):
        kernels.verdicts(4, 3, bad, np.zeros(3, np.int64), np.zeros(3, np.int64),
                         np.full((3, 1), -1, np.int64), np.zeros(4, np.bool_), z[:0], z[:0],
                         np.zeros(3, np.int64), z, z, z, z, z, has_sim=False,
                         confirmed=False, model_evidence=True, slam_quiet=False)


_TRACKER_STATE = (
    "s", "r", "h", "m", "declared", "window", "k", "ep_cats", "ep_cycles", "ep_assessed",
    "ep_dead_like", "ep_direct", "ep_ratios", "ep_n_direct", "ep_n_ratios", "by_window",
    "by_cover", "cov_run", "cov_d", "by_recip", "by_scale", "h_llr", "m_llr", "off_hist",
    "off_any",
)


def _random_evidence(rng: np.random.Generator, n: int, k: int) -> evidence.CycleEvidence:
    """A cycle's evidence with every tracker branch likely: strong and good verdicts, weak
    cycles, covered runs held and started, reciprocity and time-base evidence, and phases
    (sensor-wise) of faulty and healthy cycles so that sensors are declared and come back."""
    phase = ((np.arange(n) * 7 + k) // 9) % 3  # 0 healthy, 1 faulty, 2 flickering
    informative = rng.integers(0, 8, n)
    need = rng.integers(1, 4, n)
    bad = np.minimum(informative, rng.integers(0, 5, n) * (phase > 0))
    llr = np.where(phase == 1, rng.uniform(-1, 6, n), rng.uniform(-6, 2, n))
    llr = np.where(phase == 2, np.where(rng.random(n) < 0.5, 6.0, -6.0), llr)
    llr[rng.random(n) < 0.05] = 0.0
    # always healthy but for sensor 5's time base (below): episodes never restart (their
    # readings are trimmed)
    well = np.r_[5, n - 4:n]
    llr[well] = -3.0
    informative[well] = need[well] + 1
    bad[well] = 0
    direct = np.where(rng.random(n) < 0.6, 0.2 + 0.01 * rng.random(n), np.nan)
    ratios = np.where(rng.random(n) < 0.3, rng.uniform(0.8, 1.4, n), np.nan)
    covered = (phase == 1) & (rng.random(n) < 0.6)
    ratio = np.full((n, n), np.nan)
    if k % 4 == 0:
        i, j = rng.integers(0, n, 6), rng.integers(0, n, 6)
        ratio[i, j] = rng.uniform(0.7, 1.4, 6)
    if (k // 30) % 2:  # sensor 5's time base off against three partners (miscalibrated)
        ratio[5, [4, 6, 7]] = 1.3
        ratio[[4, 6, 7], 5] = 1.0 / 1.3
    return evidence.CycleEvidence(
        informative, bad, llr, rng.integers(0, 4, (n, evidence.NCAT)), rng.random(n) < 0.5,
        rng.random(n) < 0.7, direct, ratios, need, covered,
        covered_hold=rng.random(n) < 0.2, covered_start=rng.random(n) < 0.2,
        recip_pairs=rng.integers(0, 5, n), recip_extra=rng.integers(0, 3, n) * (phase == 1),
        scale_pairs=rng.integers(0, 5, n), scale_ratio=ratio,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tracker_equals_numpy(cfg: SonardConfig, seed: int,
                              monkeypatch: pytest.MonkeyPatch) -> None:
    """``_faultsc.tracker`` folds every cycle in as ``SensorTracker._update_numpy`` does:
    the same declared and reintegrated sensors and the same state, double for double, over
    400 random cycles (declarations of every route, reintegrations, episodes trimmed)."""
    from sonard.faults.diagnosis import SensorTracker

    n = 24
    fc = cfg.faults
    compiled, ref = SensorTracker(n, fc), SensorTracker(n, fc)
    rng = np.random.default_rng(seed)
    declared = reintegrated = 0
    for k in range(400):
        ev = _random_evidence(rng, n, k)
        got = compiled.update(ev)
        with monkeypatch.context() as m:
            m.setattr(kernels, "_faultsc", None)
            want = ref.update(ev)
        assert got == want, k
        declared += len(want[0])
        reintegrated += len(want[1])
        for name in _TRACKER_STATE:
            a, b = np.asarray(getattr(compiled, name)), np.asarray(getattr(ref, name))
            assert a.dtype == b.dtype, (k, name)
            assert np.array_equal(a, b, equal_nan=True), (k, name)
        if k % 50 == 7:
            compiled.force(k % n)
            ref.force(k % n)
        for i in range(n):
            if compiled.declared[i]:
                assert compiled.diagnose(i) == ref.diagnose(i)
    assert compiled.scale_seen == ref.scale_seen
    assert declared > 20
    assert reintegrated > 10


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_sensor_llr_and_ratios_equal_numpy(seed: int) -> None:
    """``_faultsc.sensor_llr`` and ``_faultsc.ratios`` give the numpy references' values
    double for double on random rows (silent cross pairs, caps, needs; ratios with ties,
    masked partners, sensors without any, a zero length)."""
    rng = np.random.default_rng(seed)
    n, nop = 24, 168
    owner = rng.integers(0, n, nop)
    args = (
        rng.integers(0, 3, nop), rng.random(nop) < 0.7, rng.integers(0, 4, nop),
        rng.random(nop) < 0.9, rng.random(n) < 0.3, owner, rng.integers(0, n, nop),
        rng.random(n) < 0.6, rng.integers(3, 9, n), rng.integers(0, 4, n),
        rng.integers(0, 12, n),
    )
    for cap, min_rows in ((2.0, 3), (1.5, 1), (3.0, 0)):
        scal = (math.log(0.5 / 0.02), math.log(0.5 / 0.1), math.log(0.5 / 0.9), cap, min_rows)
        got = kernels.sensor_llr(n, *args, *scal)
        want = evidence._sensor_llr_numpy(n, *args, *scal)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype
            assert np.array_equal(g, w)
    q, nx = 100, 150
    la = np.where(rng.random(q) < 0.7, rng.uniform(0.5, 3.0, q), np.nan)
    lb = np.where(rng.random(q) < 0.7, la * rng.choice([1.0, 1.1, 0.9, 1.3], q), np.nan)
    la[3], lb[3] = 1.0, 0.0
    xr = (la, lb, rng.integers(0, q, nx), rng.integers(0, n - 2, nx), rng.random(nx) < 0.5,
          rng.integers(0, n, nx))
    for declared in (np.zeros(n, np.bool_), rng.random(n) < 0.3):
        got_r = kernels.ratios(n, *xr, declared)
        want_r = evidence._ratios_numpy(n, *xr, declared)
        assert np.array_equal(got_r, want_r, equal_nan=True)
        assert np.isnan(got_r[n - 2:]).all()


@pytest.mark.parametrize("seed", [0, 1])
def test_pair_readings_equal_numpy(cfg: SonardConfig, seed: int) -> None:
    """``_faultsc.pair_readings`` gives confidence.pair_readings' distances, status and
    lengths double for double: consistent and inconsistent directions, one direction
    listened or heard only, paths shorter than the separation (the error code), beyond d_max."""
    rng = np.random.default_rng(seed)
    for ring in _rings(cfg):
        rows = AssessmentRows.from_ring(ring)
        p = ring.paths.count
        length = np.where(rng.random(p) < 0.6, rng.uniform(0.0, 2.5 * ring.range_max, p), np.nan)
        length[rng.random(p) < 0.2] = 0.01  # shorter than the separation
        # the reverse directions near, at, or far from the forward ones
        rev = ring.paths.lookup(ring.paths.rx, ring.paths.tx)
        near = (rng.random(p) < 0.5) & (rev >= 0)
        length[rev[near]] = length[near] + rng.choice([0.0, 0.01, 0.3], int(near.sum()))
        listened = rng.random(p) < 0.85
        got = kernels.pair_readings(rows, ring, length, listened, 0.05)
        want = confidence.pair_readings(rows, ring, length, listened, 0.05)
        for name in ("distance", "status", "length_ab", "length_ba"):
            g, w = getattr(got, name), getattr(want, name)
            assert g.dtype == w.dtype, name
            assert np.array_equal(g, w, equal_nan=True), name
        assert set(np.unique(want.status).tolist()) == {0, 1, 2, 3}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_step1_equal_numpy(seed: int) -> None:
    """``_faultsc.step1`` sorts the step-1 rows as evidence._step1_numpy does (ok, late,
    early, missing with a sure or an unsure narrowed cone, extra with a complete model or
    none with an incomplete one), with the pessimistic model given or not."""
    rng = np.random.default_rng(seed)
    p, nop, dmax = 60, 168, 3.0
    sp = rng.integers(0, p, nop)
    status = rng.integers(0, 4, p)
    heard = (status == 0) & (rng.random(p) < 0.9)
    dist = np.where(status == 0, rng.uniform(0.1, dmax, p), np.nan)
    sim = np.where(rng.random(p) < 0.6, dist + rng.choice([0.0, 0.05, 0.3, -0.3], p), dmax)
    sim = np.where(np.isfinite(sim), sim, rng.uniform(0.2, dmax, p))
    sure = np.where(rng.random(p) < 0.7, sim, sim + 0.5)
    kinds = set()
    for s_ in (None, sure):
        for complete, reach in ((True, 1.6), (False, 1.2)):
            args = (sp, heard, status, dist, sim, s_, dmax - 0.02, 0.12, reach, complete)
            got, want = kernels.step1(*args), evidence._step1_numpy(*args)
            for g, w in zip(got, want, strict=True):
                assert g.dtype == w.dtype
                assert np.array_equal(g, w)
            kinds |= set(want[0].tolist())
    assert kinds == {-1, 0, 1, 2, 3, 4}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_step2_equal_numpy(seed: int) -> None:
    """``_faultsc.step2`` gives evidence._step2_numpy's model agreement (and updates the
    agreement memory the same way over cycles), confirmation and step-2 rows, with a model
    and without one, complete or not."""
    rng = np.random.default_rng(seed)
    p, rn, dmax = 60, 120, 3.0
    t, r = rng.integers(0, p, rn), rng.integers(0, p, rn)
    ages = [np.full(p, 1 << 30, dtype=np.int64) for _ in range(2)]
    agreed = [np.full(p, np.nan) for _ in range(2)]
    seen_confirmed = set()
    for k in range(40):
        status = rng.integers(0, 4, p)
        heard = (status == 0) & (rng.random(p) < 0.9)
        dist = np.where(status == 0, rng.uniform(0.1, dmax, p), dmax)
        sim = None if k % 7 == 3 else np.where(
            rng.random(p) < 0.7 - 0.02 * k, dist + rng.choice([0.0, 0.05, 0.3], p), dmax)
        nb_x = np.where(rng.random(rn) < 0.8, rng.normal(0.0, 0.15, rn), np.nan)
        avail = rng.random(rn) < 0.9
        complete = k % 2 == 0
        args = (heard, status, dist, sim, dmax - 0.02, 0.12, 3, complete)
        got = kernels.step2(*args, ages[0], agreed[0], t, r, nb_x, avail)
        want = evidence._step2_numpy(*args, ages[1], agreed[1], t, r, nb_x, avail)
        assert got[1] == want[1]
        seen_confirmed.add(want[1])
        for i in (0, 2, 3, 4):
            assert got[i].dtype == want[i].dtype
            assert np.array_equal(got[i], want[i])
        assert np.array_equal(ages[0], ages[1])
        assert np.array_equal(agreed[0], agreed[1], equal_nan=True)
    assert seen_confirmed == {True, False}


def _cross_lengths(rng: np.random.Generator, rows: AssessmentRows, p: int, e: int
                   ) -> np.ndarray:
    """Random (P, E) echo lengths, ascending with NaN after the last, where the two
    directions of a cross pair often hold the same echoes (within a few mm), one direction
    an extra or a lost one, a scaled one, or a full list."""
    x = np.sort(rng.uniform(0.3, 6.0, (p, e)), axis=1)
    x[rng.random((p, e)) < 0.35] = np.nan
    x = np.sort(x, axis=1)
    _, ab, ba, _, _, _ = evidence._cross_pairs(rows)
    same = rng.random(ab.shape[0]) < 0.6
    x[ba[same]] = x[ab[same]] + rng.choice([0.0, 0.004, 0.03, 0.2], (int(same.sum()), 1))
    scaled = rng.random(ab.shape[0]) < 0.1
    x[ba[scaled]] = x[ab[scaled]] * rng.choice([0.7, 1.3, 1.02], (int(scaled.sum()), 1))
    x[rng.integers(0, p, 5), 0] = 0.0
    return np.asarray(x, np.float64)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reciprocity_and_time_base_passes_equal_numpy(cfg: SonardConfig, seed: int) -> None:
    """``_faultsc.recip`` and ``_faultsc.time_base`` give the numpy references' flags,
    counts and ratios exactly: echoes matched within the tolerance and the persistence,
    lists cut at MAX_ECHOES, a previous cycle or none, declared partners, unlistened paths,
    first echoes lost (the second matches), zero lengths; on every ring of the tests."""
    rng = np.random.default_rng(seed)
    for ring in _rings(cfg):
        rows = AssessmentRows.from_ring(ring)
        p = ring.paths.count
        for e in (4, 2, 1):
            for k in range(6):
                x = _cross_lengths(rng, rows, p, e)
                prev = None if k % 3 == 0 else np.where(
                    rng.random((p, e)) < 0.5, x + rng.choice([0.0, 0.01, 0.5], (p, e)), np.nan)
                listened = rng.random(p) < 0.9
                declared = rng.random(rows.count) < (0.0 if k < 2 else 0.2)
                got = kernels.recip(rows, x, listened, prev, declared, 0.03, 0.05)
                want = evidence._recip_numpy(rows, x, listened, prev, declared, 0.03, 0.05)
                for g, w in zip(got, want, strict=True):
                    assert g.dtype == w.dtype
                    assert g.shape == w.shape
                    assert np.array_equal(g, w)
                if e >= 2:
                    gt = kernels.time_base(rows, x, declared, 0.03, 0.1)
                    with np.errstate(divide="ignore"):  # 1 / q of a zero length: inf
                        wt = evidence._time_base_numpy(rows, x, declared, 0.03, 0.1)
                    assert gt[0].dtype == wt[0].dtype
                    assert np.array_equal(gt[0], wt[0])
                    assert gt[1].tobytes() == wt[1].tobytes()
    assert np.isfinite(wt[1]).any()


@pytest.mark.parametrize("seed", [0, 1])
def test_confidences_equal_numpy(cfg: SonardConfig, seed: int) -> None:
    """``kernels.confidences`` (the rows and sums of 7.3–7.5 in C, numpy's exponentials)
    gives confidence._confidences_numpy's cs, cn, co, tf and rows double for double, NaN for
    NaN: every pair status, models with and without echoes, no model, a model farther than
    every reading, on every ring of the tests."""
    rng = np.random.default_rng(seed)
    for ring in _rings(cfg):
        rows = AssessmentRows.from_ring(ring)
        arcs = ArcElements.build(rows, ring, cfg.faults.arc_points)
        q = rows.pair_a.shape[0]
        for k in range(8):
            status = rng.integers(0, 4, q).astype(np.int64)
            dist = np.where(status <= 1, rng.uniform(0.2, ring.range_max, q), np.nan)
            dist[status == 1] = ring.range_max
            base = confidence.pair_readings(
                rows, ring, np.full(ring.paths.count, np.nan),
                np.ones(ring.paths.count, dtype=np.bool_), 0.05)
            real = replace(base, distance=dist, status=status)
            sim = None if k % 4 == 0 else np.where(
                rng.random(q) < 0.7, dist + rng.normal(0.0, 0.2 * k, q), np.nan)
            got = kernels.confidences(rows, arcs, real, sim, 0.3, 0.05)
            want = confidence._confidences_numpy(rows, arcs, real, sim, 0.3, 0.05)
            for name in ("cs", "cn", "co", "tf", "sim_x", "nb_x"):
                g, w = getattr(got, name), getattr(want, name)
                if w is None:
                    assert g is None, name
                    continue
                assert g.dtype == w.dtype, name
                assert g.tobytes() == w.tobytes(), name


@pytest.mark.parametrize("seed", [0, 1])
def test_error_code_test_equals_numpy(cfg: SonardConfig, seed: int) -> None:
    """``kernels.err_code`` (the error-code test against the model) gives
    evidence._err_code_numpy's received distances (direct c·t/2, cross eq. 4.94, shorter
    than the separation, none, beyond d_max) and kept error codes exactly."""
    rng = np.random.default_rng(seed)
    for ring in _rings(cfg):
        rows = AssessmentRows.from_ring(ring)
        q, p, nop = rows.pair_a.shape[0], ring.paths.count, rows.sim_pair.shape[0]
        base = confidence.pair_readings(
            rows, ring, np.full(p, np.nan), np.ones(p, dtype=np.bool_), 0.05)
        ev = evidence.EvidenceRows(rows, ArcElements.build(rows, ring, cfg.faults.arc_points),
                                   cfg.faults, ring)
        for _ in range(6):
            lab = np.where(rng.random(q) < 0.7, rng.uniform(0.0, 2.5 * ring.range_max, q),
                           np.nan)
            lba = np.where(rng.random(q) < 0.5, lab + rng.choice([0.0, 0.01, 0.4], q),
                           np.where(rng.random(q) < 0.5, np.nan, rng.uniform(0.0, 6.0, q)))
            lab[:3] = 0.001  # shorter than any separation
            real = replace(base, length_ab=lab, length_ba=lba)
            sim_path = np.where(rng.random(p) < 0.7, rng.uniform(0.1, 1.2 * ring.range_max, p),
                                np.nan)
            err = rng.random(nop) < 0.6
            e1, e2 = err.copy(), err.copy()
            got = kernels.err_code(rows, ring, real, ev.recv_op, sim_path, ring.range_max,
                                   0.12, e1)
            want = evidence._err_code_numpy(rows, ring, real, ev.recv_op, sim_path,
                                            ring.range_max, 0.12, e2)
            assert got.tobytes() == want.tobytes()
            assert np.array_equal(e1, e2)
            assert e1.sum() < err.sum()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_gap_equals_numpy(seed: int) -> None:
    """``_faultsc.gap`` finds the gap signature as evidence._gap_numpy does (neighbours
    heard near and alike, the next ones out nearer or off the ring, the map's silence), with
    and without the map's prediction; indices from Python are checked before use."""
    rng = np.random.default_rng(seed)
    n, p, g = 24, 60, 40
    heard = rng.random(p) < 0.7
    dist = np.where(rng.random(p) < 0.9, rng.uniform(0.1, 1.6, p), np.nan)
    dp = np.where(rng.random(n) < 0.9, rng.integers(0, p, n), -1)
    quiet = rng.random(n) < 0.6
    mq = rng.random(n) < 0.2
    s = rng.integers(0, n, g)
    lft, rgt = (s - 1) % n, (s + 1) % n
    ol = np.where(rng.random(g) < 0.8, (s - 2) % n, rng.choice([-1, n], g))
    orr = np.where(rng.random(g) < 0.8, (s + 2) % n, rng.choice([-1, n], g))
    hits = 0
    for model_quiet in (None, mq):
        for gap_max, tol in ((1.2, 0.3), (0.8, 0.1), (2.0, 2.0)):
            args = (heard, dist, dp, quiet, model_quiet, s, lft, rgt, ol, orr, gap_max, tol,
                    tol / 3.0)
            got, want = kernels.gap(*args), evidence._gap_numpy(*args)
            assert got.dtype == want.dtype
            assert np.array_equal(got, want)
            hits += int(want.sum())
    assert hits > 0
    bad = np.array([n], dtype=np.int64)
    with pytest.raises(IndexError):
        kernels.gap(heard, dist, dp, quiet, None, bad, bad - 1, bad - 1, bad, bad, 1.0, 0.3,
                    0.1)
    with pytest.raises(IndexError):
        kernels.gap(heard, dist, np.full(n, p), quiet, None, s, lft, rgt, ol, orr, 1.0, 0.3,
                    0.1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_quiet_sensors_equal_numpy_on_random_readings(cfg: SonardConfig, seed: int) -> None:
    """``_faultsc.quiet`` counts listened and heard pairs per sensor as the numpy bincounts
    do (a direct pair once, NaN distances and echoes at d_max not heard, every status);
    sensors out of range are refused."""
    rng = np.random.default_rng(seed)
    found = 0
    for ring in _rings(cfg):
        rows = AssessmentRows.from_ring(ring)
        q = rows.pair_count
        for _ in range(20):
            status = rng.choice([0, 1, 2, 3], q, p=[0.2, 0.5, 0.1, 0.2]).astype(np.int64)
            dist = np.where(rng.random(q) < 0.9, rng.uniform(0.1, 3.2, q), np.nan)
            real = confidence.PairReadings(dist, status, dist, dist)
            kernels._quiet.clear()
            got = kernels.quiet_sensors(rows, real, 3.0)
            want = evidence.quiet_sensors(rows, real, 3.0)
            assert got.dtype == want.dtype
            assert np.array_equal(got, want)
            found += int(want.sum())
    assert found > 0
    bad = np.array([0, 5], dtype=np.int64)
    with pytest.raises(IndexError):
        kernels._faultsc.quiet(5, bad, bad, bad, np.zeros(2), 1.0, np.empty(5, np.bool_))


def test_centre_and_spread_of_poses_equal_mean_and_ptp() -> None:
    """model._centre_spread: the poses' mean and largest extent, bit for bit as ndarray.mean
    and np.ptp compute them, kept for the last few poses (the same objects again)."""
    rng = np.random.default_rng(0)
    seen = []
    for _ in range(300):
        arr = rng.normal(size=(int(rng.integers(1, 40)), 3)) * 10.0 ** rng.uniform(-3, 3)
        centre, spread = model._centre_spread(arr)
        assert centre.tobytes() == arr.mean(axis=0)[:2].tobytes()
        assert spread == float(np.ptp(arr[:, :2], axis=0).max())
        seen.append((arr, centre))
    for arr, centre in seen[-model.SPREAD_MEMO:]:
        assert model._centre_spread(arr.copy())[0] is centre
