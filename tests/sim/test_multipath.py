"""The harsh simulator's additions (issue 14): air temperature error, two-bounce ghosts,
rough-surface returns beyond the specular condition, crosstalk in a firing group
(sonard.sim.multipath, sonard.sim.simulator; docs/simulation.md section 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.model import SonardConfig
from sonard.geometry.pose import Pose2
from sonard.geometry.sound import speed_of_sound
from sonard.maps.model import LineMap, MapSegment
from sonard.sim.acoustics import PathEchoes, Radiation, simulate_echoes
from sonard.sim.environment import Environment
from sonard.sim.multipath import (
    _World,
    crosstalk_candidates,
    crosstalk_echoes,
    crosstalk_heard_by,
    crosstalk_pairs,
    crosstalk_sources,
    ghost_echoes,
    rough_echoes,
)
from sonard.sim.noise import HARSH
from sonard.sim.scenarios import map_scenario
from sonard.sim.schedule import FiringSchedule
from sonard.sim.simulator import Simulator

QUIET = {"tof_sigma_us": 0.0, "dropout_prob": 0.0, "spurious_prob": 0.0}
EFFECTS = ("temperature_offset_max_k", "ghost_gain", "rough_gain", "crosstalk_prob")


def _cfg(**sim: float) -> SonardConfig:
    base = SonardConfig()
    return base.model_copy(update={"sim": base.sim.model_copy(update={**QUIET, **sim})})


def _scene(*segs: tuple[tuple[float, float], tuple[float, float]]) -> Environment:
    return Environment.from_segments(list(segs))


def _static(cfg: SonardConfig, env_segs: list[MapSegment], seed: int = 1) -> Simulator:
    return Simulator(cfg, map_scenario(LineMap(segments=tuple(env_segs))), seed=seed,
                     pose=Pose2(0.0, 0.0, 0.0))


def test_effects_are_off_by_default_and_on_at_the_harsh_level() -> None:
    sim = SonardConfig().sim
    for key in EFFECTS:
        assert getattr(sim, key) == 0.0
        assert HARSH[key] > 0.0


def test_default_level_cycles_are_those_of_the_noise_model_alone() -> None:
    """With the new keys at 0 a cycle is the first-order geometry through EchoNoise with the
    cycle's generator, as before the additions (bit for bit: other benches depend on it)."""
    cfg = SonardConfig()
    sim = Simulator(cfg, "office", seed=3, path="locations")
    for seq in (0, 4):
        cyc = sim.cycle(seq)
        want = sim.echo_noise.apply(cyc.echoes.tof_us(sim.c), np.random.default_rng([3, seq]))
        np.testing.assert_array_equal(cyc.cycle.tof_us, want)
    assert sim.c_air == sim.c
    assert sim.temperature_offset_k == 0.0


def test_air_temperature_error_scales_every_time_of_flight_and_is_seeded_per_run() -> None:
    cfg = _cfg(temperature_offset_max_k=10.0)
    offsets = []
    for seed in (1, 2, 3):
        sim = Simulator(cfg, "office", seed=seed, path="locations")
        assert 0.0 < abs(sim.temperature_offset_k) <= 10.0
        c_true = speed_of_sound(cfg.sensors.temperature_c + sim.temperature_offset_k)
        for seq in (0, 5):  # one offset for the whole run
            cyc = sim.cycle(seq)
            nominal = cyc.echoes.tof_us(sim.c)
            fin = np.isfinite(nominal)
            ratio = cyc.cycle.tof_us[fin] / nominal[fin]
            np.testing.assert_allclose(ratio, sim.c / c_true, rtol=1e-12)
        offsets.append(sim.temperature_offset_k)
        again = Simulator(cfg, "office", seed=seed, path="locations")
        assert again.temperature_offset_k == sim.temperature_offset_k
    assert len(set(offsets)) == 3
    # 10 K warmer: sound 1.7 % faster, times 1.7 % shorter
    assert speed_of_sound(30.0) / speed_of_sound(20.0) == pytest.approx(1.0169, abs=2e-4)


