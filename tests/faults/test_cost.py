"""The assessment's shortcuts (issues 11/13, docs/faults.md §7 "Cost") change no result: the
neighbour model simulates only the pairs whose prediction can count, the squint search asks
what may be heard for the heard pairs only."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.faults import assessor as assessor_mod
from sonard.faults.assessor import FaultAssessor
from sonard.pipeline import CycleProcessor
from sonard.sim.faults import FaultSet
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator


@pytest.fixture(scope="module")
def cfg() -> SonardConfig:
    return load_config(None)


def _drive(cfg: SonardConfig, prior: bool, spec: str, cycles: int) -> list[Any]:
    scen = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, scen, faults=FaultSet.parse([spec]), seed=4, path="drive")
    proc = CycleProcessor(cfg, scen.map if prior else None)
    out = []
    for k in range(cycles):
        res = proc.process(sim.cycle(k).cycle, now=float(k))
        out.append((res.confidence, [repr(e) for e in res.events]))
    return out


@pytest.mark.parametrize(("prior", "spec"), [(True, "5:dead"), (False, "9:dead")])
def test_neighbour_model_needed_pairs_only(
    cfg: SonardConfig, prior: bool, spec: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where its prediction can count (``need``) the neighbour model gives the distances of
    the full simulation; where none can, none; the records stay those of the full model."""
    full = FaultAssessor._neighbour_model
    seen: list[int] = []

    def check(self: FaultAssessor, lines: Any, real: Any, gone: Any, pose: Any,
              need: Any = None) -> Any:
        # the memory of earlier lines is updated by each call: the same memory for both
        before = [(w.copy(), m.copy()) for w, m in self._nb_memory]
        nbm, sure = full(self, lines, real, gone, pose, need)
        after = list(self._nb_memory)
        self._nb_memory[:] = before
        ref, _ = full(self, lines, real, gone, pose, None)
        self._nb_memory[:] = after
        if nbm is None:
            assert ref is None or need is None or not np.any(need & (ref < self.ring.range_max))
        else:
            assert ref is not None
            np.testing.assert_array_equal(nbm[need], ref[need])
            seen.append(int(need.sum()))
        return nbm, sure

    reference = _drive(cfg, prior, spec, 10)
    monkeypatch.setattr(FaultAssessor, "_neighbour_model", check)
    assert _drive(cfg, prior, spec, 10) == reference
    assert seen  # the model ran


def test_squint_search_asks_heard_pairs_only(cfg: SonardConfig) -> None:
    """The lenient search's configured heading explains what a healthy sensor may hear on
    the heard pairs: asking what may be heard for those pairs only (the search's) excuses
    the same readings as asking for all of the sensor's pairs, along a faulty drive."""
    scen = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, scen, faults=FaultSet.parse(["11:squinting"]), seed=4, path="drive")
    proc = CycleProcessor(cfg, scen.map)
    a: FaultAssessor = proc.assessor
    rows, dmax, tol = a.rows, a.ring.range_max, a.fcfg.agree_m
    compared = 0
    for k in range(8):
        proc.process(sim.cycle(k).cycle, now=float(k))
        for i in (10, 11, 12):
            mine = np.flatnonzero((rows.pair_a == i) | (rows.pair_b == i))
            for _, _, real, may in a._history:
                dist = real.distance[mine]
                ok = real.status[mine] <= 1
                with np.errstate(invalid="ignore"):
                    heard = ok & (dist < dmax - 0.02)
                both = np.concatenate([rows.pair_ab[mine], rows.pair_ba[mine]])
                pos = assessor_mod._possible(np.concatenate([dist, dist]), may.at(both), tol)
                old = heard & (pos[: mine.size] | pos[mine.size:])
                h = np.flatnonzero(heard)
                new = np.zeros(mine.size, np.bool_)
                if h.size:
                    b2 = np.concatenate([rows.pair_ab[mine[h]], rows.pair_ba[mine[h]]])
                    dh = dist[h]
                    p2 = assessor_mod._possible(np.concatenate([dh, dh]), may.at(b2), tol)
                    new[h[p2[: h.size] | p2[h.size:]]] = True
                np.testing.assert_array_equal(new, old)
                compared += int(old.sum())
    assert compared > 0  # some readings were excused


