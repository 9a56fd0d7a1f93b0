"""Must not cry wolf: what a healthy sensor *may* hear is no evidence against it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.faults.model import SimulationModel, environment_from_segments, possible_distances
from sonard.pipeline import CycleProcessor
from sonard.sim.environment import Environment
from sonard.sim.faults import FaultSet
from sonard.sim.noise import HARSH
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator
from tests.conftest import CONFIG_DIR


def _entries(
    cycles: int, seed: int, path: str, prior: bool = True, start: int = 0, xr: bool = False,
    **sim: float,
) -> list[tuple[int, int, str]]:
    cfg = load_config(CONFIG_DIR / "xr4000.toml") if xr else SonardConfig()
    if sim:
        cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update=sim)})
    scen = load_scenario("office")
    src = Simulator(cfg, scen, faults=FaultSet(), seed=seed, path=path)
    proc = CycleProcessor(cfg, scen.map if prior else None)
    out = []
    for k in range(start, cycles):
        res = proc.process(src.cycle(k).cycle, now=float(k))
        out += [(k, s, ev.kind) for ev in res.events if ev.severity == "warning"
                for s in ev.sensors]
    return out


def _body_run(
    config: str, scene: str, cycles: int, harsh: bool = False
) -> tuple[list[tuple[int, str, tuple[int, ...]]], set[str | None]]:
    """A faultless seed-7 run of ``config`` in ``scene`` with the scenario map as prior map:
    the entries that name sensors (cycle, kind, sensors) and the models step 1 used."""
    cfg = load_config(CONFIG_DIR / f"{config}.toml")
    if harsh:
        cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update=dict(HARSH))})
    scen = load_scenario(scene)
    src = Simulator(cfg, scen, faults=FaultSet(), seed=7)
    proc = CycleProcessor(cfg, scen.map)
    entries: list[tuple[int, str, tuple[int, ...]]] = []
    models: set[str | None] = set()
    for k in range(cycles):
        res = proc.process(src.cycle(k).cycle, now=float(k))
        entries += [(k, ev.kind, tuple(ev.sensors)) for ev in res.events if ev.sensors]
        models.add(res.confidence["model"])
    return entries, models


def test_a_desk_at_the_edge_of_a_cone_is_not_a_covered_sensor() -> None:
    """The office tour passes the low desk 0.45 m away: sensor 16 hears it at 0.235 m at
    its cone's edge (30° off its normal) while its neighbours and cross paths are silent —
    the covered signature, but one the wide cone's model explains (it was declared covered
    at cycle 37 when only the configured cone's model was asked)."""
    assert _entries(45, seed=1, path="tour") == []


def test_diffuse_returns_of_rough_walls_are_not_faults() -> None:
    """Rough walls at −20 dB (the harsh noise level's): their diffuse returns are first
    echoes the map's specular model does not predict (asking the specular model only:
    9 squinting and 6 hallucinating entries in these 120 cycles of the office drive)."""
    assert _entries(120, seed=1, path="drive", rough_gain=0.1) == []


def test_crosstalk_in_a_firing_group_is_not_hallucinating() -> None:
    """Harsh noise (3 % crosstalk per path): a group member's first echo heard on the
    paths one sensor receives is what the reciprocity test calls an extra echo — the other
    directions lack it. Sensor 13 was declared hallucinating at cycle 228 of the office
    drive; the crosstalk the map predicts (the simulator's geometry, every member) may be
    heard."""
    got = _entries(232, seed=2, path="drive", xr=True, **HARSH)
    assert [e for e in got if e[1] == 13] == []


def test_the_built_maps_corners_do_not_make_silent_sensors_dead() -> None:
    """SLAM: at the end of the office drive the map being built predicted an echo at 0.6 m
    on sensor 8's paths where nothing is (a corner where two built segments meet): sensor 8,
    silent as it should be, was declared dead at cycle 286 (config/xr4000.toml). What must
    be heard comes from the segments as bare planes, shortened at both ends."""
    got = _entries(292, seed=1, path="drive", prior=False, xr=True)
    assert [e for e in got if e[0] >= 270 and e[1] == 8] == []


