"""Range noise growing with the path (issue 14's harsh level, sonard.sim.noise.HARSH)."""

from __future__ import annotations

import numpy as np

from sonard.sim.noise import HARSH, EchoNoise

C = 343.4e-6  # m per µs


def _spread(noise: EchoNoise, path_m: float) -> float:
    tof = np.full((20000, 1), path_m / C)
    out = noise.apply(tof, np.random.default_rng(7))
    return float(np.nanstd(out[:, 0] - path_m / C) * C)


def test_range_noise_is_constant_plus_proportional_to_the_path() -> None:
    noise = EchoNoise(0.0, 0.0, 0.0, range_sigma_m=0.003, range_sigma_rel=0.004,
                      speed_m_per_us=C)
    for path in (1.0, 2.0, 4.0):
        assert abs(_spread(noise, path) - (0.003 + 0.004 * path)) < 0.0003


def test_default_level_has_no_range_noise_and_harsh_adds_it() -> None:
    assert EchoNoise().range_sigma_m == 0.0
    assert EchoNoise().range_sigma_rel == 0.0
    jitter = EchoNoise(20.0, 0.0, 0.0, speed_m_per_us=C)
    harsh = EchoNoise(20.0, 0.0, 0.0, range_sigma_m=HARSH["range_sigma_m"],
                      range_sigma_rel=HARSH["range_sigma_rel"], speed_m_per_us=C)
    assert _spread(harsh, 2.0) > 1.5 * _spread(jitter, 2.0)
    assert _spread(harsh, 4.0) > _spread(harsh, 1.0)