def test_certain_pose_equals_the_eigensolver(cfg: SonardConfig) -> None:
    """The pose-certainty test's bounds decide as the eigenvalue itself would, also next to
    the limits and for slightly asymmetric covariances."""
    a = FaultAssessor(cfg)
    fc = cfg.faults
    rng = np.random.default_rng(3)
    lim_p, lim_h = fc.model_position_sigma_m, np.radians(fc.model_heading_sigma_deg)
    for _ in range(3000):
        s = lim_p * rng.choice([0.3, 0.9, 1.0, 1.1, 2.0]) * rng.random(2)
        rot = rng.random() * np.pi
        r = np.array([[np.cos(rot), -np.sin(rot)], [np.sin(rot), np.cos(rot)]])
        cov = np.zeros((3, 3))
        cov[:2, :2] = r @ np.diag(s * s) @ r.T
        cov[1, 0] += rng.choice([0.0, 1e-7]) * lim_p * lim_p
        cov[2, 2] = (lim_h * rng.choice([0.5, 1.0, 1.5])) ** 2
        if rng.random() < 0.05:  # exactly at the limit
            cov[:2, :2] = np.diag([lim_p * lim_p, 0.0])
        heading = np.degrees(np.sqrt(max(cov[2, 2], 0.0)))
        position = np.sqrt(max(float(np.linalg.eigvalsh(cov[:2, :2])[-1]), 0.0))
        want = heading <= fc.model_heading_sigma_deg and position <= lim_p
        assert a._certain(cov, a._heading_sd(cov)) == want


@pytest.mark.parametrize(("path", "spec"), [("drive", "5:dead"), ("static", "9:dead")])
def test_pessimistic_model_where_it_is_read(
    cfg: SonardConfig, path: str, spec: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The narrowed cone is simulated on the pairs evidence.cycle reads it on (an echo
    expected, silent or heard beyond reach), also when standing still (kept, completed):
    there it equals the simulation of every path."""
    from sonard.faults.confidence import SILENT, simulated_pairs
    from sonard.faults.evidence import RANGE_EPS_M, EvidenceRows

    scen = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, scen, faults=FaultSet.parse([spec]), seed=2, path=path)
    proc = CycleProcessor(cfg, scen.map)
    a: FaultAssessor = proc.assessor
    cycle_fn = EvidenceRows.cycle
    checked: list[int] = []

    def check(self: EvidenceRows, real: Any, sim_d: Any, *args: Any, **kw: Any) -> Any:
        sure = kw.get("sure")
        if sure is not None:
            env, poses = a._history[-1][0], a._history[-1][1]
            full = simulated_pairs(a.rows, a.ring, a.sure_model.distances(env, poses))
            dm = a.ring.range_max - RANGE_EPS_M
            with np.errstate(invalid="ignore"):
                far = (real.status == SILENT) | ((real.status == 0) & ~(real.distance < dm))
            read = far & (sim_d < dm)
            np.testing.assert_array_equal(sure[read], full[read])
            checked.append(int(read.sum()))
        return cycle_fn(self, real, sim_d, *args, **kw)

    monkeypatch.setattr(EvidenceRows, "cycle", check)
    for k in range(8):
        proc.process(sim.cycle(k).cycle, now=float(k))
    assert checked
    assert sum(checked) > 0


def test_squint_prefilter_rejects_only_what_would_not_declare(
    cfg: SonardConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the specular scores already fail the declaration's tests, the lenient search
    (what may be heard as agreement) does not declare either: checked on every search of a
    drive with a squinting and a healthy ring (the searches the prefilter lets through are
    the full search)."""
    full = FaultAssessor._squint_offset
    rejected, passed = [0], [0]

    def check(self: FaultAssessor, i: int, lenient: bool = False, prefilter: bool = False
              ) -> Any:
        if not prefilter:
            return full(self, i, lenient)
        ref = full(self, i, lenient)
        steady = self._squint_steady
        got = full(self, i, lenient, prefilter)
        if got is None and ref is not None:
            off, best, at0, dead = ref
            margin = assessor_mod.SQUINT_DETECT_M * len(self._history)
            declares = (abs(off) >= assessor_mod.SQUINT_MIN_DEG
                        and best <= min(at0, dead) - margin and steady)
            assert not declares
            rejected[0] += 1
        else:
            assert got == ref
            passed[0] += 1
        return got

    monkeypatch.setattr(FaultAssessor, "_squint_offset", check)
    scen = load_scenario(cfg.sim.scenario)
    for spec in ("11:squinting", "3:squinting:-20"):
        sim = Simulator(cfg, scen, faults=FaultSet.parse([spec]), seed=6, path="drive")
        proc = CycleProcessor(cfg, scen.map)
        for k in range(40):
            proc.process(sim.cycle(k).cycle, now=float(k))
    assert rejected[0] > 0
    assert passed[0] > 0
