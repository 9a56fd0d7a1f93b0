"""Tangential regression (4.3.2): solvers against each other and against brute force, and the
extractor on echo sets whose times of flight come from exact reflection geometry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonard.config.extraction import ExtractionConfig, TRConfig
from sonard.config.load import load_config
from sonard.cycles.model import Cycle
from sonard.extraction import extract
from sonard.extraction.echoes import EchoSet
from sonard.extraction.tr import (
    extract_tr,
    fit_windows,
    solve_1d,
    solve_approximate,
    solve_exact,
)
from sonard.geometry.lines import wrap_angle
from sonard.geometry.ring import SensorRing

ROOT = Path(__file__).resolve().parents[2]

# A wall: (ρ, θ) and optionally its extent (t_min, t_max) along (−sin θ, cos θ).
Wall = tuple[float, float] | tuple[float, float, float, float]


@pytest.fixture(scope="module")
def ring() -> SensorRing:
    return load_config(ROOT / "config" / "xr4000.toml").sensors.ring()


def reflection(ring: SensorRing, tx: int, rx: int, wall: Wall) -> float | None:
    """Acoustic path length tx → wall → rx by the mirror construction, or None if the
    reflection point is outside either cone, off the wall or beyond range."""
    pos, head = ring.positions, ring.headings
    rho, th = wall[0], wall[1]
    n = np.array([math.cos(th), math.sin(th)])
    dt, dr = rho - float(pos[tx] @ n), rho - float(pos[rx] @ n)
    if dt <= 0.0 or dr <= 0.0:
        return None
    mirror = pos[rx] + 2.0 * dr * n
    length = float(np.linalg.norm(mirror - pos[tx]))
    p = pos[tx] + (mirror - pos[tx]) * dt / (dt + dr)
    half = 0.5 * ring.cone
    for s in (tx, rx):
        v = p - pos[s]
        if abs(wrap_angle(math.atan2(v[1], v[0]) - head[s])) > half:
            return None
    if len(wall) == 4:
        t = -p[0] * n[1] + p[1] * n[0]
        if not wall[2] <= t <= wall[3]:
            return None
    if 0.5 * length > ring.range_max:
        return None
    return length


def wall_cycle(
    ring: SensorRing,
    walls: list[Wall],
    *,
    direct: bool = True,
    cross: bool = True,
    extra_m: dict[tuple[int, int], float] | None = None,
    noise_m: float = 0.0,
    seed: int = 0,
) -> Cycle:
    """A cycle whose first echo per path is the nearest wall reflection (exact geometry)."""
    rng = np.random.default_rng(seed)
    c = ring.speed_of_sound
    recs: list[tuple[int, int, list[float]]] = []
    for tx, rx in zip(ring.paths.tx.tolist(), ring.paths.rx.tolist(), strict=True):
        if (tx == rx and not direct) or (tx != rx and not cross):
            recs.append((tx, rx, []))
            continue
        lengths = [x for w in walls if (x := reflection(ring, tx, rx, w)) is not None]
        if not lengths:
            recs.append((tx, rx, []))
            continue
        path = min(lengths) + 2.0 * (extra_m or {}).get((tx, rx), 0.0)
        path += 2.0 * noise_m * float(rng.normal())
        recs.append((tx, rx, [path / c * 1e6]))
    return Cycle.from_echo_lists(0, 0.0, recs, ring.count)


def close_angle(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


def in_domains(echoes: EchoSet, line_theta: float, paths: tuple[tuple[int, int], ...]) -> bool:
    for tx, rx in paths:
        k = int(np.flatnonzero((echoes.tx == tx) & (echoes.rx == rx))[0])
        if close_angle(line_theta, float(echoes.axis[k])) > float(echoes.half_width[k]) + 1e-9:
            return False
    return True


# --- solvers ----------------------------------------------------------------------------


def arc(deg_from: float, deg_to: float, step: float, radius: float = 0.25) -> np.ndarray:
    a = np.deg2rad(np.arange(deg_from, deg_to + 1e-9, step))
    return radius * np.c_[np.cos(a), np.sin(a)]


def tangent_radii(c: np.ndarray, rho: float, theta: float) -> np.ndarray:
    """Radii of circles about ``c`` tangent to the line (sensors on the origin side)."""
    return rho - c @ np.array([math.cos(theta), math.sin(theta)])


def brute_force(c: np.ndarray, r: np.ndarray, steps: int = 200_000) -> tuple[float, float]:
    """min over θ of F(θ) with the optimal ρ (4.35), on a dense grid: (θ, F)."""
    th = np.linspace(-math.pi, math.pi, steps, endpoint=False)
    v = c[:, 0, None] * np.cos(th) + c[:, 1, None] * np.sin(th) + r[:, None]
    f = ((v - v.mean(axis=0)) ** 2).sum(axis=0)
    k = int(np.argmin(f))
    return float(th[k]), float(f[k])


@pytest.mark.parametrize(
    "centres",
    [
        arc(-30, 30, 7.5),
        arc(100, 190, 15),
        np.array([[0.1, 0.0], [0.3, 0.2], [-0.2, 0.25], [0.0, -0.1], [0.2, -0.3], [-0.1, 0.05]]),
    ],
)
def test_noise_free_circles_all_solvers_give_the_tangent(centres: np.ndarray) -> None:
    rho, theta = 1.3, float(np.arctan2(centres[:, 1].mean(), centres[:, 0].mean()) + 0.05)
    r = tangent_radii(centres, rho, theta)
    for fits in (solve_exact(centres, r), solve_approximate(centres, r), solve_1d(centres, r)):
        best = fits[0]
        assert best.rho == pytest.approx(rho, abs=1e-9)
        assert close_angle(best.theta, theta) < 1e-9
        assert best.rmse < 1e-9


def test_collinear_sensors_1d_equals_exact_and_approximate_is_undefined() -> None:
    rng = np.random.default_rng(3)
    u = np.array([math.cos(0.7), math.sin(0.7)])
    c = np.outer(np.linspace(-0.4, 0.4, 7), u) + np.array([0.2, -0.1])
    r = tangent_radii(c, 1.1, 0.7 + 1.2) + rng.normal(0.0, 0.004, 7)
    exact, one_d = solve_exact(c, r), solve_1d(c, r)
    # Two mirror-image tangents (reflected about the sensors' line), equal F (4.36 ±).
    assert exact[0].sse == pytest.approx(exact[1].sse, rel=1e-9)
    assert {round(f.theta, 9) for f in exact[:2]} == {round(f.theta, 9) for f in one_d}
    for a, b in zip(
        sorted(exact[:2], key=lambda f: f.theta), sorted(one_d, key=lambda f: f.theta), strict=True
    ):
        assert a.rho == pytest.approx(b.rho, abs=1e-12)
        assert a.sse == pytest.approx(b.sse, rel=1e-9)
    with pytest.raises(ValueError, match="straight line"):
        solve_approximate(c, r)


def test_two_dimensional_spread_with_noise_exact_is_the_global_minimum() -> None:
    rng = np.random.default_rng(11)
    c = np.array([[0.3 * math.cos(a), 0.3 * math.sin(a)] for a in np.linspace(0, 5.5, 9)])
    r = tangent_radii(c, 1.6, 0.4) + rng.normal(0.0, 0.05, c.shape[0])
    exact, approx, one_d = solve_exact(c, r)[0], solve_approximate(c, r)[0], solve_1d(c, r)[0]
    th_bf, f_bf = brute_force(c, r)
    assert close_angle(exact.theta, th_bf) < 1e-4
    assert exact.sse == pytest.approx(f_bf, rel=1e-6)
    # The relaxed (approximate) and the 1-D solutions are feasible lines, not the minimum.
    assert approx.sse >= exact.sse
    assert close_angle(approx.theta, exact.theta) > math.radians(0.05)
    assert one_d.sse > exact.sse * 1.01
    assert close_angle(one_d.theta, exact.theta) > math.radians(0.5)


def test_isotropic_sensors_approximate_equals_exact() -> None:
    """S ∝ I (the whole ring): (S + λI) n = −g makes n ∥ g for every λ, so normalising the
    relaxed solution (4.49–4.50) is exact, whatever the noise."""
    rng = np.random.default_rng(2)
    c = arc(0, 345, 15)
    r = tangent_radii(c, 2.0, -0.3) + rng.normal(0.0, 0.02, c.shape[0])
    exact, approx = solve_exact(c, r)[0], solve_approximate(c, r)[0]
    assert close_angle(exact.theta, approx.theta) < 1e-9
    assert exact.rho == pytest.approx(approx.rho, abs=1e-12)
    assert exact.sse == pytest.approx(approx.sse, rel=1e-9)


def test_ring_arc_with_noise_exact_beats_approximate() -> None:
    """A 60° arc of the ring is nearly one-dimensional: the relaxed solution is noise
    sensitive (small eigenvalue of S), the exact one is not; 1-D is close to exact."""
    rng = np.random.default_rng(5)
    c = arc(-30, 30, 7.5)
    worse = 0
    for _ in range(20):
        r = tangent_radii(c, 1.0, 0.1) + rng.normal(0.0, 0.005, c.shape[0])
        exact, approx, one_d = (s(c, r)[0] for s in (solve_exact, solve_approximate, solve_1d))
        assert exact.sse <= approx.sse * (1 + 1e-12)
        assert exact.sse <= one_d.sse * (1 + 1e-12)
        assert close_angle(one_d.theta, exact.theta) < math.radians(0.3)
        worse += approx.sse > exact.sse * 1.01
    assert worse >= 5


def test_batched_fits_match_the_quartic_roots() -> None:
    """The extractor's vectorised exact solver (largest root) equals solve_exact (numpy.roots,
    all candidates, least F) on random windows of every kind."""
    rng = np.random.default_rng(7)
    cfg = TRConfig(rmse_max_m=1e9)
    for trial in range(300):
        n = int(rng.integers(3, 16))
        if trial % 3 == 0:
            c = rng.normal(size=(n, 2)) * rng.uniform(0.01, 1.0)
        elif trial % 3 == 1:
            a0 = rng.uniform(-math.pi, math.pi)
            a = a0 + np.linspace(0.0, rng.uniform(0.2, 1.5), n)
            c = 0.25 * np.c_[np.cos(a), np.sin(a)]
        else:
            u = rng.normal(size=2)
            c = np.outer(rng.normal(size=n), u / np.linalg.norm(u)) + rng.normal(size=2)
        r = tangent_radii(c, 2.0, rng.uniform(-math.pi, math.pi))
        r = r + rng.normal(size=n) * rng.choice([0.0, 1e-3, 0.05, 0.5])
        ref = solve_exact(c, r)[0]
        one = np.array([0])
        fit = fit_windows(
            c, r, one, np.array([n]), np.array([-9.0]), np.array([9.0]), np.array([r.min()]), cfg
        )
        assert float(fit.sse[0]) == pytest.approx(ref.sse, rel=1e-9, abs=1e-12)


# --- the extractor on constructed echo sets ---------------------------------------------


def _sensors(echoes: EchoSet) -> set[tuple[int, int]]:
    """Real and virtual sensors: (a, b) and (b, a) share one."""
    return {
        (min(a, b), max(a, b)) for a, b in zip(echoes.tx.tolist(), echoes.rx.tolist(), strict=True)
    }


def test_one_wall_seen_by_six_sensors(ring: SensorRing) -> None:
    # A short wall piece in front of sensors 0 and 1: six (virtual) sensors, ten paths.
    wall: Wall = (1.0, 0.1, -0.08, 0.07)
    echoes = EchoSet.from_cycle(wall_cycle(ring, [wall]), ring)
    assert len(_sensors(echoes)) == 6
    assert echoes.count == 10
    lines = extract_tr(echoes, ring, TRConfig())
    assert len(lines) == 1
    ln = lines[0]
    assert ln.method == "tr"
    assert ln.line.rho == pytest.approx(1.0, abs=0.002)
    assert close_angle(ln.line.theta, 0.1) < math.radians(0.3)
    assert len(ln.paths) == 10
    assert in_domains(echoes, ln.line.theta, ln.paths)


def test_six_paths_from_four_sensors_need_the_path_list(ring: SensorRing) -> None:
    """Six readings but only four (virtual) sensor positions: below min_sensors = 5 by
    default; the literal per-path list (one entry per echo path) takes it."""
    wall: Wall = (1.0, 0.1, 0.02, 0.14)
    echoes = EchoSet.from_cycle(wall_cycle(ring, [wall]), ring)
    assert echoes.count == 6
    assert len(_sensors(echoes)) == 4
    assert extract_tr(echoes, ring, TRConfig()) == []
    assert extract_tr(echoes, ring, TRConfig(min_sensors=4)) != []
    lines = extract_tr(echoes, ring, TRConfig(window_unit="path", min_sensors=1))
    assert len(lines) == 1
    assert len(lines[0].paths) == 6
    assert lines[0].line.rho == pytest.approx(1.0, abs=0.002)
    assert close_angle(lines[0].line.theta, 0.1) < math.radians(0.3)


def test_one_long_wall_takes_every_path_and_endpoints(ring: SensorRing) -> None:
    echoes = EchoSet.from_cycle(wall_cycle(ring, [(1.0, 0.1)]), ring)
    lines = extract_tr(echoes, ring, TRConfig())
    assert len(lines) == 1
    ln = lines[0]
    assert len(ln.paths) == echoes.count
    assert ln.line.rho == pytest.approx(1.0, abs=0.001)
    assert close_angle(ln.line.theta, 0.1) < math.radians(0.1)
    # End points: feet of the outermost perpendiculars from the contributing (virtual) sensors.
    d = np.array([-math.sin(0.1), math.cos(0.1)])
    t = echoes.origin @ d
    ends = sorted([float(np.array(ln.p1) @ d), float(np.array(ln.p2) @ d)])
    assert ends == pytest.approx([float(t.min()), float(t.max())], abs=0.003)
    for p in (ln.p1, ln.p2):
        assert p[0] * math.cos(0.1) + p[1] * math.sin(0.1) == pytest.approx(1.0, abs=0.002)
    cov = ln.cov
    assert cov.shape == (2, 2)
    assert np.allclose(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) > 0.0)


@pytest.mark.parametrize("solver", ["exact", "approximate", "1d"])
def test_corner_two_walls(ring: SensorRing, solver: str) -> None:
    walls: list[Wall] = [(1.0, 0.3), (1.2, 0.3 + math.pi / 2)]
    echoes = EchoSet.from_cycle(wall_cycle(ring, walls), ring)
    lines = extract_tr(echoes, ring, TRConfig(solver=solver))
    assert len(lines) == 2
    found = sorted(lines, key=lambda x: x.line.theta)
    for ln, (rho, th) in zip(found, walls, strict=True):
        assert ln.line.rho == pytest.approx(rho, abs=0.002)
        assert close_angle(ln.line.theta, th) < math.radians(0.3)
        assert in_domains(echoes, ln.line.theta, ln.paths)
    assert not set(found[0].paths) & set(found[1].paths)


@pytest.mark.parametrize(
    ("theta", "tol", "missing"),
    [
        (math.pi - 0.03, 2.0, 0),
        (-math.pi + 0.03, 2.0, 0),
        (math.pi, 2.0, 0),
        (math.pi - 0.03, 0.0, 0),
        (math.pi, 0.0, 1),
    ],
)
def test_wall_behind_the_robot_fuses_across_the_list_end(
    ring: SensorRing, theta: float, tol: float, missing: int
) -> None:
    echoes = EchoSet.from_cycle(wall_cycle(ring, [(0.9, theta)]), ring)
    # The ordered list starts near −π: the wall's echoes sit at both ends of it.
    assert echoes.axis.min() < -2.8
    assert echoes.axis.max() > 2.8
    lines = extract_tr(echoes, ring, TRConfig(domain_tol_deg=tol))
    assert len(lines) == 1
    # θ = π: sensor 14's perpendicular lies exactly on its cone's edge (30°); without the
    # domain tolerance the fitted θ, a hair off π, puts it just outside and that path is
    # left out.
    assert len(lines[0].paths) == echoes.count - missing
    assert lines[0].line.rho == pytest.approx(0.9, abs=0.001)
    assert close_angle(lines[0].line.theta, theta) < math.radians(0.1)


def test_cross_echo_only_wall(ring: SensorRing) -> None:
    echoes = EchoSet.from_cycle(wall_cycle(ring, [(1.5, 2.0)], direct=False), ring)
    assert echoes.count >= 6
    assert not echoes.is_direct.any()
    lines = extract_tr(echoes, ring, TRConfig())
    assert len(lines) == 1
    ln = lines[0]
    assert all(tx != rx for tx, rx in ln.paths)
    assert len(ln.paths) == echoes.count
    assert ln.line.rho == pytest.approx(1.5, abs=0.002)
    assert close_angle(ln.line.theta, 2.0) < math.radians(0.3)


def test_room_of_four_walls(ring: SensorRing) -> None:
    walls: list[Wall] = [
        (1.0, 0.1),
        (1.5, 0.1 + math.pi / 2),
        (1.2, 0.1 + math.pi),
        (1.4, 0.1 - math.pi / 2),
    ]
    echoes = EchoSet.from_cycle(wall_cycle(ring, walls, noise_m=0.002, seed=4), ring)
    lines = extract_tr(echoes, ring, TRConfig())
    assert len(lines) == 4
    for rho, th in walls:
        best = min(lines, key=lambda x: close_angle(x.line.theta, th))
        assert best.line.rho == pytest.approx(rho, abs=0.01)
        assert close_angle(best.line.theta, th) < math.radians(2.0)


def test_every_member_sees_the_line_in_its_detection_domain(ring: SensorRing) -> None:
    """Circles tangent to one line on every path, even those whose domain does not contain
    its normal: TR keeps only windows whose perpendiculars fall inside every domain."""
    c = ring.speed_of_sound
    p = ring.paths
    n = np.array([math.cos(0.2), math.sin(0.2)])
    d = 1.2 - p.origin @ n  # distance of each (virtual) sensor to the line
    path_len = 2.0 * np.sqrt(d * d + p.half_separation**2)  # inverse of eq. 4.94
    recs = [
        (int(a), int(b), [float(x) / c * 1e6] if x / 2 < 1.9 else [])
        for a, b, x in zip(p.tx, p.rx, path_len, strict=True)
    ]
    echoes = EchoSet.from_cycle(Cycle.from_echo_lists(0, 0.0, recs, ring.count), ring)
    lines = extract_tr(echoes, ring, TRConfig())
    assert lines
    for ln in lines:
        assert in_domains(echoes, ln.line.theta, ln.paths)
    best = max(lines, key=lambda x: len(x.paths))
    assert close_angle(best.line.theta, 0.2) < 1e-6
    seeing = np.abs(np.remainder(0.2 - echoes.axis + math.pi, 2 * math.pi) - math.pi)
    assert len(best.paths) <= int(np.sum(seeing <= echoes.half_width + 1e-9))


def test_corner_phantoms_are_dropped_on_the_office(ring: SensorRing) -> None:
    """Simulated office, 17 locations: the lines ``corner_radius_m`` removes are exactly the
    corner phantoms (each lies on another line's extension beyond its segment, or through
    the corner of two others); ``corner_radius_m = 0`` keeps them."""
    from sonard.extraction.corners import corner_lines, corner_lines_one_wall
    from sonard.sim.simulator import Simulator

    cfg = load_config(ROOT / "config" / "xr4000.toml")
    sim = Simulator(cfg, "office", noise=True, seed=1, path="locations", cycles_per_location=1)
    kept = dropped = 0
    for seq in range(17):
        echoes = EchoSet.from_cycle(sim.cycle(seq).cycle, ring)
        every = extract_tr(echoes, ring, TRConfig(corner_radius_m=0.0))
        lines = extract_tr(echoes, ring, TRConfig())
        flags = corner_lines(every, 0.1) | corner_lines_one_wall(every, 0.1)
        assert [ln.line for ln in lines] == [
            ln.line for ln, f in zip(every, flags, strict=True) if not f
        ]
        kept += len(lines)
        dropped += int(flags.sum())
    assert dropped >= 1
    assert kept >= 35


def test_rmse_threshold_rejects_noisy_walls(ring: SensorRing) -> None:
    cyc = wall_cycle(ring, [(1.0, 0.1)], noise_m=0.05, seed=1)
    echoes = EchoSet.from_cycle(cyc, ring)
    # reciprocity off: every reading enters the list, only the RMSE condition decides
    assert extract_tr(echoes, ring, TRConfig(reciprocity_m=0.0)) == []
    loose = extract_tr(echoes, ring, TRConfig(rmse_max_m=0.5, reciprocity_m=0.0))
    assert len(loose) >= 1


def test_min_window(ring: SensorRing) -> None:
    echoes = EchoSet.from_cycle(wall_cycle(ring, [(1.0, 0.1)]), ring)
    assert len(extract_tr(echoes, ring, TRConfig(min_window=echoes.count))) == 1
    assert extract_tr(echoes, ring, TRConfig(min_window=echoes.count + 1)) == []


def _middle_path(echoes: EchoSet) -> tuple[int, int]:
    order = np.argsort(echoes.axis, kind="stable")
    k = int(order[len(order) // 2])
    return int(echoes.tx[k]), int(echoes.rx[k])


def test_outlier_breaks_the_window_off(ring: SensorRing) -> None:
    """4.3.3: TR is interrupted at a strong outlier (the RMSE rises), unlike PSC."""
    clean = EchoSet.from_cycle(wall_cycle(ring, [(1.0, 0.1)]), ring)
    bad = _middle_path(clean)
    cyc = wall_cycle(ring, [(1.0, 0.1)], extra_m={bad: 0.15})
    echoes = EchoSet.from_cycle(cyc, ring)
    lines = extract_tr(echoes, ring, TRConfig())
    assert len(extract_tr(clean, ring, TRConfig())[0].paths) == clean.count
    assert all(bad not in ln.paths for ln in lines)
    assert all(len(ln.paths) < echoes.count - 1 for ln in lines)
    for ln in lines:  # what remains is still the wall
        assert ln.line.rho == pytest.approx(1.0, abs=0.003)


def test_excluding_the_faulty_sensor_restores_the_line(ring: SensorRing) -> None:
    clean = EchoSet.from_cycle(wall_cycle(ring, [(1.0, 0.1)]), ring)
    direct = [k for k in range(clean.count) if clean.tx[k] == clean.rx[k]]
    sensor = int(clean.tx[direct[len(direct) // 2]])
    cyc = wall_cycle(ring, [(1.0, 0.1)], extra_m={(sensor, sensor): 0.15})
    exclude = np.zeros(ring.count, dtype=np.bool_)
    exclude[sensor] = True
    echoes = EchoSet.from_cycle(cyc, ring, exclude=exclude)
    lines = extract_tr(echoes, ring, TRConfig())
    assert len(lines) == 1
    assert all(sensor not in pair for pair in lines[0].paths)
    assert lines[0].line.rho == pytest.approx(1.0, abs=0.002)


def test_covariance_grows_with_residuals(ring: SensorRing) -> None:
    quiet = EchoSet.from_cycle(wall_cycle(ring, [(1.0, 0.1)]), ring)
    noisy = EchoSet.from_cycle(wall_cycle(ring, [(1.0, 0.1)], noise_m=0.008, seed=3), ring)
    cfg = TRConfig(rmse_max_m=0.05)
    a = extract_tr(quiet, ring, cfg)[0]
    b = max(extract_tr(noisy, ring, cfg), key=lambda x: len(x.paths))
    assert b.cov[0, 0] > a.cov[0, 0]
    assert b.cov[1, 1] > a.cov[1, 1]
    # Noise-free: the floor σ = range_sigma_min_m keeps the covariance proper.
    assert a.cov[0, 0] >= 0.005**2 / len(a.paths) * 0.5


def test_dispatcher_runs_tr(ring: SensorRing) -> None:
    cyc = wall_cycle(ring, [(1.0, 0.3), (1.2, 0.3 + math.pi / 2)])
    lines = extract(cyc, ring, ExtractionConfig(methods=["tr"]))
    assert [ln.method for ln in lines] == ["tr", "tr"]
    rec = lines[0].as_record()
    assert rec["method"] == "tr"
    assert len(rec["paths"]) == len(lines[0].paths)


def test_full_cycle_with_every_path_echoing(ring: SensorRing) -> None:
    """All 168 paths with an echo (walls plus clutter): TR still finds the walls (its speed
    is measured in tools/bench_extraction.py and bench_pipeline.py, not here)."""
    rng = np.random.default_rng(9)
    walls: list[Wall] = [
        (1.0, 0.1),
        (1.5, 0.1 + math.pi / 2),
        (1.2, 0.1 + math.pi),
        (1.4, 0.1 - math.pi / 2),
    ]
    base = wall_cycle(ring, walls)
    c = ring.speed_of_sound
    recs = [
        (a, b, t or [float(rng.uniform(0.6, 1.9)) * (2.0 if a == b else 2.05) / c * 1e6])
        for a, b, t in base.echo_lists()
    ]
    echoes = EchoSet.from_cycle(Cycle.from_echo_lists(0, 0.0, recs, ring.count), ring)
    assert echoes.count == 168
    cfg = TRConfig()
    lines = extract_tr(echoes, ring, cfg)
    assert len(lines) >= 3
    again = extract_tr(echoes, ring, cfg)  # no state carried from call to call
    assert [(ln.line.rho, ln.line.theta) for ln in again] == [
        (ln.line.rho, ln.line.theta) for ln in lines
    ]


@pytest.mark.parametrize("unit", ["sensor", "path"])
def test_both_list_kinds_find_the_corner(ring: SensorRing, unit: str) -> None:
    walls: list[Wall] = [(1.0, 0.3), (1.2, 0.3 + math.pi / 2)]
    echoes = EchoSet.from_cycle(wall_cycle(ring, walls, noise_m=0.002, seed=8), ring)
    lines = extract_tr(echoes, ring, TRConfig(window_unit=unit))  # type: ignore[arg-type]
    assert len(lines) == 2
    for ln, (rho, th) in zip(sorted(lines, key=lambda x: x.line.theta), walls, strict=True):
        assert ln.line.rho == pytest.approx(rho, abs=0.005)
        assert close_angle(ln.line.theta, th) < math.radians(2.0)


def test_open_ring_does_not_fuse_across_the_list_end(ring: SensorRing) -> None:
    open_ring = SensorRing(
        mounts=ring.mounts,
        cone=ring.cone,
        neighbors=ring.neighbors,
        closed=False,
        range_min=ring.range_min,
        range_max=ring.range_max,
        speed_of_sound=ring.speed_of_sound,
    )
    front = EchoSet.from_cycle(wall_cycle(open_ring, [(1.0, 0.1)]), open_ring)
    lines = extract_tr(front, open_ring, TRConfig())
    assert len(lines) == 1
    assert lines[0].line.rho == pytest.approx(1.0, abs=0.002)
    # Behind the robot the list ends cut the wall's sensors in two: no fusion on an open ring.
    back = EchoSet.from_cycle(wall_cycle(open_ring, [(0.9, math.pi - 0.03)]), open_ring)
    split = extract_tr(back, open_ring, TRConfig(min_sensors=3, min_window=3))
    fused = extract_tr(back, ring, TRConfig(min_sensors=3, min_window=3))
    assert split
    assert all(len(ln.paths) < back.count for ln in split)
    # The same echoes on the closed ring: fused into one line with every path.
    assert len(fused) == 1
    assert len(fused[0].paths) == back.count


def test_later_echoes_are_ignored(ring: SensorRing) -> None:
    """The first-echo list of 4.3.2 ignores later echoes; the second-echo pass (section 12)
    leaves the first list's line as it is and reads the later echoes as the surface behind."""
    base = wall_cycle(ring, [(1.0, 0.1)])
    c = ring.speed_of_sound
    recs = [(a, b, t + [t[0] + 0.8 / c * 1e6] if t else t) for a, b, t in base.echo_lists()]
    cyc = Cycle.from_echo_lists(0, 0.0, recs, ring.count)
    first = extract_tr(EchoSet.from_cycle(cyc, ring), ring, TRConfig())
    literal = TRConfig(second_echo_pass=False)
    every = extract_tr(EchoSet.from_cycle(cyc, ring, later_echoes=True), ring, literal)
    assert len(first) == len(every) == 1
    assert first[0].line == every[0].line
    both = extract_tr(EchoSet.from_cycle(cyc, ring, later_echoes=True), ring, TRConfig())
    assert both[0].line == first[0].line
    assert len(both) == 2
    assert both[1].line.rho == pytest.approx(1.4, abs=0.01)  # every echo 0.4 m behind