def _gap_walls(gap: float) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Two perpendicular walls at x = 1 and y = 1 stopping ``gap`` short of meeting."""
    return [((1.0, -1.0), (1.0, 1.0 - gap)), ((-1.0, 1.0), (1.0 - gap, 1.0))]


def test_two_bounce_ghost_by_the_image_method() -> None:
    """Sensors looking at (1, 1) hear nothing first-order (the walls' perpendiculars are 45°
    off and the walls do not meet: no corner), but the sound bounces off both walls: the
    path length is |tx_AB − rx| with tx_AB = 2·(1, 1) − tx, the point reflection in the
    virtual corner."""
    ring = SonardConfig().sensors.ring()
    env = _scene(*_gap_walls(0.02))
    assert env.corner_count == 0
    poses = np.zeros((ring.count, 3))
    geo = simulate_echoes(ring, env, poses)
    rad = Radiation.for_cone(0.5 * ring.cone)
    rows, length = ghost_echoes(ring, env, _World.of(ring, poses), rad, 1.0)
    assert rows.size >= 4
    pos = ring.positions
    for r, ln in zip(rows, length, strict=True):
        tx, rx = ring.paths.tx[r], ring.paths.rx[r]
        image = 2.0 * np.array([1.0, 1.0]) - pos[tx]
        assert ln == pytest.approx(float(np.hypot(*(image - pos[rx]))), abs=1e-9)
        assert math.degrees(ring.headings[tx]) == pytest.approx(45.0, abs=16.0)
        assert not np.isfinite(geo.length_m[r, 0])
    # a gap too wide for the reflection points, a wall across the legs, no amplitude: none
    assert ghost_echoes(ring, _scene(*_gap_walls(0.3)), _World.of(ring, poses), rad,
                        1.0)[0].size == 0
    blocked = _scene(*_gap_walls(0.02), ((0.5, 0.3), (0.3, 0.5)))
    assert ghost_echoes(ring, blocked, _World.of(ring, poses), rad, 1.0)[0].size == 0
    assert ghost_echoes(ring, env, _World.of(ring, poses), rad, 0.3)[0].size == 0


def test_two_walls_of_a_corner_give_no_ghost_besides_the_corner_echo() -> None:
    ring = SonardConfig().sensors.ring()
    env = _scene(*_gap_walls(0.0))
    assert env.corner_count == 1
    poses = np.zeros((ring.count, 3))
    rows, _ = ghost_echoes(ring, env, _World.of(ring, poses),
                           Radiation.for_cone(0.5 * ring.cone), 1.0)
    assert rows.size == 0


def test_ghosts_reach_the_cycle_only_when_switched_on() -> None:
    segs = [MapSegment(a, b) for a, b in _gap_walls(0.02)]
    off = _static(_cfg(), segs).cycle(0).cycle.tof_us
    on_sim = _static(_cfg(ghost_gain=1.0), segs)
    on = on_sim.cycle(0).cycle.tof_us
    new = np.isfinite(on[:, 0]) & ~np.isfinite(off[:, 0])
    assert new.sum() >= 4
    np.testing.assert_allclose(on[new, 0] * on_sim.c * 1e-6, 2.0 * (math.sqrt(2) - 0.25),
                               atol=0.02)


def _brute_rough(ring_pos: np.ndarray, heads: np.ndarray, tx: int, rx: int,
                 wall: tuple[np.ndarray, np.ndarray], half: float) -> float:
    """Least |tx − P| + |P − rx| over points of the wall inside both cones (dense samples)."""
    a, b = wall
    pts = a[None, :] + np.linspace(0.0, 1.0, 40001)[:, None] * (b - a)[None, :]
    ok = np.ones(pts.shape[0], dtype=bool)
    for k in (tx, rx):
        v = pts - ring_pos[k]
        off = np.angle(np.exp(1j * (np.arctan2(v[:, 1], v[:, 0]) - heads[k])))
        ok &= np.abs(off) <= half
    if not ok.any():
        return math.nan
    d = np.hypot(*(pts - ring_pos[tx]).T) + np.hypot(*(pts - ring_pos[rx]).T)
    return float(d[ok].min())


def test_rough_wall_returns_from_the_nearest_point_inside_the_cones() -> None:
    """A wall whose perpendicular lies outside a sensor's cone gives no specular echo; a rough
    one scatters back from the nearest point of it both cones cover (checked against dense
    sampling), weak (only near walls), and only where the specular condition fails."""
    ring = SonardConfig().sensors.ring()
    half = 0.5 * ring.cone
    env = _scene(((0.55, -2.0), (0.55, 2.0)))  # 0.3 m in front of sensor 0
    poses = np.zeros((ring.count, 3))
    geo = simulate_echoes(ring, env, poses)
    rad = Radiation.for_cone(half)
    w = _World.of(ring, poses)
    rows, length = rough_echoes(ring, env, w, geo, rad, 100.0, np.random.default_rng(1))
    assert rows.size > 0
    paths = ring.paths
    pos, heads = w.spos, ring.headings
    assert not np.isfinite(geo.length_m[rows, 0]).any()  # no specular echo on these paths
    for r, ln in list(zip(rows, length, strict=True))[:: max(1, rows.size // 8)]:
        want = _brute_rough(pos, heads, int(paths.tx[r]), int(paths.rx[r]),
                            (env.p1[0], env.p2[0]), half)
        assert ln == pytest.approx(want, abs=3e-4)
    # sensor 3 looks 45° off the normal: its diffuse point is on its cone edge, 15° off
    direct3 = paths.lookup(np.array([3]), np.array([3]))[0]
    d3 = 0.55 - pos[3, 0]
    assert direct3 in rows
    assert length[list(rows).index(direct3)] == pytest.approx(2 * d3 / math.cos(
        math.radians(15.0)), abs=1e-9)
    # weak: at the harsh level's gain a wall 1.2 m away returns nothing diffuse
    far = _scene(((1.45, -2.0), (1.45, 2.0)))
    far_geo = simulate_echoes(ring, far, poses)
    assert rough_echoes(ring, far, w, far_geo, rad, HARSH["rough_gain"],
                        np.random.default_rng(1))[0].size == 0


def test_rough_returns_are_seeded_by_their_speckle() -> None:
    cfg = _cfg(rough_gain=0.3)
    segs = [MapSegment((0.55, -2.0), (0.55, 2.0)), MapSegment((-2.0, 0.6), (2.0, 0.6))]
    runs = {seed: [_static(cfg, segs, seed).cycle(k).cycle.tof_us for k in range(3)]
            for seed in (1, 2)}
    again = [_static(cfg, segs, 1).cycle(k).cycle.tof_us for k in range(3)]
    for a, b in zip(runs[1], again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(a, b, equal_nan=True)
               for a, b in zip(runs[1], runs[2], strict=True))
    clean = _static(_cfg(), segs).cycle(0).cycle.tof_us
    assert np.isfinite(runs[1][0]).sum() > np.isfinite(clean).sum()


def test_crosstalk_is_the_group_neighbours_echo_heard_by_the_receiver() -> None:
    cfg = SonardConfig()
    ring = cfg.sensors.ring()
    sim = Simulator(cfg, "office", seed=1, path="locations")
    env = sim.scenario.environment
    poses = sim.sensor_poses(0.0)
    geo = simulate_echoes(ring, env, poses)
    groups = FiringSchedule.for_ring(ring).group_of()
    w = _World.of(ring, poses)
    rows, length = crosstalk_echoes(ring, env, w, geo, groups, 1.0, np.random.default_rng(5))
    assert rows.size > 20
    paths = ring.paths
    early = 0
    for r, ln in zip(rows, length, strict=True):
        tx = int(paths.tx[r])
        # some member m ≠ tx of tx's group whose direct echo, reflected at its specular
        # point, reaches rx over exactly this length
        fits = []
        for m in np.flatnonzero(groups == groups[tx]):
            if m == tx:
                continue
            own = paths.lookup(np.array([m]), np.array([m]))[0]
            lm = geo.length_m[own, 0]
            if not np.isfinite(lm):
                continue
            fits.append(0.5 * lm + float(np.hypot(*(_foot(env, geo, own, w.spos[m])
                                                     - w.rpos[r]))))
        assert min(abs(f - ln) for f in fits) < 1e-9
        early += int(not np.isfinite(geo.length_m[r, 0]) or ln < geo.length_m[r, 0])
    assert early > 0  # sometimes earlier than the path's own echo (or its only one)


def _foot(env: Environment, geo: object, own: int, src: np.ndarray) -> np.ndarray:
    f = int(geo.feature[own, 0])  # type: ignore[attr-defined]
    if f >= env.segment_count:
        return np.asarray(env.corners[f - env.segment_count])
    a, b = env.p1[f], env.p2[f]
    d = (b - a) / np.hypot(*(b - a))
    return np.asarray(a + float(np.dot(src - a, d)) * d)


def test_crosstalk_is_seeded_and_rare_at_the_harsh_level() -> None:
    cfg = _cfg(crosstalk_prob=HARSH["crosstalk_prob"])
    sims = {s: Simulator(cfg, "office", seed=s, path="locations") for s in (1, 2)}
    clean = Simulator(_cfg(), "office", seed=1, path="locations")
    a = [sims[1].cycle(k).cycle.tof_us for k in range(4)]
    b = [sims[2].cycle(k).cycle.tof_us for k in range(4)]
    c = [clean.cycle(k).cycle.tof_us for k in range(4)]
    again = Simulator(cfg, "office", seed=1, path="locations")
    for k in range(4):
        np.testing.assert_array_equal(a[k], again.cycle(k).cycle.tof_us)
    changed = sum(int((~np.isclose(x, y, equal_nan=True)).any(axis=1).sum())
                  for x, y in zip(a, c, strict=True))
    assert 0 < changed < 0.1 * 4 * clean.ring.paths.count
    assert any(not np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b, strict=True))


def test_harsh_level_runs_and_noise_off_switches_every_effect_off() -> None:
    cfg = _cfg(**HARSH)
    sim = Simulator(cfg, "office", seed=1, path="locations")
    cyc = sim.cycle(0)
    assert np.isfinite(cyc.cycle.tof_us).any()
    quiet = Simulator(cfg, "office", seed=1, path="locations", noise=False)
    np.testing.assert_array_equal(quiet.cycle(0).cycle.tof_us, cyc.echoes.tof_us(sim.c))


class _EveryMember(np.random.Generator):
    """Uniform draws that hit every path and pick the member of slot ``j`` (the simulator's
    crosstalk made deterministic, one member at a time)."""

    def __init__(self, size: np.ndarray, j: int) -> None:
        super().__init__(np.random.PCG64(0))
        self._draws = [np.zeros(size.shape[0]), (j + 0.5) / np.maximum(size, 1)]

    def random(self, size: object = None, dtype: object = None, out: object = None) -> object:  # noqa: ARG002
        return self._draws.pop(0)


def test_crosstalk_candidates_are_every_members_crosstalk_of_the_simulator() -> None:
    """crosstalk_candidates (the fault model's "may be heard") is crosstalk_echoes with
    every path hit by each member of its group in turn; on a subset of paths it gives those
    paths' entries, in the same order, and needs only the direct echoes of the members
    crosstalk_pairs names."""
    cfg = SonardConfig()
    ring = cfg.sensors.ring()
    sim = Simulator(cfg, "office", seed=1, path="locations")
    env = sim.scenario.environment
    groups = FiringSchedule.for_ring(ring).group_of()
    size = np.bincount(groups)[groups[ring.paths.tx]] - 1
    for k in (0, 3, 7):
        poses = sim.sensor_poses(0.3 * k)
        geo = simulate_echoes(ring, env, poses)
        w = _World.of(ring, poses)
        want_p, want_l = [], []
        for j in range(int(size.max())):
            p, ln = crosstalk_echoes(ring, env, w, geo, groups, 1.0, _EveryMember(size, j))
            want_p.append(p[j < size[p]])
            want_l.append(ln[j < size[p]])
        rows, length = crosstalk_candidates(ring, env, w, geo, groups, np.arange(ring.paths.count))
        np.testing.assert_array_equal(rows, np.concatenate(want_p))
        np.testing.assert_array_equal(length, np.concatenate(want_l))
        sub = np.array([2, 17, 40, 41, 100, 150])
        only = np.zeros_like(geo.length_m) + np.nan
        members = np.unique(crosstalk_pairs(ring, groups, sub)[1])
        own = ring.paths.lookup(members, members)
        only[own] = geo.length_m[own]
        part = PathEchoes(only, geo.feature, geo.segment_count)
        r2, l2 = crosstalk_candidates(ring, env, w, part, groups, sub)
        keep = np.isin(rows, sub)
        np.testing.assert_array_equal(r2, rows[keep])
        np.testing.assert_array_equal(l2, length[keep])


def test_compiled_rough_returns_equal_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """The diffuse returns in the compiled kernel (_acousticsc.rough) are the numpy code's,
    bit for bit (the same speckle draws), on poses all over the office at three gains."""
    from sonard.sim import acoustics

    if acoustics._acousticsc is None:  # pragma: no cover - no compiler at install time
        pytest.skip("compiled kernel not built")
    from tests.conftest import numpy_is_libm

    cfg = SonardConfig()
    ring = cfg.sensors.ring()
    env = Simulator(cfg, "office", seed=1, path="locations").scenario.environment
    rad = Radiation.for_cone(0.5 * ring.cone)
    rng = np.random.default_rng(1)
    lo, hi = env.p1.min(axis=0), env.p1.max(axis=0)
    total = 0
    for i in range(60):
        pose = np.array([*rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)])
        poses = pose + rng.normal(0.0, 0.01, (ring.count, 3))
        geo = simulate_echoes(ring, env, poses, radiation=rad)
        w = _World.of(ring, poses)
        for gain in (0.1, 0.3, 1.0):
            got = rough_echoes(ring, env, w, geo, rad, gain, np.random.default_rng(i))
            with monkeypatch.context() as m:
                m.setattr(acoustics, "_acousticsc", None)
                want = rough_echoes(ring, env, w, geo, rad, gain, np.random.default_rng(i))
            np.testing.assert_array_equal(got[0], want[0])
            if numpy_is_libm():
                np.testing.assert_array_equal(got[1], want[1])
            else:  # pragma: no cover - numpy's SIMD trigonometry (AVX-512)
                np.testing.assert_allclose(got[1], want[1], rtol=0.0, atol=1e-12)
            total += got[0].size
    assert total > 1000


def test_compiled_world_equals_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """_World.of through acoustics' compiled world kernel is the numpy code's, bit for bit."""
    from sonard.sim import acoustics
    from tests.conftest import numpy_is_libm

    if acoustics._acousticsc is None or not numpy_is_libm():  # pragma: no cover
        pytest.skip("compiled kernel not built or numpy's trigonometry is not libm's")
    ring = SonardConfig().sensors.ring()
    poses = np.random.default_rng(2).normal(0.0, 2.0, (ring.count, 3))
    got = _World.of(ring, poses)
    with monkeypatch.context() as m:
        m.setattr(acoustics, "_acousticsc", None)
        want = _World.of(ring, poses)
    for name in ("tpos", "rpos", "th", "rh", "direct", "spos"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


def test_compiled_crosstalk_equals_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """The crosstalk sources and the pairing of sources with paths (_acousticsc.xt_sources,
    xt_heard) give the numpy code's entries, bit for bit and in its order; with every
    sensor's source given, crosstalk_heard_by is crosstalk_candidates."""
    from sonard.sim import acoustics

    if acoustics._acousticsc is None:  # pragma: no cover - no compiler at install time
        pytest.skip("compiled kernel not built")
    cfg = SonardConfig()
    ring = cfg.sensors.ring()
    sim = Simulator(cfg, "office", seed=1, path="drive")
    env = sim.scenario.environment
    groups = FiringSchedule.for_ring(ring).group_of()
    every = np.arange(ring.count)
    sub = np.array([0, 1, 5, 40, 41, 90, 120, 167])
    total = 0
    for t in (0.0, 4.0, 9.0, 17.0):
        poses = sim.sensor_poses(t)
        geo = simulate_echoes(ring, env, poses)
        w = _World.of(ring, poses)
        got = [crosstalk_candidates(ring, env, w, geo, groups, sub),
               crosstalk_heard_by(ring, w, groups, sub,
                                  *crosstalk_sources(ring, env, w, geo, every))]
        with monkeypatch.context() as m:
            m.setattr(acoustics, "_acousticsc", None)
            want = crosstalk_candidates(ring, env, w, geo, groups, sub)
            got.append(crosstalk_heard_by(ring, w, groups, sub,
                                          *crosstalk_sources(ring, env, w, geo, every)))
        total += want[0].size
        for rows, length in got:
            np.testing.assert_array_equal(rows, want[0])
            np.testing.assert_array_equal(length, want[1])
    assert total > 10
