"""Relocalisation (issue #14): global localisation against a line map, at start and when lost."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.config.localization import LocalizationConfig
from sonard.config.model import SonardConfig
from sonard.cycles.model import Cycle
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.localization import Localizer
from sonard.localization.measurement import TargetArrays
from sonard.localization.relocalise import (
    Relocalised,
    Relocaliser,
    expected,
    explained,
    line_poses,
    pair_poses,
)
from sonard.mapping.types import MapTarget
from sonard.pipeline import CycleProcessor
from sonard.sim.acoustics import simulated_distances
from sonard.sim.environment import Environment
from sonard.sim.noise import HARSH
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator
from tests.localization._scene import observe, wall

ROOT = Path(__file__).resolve().parents[2]

# an L-shaped room: no symmetry that maps it onto itself
ROOM = [
    wall(0, (0.0, 0.0), (4.0, 0.0)),
    wall(1, (4.0, 0.0), (4.0, 2.0)),
    wall(2, (4.0, 2.0), (2.0, 2.0)),
    wall(3, (2.0, 2.0), (2.0, 3.0)),
    wall(4, (2.0, 3.0), (0.0, 3.0)),
    wall(5, (0.0, 3.0), (0.0, 0.0)),
]


def test_a_pair_of_lines_gives_the_pose() -> None:
    """Two non-parallel lines matched to two walls fix the pose (eq. 5.38 solved)."""
    truth = Pose2(1.1, 0.9, 0.7)
    ta = TargetArrays.from_targets(ROOM)
    rng = np.random.default_rng(1)
    lines = [observe(ROOM[0], truth, rng, 0.0, 0.0), observe(ROOM[5], truth, rng, 0.0, 0.0)]
    z = np.array([[ln.line.rho, ln.line.theta] for ln in lines])
    poses = pair_poses(z, (np.array([0]), np.array([1])), ta, LocalizationConfig())
    err = np.hypot(poses[:, 0] - truth.x, poses[:, 1] - truth.y) + np.abs(
        np.array([wrap_angle(float(t) - truth.theta) for t in poses[:, 2]])
    )
    assert float(err.min()) < 1e-9
    ends = np.array([[ln.p1, ln.p2] for ln in lines])
    lines_ok, targets_ok = explained(poses, z, ends, ta, 0.05, 0.14)
    k = int(np.argmin(err))
    assert lines_ok[k].all()
    assert targets_ok[k, [0, 5]].all()


def short(target: MapTarget, pose: Pose2, rng: np.random.Generator) -> ExtractedLine:
    """The wall as a sonar sees it: 0.4 m around the foot of the perpendicular, with noise."""
    ln = observe(target, pose, rng, 0.003, 0.01)
    foot = np.array(ln.line.foot())
    d = np.array([-math.sin(ln.line.theta), math.cos(ln.line.theta)])
    return replace(ln, p1=tuple(foot - 0.2 * d), p2=tuple(foot + 0.2 * d))


def run_until_found(
    reloc: Relocaliser, odom: Pose2, pose: Pose2, walls: tuple[int, ...],
    rng: np.random.Generator, cycles: int, check: Callable[[Relocaliser], None] | None = None,
) -> Relocalised | None:
    """Cycles of ``walls`` of ROOM seen from ``pose`` until the relocaliser confirms one."""
    ta = TargetArrays.from_targets(ROOM)
    for _ in range(cycles):
        found = reloc.step(odom, [short(ROOM[k], pose, rng) for k in walls], ta)
        if check is not None:
            check(reloc)
        if found is not None:
            return found
    return None


def test_relocaliser_finds_the_pose_and_refuses_to_guess() -> None:
    """Lines of the L room over a few cycles: the pose is found; a single wall (one
    direction) never gives a pose."""
    cfg = LocalizationConfig()
    truth = Pose2(1.5, 2.4, -2.5)
    ta = TargetArrays.from_targets(ROOM)
    rng = np.random.default_rng(2)
    found = run_until_found(Relocaliser(cfg), Pose2(0.0, 0.0, 0.0), truth, (3, 4, 5, 0), rng, 8)
    assert found is not None
    assert math.hypot(found.pose.x - truth.x, found.pose.y - truth.y) < 0.03
    assert abs(wrap_angle(found.pose.theta - truth.theta)) < math.radians(2.0)
    one = Relocaliser(cfg)
    for _ in range(8):
        assert one.step(Pose2(0.0, 0.0, 0.0), [short(ROOM[0], truth, rng)], ta) is None


def test_reset_ends_a_relocalisation() -> None:
    loc = Localizer(LocalizationConfig(relocalise_at_start=True))
    assert loc.relocalising
    est = loc.step(0.0, Pose2(0.0, 0.0, 0.0), [], ROOM)
    assert est.lost
    loc.reset(Pose2(1.0, 1.0, 0.0))
    assert not loc.relocalising
    assert not loc.step(0.25, Pose2(0.0, 0.0, 0.0), [], ROOM).lost


@pytest.fixture(scope="module")
def tour() -> tuple[SonardConfig, list[Pose2], list[Cycle]]:
    base = SonardConfig()
    sim = base.sim.model_copy(update={
        "odom_trans_scale": 0.05, "odom_rot_scale": 0.01,
        "odom_heading_bias_rad_per_m": math.radians(3.0),
    })
    cfg = base.model_copy(update={"sim": sim})
    s = Simulator(cfg, load_scenario("office"), seed=3, path="tour")
    cycles = [s.cycle(k) for k in range(330)]
    return cfg, [c.truth for c in cycles], [c.cycle for c in cycles]


@pytest.mark.parametrize("k0", [20, 75, 140, 205, 260])
def test_relocalises_from_a_random_start(
    tour: tuple[SonardConfig, list[Pose2], list[Cycle]], k0: int
) -> None:
    """No initial pose: within 10 cycles the pipeline's pose is found, within 0.3 m."""
    cfg, truth, cycles = tour
    loc = cfg.localization.model_copy(update={"relocalise_at_start": True})
    proc = CycleProcessor(cfg.model_copy(update={"localization": loc}),
                          load_scenario("office").map, build_map=False)
    for i in range(10):
        est = proc.process(cycles[k0 + i]).estimate
        assert est is not None
        if not est.lost:
            t = truth[k0 + i]
            assert math.hypot(est.pose.x - t.x, est.pose.y - t.y) < 0.3
            assert abs(wrap_angle(est.pose.theta - t.theta)) < math.radians(10.0)
            return
    pytest.fail("not relocalised within 10 cycles")


