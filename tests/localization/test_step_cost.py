"""The localizer step's cheaper paths (docs/localization.md, "Cost") give the figures of the
definitions they replace, to the bit: the plant on floats, the batched deskew, the corner
rule's per-map geometry, a prediction handed to the matching."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from sonard.config.model import SonardConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization import Localizer, plant
from sonard.localization.matching import corner_refused, match_lines
from sonard.localization.measurement import TargetArrays, predict_targets
from sonard.localization.motion import deskew, mean_of, rotated
from sonard.pipeline import prior_targets
from sonard.sim.environment import Environment
from sonard.sim.scenarios import load_scenario
from tests.localization._scene import observe


def _bits(a: object) -> bytes:
    return np.asarray(a, dtype=np.float64).tobytes()


def test_plant_steps_on_floats_are_the_array_functions() -> None:
    rng = np.random.default_rng(3)
    for _ in range(500):
        x = rng.uniform(-5.0, 5.0, 3)
        u = rng.normal(0.0, 0.1, 3)
        if rng.random() < 0.2:
            u[0] = -abs(u[0])  # reversing: the signed chord
        args = (*x.tolist(), *u.tolist())
        assert _bits(plant.holonomic_step(*args)) == _bits(plant.holonomic_f(x, u))
        assert _bits(plant.differential_step(*args)) == _bits(plant.differential_f(x, u))


@pytest.mark.parametrize("n", [1, 2, 7, 8, 9, 16, 17, 40])
def test_mean_of_is_ndarray_mean(n: int) -> None:
    """Pairwise summation starts at 8 items: lengths on both sides of it."""
    rng = np.random.default_rng(n)
    for _ in range(200):
        a = rng.uniform(0.0, 0.2, n)
        assert mean_of(a) == float(a.mean())


def _line(theta_deg: float, paths: tuple[tuple[int, int], ...]) -> ExtractedLine:
    th = math.radians(theta_deg)
    n, t = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    p1, p2 = 1.5 * n - 0.4 * t, 1.5 * n + 0.4 * t
    return ExtractedLine("tr", Line.normalized(1.5, th), np.diag([1e-4, 1e-3]),
                         (float(p1[0]), float(p1[1])), (float(p2[0]), float(p2[1])), paths)


def test_batched_deskew_equals_each_line_alone() -> None:
    """:meth:`Localizer.deskewed` looks every line's paths up at once; each line then gets
    :func:`deskew` and :func:`rotated` over its own paths of the ring (pairs that are no path
    of it left out, a line without one unchanged), exactly as line by line."""
    cfg = SonardConfig()
    ring = cfg.sensors.ring()
    loc = Localizer(cfg.localization, ring=ring)
    loc.step(0.0, Pose2(0.0, 0.0, 0.0), [])
    loc.step(0.25, Pose2(0.05, 0.012, 0.03), [])
    u = plant.control_from_odometry(Pose2(0.0, 0.0, 0.0), Pose2(0.05, 0.012, 0.03))
    v, omega = u[:2] / 0.25, float(u[2]) / 0.25
    groups = 2 * ring.neighbors + 2
    valid = ((2, 2), (2, 3), (3, 3), (3, 4), (4, 4))
    sets = [
        [_line(40.0, valid), _line(120.0, ((9, 9), (9, 10), (10, 10)))],  # every pair a path
        [_line(40.0, valid), _line(75.0, ((5, 5), (99, 99), (5, 17), (6, 6))),  # some are not
         _line(200.0, ((99, 99), (3, 17))), _line(300.0, ())],  # none; no paths (laser)
    ]
    for lines in sets:
        got = loc.deskewed(lines)
        for ln, out in zip(lines, got, strict=True):
            tx = np.array([p[0] for p in ln.paths], dtype=np.int64)
            rx = np.array([p[1] for p in ln.paths], dtype=np.int64)
            ids = ring.paths.lookup(tx, rx) if ln.paths else np.zeros(0, dtype=np.int64)
            ok = ids >= 0
            if not ok.any():
                assert out is ln
                continue
            taus = (tx[ok] % groups).astype(np.float64) * cfg.localization.firing_slot_s
            want = rotated(deskew(ln, ring.paths.origin[ids[ok]], taus, v),
                           omega * float(taus.mean()))
            assert out.line.rho == want.line.rho
            assert out.line.theta == want.line.theta
            assert out.p1 == want.p1
            assert out.p2 == want.p2
            assert out.line != ln.line  # moved: the test sees the deskew


def test_corner_geometry_follows_the_target_ids() -> None:
    """The corner rule keeps the map's corner geometry per (environment, ring, target ids):
    the same targets in another order, or fewer of them, give the refusals of those targets
    (columns in their order), not the last set's."""
    cfg = SonardConfig()
    ring = cfg.sensors.ring()
    sc = load_scenario("office")
    env = Environment.from_map(sc.map)
    targets = prior_targets(sc.map)
    ta = TargetArrays.from_targets(targets)
    ids = [t.id for t in targets]
    rng = np.random.default_rng(11)
    front = ((1, 1), (1, 2), (2, 2), (2, 3), (3, 3), (3, 4), (4, 4))
    rear = ((12, 12), (12, 13), (13, 13))
    hits = 0
    for _ in range(60):
        pose = Pose2(rng.uniform(-1.3, 1.3), rng.uniform(-1.3, 1.3), rng.uniform(-3.1, 3.1))
        theta = predict_targets(ta, pose).z[:, 1]
        lines = [_line(float(rng.uniform(-180, 180)), front),
                 _line(float(rng.uniform(-180, 180)), rear)]
        # lines close to the targets' predicted normals, turned a little either way
        for j in rng.choice(len(ids), 4, replace=False):
            lines.append(_line(math.degrees(theta[j]) + float(rng.uniform(-15, 15)), front))
        full = corner_refused(lines, ids, theta, env, ring, pose)
        back = corner_refused(lines, ids[::-1], theta[::-1], env, ring, pose)
        some = list(range(0, len(ids), 2))
        part = corner_refused(lines, [ids[j] for j in some], theta[some], env, ring, pose)
        if full is None:
            assert back is None
            assert part is None or not part.any()
            continue
        hits += 1
        assert back is not None
        assert np.array_equal(back, full[:, ::-1])
        want = full[:, some]
        assert (part is None and not want.any()) or (part is not None and
                                                     np.array_equal(part, want))
    assert hits >= 5, "the poses must put lines next to corners"


