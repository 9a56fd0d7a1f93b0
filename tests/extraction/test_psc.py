"""PSC (4.3.1) on echo sets whose times of flight come from exact mirror geometry."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sonard.config.extraction import ExtractionConfig, PSCConfig
from sonard.cycles.jsonl import write_cycles
from sonard.cycles.model import Cycle
from sonard.extraction import extract
from sonard.extraction.echoes import EchoSet
from sonard.extraction.psc import (
    connected_components,
    discretise_arcs,
    extract_psc,
    fir_kernel,
    low_pass,
    misfit_tolerance,
    psc_stages,
    tangent_to_members,
)
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.ring import SensorRing

Wall = tuple[tuple[float, float], tuple[float, float]]


def xr4000() -> SensorRing:
    return SensorRing.uniform(
        24,
        0.25,
        math.radians(15.0),
        0.0,
        cone=math.radians(60.0),
        neighbors=3,
        closed=True,
        range_min=0.2,
        range_max=2.0,
        speed_of_sound=343.4,
    )


def wall_echoes(
    ring: SensorRing, walls: list[Wall], direct: bool = True
) -> tuple[Cycle, dict[int, list[tuple[int, int]]]]:
    """First echo of every path off the nearest wall by the mirror construction.

    A direct echo at distance d takes 2d/c; a cross echo tx → wall → rx takes |tx' − rx|/c
    with tx' the mirror image of tx; the reflection point must lie on the wall and inside
    both sensors' cones. Returns the cycle and, per wall, the paths it answered.
    """
    pos, head, half = ring.positions, ring.headings, 0.5 * ring.cone
    recs: list[tuple[int, int, list[float]]] = []
    seen: dict[int, list[tuple[int, int]]] = {}
    for tx, rx in ring.neighbor_pairs():
        if tx == rx and not direct:
            continue
        best, who = math.inf, -1
        for w, (p1, p2) in enumerate(walls):
            a0, b0 = np.array(p1), np.array(p2)
            length = float(np.hypot(*(b0 - a0)))
            u = (b0 - a0) / length
            n = np.array([-u[1], u[0]])
            da, db = float((pos[tx] - a0) @ n), float((pos[rx] - a0) @ n)
            if da * db <= 0.0:
                continue
            ta, tb = float((pos[tx] - a0) @ u), float((pos[rx] - a0) @ u)
            tq = ta + (tb - ta) * abs(da) / (abs(da) + abs(db))
            if not 0.0 <= tq <= length:
                continue
            q = a0 + tq * u
            ok = True
            for s in (tx, rx):
                v = q - pos[s]
                off = math.remainder(math.atan2(v[1], v[0]) - head[s], 2.0 * math.pi)
                ok &= abs(off) <= half
            path = float(np.hypot(*(pos[rx] - (pos[tx] - 2.0 * da * n))))
            if ok and ring.range_min <= 0.5 * path <= ring.range_max and path < best:
                best, who = path, w
        if who >= 0:
            recs.append((tx, rx, [best / ring.speed_of_sound * 1e6]))
            seen.setdefault(who, []).append((tx, rx))
        else:
            recs.append((tx, rx, []))
    return Cycle.from_echo_lists(0, 0.0, recs, ring.count), seen


def true_line(wall: Wall) -> Line:
    return Line.through(*wall)


def near(line: ExtractedLine, truth: Line, drho: float = 0.015, dtheta_deg: float = 2.0) -> bool:
    dt = abs(math.remainder(line.line.theta - truth.theta, 2.0 * math.pi))
    return abs(line.line.rho - truth.rho) <= drho and math.degrees(dt) <= dtheta_deg


def run(
    walls: list[Wall], cfg: PSCConfig | None = None
) -> tuple[list[ExtractedLine], dict[int, list[tuple[int, int]]]]:
    ring = xr4000()
    cycle, seen = wall_echoes(ring, walls)
    return extract_psc(EchoSet.from_cycle(cycle, ring), ring, cfg or PSCConfig()), seen


def test_one_wall_seen_by_many_paths() -> None:
    wall: Wall = ((1.3, -3.0), (0.9, 3.0))  # oblique, ~1.1 m away
    lines, seen = run([wall])
    assert len(seen[0]) >= 6
    assert len(lines) == 1
    (got,) = lines
    assert near(got, true_line(wall))
    assert got.method == "psc"
    assert set(got.paths) <= set(seen[0])
    assert len(got.paths) >= 6
    # the end points lie on the line, span the contributing sensors and are ordered
    d = got.line.distance(np.array([got.p1, got.p2]))
    assert np.all(np.abs(d) < 1e-9)
    assert 0.1 < math.dist(got.p1, got.p2) < 1.0
    assert got.cov.shape == (2, 2)
    assert got.cov[0, 0] > 0.0
    assert got.cov[1, 1] > 0.0


def test_two_walls_at_a_corner() -> None:
    walls: list[Wall] = [((1.2, -3.0), (1.2, 1.0)), ((1.2, 1.0), (-3.0, 1.0))]
    lines, _ = run(walls)
    assert len(lines) == 2
    for w in walls:
        assert sum(near(ln, true_line(w)) for ln in lines) == 1


@pytest.mark.parametrize("tilt_deg", [0.0, 1.5, -1.5])
def test_wall_at_theta_pi_is_one_cluster(tilt_deg: float) -> None:
    t = math.radians(tilt_deg)
    c, s = math.cos(math.pi + t), math.sin(math.pi + t)
    rho = 1.1
    # the wall x cos θ + y sin θ = ρ with θ = π + tilt, from far below to far above
    foot = np.array([rho * c, rho * s])
    d = np.array([-s, c])
    wall: Wall = (tuple(foot - 3.0 * d), tuple(foot + 3.0 * d))  # type: ignore[assignment]
    lines, _ = run([wall])
    assert len(lines) == 1
    assert near(lines[0], Line.normalized(rho, math.pi + t))


def test_cross_echo_only_wall() -> None:
    ring = xr4000()
    wall: Wall = ((1.2, -3.0), (1.2, 3.0))
    cycle, seen = wall_echoes(ring, [wall], direct=False)
    echoes = EchoSet.from_cycle(cycle, ring)
    assert echoes.count >= 6
    assert not echoes.is_direct.any()
    lines = extract_psc(echoes, ring, PSCConfig())
    assert len(lines) == 1
    assert near(lines[0], true_line(wall))
    assert all(a != b for a, b in lines[0].paths)


def test_robust_to_an_outlying_sensor() -> None:
    """4.3.3: one sensor with a grossly wrong reading does not spoil the PSC line."""
    ring = xr4000()
    wall: Wall = ((1.2, -3.0), (1.2, 3.0))
    cycle, _ = wall_echoes(ring, [wall])
    tof = cycle.tof_us.copy()
    bad = (cycle.tx == 0) & (cycle.rx == 0)
    tof[bad, 0] *= 0.6  # sensor 0 reports 0.57 m instead of 0.95 m
    broken = Cycle(cycle.seq, cycle.t, cycle.tx, cycle.rx, tof, cycle.sensor_ok)
    lines = extract_psc(EchoSet.from_cycle(broken, ring), ring, PSCConfig())
    assert any(near(ln, true_line(wall)) for ln in lines)
    assert all(
        not near(ln, true_line(wall), 0.2, 20.0) or near(ln, true_line(wall)) for ln in lines
    )


def test_room_lines() -> None:
    walls: list[Wall] = [
        ((1.5, -1.2), (1.5, 1.0)),
        ((1.5, 1.0), (-1.3, 1.0)),
        ((-1.3, 1.0), (-1.3, -1.2)),
        ((-1.3, -1.2), (1.5, -1.2)),
    ]
    ring = xr4000()
    cycle, _ = wall_echoes(ring, walls)
    echoes = EchoSet.from_cycle(cycle, ring)
    cfg = PSCConfig()
    lines = extract_psc(echoes, ring, cfg)
    assert len(lines) == 4
    for w in walls:
        assert sum(near(ln, true_line(w)) for ln in lines) == 1


def test_ellipse_points_and_tangents() -> None:
    """Cross echo arcs: points on the ellipse, potential lines reflect tx into rx."""
    ring = xr4000()
    cycle, _ = wall_echoes(ring, [((1.2, -3.0), (1.2, 3.0))], direct=False)
    echoes = EchoSet.from_cycle(cycle, ring)
    arcs = discretise_arcs(echoes, ring, 11)
    f1 = ring.positions[echoes.tx][:, None, :]
    f2 = ring.positions[echoes.rx][:, None, :]
    total = np.linalg.norm(arcs.points - f1, axis=-1) + np.linalg.norm(arcs.points - f2, axis=-1)
    np.testing.assert_allclose(
        total, np.broadcast_to(echoes.path_m[:, None], total.shape), atol=1e-9
    )
    n = np.stack([np.cos(arcs.theta), np.sin(arcs.theta)], axis=-1)
    np.testing.assert_allclose(np.sum(arcs.points * n, axis=-1), arcs.rho, atol=1e-9)
    # the tangent is the bisector's normal: equal angles of incidence and reflection
    u1 = (f1 - arcs.points) / np.linalg.norm(f1 - arcs.points, axis=-1, keepdims=True)
    u2 = (f2 - arcs.points) / np.linalg.norm(f2 - arcs.points, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.sum(u1 * n, axis=-1), np.sum(u2 * n, axis=-1), atol=1e-9)
    # arcs limited to the detection domain: bearings from the virtual sensor within ± half
    v = arcs.points - echoes.origin[:, None, :]
    off = np.remainder(np.arctan2(v[..., 1], v[..., 0]) - echoes.axis[:, None] + np.pi, 2 * np.pi)
    assert np.all(np.abs(off - np.pi) <= echoes.half_width[:, None] + 1e-9)


def test_filter_is_zero_phase_unit_gain_and_wraps_theta() -> None:
    cfg = PSCConfig()
    h = fir_kernel(cfg.fir_size, cfg.fir_cutoff)
    np.testing.assert_allclose(h, h[::-1])
    assert h.sum() == pytest.approx(1.0)
    grid = np.zeros((cfg.rho_bins, cfg.theta_bins))
    grid[50, 0] = 1.0
    b = low_pass(grid, cfg)
    assert b.sum() == pytest.approx(1.0)
    assert np.unravel_index(np.argmax(b), b.shape) == (50, 0)
    np.testing.assert_allclose(b[50, 1:6], b[50, -1:-6:-1])  # symmetric across the wrap
    np.testing.assert_allclose(b[45:50, 0], b[55:50:-1, 0])


def test_components_merge_across_theta_wrap() -> None:
    mask = np.zeros((10, 12), dtype=np.bool_)
    mask[3:5, 0] = True
    mask[5, 11] = True  # diagonal neighbour of (4, 0) across the edge
    mask[8, 6] = True
    labels, count = connected_components(mask)
    assert count == 2
    assert labels[3, 0] == labels[5, 11] != labels[8, 6]


def test_dispatcher_excludes_faulty_sensors() -> None:
    ring = xr4000()
    walls: list[Wall] = [((1.2, -3.0), (1.2, 3.0))]
    cycle, _ = wall_echoes(ring, walls)
    exclude = np.zeros(24, dtype=np.bool_)
    exclude[0] = True
    lines = extract(cycle, ring, ExtractionConfig(), ["psc"], exclude)
    assert len(lines) == 1
    assert all(0 not in p for p in lines[0].paths)
    assert near(lines[0], true_line(walls[0]))
    with pytest.raises(ValueError, match="unknown extractor"):
        extract(cycle, ring, ExtractionConfig(), ["hough"])


def test_stages_point_membership_matches_paths() -> None:
    ring = xr4000()
    cycle, _ = wall_echoes(ring, [((1.2, -3.0), (1.2, 1.0)), ((1.2, 1.0), (-3.0, 1.0))])
    echoes = EchoSet.from_cycle(cycle, ring)
    st = psc_stages(echoes, ring, PSCConfig())
    for k, ln in enumerate(st.lines):
        rows = np.nonzero((st.point_cluster == k).any(axis=1))[0]
        assert set(zip(echoes.tx[rows].tolist(), echoes.rx[rows].tolist(), strict=True)) == set(
            ln.paths
        )
    assert st.grid_a.sum() <= echoes.count * 11
    assert st.labels.max() >= len(st.lines)


def _line(
    rho: float, theta_deg: float, p1: tuple[float, float], p2: tuple[float, float]
) -> ExtractedLine:
    return ExtractedLine("psc", Line.normalized(rho, math.radians(theta_deg)), np.eye(2), p1, p2)


def test_corner_phantom_detection() -> None:
    from sonard.extraction.psc import corner_lines

    walls = [
        _line(1.2, 0.0, (1.2, 0.2), (1.2, 0.8)),
        _line(1.0, 90.0, (0.3, 1.0), (0.9, 1.0)),
    ]
    # the line through the corner (1.2, 1.0) perpendicular to its bearing from the robot
    b = math.atan2(1.0, 1.2)
    rho = 1.2 * math.cos(b) + 1.0 * math.sin(b)
    phantom = _line(rho, math.degrees(b), (1.17, 1.04), (1.23, 0.96))
    parallel = _line(1.25, 0.0, (1.25, 0.9), (1.25, 1.1))  # a wall piece, not oblique
    drop = corner_lines([*walls, phantom, parallel], 0.1)
    assert drop.tolist() == [False, False, True, False]
    assert not corner_lines([walls[0], phantom], 0.1).any()


def test_corner_phantom_with_one_wall_extracted() -> None:
    """Only the wall x = 1.2 was extracted: the phantom at the corner (1.2, 1.0) lies on its
    line beyond its segment and is oblique to it; the wall and a wall in front are kept."""
    from sonard.extraction.psc import corner_lines_one_wall

    wall = _line(1.2, 0.0, (1.2, 0.2), (1.2, 0.8))
    b = math.atan2(1.0, 1.2)
    rho = 1.2 * math.cos(b) + 1.0 * math.sin(b)
    phantom = _line(rho, math.degrees(b), (1.17, 1.04), (1.23, 0.96))
    other = _line(1.0, 90.0, (-0.5, 1.0), (0.2, 1.0))  # a real wall, its midpoint far away
    assert corner_lines_one_wall([wall, phantom, other], 0.1).tolist() == [False, True, False]
    # inside the wall's segment (not at its end) it is no corner of that wall
    inner = _line(1.2 * math.cos(0.6) + 0.5 * math.sin(0.6), math.degrees(0.6),
                  (1.19, 0.52), (1.21, 0.48))
    assert not corner_lines_one_wall([wall, inner], 0.1).any()
    # the robot's own walls: two perpendicular walls do not drop each other
    a = _line(1.0, 0.0, (1.0, -0.3), (1.0, 0.3))
    c = _line(1.0, 90.0, (-0.3, 1.0), (0.3, 1.0))
    assert not corner_lines_one_wall([a, c], 0.1).any()


def test_simulated_office_locations() -> None:
    """The simulated office's 17 locations: walls answered by ≥ 6 paths are found, and
    almost every line lies on a wall (the bench's rule, tools/bench_extraction.py)."""
    from sonard.config.model import SonardConfig
    from sonard.sim.simulator import Simulator

    cfg = SonardConfig()
    sim = Simulator(cfg, "office", noise=True, seed=1, path="locations", cycles_per_location=1)
    env = sim.scenario.environment
    walls_found = walls_total = lines_total = lines_ok = 0
    for loc in range(len(sim.scenario.locations)):
        sc = sim.cycle(loc)
        truth = [
            Line.through(
                tuple(sc.truth.to_local(env.p1[s][None, :])[0]),  # type: ignore[arg-type]
                tuple(sc.truth.to_local(env.p2[s][None, :])[0]),  # type: ignore[arg-type]
            )
            for s in range(env.segment_count)
        ]
        first = sc.echoes.feature[:, 0]
        count = np.bincount(
            first[(first >= 0) & (first < env.segment_count)], minlength=env.segment_count
        )
        lines = extract(sc.cycle, sim.ring, cfg.extraction, ["psc"])
        lines_total += len(lines)
        lines_ok += sum(any(near(ln, t, 0.05, 6.0) for t in truth) for ln in lines)
        for s in np.flatnonzero(count >= 6):
            walls_total += 1
            walls_found += any(near(ln, truth[s], 0.05, 6.0) for ln in lines)
    assert walls_total >= 30
    assert walls_found >= 0.85 * walls_total
    assert lines_ok >= 0.85 * lines_total


@pytest.mark.parametrize(("seed", "loc"), [(22, 8), (27, 12), (28, 8)])
def test_wall_next_to_a_corner_is_not_tilted(seed: int, loc: int) -> None:
    """Office cycles where a concave corner 2–3 cm behind a wall's end used to pass as wall
    echoes (misfit ≤ 0.03 m) and tilted PSC's line by 7.7–8.4°: with max_residual_m = 0.02 and
    no line from fewer than min_paths fitting echoes, every line near a wall is within the
    dissertation's 7.4°."""
    from sonard.config.model import SonardConfig
    from sonard.sim.simulator import Simulator

    cfg = SonardConfig()
    sim = Simulator(cfg, "office", noise=True, seed=seed, path="locations", cycles_per_location=1)
    env = sim.scenario.environment
    for k in range(loc):
        sc = sim.cycle(k)
    truth = [
        Line.through(
            tuple(sc.truth.to_local(env.p1[s][None, :])[0]),  # type: ignore[arg-type]
            tuple(sc.truth.to_local(env.p2[s][None, :])[0]),  # type: ignore[arg-type]
        )
        for s in np.flatnonzero(env.sonar_visible)
    ]
    lines = extract(sc.cycle, sim.ring, cfg.extraction, ["psc"])
    assert lines
    for ln in lines:
        for t in truth:
            if near(ln, t, 0.05, 10.0):
                assert near(ln, t, 0.05, 7.4)


def test_plot_cycle_cli(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    ring = xr4000()
    cycle, _ = wall_echoes(ring, [((1.2, -3.0), (1.2, 1.0)), ((1.2, 1.0), (-3.0, 1.0))])
    cycle = Cycle(5, 1.0, cycle.tx, cycle.rx, cycle.tof_us, cycle.sensor_ok)
    src = tmp_path / "cycles.jsonl"
    with src.open("w") as fh:
        write_cycles(fh, [cycle])
    out = tmp_path / "fig.png"
    cmd = [
        sys.executable,
        "-m",
        "sonard",
        "plot",
        "cycle",
        str(src),
        "--seq",
        "5",
        "--out",
        str(out),
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "2 psc" in done.stdout
    bad = subprocess.run(
        [*cmd[:-4], "--seq", "6", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert bad.returncode == 2
    assert "no cycle with seq 6" in bad.stderr


def test_centre_covariance_is_the_spread_over_the_echoes() -> None:
    """``covariance = "centre"``: eq. 4.17's spread divided by the cluster's echo count."""
    wall: Wall = ((1.3, -3.0), (0.9, 3.0))
    spread, _ = run([wall])
    centre, _ = run([wall], PSCConfig(covariance="centre"))
    assert len(spread) == len(centre) == 1
    a, b = spread[0], centre[0]
    assert a.line == b.line
    assert np.allclose(b.cov * len(a.paths), a.cov)
    assert math.sqrt(a.cov[1, 1]) > 0.05  # the spread of the points: several degrees
    assert math.sqrt(b.cov[1, 1]) < math.sqrt(a.cov[1, 1]) / 2


def test_lines_identical_to_the_saved_reference() -> None:
    """The office locations, noise seed 1: the lines of the PSC before its per-geometry tables
    and sparse filter (tests/extraction/data/psc_office_seed1.json), to rounding; the cluster
    centres of the text (``fit_rounds = 0``: the reference predates the member fit)."""
    import json

    from sonard.config.load import load_config
    from sonard.extraction import echo_set
    from sonard.sim.simulator import Simulator

    ref = json.loads((Path(__file__).parent / "data" / "psc_office_seed1.json").read_text())
    cfg = load_config(None)
    sim = Simulator(cfg, "office", noise=True, seed=1, path="locations", cycles_per_location=1)
    assert len(sim.scenario.locations) == len(ref["cycles"])
    for loc, want in enumerate(ref["cycles"]):
        echoes = echo_set(sim.cycle(loc).cycle, sim.ring, cfg.extraction)
        got = extract_psc(echoes, sim.ring, cfg.extraction.psc.model_copy(
            update={"fit_rounds": 0}))
        assert len(got) == len(want), f"location {loc + 1}"
        for ln, w in zip(got, want, strict=True):
            assert [list(p) for p in ln.paths] == w["paths"]
            np.testing.assert_allclose(
                [ln.line.rho, ln.line.theta, *ln.p1, *ln.p2],
                [w["rho"], w["theta"], *w["p1"], *w["p2"]],
                rtol=0.0, atol=1e-12,
            )
            np.testing.assert_allclose(ln.cov, w["cov"], rtol=1e-9, atol=1e-15)


def _turned_wall(normal_deg: float, dist: float = 1.2, half: float = 1.5) -> Wall:
    n = (math.cos(math.radians(normal_deg)), math.sin(math.radians(normal_deg)))
    t = (-n[1], n[0])
    return ((dist * n[0] - half * t[0], dist * n[1] - half * t[1]),
            (dist * n[0] + half * t[0], dist * n[1] + half * t[1]))


@pytest.mark.parametrize("normal_deg", [3.75, 7.0, 11.25, -40.0])
def test_member_fit_removes_the_centre_bias_off_the_sensor_axes(normal_deg: float) -> None:
    """A wall whose normal lies between sensor axes: the cluster centre (4.15, 4.16) is off
    by up to a few degrees (the hearing paths are not symmetric about the normal); the fit of
    the member echoes' tangency conditions (fit_lines) puts the line where the echoes are."""
    wall = _turned_wall(normal_deg)
    truth = true_line(wall)
    centre, _ = run([wall], PSCConfig(fit_rounds=0))
    fitted, _ = run([wall], PSCConfig(fit_rounds=4, fit_keep_k=0.0, covariance="fit"))
    assert len(centre) == len(fitted) == 1
    c, f = centre[0], fitted[0]
    assert f.paths == c.paths  # the same cluster
    err = abs(math.degrees(math.remainder(f.line.theta - truth.theta, 2.0 * math.pi)))
    assert err < 0.01
    assert abs(f.line.rho - truth.rho) < 1e-4
    # its covariance: positive definite, the fit's (a fraction of a degree, not eq. 4.17's)
    assert np.all(np.linalg.eigvalsh(f.cov) > 0.0)
    assert math.sqrt(f.cov[1, 1]) < math.sqrt(c.cov[1, 1])
    # the end points are on the fitted line
    for p in (f.p1, f.p2):
        assert abs(p[0] * math.cos(f.line.theta) + p[1] * math.sin(f.line.theta)
                   - f.line.rho) < 1e-9


def test_member_fit_bias_is_real_for_the_text_centre() -> None:
    """The defect the fit addresses: some off-axis heading puts the text's centre > 1° off."""
    worst = 0.0
    for normal_deg in (3.75, 7.0, 11.25):
        wall = _turned_wall(normal_deg)
        (c,), _ = run([wall], PSCConfig(fit_rounds=0))
        err = math.remainder(c.line.theta - true_line(wall).theta, 2.0 * math.pi)
        worst = max(worst, abs(math.degrees(err)))
    assert worst > 1.0


def test_member_fit_keeps_the_centre_angle_within_its_own_uncertainty() -> None:
    """fit_keep_k: a fitted θ within that many σθ of the centre's keeps the centre's θ (ρ is
    still fitted); a huge keep_k therefore leaves θ alone."""
    wall = _turned_wall(7.0)
    (c,), _ = run([wall], PSCConfig(fit_rounds=0))
    (k,), _ = run([wall], PSCConfig(fit_rounds=4, fit_keep_k=1e6))
    assert k.line.theta == c.line.theta
    assert abs(k.line.rho - true_line(wall).rho) <= abs(c.line.rho - true_line(wall).rho) + 1e-6


def test_misfit_tolerance_grows_with_the_lever_arm_only() -> None:
    """max(max_residual_m, span · tan(max_residual_deg)): a ring cluster (three sensors, feet
    0.13 m apart; five sensors 0.25 m) keeps the fixed 0.02 m, a flat face's 0.6 m span gets
    0.6 · tan 3° = 31 mm, and 0° is the fixed test everywhere."""
    cfg = PSCConfig()
    tol = misfit_tolerance(cfg, np.array([0.0, 0.13, 0.25, 0.6]))
    assert tol.tolist()[:3] == [0.02, 0.02, 0.02]
    assert tol[3] == pytest.approx(0.6 * math.tan(math.radians(3.0)))
    off = misfit_tolerance(cfg.model_copy(update={"max_residual_deg": 0.0}), np.array([5.0]))
    assert off.tolist() == [0.02]


def test_a_line_its_paths_do_not_fit_is_dropped() -> None:
    """tangent_to_members keeps every line PSC extracts on the office (each is the common
    tangent of its paths' echoes within 0.02 m) and drops the same lines moved 3 cm along
    their normals (every path then misfits by 6 cm), unless the misfit test is off."""
    from dataclasses import replace

    from sonard.config.model import SonardConfig
    from sonard.sim.simulator import Simulator

    cfg = SonardConfig()
    sim = Simulator(cfg, "office", noise=True, seed=1, path="locations", cycles_per_location=1)
    kept = moved_kept = total = 0
    off = cfg.extraction.psc.model_copy(update={"max_residual_m": 0.0})
    for loc in range(len(sim.scenario.locations)):
        echoes = EchoSet.from_cycle(sim.cycle(loc).cycle, sim.ring)
        lines = extract_psc(echoes, sim.ring, cfg.extraction.psc)
        moved = [replace(ln, line=Line.normalized(ln.line.rho + 0.03, ln.line.theta))
                 for ln in lines]
        total += len(lines)
        kept += len(tangent_to_members(lines, echoes, sim.ring, cfg.extraction.psc))
        moved_kept += len(tangent_to_members(moved, echoes, sim.ring, cfg.extraction.psc))
        assert tangent_to_members(moved, echoes, sim.ring, off) == moved
    assert total > 30
    assert kept == total
    assert moved_kept == 0