def test_tracking_the_true_pose_is_never_lost(
    tour: tuple[SonardConfig, list[Pose2], list[Cycle]],
) -> None:
    """The echo test (lost_echo_agreement) and the rest of the lost test stay quiet while
    the pose is right."""
    cfg, truth, cycles = tour
    proc = CycleProcessor(cfg, load_scenario("office").map, build_map=False)
    proc.reset_pose(truth[0])
    for c, t in zip(cycles[:160], truth[:160], strict=True):
        est = proc.process(c).estimate
        assert est is not None
        assert not est.lost
        assert math.hypot(est.pose.x - t.x, est.pose.y - t.y) < 0.05


def assert_tracked_never_lost(
    cfg: SonardConfig, scene_name: str, path: str, seed: int, cycles: int
) -> None:
    """Track a simulated drive against its prior map from the true start: never lost, the
    position within 5 cm."""
    scene = load_scenario(scene_name)
    s = Simulator(cfg, scene, seed=seed, path=path)
    proc = CycleProcessor(cfg, scene.map, build_map=False)
    for k in range(cycles):
        c = s.cycle(k)
        if k == 0:
            proc.reset_pose(c.truth)
        est = proc.process(c.cycle).estimate
        assert est is not None
        assert not est.lost, f"lost at cycle {k}"
        assert math.hypot(est.pose.x - c.truth.x, est.pose.y - c.truth.y) < 0.05


