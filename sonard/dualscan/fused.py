"""Raw-data constraints and the fused distance of the two transducers (section II-B/C).

The text is garbled here; docs/song-tang.md derives both from the geometry of Fig. 2–3.
With Δ = d1 − d2, S_d the separation and β the beam opening:

- situation 1 (ψ ≤ β/2, |Δ| ≤ S_d sin(β/2)): both transducers see the foot of their
  perpendicular on the wall inside the beam, so d_i are the perpendicular distances;
  sin ψ = |Δ|/S_d and the distance along the platform axis from the rotation centre to the
  wall is d = (d1 + d2) / (2 cos ψ)                                   (paper, situation 1);
- situation 2 (ψ > β/2): both first echoes come from the beam edge nearer the normal;
  the two echo points lie on the wall, tan ψ = |Δ| cos(β/2) / (S_d − |Δ| sin(β/2)) and
  d = (d1 + d2) S_d cos(β/2) / (2 (S_d − |Δ| sin(β/2)))              (paper, situation 2).

Constraints (paper, section II-C): 1) 0.30 < d1, d2 < 10.00 m; 2) |d1 − d2| sin(β/2) < S_d
(the denominator of situation 2 stays positive: both echoes can come from one plane);
3) the incidence ψ estimated from the pair (the tan⁻¹ above) is below α.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.dualscan.geometry import DualScanner

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

OK = 0
REJECT_RANGE = 1  # constraint 1
REJECT_PAIR = 2  # constraint 2
REJECT_INCIDENCE = 3  # constraint 3


@dataclass(frozen=True, slots=True)
class FusedReadings:
    """One scan's readings after the constraints and the fusion (arrays per step).

    ``verdict`` is OK or the first constraint a reading fails; ``d`` the fused distance
    along the platform axis from the rotation centre (NaN where rejected); ``psi`` the
    estimated incidence, ``side`` +1 when S1 (left) is the nearer transducer (the wall normal
    is turned left of the axis, normal angle θ + ψ), −1 otherwise; ``situation`` 1 or 2.
    """

    theta: FloatArray
    d1: FloatArray
    d2: FloatArray
    d: FloatArray
    sigma_d: FloatArray
    psi: FloatArray
    sigma_psi: FloatArray
    side: FloatArray
    situation: NDArray[np.int8]
    verdict: NDArray[np.int8]

    @property
    def accepted(self) -> BoolArray:
        out: BoolArray = self.verdict == OK
        return out

    def rejections(self) -> dict[str, int]:
        """Readings rejected by each constraint (a reading counts for the first it fails)."""
        v = self.verdict
        return {"range": int(np.sum(v == REJECT_RANGE)), "pair": int(np.sum(v == REJECT_PAIR)),
                "incidence": int(np.sum(v == REJECT_INCIDENCE)),
                "accepted": int(np.sum(v == OK))}

    def points(self) -> FloatArray:
        """Fused wall points d (cos θ, sin θ) of the accepted readings, (n, 2)."""
        a = self.accepted
        out: FloatArray = np.stack(
            [self.d[a] * np.cos(self.theta[a]), self.d[a] * np.sin(self.theta[a])], axis=1)
        return out


def incidence(d1: FloatArray, d2: FloatArray, g: DualScanner) -> tuple[FloatArray,
                                                                         NDArray[np.int8]]:
    """Estimated incidence ψ of the wall (axis-to-normal angle) and the situation (1 or 2).

    Situation 1: sin ψ = |Δ|/S_d; situation 2: tan ψ = |Δ| cos(β/2) / (S_d − |Δ| sin(β/2)).
    NaN where the pair fails constraint 2 (no plane gives these readings).
    """
    delta = np.abs(np.asarray(d1, dtype=np.float64) - np.asarray(d2, dtype=np.float64))
    sd, hb = g.separation_m, g.half_beam
    sit1 = delta <= sd * np.sin(hb)
    denom = sd - delta * np.sin(hb)
    with np.errstate(invalid="ignore", divide="ignore"):
        psi1 = np.arcsin(np.clip(delta / sd, 0.0, 1.0))
        psi2 = np.where(denom > 0.0, np.arctan2(delta * np.cos(hb), denom), np.nan)
    psi = np.where(sit1, psi1, psi2)
    return psi, np.where(sit1, 1, 2).astype(np.int8)


def fused_distance(d1: FloatArray, d2: FloatArray, g: DualScanner) -> FloatArray:
    """Distance along the platform axis from the rotation centre to the wall (both situations).

    Situation 1: d = (d1 + d2) / (2 cos ψ); situation 2:
    d = (d1 + d2) S_d cos(β/2) / (2 (S_d − |Δ| sin(β/2))).
    """
    d1 = np.asarray(d1, dtype=np.float64)
    d2 = np.asarray(d2, dtype=np.float64)
    psi, sit = incidence(d1, d2, g)
    delta = np.abs(d1 - d2)
    sd, hb = g.separation_m, g.half_beam
    with np.errstate(invalid="ignore", divide="ignore"):
        f1 = (d1 + d2) / (2.0 * np.cos(psi))
        f2 = (d1 + d2) * sd * np.cos(hb) / (2.0 * (sd - delta * np.sin(hb)))
    out: FloatArray = np.where(sit == 1, f1, f2)
    return out


def fused_sigma(d1: FloatArray, d2: FloatArray, g: DualScanner) -> FloatArray:
    """σ of the fused distance from σ of each reading (first-order, central differences)."""
    h = 1e-6
    s = g.sigma_range_m
    g1 = (fused_distance(d1 + h, d2, g) - fused_distance(d1 - h, d2, g)) / (2.0 * h)
    g2 = (fused_distance(d1, d2 + h, g) - fused_distance(d1, d2 - h, g)) / (2.0 * h)
    out: FloatArray = s * np.sqrt(g1 * g1 + g2 * g2)
    return out


def incidence_sigma(d1: FloatArray, d2: FloatArray, g: DualScanner) -> FloatArray:
    """σ of the estimated incidence ψ from σ of each reading (first order)."""
    h = 1e-6

    def psi(a: FloatArray, b: FloatArray) -> FloatArray:
        return incidence(a, b, g)[0]

    g1 = (psi(d1 + h, d2) - psi(d1 - h, d2)) / (2.0 * h)
    g2 = (psi(d1, d2 + h) - psi(d1, d2 - h)) / (2.0 * h)
    out: FloatArray = g.sigma_range_m * np.sqrt(g1 * g1 + g2 * g2)
    return out


def apply_constraints(theta: FloatArray, d1: FloatArray, d2: FloatArray,
                      g: DualScanner) -> FusedReadings:
    """The three constraints of II-C and the fused distance for one scan (vectorised).

    Missing readings (NaN: no echo) fail constraint 1.
    """
    theta = np.asarray(theta, dtype=np.float64)
    d1 = np.asarray(d1, dtype=np.float64)
    d2 = np.asarray(d2, dtype=np.float64)
    verdict = np.zeros(theta.shape, dtype=np.int8)
    with np.errstate(invalid="ignore"):
        in_range = ((d1 > g.range_min_m) & (d1 < g.range_max_m)
                    & (d2 > g.range_min_m) & (d2 < g.range_max_m))  # constraint 1
        pair = np.abs(d1 - d2) * np.sin(g.half_beam) < g.separation_m  # constraint 2
    psi, sit = incidence(d1, d2, g)
    with np.errstate(invalid="ignore"):
        inc = psi < g.max_incidence_rad  # constraint 3
    verdict[~inc] = REJECT_INCIDENCE
    verdict[~pair] = REJECT_PAIR
    verdict[~in_range] = REJECT_RANGE
    ok = verdict == OK
    d = np.where(ok, fused_distance(d1, d2, g), np.nan)
    sig = np.where(ok, fused_sigma(d1, d2, g), np.nan)
    sig_psi = np.where(ok, incidence_sigma(d1, d2, g), np.nan)
    side = np.where(d1 <= d2, 1.0, -1.0)
    return FusedReadings(theta=theta, d1=d1, d2=d2, d=d, sigma_d=sig,
                         psi=np.where(ok, psi, np.nan), sigma_psi=sig_psi, side=side, situation=sit,
                         verdict=verdict)
