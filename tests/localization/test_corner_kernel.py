"""The compiled corner rule (``_laserc.corner_refused``) against its numpy reference
(:func:`sonard.localization.matching._corner_refused_numpy`): the same refused pairs on random
and replayed inputs, and every count from Python checked before use."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonard.config.load import load_config
from sonard.config.model import SonardConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization import localizer as localizer_module
from sonard.localization import matching
from sonard.localization.measurement import TargetArrays, predict_targets
from sonard.pipeline import CycleProcessor, prior_targets
from sonard.sim.environment import Environment
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(matching._laserc is None, reason="no compiled kernel")


def _both(
    lines: list[ExtractedLine], ids: list[int], theta: np.ndarray, env: Environment,
    ring: object, pose: Pose2, monkeypatch: pytest.MonkeyPatch,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    compiled = matching.corner_refused(lines, ids, theta, env, ring, pose)  # type: ignore[arg-type]
    with monkeypatch.context() as mp:
        mp.setattr(matching, "_laserc", None)
        ref = matching.corner_refused(lines, ids, theta, env, ring, pose)  # type: ignore[arg-type]
    return compiled, ref


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and bool(np.array_equal(a, b))


@pytest.mark.parametrize("body", ["xr4000.toml", "wheelchair.toml"])
def test_random_inputs_refuse_the_same_pairs(body: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Random poses in the office and lines turned from a target's normal about the rule's
    limit (towards and away from corners), from random sensors (some not on the ring)."""
    ring = load_config(ROOT / "config" / body).sensors.ring()
    sc = load_scenario("office")
    env = Environment.from_map(sc.map)
    targets = prior_targets(sc.map)
    ids = [t.id for t in targets]
    ta = TargetArrays.from_targets(targets)
    rng = np.random.default_rng(3)
    refusing = 0
    for _ in range(400):
        pose = Pose2(float(rng.uniform(-1.8, 1.8)), float(rng.uniform(-1.8, 1.8)),
                     float(rng.uniform(-math.pi, math.pi)))
        theta = predict_targets(ta, pose).z[:, 1]
        lines = []
        for _ in range(int(rng.integers(1, 9))):
            j = int(rng.integers(0, len(targets)))
            th = float(theta[j]) + float(rng.normal(0.0, 0.3))
            k = int(rng.integers(0, 6))
            paths = tuple((int(a), int(b)) for a, b in rng.integers(-1, ring.count + 1, (k, 2)))
            lines.append(ExtractedLine("tr", Line.normalized(1.0, th), np.eye(2) * 1e-4,
                                       (1.0, -0.3), (1.0, 0.3), paths))
        a, b = _both(lines, ids, theta, env, ring, pose, monkeypatch)
        assert _same(a, b)
        refusing += a is not None
    assert refusing > 20  # the rule refused pairs in many of the trials


def test_replayed_inputs_refuse_the_same_pairs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every call of the office drive with the prior map (first 120 cycles)."""
    cfg = SonardConfig()
    sc = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, sc, seed=1, path="drive")
    calls: list[tuple[object, ...]] = []
    original = localizer_module.corner_refused

    def record(*args: object) -> object:
        calls.append(args)
        return original(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(localizer_module, "corner_refused", record)
    proc = CycleProcessor(cfg, sc.map)
    for k in range(120):
        proc.process(sim.cycle(k).cycle)
    assert len(calls) > 100
    refusing = 0
    for lines, ids, theta, env, ring, pose in calls:
        a, b = _both(list(lines), list(ids), np.asarray(theta), env, ring, pose,  # type: ignore
                     monkeypatch)
        assert _same(a, b)
        refusing += a is not None
    assert refusing > 0


def test_counts_are_checked() -> None:
    """Path counts that do not add up to the sensors handed over raise instead of reading past
    the array."""
    z = np.zeros(2)
    args = (np.zeros((1, 2)), np.zeros(1), np.ones(1), np.ones(1, dtype=np.int8),
            np.zeros((1, 3)), np.array([1.0, 0.0, 1.0, 0.0]), z, np.zeros(2, dtype=np.int64),
            np.zeros(1))
    out = np.zeros((2, 1), dtype=np.bool_)
    assert matching._laserc is not None
    for counts in ([2, 2], [4, -2], [3, 0]):
        with pytest.raises(ValueError, match="counts"):
            matching._laserc.corner_refused(*args, np.array(counts, dtype=np.int64), out,
                                            0.2, 5.0, 0.25, 0.03)
    with pytest.raises(ValueError, match="out"):  # out of the wrong size
        matching._laserc.corner_refused(*args, np.array([2, 0], dtype=np.int64),
                                        np.zeros((1, 1), dtype=np.bool_), 0.2, 5.0, 0.25, 0.03)
    assert matching._laserc.corner_refused(*args, np.array([2, 0], dtype=np.int64), out,
                                           0.2, 5.0, 0.25, 0.03) in (-1, 0, 1, 2)