@pytest.mark.parametrize(("body", "path", "seed", "cycles"), [
    ("xr4000", "tour", 1, 240), ("xr4000", "tour", 3, 240), ("wheelchair", "drive", 4, 100),
])
def test_a_noisy_ring_at_the_right_pose_is_never_lost(
    body: str, path: str, seed: int, cycles: int
) -> None:
    """At the harsh noise level (rough walls, dropouts, crosstalk) the direct echoes agree
    less with the model at the right pose (0.74 median against 0.99): the echo test's
    threshold follows the agreement the run shows while not lost, so no lost is raised on a
    pose within centimetres (the fixed threshold raised it from cycle 115 of the ring's seed 1;
    the wheelchair body, which matches one wall in most cycles, at cycle 67)."""
    base = load_config(ROOT / "config" / f"{body}.toml")
    cfg = base.model_copy(update={"sim": base.sim.model_copy(update=dict(HARSH))})
    assert_tracked_never_lost(cfg, "office", path, seed, cycles)


def test_facing_a_corner_is_not_lost() -> None:
    """The wheelchair body turning in the rectangle room's middle faces its corners for
    seconds: the lines it sees are the corners' phantoms (a short line across the bearing to
    the corner, at the corner's distance), matching no wall; they do not run the lost clock
    (lost_after_s), which raised lost at cycle 40 on a pose 2 cm off."""
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    assert_tracked_never_lost(cfg, "rectangle", "drive", 7, 60)


def test_kidnapped_robot_is_lost_then_relocalised_with_fault_entries(
    tour: tuple[SonardConfig, list[Pose2], list[Cycle]],
) -> None:
    """Carried 2 m without odometry: lost is raised (fault entry localization_lost), the
    relocalisation starts by itself and finds the pose within 10 cycles (entry cleared)."""
    cfg, truth, cycles = tour
    k1 = 60
    xy = np.array([[p.x, p.y] for p in truth])
    d = np.hypot(*(xy - xy[k1]).T)
    k2 = int(np.flatnonzero((d > 1.9) & (d < 2.1) & (np.arange(len(xy)) > 150))[0])
    proc = CycleProcessor(cfg, load_scenario("office").map, build_map=False)
    proc.reset_pose(truth[k1 - 20])
    for k in range(k1 - 20, k1 + 1):
        proc.process(cycles[k])
    o1, o2 = cycles[k1].odom, cycles[k2].odom
    assert o1 is not None
    assert o2 is not None
    shift = o1.compose(o2.inverse())
    lost_at = None
    kinds = []
    for i in range(1, len(cycles) - k2):
        c = cycles[k2 + i]
        assert c.odom is not None
        moved = replace(c, t=cycles[k1].t + 0.25 * i, odom=shift.compose(c.odom))
        res = proc.process(moved, now=moved.t)
        est = res.estimate
        assert est is not None
        kinds += [(ev.kind, ev.severity) for ev in res.events if ev.kind == "localization_lost"]
        if est.lost and lost_at is None:
            lost_at = i
            # the relocalisation starts with the cycle that raised the flag
            assert proc.localizer is not None
            assert proc.localizer.relocalisation_cycles == 1
        if lost_at is not None and not est.lost:
            t = truth[k2 + i]
            assert lost_at <= 12  # the echoes disagree with the map at the carried-off pose
            assert i - lost_at <= 10
            assert math.hypot(est.pose.x - t.x, est.pose.y - t.y) < 0.3
            break
    else:
        pytest.fail(f"not relocalised (lost at {lost_at})")
    assert kinds == [("localization_lost", "warning"), ("localization_lost", "cleared")]