OFFICE_TARGETS = prior_targets(load_scenario("office").map)
OFFICE_TA = TargetArrays.from_targets(OFFICE_TARGETS)
OFFICE_P = np.diag([0.03, 0.03, 0.02]) ** 2


def office_lines(
    rng: np.random.Generator, n: int
) -> Iterator[tuple[Pose2, list[ExtractedLine]]]:
    """``n`` random poses in the office, each with five of its walls seen from there."""
    for _ in range(n):
        pose = Pose2(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0))
        yield pose, [observe(OFFICE_TARGETS[int(j)], pose, rng)
                     for j in rng.choice(len(OFFICE_TARGETS), 5, replace=False)]


def test_a_prediction_handed_to_the_matching_gives_the_same_matches() -> None:
    """match_lines with ``predicted`` (the targets at ``pose``) gives what it computes itself;
    a prediction at another pose is not used for lines measured elsewhere (shifts)."""
    cfg, ta, p = SonardConfig().localization, OFFICE_TA, OFFICE_P
    rng = np.random.default_rng(4)
    matched = 0
    for pose, lines in office_lines(rng, 40):
        guess = Pose2(pose.x + 0.01, pose.y - 0.02, pose.theta + 0.01)
        pred = predict_targets(ta, guess)
        elsewhere = predict_targets(ta, pose)
        shifts = [Pose2(0.01 * k, 0.0, 0.002 * k) for k in range(1, len(lines) + 1)]
        for kw, other in (({}, {"predicted": pred}),
                          ({"shifts": shifts}, {"shifts": shifts, "predicted": elsewhere})):
            a = match_lines(lines, ta, guess, p, cfg, **kw)  # type: ignore[arg-type]
            b = match_lines(lines, ta, guess, p, cfg, **other)  # type: ignore[arg-type]
            assert [(m.line_index, m.target_index, m.d2) for m in a] == [
                (m.line_index, m.target_index, m.d2) for m in b]
            for ma, mb in zip(a, b, strict=True):
                assert _bits(ma.z_pred) == _bits(mb.z_pred)
                assert _bits(ma.h) == _bits(mb.h)
                assert _bits(ma.r) == _bits(mb.r)
            matched += len(a)
    assert matched > 40


