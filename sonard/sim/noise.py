"""Measurement noise of the simulated ring: time-of-flight jitter, dropouts, spurious echoes.

All draws come from the caller's seeded generator; :data:`NO_NOISE` switches everything off.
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

    def apply(self, tof_us: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Noisy copy of (P, MAX_ECHOES) times of flight, ascending, NaN padded."""
        t = np.array(tof_us, dtype=np.float64, copy=True)
        fin = np.isfinite(t)
        if self.tof_sigma_us > 0.0:
            t[fin] += rng.normal(0.0, self.tof_sigma_us, int(fin.sum()))
            t[fin] = np.maximum(t[fin], 0.0)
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