def test_one_line_gives_the_heading_and_distance_along_the_wall_sampled() -> None:
    """A single line matched to its wall: among the samples along the wall is the true pose
    (within half a step along it, exact across it and in heading)."""
    truth = Pose2(1.13, 0.9, 0.7)
    ta = TargetArrays.from_targets(ROOM)
    rng = np.random.default_rng(1)
    ln = observe(ROOM[0], truth, rng, 0.0, 0.0)
    z = np.array([[ln.line.rho, ln.line.theta]])
    poses = line_poses(z, np.array([0], dtype=np.int64), ta, 0.05)
    head = np.abs(np.array([wrap_angle(float(t) - truth.theta) for t in poses[:, 2]]))
    err = np.hypot(poses[:, 0] - truth.x, poses[:, 1] - truth.y)
    k = int(np.argmin(err + head))
    assert head[k] < 1e-9
    assert abs(poses[k, 1] - truth.y) < 1e-9  # across the wall y = 0: exact
    assert err[k] <= 0.025 + 1e-9  # along it: the nearest sample


def test_a_ghost_line_beside_one_wall_falls_back_to_single_line_hypotheses() -> None:
    """One wall in view and a phantom line whose angle to it fits no two walls of the map:
    the pair gives no hypothesis, so the wall alone does (sampled along it, scored by the
    echoes), and the best of them is the true pose — not no hypothesis at all."""
    cfg = LocalizationConfig()
    truth = Pose2(2.6, 0.9, 1.9)
    ta = TargetArrays.from_targets(ROOM)
    ring = replace(SonardConfig().sensors.ring(), neighbors=0)
    env = Environment.from_segments([(t.p1, t.p2) for t in ROOM])
    ranges = simulated_distances(ring, env, truth, fill=ring.range_max)
    rng = np.random.default_rng(4)
    reloc = Relocaliser(cfg, ring=ring, environment=env)
    for _ in range(3):
        wall_line = short(ROOM[0], truth, rng)
        # a phantom 32° off the wall's normal, 0.3 m further out
        ghost_th = wall_line.line.theta + math.radians(32.0)
        ghost = replace(wall_line, line=Line.normalized(wall_line.line.rho + 0.3, ghost_th))
        reloc.step(Pose2(0.0, 0.0, 0.0), [wall_line, ghost], ta, ranges)
        assert reloc.hypotheses > 0
    assert reloc.best is not None
    assert math.hypot(reloc.best.x - truth.x, reloc.best.y - truth.y) < 0.1
    assert abs(wrap_angle(reloc.best.theta - truth.theta)) < math.radians(3.0)


def test_an_odometry_reset_starts_the_relocalisation_again() -> None:
    """An odometry jump beyond ``max_odom_step_m`` is a reset, not motion: the lines seen
    before it are not carried into the new frame (they would be 2 m off), the confirmation
    starts again, and the pose is found from the lines after it."""
    cfg = LocalizationConfig()
    truth = Pose2(1.5, 2.4, -2.5)
    ta = TargetArrays.from_targets(ROOM)
    rng = np.random.default_rng(3)
    reloc = Relocaliser(cfg)
    lines = [short(ROOM[k], truth, rng) for k in (3, 4, 5, 0)]
    assert reloc.step(Pose2(0.0, 0.0, 0.0), lines, ta) is None
    found = None
    for i in range(8):
        lines = [short(ROOM[k], truth, rng) for k in (3, 4, 5, 0)]
        found = reloc.step(Pose2(2.0, 0.0, 0.0), lines, ta)
        if i == 0:
            assert reloc.trace.get("odom_reset") is True
            assert reloc.trace["lines"] == len(lines)  # the earlier cycle's lines dropped
        if found is not None:
            break
    assert found is not None
    assert found.cycles >= 4  # the cycle before the reset did not count
    assert math.hypot(found.pose.x - truth.x, found.pose.y - truth.y) < 0.03


