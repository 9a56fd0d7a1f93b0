"""Measurement noise of the simulated ring: time-of-flight jitter, range noise growing with
the path, dropouts, spurious echoes (the echo geometry's additions at the harsh level, ghosts,
rough returns, crosstalk and the air temperature error, are in sonard.sim.multipath and
sonard.sim.simulator).

All draws come from the caller's seeded generator; :data:`NO_NOISE` switches everything off.
:data:`HARSH` is the documented harsh level of the benches (docs/simulation.md): range noise
of 3 mm + 0.4 % of the path (what an independent specular simulator and real rings show, issue
14), on top of the default jitter, with 5 % dropouts and 2 % spurious echoes, and the air
temperature off by up to 10 K, two-bounce ghosts, rough-wall returns and group crosstalk.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.cycles.model import MAX_ECHOES

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class EchoNoise:
    tof_sigma_us: float = 20.0  # Gaussian jitter of every time of flight
    dropout_prob: float = 0.02  # an echo is missed
    spurious_prob: float = 0.01  # a path hears one random echo (per path and cycle)
    min_tof_us: float = 1200.0  # spurious echoes after the dead time …
    max_tof_us: float = 12000.0  # … within the 12 ms measuring window (3.2)
    # range noise on the acoustic path (tx → wall → rx): σ = range_sigma_m + range_sigma_rel ·
    # path, Gaussian, independent of the jitter above; 0 = off (the default level)
    range_sigma_m: float = 0.0
    range_sigma_rel: float = 0.0
    speed_m_per_us: float = 343.4e-6  # converts the path noise into time of flight

    def apply(self, tof_us: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Noisy copy of (P, MAX_ECHOES) times of flight, ascending, NaN padded."""
        t = np.array(tof_us, dtype=np.float64, copy=True)
        fin = np.isfinite(t)
        if self.tof_sigma_us > 0.0:
            t[fin] += rng.normal(0.0, self.tof_sigma_us, int(fin.sum()))
            t[fin] = np.maximum(t[fin], 0.0)
        if self.range_sigma_m > 0.0 or self.range_sigma_rel > 0.0:
            path = t[fin] * self.speed_m_per_us
            sigma = self.range_sigma_m + self.range_sigma_rel * path
            t[fin] = np.maximum(t[fin] + rng.normal(0.0, 1.0, path.shape) * sigma
                                / self.speed_m_per_us, 0.0)
        if self.dropout_prob > 0.0:
            t[fin & (rng.random(t.shape) < self.dropout_prob)] = np.nan
        if self.spurious_prob > 0.0:
            hit = np.asarray(rng.random(t.shape[0]) < self.spurious_prob, dtype=np.bool_)
            extra = np.full((t.shape[0], 1), np.nan)
            extra[hit, 0] = rng.uniform(self.min_tof_us, self.max_tof_us, int(hit.sum()))
            t = np.concatenate([t, extra], axis=1)
        t.sort(axis=1)
        return t[:, :MAX_ECHOES]


NO_NOISE = EchoNoise(0.0, 0.0, 0.0)

# the harsh level of the benches ([sim] keys; docs/simulation.md, docs/extraction-*.md)
HARSH: dict[str, float] = {
    "range_sigma_m": 0.003,
    "range_sigma_rel": 0.004,
    "dropout_prob": 0.05,
    "spurious_prob": 0.02,
    # sonard.sim.multipath and the air (issue 14): per-run temperature error in ±10 K,
    # two-bounce ghosts at the image-source amplitude, rough walls at −20 dB, 3 % crosstalk
    "temperature_offset_max_k": 10.0,
    "ghost_gain": 1.0,
    "rough_gain": 0.1,
    "crosstalk_prob": 0.03,
}
NOISE_LEVELS: dict[str, dict[str, float]] = {"default": {}, "harsh": HARSH}