def test_domain_tolerance_admits_the_edge_sensor_only_within_it(ring: SensorRing) -> None:
    """Validity (b) with ``domain_tol_deg``: a member whose domain misses the fitted
    perpendicular by less than the tolerance stays; by more, the window stops before it."""
    echoes = EchoSet.from_cycle(wall_cycle(ring, [(0.9, math.pi)]), ring)
    strict = extract_tr(echoes, ring, TRConfig(domain_tol_deg=0.0))[0]
    loose = extract_tr(echoes, ring, TRConfig(domain_tol_deg=2.0))[0]
    assert len(loose.paths) == len(strict.paths) + 1
    for ln, tol in ((strict, 0.0), (loose, 2.0)):
        for tx, rx in ln.paths:
            k = int(np.flatnonzero((echoes.tx == tx) & (echoes.rx == rx))[0])
            off = close_angle(ln.line.theta, float(echoes.axis[k])) - float(echoes.half_width[k])
            assert off <= math.radians(tol) + 1e-9


def test_reciprocity_drops_an_unconfirmed_cross_reading(ring: SensorRing) -> None:
    """A spurious first echo on one cross path of the wall would break TR off (4.3.3); the
    reciprocity check leaves the virtual sensor out, and the wall is one line again."""
    clean = EchoSet.from_cycle(wall_cycle(ring, [(1.0, 0.1)]), ring)
    cross = [k for k in range(clean.count) if clean.tx[k] != clean.rx[k]]
    order = sorted(cross, key=lambda k: float(clean.axis[k]))
    k = order[len(order) // 2]
    bad = (int(clean.tx[k]), int(clean.rx[k]))
    cyc = wall_cycle(ring, [(1.0, 0.1)], extra_m={bad: -0.15})
    echoes = EchoSet.from_cycle(cyc, ring)
    off = extract_tr(echoes, ring, TRConfig(reciprocity_m=0.0))
    assert all(len(ln.paths) < echoes.count - 2 for ln in off)  # broken off at the outlier
    on = extract_tr(echoes, ring, TRConfig())
    assert len(on) == 1
    assert len(on[0].paths) == echoes.count - 2  # both readings of that virtual sensor out
    assert bad not in on[0].paths
    assert bad[::-1] not in on[0].paths
    assert on[0].line.rho == pytest.approx(1.0, abs=0.002)


def test_far_side_minimum_does_not_invalidate_a_ring_arc_window() -> None:
    """Five sensors on a 30° arc of the 0.25 m ring, a wall 1.2 m ahead. Range errors of the
    size of the arc's bend (9 mm) that flatten it make the far-side tangent (perpendicular
    pointing back at the ring) the least F: the literal window is invalid, the valid-side
    local minimum (default) is the wall within a few degrees."""
    phi = np.radians([-15.0, -7.5, 0.0, 7.5, 15.0])
    c = 0.25 * np.c_[np.cos(phi), np.sin(phi)]
    r = tangent_radii(c, 1.2, 0.0)
    bend = c[:, 0] - c[:, 0].mean()
    r = r + 1.6 * bend + np.array([0.0, 1e-3, -1e-3, 0.5e-3, 0.0])  # flattened, and noise
    assert abs(close_angle(solve_exact(c, r)[0].theta, math.pi)) < math.radians(10.0)
    one, n = np.array([0]), np.array([5])
    lo, hi = np.array([math.radians(-15.0)]), np.array([math.radians(15.0)])
    rmin = np.array([r.min()])
    literal = fit_windows(c, r, one, n, lo, hi, rmin, TRConfig(valid_side=False))
    assert not bool(literal.valid[0])
    fit = fit_windows(c, r, one, n, lo, hi, rmin, TRConfig())
    assert bool(fit.valid[0])
    assert abs(close_angle(float(fit.theta[0]), 0.0)) < math.radians(5.0)
    assert float(fit.rho[0]) == pytest.approx(1.2, abs=0.01)