def test_a_symmetric_room_is_never_relocalised_wrongly() -> None:
    """The rectangle room looks the same turned by 180°: a relocalisation from a start
    without a pose may refuse for as long as it likes, but never take the twin (the wheelchair
    body, seed 2, start at cycle 28 of the drive: summed margins counted from a third of the
    margin took it at the 8th cycle, 1.9 m off — the pose carried and refined from the last
    cycle out-scores a raw hypothesis of its twin by 2–2.6 in every cycle)."""
    cfg = load_config(ROOT / "config" / "wheelchair.toml")
    loc = cfg.localization.model_copy(update={"relocalise_at_start": True})
    cfg = cfg.model_copy(update={"localization": loc})
    scene = load_scenario("rectangle")
    s = Simulator(cfg, scene, seed=2, path="drive")
    cycles = [s.cycle(k) for k in range(60)]
    proc = CycleProcessor(cfg, scene.map, build_map=False)
    for c in cycles[28:58]:
        est = proc.process(c.cycle).estimate
        assert est is not None
        if not est.lost:
            assert math.hypot(est.pose.x - c.truth.x, est.pose.y - c.truth.y) < 0.3


def test_a_cycle_without_lines_of_its_own_does_not_confirm() -> None:
    """The window's earlier lines are placed by the odometry; a robot carried without it
    (the harsh office tour, kidnap trial 19: a relocalisation running when the robot was
    carried 1.8 m, then two cycles without lines) leaves them where it was. Cycles that bring
    no line of their own do not confirm the pose those earlier lines give (it was taken 1.8 m
    and 66° off); the pose is found once lines of the new place arrive."""
    cfg = LocalizationConfig()
    before, after = Pose2(1.5, 2.4, -2.5), Pose2(2.6, 1.0, 0.4)
    ta = TargetArrays.from_targets(ROOM)
    rng = np.random.default_rng(4)
    reloc = Relocaliser(cfg)
    for _ in range(2):  # heard at `before`: clear, not yet confirmed
        lines = [short(ROOM[k], before, rng) for k in (3, 4, 5, 0)]
        assert reloc.step(Pose2(0.0, 0.0, 0.0), lines, ta) is None
    assert reloc.trace.get("clear") is True
    for _ in range(6):  # carried to `after`, the odometry unchanged, nothing heard
        assert reloc.step(Pose2(0.0, 0.0, 0.0), [], ta) is None
        assert reloc.trace.get("clear") is not True
    found = run_until_found(reloc, Pose2(0.0, 0.0, 0.0), after, (0, 1, 2), rng, 12)
    assert found is not None
    assert math.hypot(found.pose.x - after.x, found.pose.y - after.y) < 0.05


def test_the_cycles_own_lines_are_known_by_their_place_in_the_window() -> None:
    """odom⁻¹ ∘ odom is not exactly the zero pose for most odometry poses (rounding, 1e-18):
    this cycle's lines must not be told from the window's by that equality (they were missed
    in 65 % of cycles: not preferred for hypotheses, not in the confirmed pose's refinement,
    the relocalised pose then refined from no line at all)."""
    odom = Pose2(1.3, 0.7, 0.9)
    assert odom.inverse().compose(odom) != Pose2(0.0, 0.0, 0.0)  # the trap itself
    cfg = LocalizationConfig()

    def all_four_are_this_cycles(reloc: Relocaliser) -> None:
        assert str(reloc.trace.get("accounted_newest", "0/4")).endswith("/4")

    found = run_until_found(Relocaliser(cfg), odom, Pose2(1.5, 2.4, -2.5), (3, 4, 5, 0),
                            np.random.default_rng(2), 8, all_four_are_this_cycles)
    assert found is not None
    prior = (cfg.reloc_angle_tol_rad / 2.0) ** 2
    assert found.cov[2, 2] < 0.5 * prior  # refined with this cycle's lines, not left at the prior


