"""The compiled validation gates (``_laserc.gate``) against match_lines' numpy gates: the same
matches to the bit (z, ẑ, H, R, d²) on random and replayed inputs, and every count from Python
checked before use."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonard.config.localization import LocalizationConfig
from sonard.config.model import SonardConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization import localizer as localizer_module
from sonard.localization import matching
from sonard.localization.matching import Match
from sonard.localization.measurement import TargetArrays, predict_targets
from sonard.mapping.types import MapTarget
from sonard.pipeline import CycleProcessor, prior_targets
from sonard.sim.scenarios import load_scenario
from sonard.sim.simulator import Simulator

pytestmark = pytest.mark.skipif(matching._laserc is None, reason="no compiled kernel")


def _key(ms: list[Match]) -> list[tuple[object, ...]]:
    return [(m.line_index, m.target_index, m.z.tobytes(), m.z_pred.tobytes(), m.h.tobytes(),
             m.r.tobytes(), float(m.d2).hex()) for m in ms]


def _both(monkeypatch: pytest.MonkeyPatch, *args: object) -> tuple[list[Match], list[Match]]:
    compiled = matching.match_lines(*args)  # type: ignore[arg-type]
    with monkeypatch.context() as mp:
        mp.setattr(matching, "_laserc", None)
        ref = matching.match_lines(*args)  # type: ignore[arg-type]
    return compiled, ref


def _random_targets(rng: np.random.Generator, m: int, covariance: bool) -> list[MapTarget]:
    out = []
    for k in range(m):
        a = rng.uniform(-4.0, 4.0, 2)
        b = a + rng.normal(0.0, 1.5, 2) * (k % 7 != 0)  # some of zero length
        th = math.atan2(b[0] - a[0], -(b[1] - a[1])) if k % 7 else float(rng.uniform(-3, 3))
        line = Line.normalized(float(a[0] * math.cos(th) + a[1] * math.sin(th)), th)
        cov = np.diag(rng.uniform(1e-5, 1e-3, 2)) if covariance else None
        out.append(MapTarget(k, line, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])),
                             cov))
    return out


@pytest.mark.parametrize("covariance", [False, True])
def test_random_inputs_give_the_same_matches(covariance: bool,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """Random targets (some of zero length, with and without covariances), poses, covariances
    and lines near the predicted ones, with corner refusals."""
    rng = np.random.default_rng(5)
    cfg = LocalizationConfig()
    matched = 0
    for trial in range(300):
        targets = _random_targets(rng, int(rng.integers(1, 30)), covariance)
        ta = TargetArrays.from_targets(targets)
        pose = Pose2(*(float(v) for v in rng.uniform(-2.0, 2.0, 3)))
        a = rng.normal(size=(3, 3)) * rng.uniform(0.01, 0.3)
        p = a @ a.T
        pred = predict_targets(ta, pose)
        lines = []
        for _ in range(int(rng.integers(1, 10))):
            j = int(rng.integers(0, ta.size))
            z = pred.z[j] + rng.normal(0.0, 0.05, 2) * rng.uniform(0.1, 5.0)
            e = rng.normal(0.0, 2.0, 4)
            lines.append(ExtractedLine(
                "tr", Line.normalized(float(z[0]), float(z[1])),
                np.diag(rng.uniform(1e-5, 1e-2, 2)), (float(e[0]), float(e[1])),
                (float(e[2]), float(e[3])), pseudo=bool(rng.random() < 0.1)))
        refused = rng.random((len(lines), ta.size)) < 0.1 if trial % 2 else None
        given = pred if trial % 3 else None
        got, ref = _both(monkeypatch, lines, ta, pose, p, cfg, None, refused, given)
        assert _key(got) == _key(ref)
        matched += len(ref)
    assert matched > 300


def test_replayed_inputs_give_the_same_matches(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every call of the office drive with the prior map (first 120 cycles)."""
    cfg = SonardConfig()
    sc = load_scenario(cfg.sim.scenario)
    sim = Simulator(cfg, sc, seed=1, path="drive")
    calls: list[tuple[object, ...]] = []
    original = localizer_module.match_lines

    def record(*args: object) -> list[Match]:
        calls.append(args)
        return original(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(localizer_module, "match_lines", record)
    proc = CycleProcessor(cfg, sc.map)
    for k in range(120):
        proc.process(sim.cycle(k).cycle)
    assert len(calls) > 100
    matched = 0
    for args in calls:
        got, ref = _both(monkeypatch, *args)
        assert _key(got) == _key(ref)
        matched += len(ref)
    assert matched > 200
    assert prior_targets(sc.map)


def test_counts_are_checked() -> None:
    """Arrays whose sizes disagree with the target and line counts raise instead of reading
    past them."""
    assert matching._laserc is not None
    m, n = 3, 2

    def args(**over: object) -> list[object]:
        a: dict[str, object] = {
            "p1": np.zeros((m, 2)), "ab": np.ones((m, 2)), "long": np.ones(m, dtype=np.bool_),
            "div": np.ones(m), "zp": np.ones((m, 2)), "hph": np.zeros((m, 2, 2)),
            "rt": np.zeros((m, 2, 2)), "d": np.ones((m, 2)), "at": np.array([0, 0, 1.0, 0]),
            "lo": np.zeros(m), "hi": np.ones(m), "z": np.ones((n, 2)),
            "r": np.zeros((n, 2, 2)), "ends": np.zeros((n, 2, 2)), "refused": None,
            "params": np.array([5.0, 0.1, 0.5, 0.1, 0.1, 9.0, 1e4]),
            "ok": np.zeros((n, m), dtype=np.bool_), "d2": np.zeros((n, m)),
            "cost": np.zeros((n, m)),
        }
        a.update(over)
        return list(a.values())

    assert matching._laserc.gate(*args()) >= 0
    for name, bad in (("hi", np.ones(m + 1)), ("r", np.zeros((n + 1, 2, 2))),
                      ("refused", np.zeros((n, m + 1), dtype=np.bool_)),
                      ("ok", np.zeros((n, m - 1), dtype=np.bool_)), ("d2", np.zeros(1)),
                      ("z", np.ones(5)), ("params", np.ones(6))):
        with pytest.raises(ValueError, match="elements|not"):
            matching._laserc.gate(*args(**{name: bad}))


def test_the_compiled_prediction_is_the_numpy_prediction(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """predict_targets compiled and in numpy: the same ẑ, H, R and σ to the bit, for targets
    on both sides of the pose, with and without covariances."""
    from sonard.localization import measurement

    rng = np.random.default_rng(9)
    for trial in range(300):
        targets = _random_targets(rng, int(rng.integers(1, 40)), trial % 2 == 1)
        ta = TargetArrays.from_targets(targets)
        pose = Pose2(*(float(v) for v in rng.uniform(-3.0, 3.0, 3)))
        got = measurement.predict_targets(ta, pose)
        with monkeypatch.context() as mp:
            mp.setattr(measurement, "_laserc", None)
            want = measurement.predict_targets(ta, pose)
        for a, b in ((got.z, want.z), (got.h, want.h), (got.r, want.r),
                     (got.sign, want.sign)):
            assert a.shape == b.shape
            assert a.tobytes() == b.tobytes()


def test_prediction_sizes_are_checked() -> None:
    assert matching._laserc is not None
    m = 4
    with pytest.raises(ValueError, match="elements"):
        matching._laserc.predict_targets(np.zeros(m), np.zeros(m), np.ones(m), np.zeros(m - 1),
                                         np.zeros(3), np.empty((m, 2)), np.empty((m, 2, 3)),
                                         np.empty(m))
    with pytest.raises(ValueError, match="elements"):
        matching._laserc.predict_targets(np.zeros(m), np.zeros(m), np.ones(m), np.zeros(m),
                                         np.zeros(3), np.empty((m, 2)), np.empty((m, 2, 2)),
                                         np.empty(m))