def test_cached_target_arrays_carry_the_overlap_bounds() -> None:
    """t_lo/t_hi, the targets' extents along their direction, are min/max of t1, t2, and
    the segment distance's divisors are kept with them; arrays built without these give the
    same matches (computed where needed)."""
    sc = load_scenario("office")
    targets = prior_targets(sc.map)
    ta = TargetArrays.from_targets(targets)
    assert ta.t_lo is not None
    assert ta.t_hi is not None
    assert ta.t1 is not None
    assert ta.t2 is not None
    assert np.array_equal(ta.t_lo, np.minimum(ta.t1, ta.t2))
    assert np.array_equal(ta.t_hi, np.maximum(ta.t1, ta.t2))
    assert ta.ab2 is not None
    assert ta.ab2_long is not None
    assert ta.ab2_div is not None
    assert np.array_equal(ta.ab2_long, ta.ab2 > 0.0)
    assert np.array_equal(ta.ab2_div, np.where(ta.ab2 > 0.0, ta.ab2, 1.0))
    bare = replace(ta, t_lo=None, t_hi=None, ab2_long=None, ab2_div=None)
    rng = np.random.default_rng(8)
    cfg = SonardConfig().localization
    pose = Pose2(0.2, -0.3, 0.4)
    lines = [observe(t, pose, rng) for t in targets[:6]]
    p = np.diag([0.02, 0.02, 0.01]) ** 2
    a, b = match_lines(lines, ta, pose, p, cfg), match_lines(lines, bare, pose, p, cfg)
    assert a
    assert [(m.line_index, m.target_index, m.d2) for m in a] == [
        (m.line_index, m.target_index, m.d2) for m in b]


def test_lines_measured_from_several_poses_are_predicted_each_from_its_own() -> None:
    """With shifts (no ring to deskew) the lines fall into measurement poses; each pose's
    predictions fill the rows of its lines: a matched pair has the figures of that line
    matched alone at its shift."""
    cfg, ta, p = SonardConfig().localization, OFFICE_TA, OFFICE_P
    rng = np.random.default_rng(9)
    compared = 0
    for pose, lines in office_lines(rng, 30):
        # two lines share a pose, the others have their own
        shifts = [Pose2(0.01, 0.0, 0.002), Pose2(0.0, 0.0, 0.0), Pose2(0.01, 0.0, 0.002),
                  Pose2(-0.02, 0.01, -0.004), Pose2(0.03, -0.01, 0.006)]
        for m in match_lines(lines, ta, pose, p, cfg, shifts):
            i = m.line_index
            alone = match_lines([lines[i]], ta, pose, p, cfg, [shifts[i]])
            same = [a for a in alone if a.target_index == m.target_index]
            if not same:
                continue  # alone the line chose another target
            a = same[0]
            assert _bits(a.z_pred) == _bits(m.z_pred)
            assert _bits(a.h) == _bits(m.h)
            assert _bits(a.r) == _bits(m.r)
            assert a.d2 == m.d2
            compared += 1
    assert compared > 40


def test_the_joint_tests_stack_is_the_updates() -> None:
    """jointly_compatible_stacked hands its stacked matches and innovation to the update:
    they are stack() and residual() of the kept matches, and the update given them ends
    where the update computing them ends, to the bit."""
    from sonard.localization import PoseEKF, residual
    from sonard.localization.matching import jointly_compatible, jointly_compatible_stacked, stack

    cfg = SonardConfig().localization
    sc = load_scenario("office")
    targets = prior_targets(sc.map)
    ta = TargetArrays.from_targets(targets)
    rng = np.random.default_rng(6)
    p = np.diag([0.03, 0.03, 0.02]) ** 2
    stacked_once = 0
    for _ in range(30):
        pose = Pose2(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0))
        lines = [observe(targets[int(j)], pose, rng)
                 for j in rng.choice(len(targets), 5, replace=False)]
        ms = match_lines(lines, ta, pose, p, cfg)
        kept, st = jointly_compatible_stacked(ms, p, cfg)
        assert kept == jointly_compatible(ms, p, cfg)
        if len(kept) < 2:
            assert st is None
            continue
        assert st is not None
        z, zp, h, r = stack(kept)
        for a, b in ((st.z, z), (st.z_pred, zp), (st.h, h), (st.r, r), (st.nu, residual(z, zp))):
            assert _bits(a) == _bits(b)
        ekf_a, ekf_b = PoseEKF(pose.as_array(), p), PoseEKF(pose.as_array(), p)
        ra = ekf_a.update(z, zp, h, r, residual)
        rb = ekf_b.update(st.z, st.z_pred, st.h, st.r, residual, st.nu)
        assert ra.nis == rb.nis
        assert _bits(ekf_a.x) == _bits(ekf_b.x)
        assert _bits(ekf_a.p) == _bits(ekf_b.p)
        stacked_once += 1
    assert stacked_once > 10