def test_expected_walls_are_the_near_ones_in_plain_view() -> None:
    """A wall the ring cannot miss: the foot of the perpendicular on it (inset from its ends)
    within reach and nothing in between. Behind a nearer wall, beyond reach, or with the foot
    off its end, it is not expected; the occlusion is tested per pose."""
    walls = [
        wall(0, (-1.0, 0.5), (1.0, 0.5)),  # in front of the first pose, 0.5 m
        wall(1, (-1.0, 0.9), (1.0, 0.9)),  # behind wall 0 there, in plain view of the third
        wall(2, (3.0, -1.0), (3.0, 1.0)),  # 3 m to the side: beyond reach
        wall(3, (1.2, -0.2), (1.6, -0.2)),  # foot off its end
    ]
    ta = TargetArrays.from_targets(walls)
    poses = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 0.0], [0.0, 1.3, 0.0]])
    exp = expected(poses, ta, reach_m=1.0, inset_m=0.15)
    assert exp[0].tolist() == [True, False, False, False]
    assert not exp[1].any()
    assert exp[2].tolist() == [False, True, False, False]


def test_the_best_distinct_poses_are_taken_best_first_once_each() -> None:
    """Of look-alike poses (within reloc_distinct_m and reloc_distinct_rad) only the best is
    taken; a pose as near but turned beyond reloc_distinct_rad, or as turned but further,
    is a pose of its own."""
    cfg = LocalizationConfig()
    m, r = cfg.reloc_distinct_m, cfg.reloc_distinct_rad
    poses = np.array([
        [0.0, 0.0, 0.0],  # 0: best
        [0.5 * m, 0.0, 0.5 * r],  # 1: alike 0
        [0.0, 0.0, 1.5 * r],  # 2: turned away from 0 (alike 1 only: 1.0 r)
        [1.5 * m, 0.0, 0.0],  # 3: further than m from 0, within m of 1
        [10.0, 10.0, math.pi - 0.01],  # 4
        [10.0, 10.0, -math.pi + 0.01],  # 5: alike 4 across ±π
    ])
    score = np.array([9.0, 8.0, 7.0, 6.0, 5.0, 4.0])
    top = Relocaliser(cfg)._top(poses, score, 10)
    assert top.tolist() == [0, 2, 3, 4]
    assert Relocaliser(cfg)._top(poses, score, 2).tolist() == [0, 2]


def test_a_false_lost_teaches_the_echo_test_the_bodys_agreement() -> None:
    """The SCITOS ring at the harsh level agrees 0.45–0.6 with the model at the right pose
    (a third of its 24 echoes come from furniture the map lacks): the fixed start threshold
    (lost_echo_agreement 0.65) raised lost within a few tests, the relocalisation found the
    same pose, and the reference of the test never learnt anything — the tests that failed
    were never in it — so lost came back every 20 cycles (96 of 200 cycles on the office
    drive). A relocalisation that finds the pose the filter had proves the lost false: the
    tests that raised it join the reference, and the flag stays down once it holds enough
    (after four episodes here: 74 lost cycles of 200, none after cycle 140)."""
    base = load_config(ROOT / "config" / "scitos.toml")
    cfg = base.model_copy(update={"sim": base.sim.model_copy(update=dict(HARSH))})
    scene = load_scenario("office")
    s = Simulator(cfg, scene, seed=7)
    proc = CycleProcessor(cfg, scene.map, build_map=False)
    lost = []
    for k in range(200):
        c = s.cycle(k)
        if k == 0:
            proc.reset_pose(c.truth)
        est = proc.process(c.cycle).estimate
        assert est is not None
        lost.append(est.lost)
        if not est.lost:
            assert math.hypot(est.pose.x - c.truth.x, est.pose.y - c.truth.y) < 0.08
    assert any(lost[:40])  # the first episodes: the start threshold is too high for this ring
    assert not any(lost[140:]), [k for k, f in enumerate(lost) if f]