def test_may_holds_the_cone_edge_and_near_diffuse_returns_only() -> None:
    """A wall 0.5 m ahead at 33° off sensor 0's normal (outside its 60° cone, inside the
    cone widened by 2 × 4°) is a possible echo; a wall 0.6 m away at 50° off (outside both)
    only as the diffuse return of a rough wall from its nearest point inside the cone, and
    the same wall 1.5 m away not even so (a diffuse return is weak)."""
    ring = SonardConfig().sensors.ring()
    model = SimulationModel.for_ring(ring)
    wide = SimulationModel.for_ring(replace(ring, cone=ring.cone + np.radians(16.0)))
    m0 = ring.mounts[0]
    direct = int(ring.paths.index[0, 0])

    def wall_at(dist: float, off_deg: float) -> Environment:
        # a long wall whose normal from sensor 0 points off_deg off the sensor's heading
        a = m0.heading + np.radians(off_deg)
        n = np.array([np.cos(a), np.sin(a)])
        foot = np.array([m0.x, m0.y]) + dist * n
        t = np.array([-n[1], n[0]])
        a1, a2 = foot - 3 * t, foot + 3 * t
        return environment_from_segments([((a1[0], a1[1]), (a2[0], a2[1]))])

    pose = np.zeros(3)
    edge = wall_at(0.5, 33.0)
    assert not np.isfinite(model.distances(edge, pose)[direct])
    may = possible_distances(model, wide, edge, pose, rough_gain=0.0)
    assert np.nanmin(np.abs(may[direct] - 0.5)) < 0.02
    side = wall_at(0.6, 50.0)
    assert np.isnan(possible_distances(model, wide, side, pose, rough_gain=0.0)[direct]).all()
    rough = possible_distances(model, wide, side, pose, rough_gain=0.3)[direct]
    assert abs(np.nanmin(rough) - 0.6 / np.cos(np.radians(20.0))) < 0.03
    far = wall_at(1.5, 50.0)
    assert np.isnan(possible_distances(model, wide, far, pose, rough_gain=0.3)[direct]).all()


def test_silence_a_surveyed_map_predicts_is_not_outvoted_by_the_neighbours_lines() -> None:
    """The wheelchair drives up to a table edge: its front sensors 1 and 2 hear it down to
    0.20 m (the dead time), then nothing — the map predicts that silence (the edge is nearer
    than the dead time and hides the wall behind it), but the line of the wall 0.45 m ahead
    that the outer front sensors hear predicted echoes on their paths: both were declared
    dead at cycle 83 on the neighbours' lines alone."""
    entries, _ = _body_run("wheelchair", "office", 90)
    assert [e for e in entries if e[1] == "dead"] == []


def test_the_prior_map_is_no_model_at_a_pose_the_filter_barely_knows() -> None:
    """A Pioneer's 16 direct-only sonars match few walls: its heading σ grows to ~40° and
    the estimate drifts 7° off, so the map's walls are a cone's width off the simulated
    ones; sensor 1, hearing a real wall the model at that pose lacks, was declared
    hallucinating at cycle 194 of the office drive (faultless). Beyond 5° / 0.3 m (1 σ) the
    map is not used as a model: such sensors are unassessed, not faulty."""
    entries, models = _body_run("pioneer3dx", "office", 198)
    assert entries == []
    assert None in models  # the uncertain cycles had no model


def test_a_line_of_one_cycle_is_no_wall_a_silent_sensor_must_hear() -> None:
    """Harsh noise, SLAM, office drive: sensor 2 faces open space; in cycle 65 a ghost echo
    of its makes part of a line, and for the next three cycles that line, remembered and
    moved by the pose, predicted echoes on its silent pairs — declared dead at cycle 68. Of
    the earlier cycles' lines only walls seen in more than one cycle count now."""
    got = _entries(70, seed=1, path="drive", prior=False, xr=True, **HARSH)
    assert [e for e in got if e[2] == "dead"] == []


def test_no_heading_search_at_a_heading_the_filter_does_not_know() -> None:
    """The maid body in the rectangle room at harsh noise: the pose is 2.7° off while its
    heading σ grows to 4°; against the map at that pose a turned cone explained sensor 0's
    readings better than its configured one and the healthy sensor was declared squinting
    by +25° at cycle 24. The search needs the heading within 1.5° (1 σ)."""
    entries, _ = _body_run("maid", "rectangle", 28, harsh=True)
    assert [e for e in entries if e[1] == "squinting"] == []
