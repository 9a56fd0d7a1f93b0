"""Tangential regression (TR) line extraction (dissertation 4.3.2, docs/extraction-tr.md).

Every echo is a circle about its (real or virtual) sensor: centre c_i = the path's origin,
radius r_i = the range (direct c·t/2; cross eq. 4.94). A regression line x·cos θ + y·sin θ = ρ
with the sensors on its origin side is the common tangent minimising

    F(ρ, θ) = Σ (c_i·n(θ) + r_i − ρ)²                                           (eq. 4.30)

Three solvers: the exact Lagrangian one (quartic in λ, 4.58–4.69), the approximate closed
form (relaxed normal vector, normalised, 4.46–4.55 and 4.49–4.50) and the 1-D closed form
(4.35–4.36, sensors on one straight line). The extractor orders the echoes by the axis angle
of their (virtual) sensor, grows windows of ≥ ``min_window`` echoes while the fit is valid and
fuses the end of the list with its start (the ring is closed).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
from numpy.typing import NDArray

from sonard.config.extraction import TRConfig
from sonard.extraction.corners import corner_phantoms
from sonard.extraction.echoes import EchoSet
from sonard.extraction.endpoints import segment_endpoints
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle, wrap_angles
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "TangentFit",
    "WindowFits",
    "covariance",
    "extract_tr",
    "fit_windows",
    "fit_windows_numpy",
    "solve_1d",
    "solve_approximate",
    "solve_exact",
    "stack_echoes",
]

try:  # the compiled kernel (setup.py builds it; without a compiler TR runs in numpy)
    from sonard.extraction import _pscc
except ImportError:  # pragma: no cover - depends on the build
    _pscc = None  # type: ignore[assignment]

_INT64_MAX = int(np.iinfo(np.int64).max)
_TWO_PI_9 = round(2.0 * math.pi, 9)  # the axis key's full turn (_axis_key)
_DOMAIN_EPS = 1e-9  # rad; a perpendicular exactly on a domain boundary counts as inside
_GRID = np.linspace(0.0, 1.0, 13)  # _min_near's grid over the widened domain intersection


@dataclass(frozen=True, slots=True)
class TangentFit:
    """One candidate tangent line: ρ, θ in (−π, π] (ρ may be negative: the line is then on
    the other side of the origin), F = Σ residual² and the number of circles n."""

    rho: float
    theta: float
    sse: float
    n: int

    @property
    def rmse(self) -> float:
        return math.sqrt(max(self.sse, 0.0) / self.n)


# --- single-window solvers ------------------------------------------------------------------


def _centred(centres: FloatArray, radii: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    if c.shape[0] != r.shape[0] or c.shape[0] < 2:
        raise ValueError("need at least two circles (centres (n, 2), radii (n,))")
    return c, r, c - c.mean(axis=0)  # 4.51–4.52: centre of gravity in the origin


def _fit(c: FloatArray, r: FloatArray, theta: float) -> TangentFit:
    """ρ from 4.35/4.45/4.63 (mean of c·n + r) and F for a given θ."""
    n = np.array([math.cos(theta), math.sin(theta)])
    v = c @ n + r
    rho = float(v.mean())
    return TangentFit(rho, wrap_angle(theta), float(np.sum((v - rho) ** 2)), int(r.shape[0]))


def _sorted(fits: list[TangentFit]) -> tuple[TangentFit, ...]:
    return tuple(sorted(fits, key=lambda f: f.sse))


def solve_exact(centres: FloatArray, radii: FloatArray) -> tuple[TangentFit, ...]:
    """Exact common tangent for any sensor arrangement (Lagrangian, eq. 4.58–4.69).

    With S = Σ s's'ᵀ (centred sensors) and g = Σ m_i s'_i, the critical points satisfy
    (S + λI) n = −g, |n| = 1 (4.64); inserting n(λ) = −adj(S + λI) g / det(S + λI)
    (4.65–4.66) into |n|² = 1 gives the quartic det² − |adj g|² = 0 (4.67–4.68), solved
    with ``numpy.roots``. Returns the candidate lines sorted by F (first = the solution);
    where S + λI is singular (sensors on one line, 4.56–4.57) both mirror-image tangents
    are returned.
    """
    c, r, s = _centred(centres, radii)
    a, b, d = float(s[:, 0] @ s[:, 0]), float(s[:, 0] @ s[:, 1]), float(s[:, 1] @ s[:, 1])
    gx, gy = float(r @ s[:, 0]), float(r @ s[:, 1])
    p, q0 = a + d, a * d - b * b
    ux, uy = d * gx - b * gy, a * gy - b * gx  # adj(S) g
    coeffs = np.array(
        [
            1.0,
            2.0 * p,
            p * p + 2.0 * q0 - gx * gx - gy * gy,
            2.0 * p * q0 - 2.0 * (gx * ux + gy * uy),
            q0 * q0 - ux * ux - uy * uy,
        ]
    )
    scale = max(p, math.hypot(gx, gy), 1e-300)
    fits: list[TangentFit] = []
    for lam in np.roots(coeffs):
        if abs(lam.imag) > 1e-6 * scale:
            continue
        lr = float(lam.real)
        det = q0 + p * lr + lr * lr
        if abs(det) <= 1e-12 * scale * scale:
            continue  # singular S + λI: the degenerate candidates below
        nx = -((d + lr) * gx - b * gy) / det  # 4.65
        ny = -((a + lr) * gy - b * gx) / det  # 4.66
        fits.append(_fit(c, r, math.atan2(ny, nx)))
    # S + λI singular at λ = −e_k: the eigen-direction v_k is free, |n| = 1 fixes it up to sign.
    evals, evecs = np.linalg.eigh(np.array([[a, b], [b, d]]))
    g = np.array([gx, gy])
    for k in (0, 1):
        o = 1 - k
        vk, vo = evecs[:, k], evecs[:, o]
        gap = evals[o] - evals[k]
        if abs(float(vk @ g)) > 1e-9 * scale or abs(gap) <= 1e-15 * scale:
            continue
        no = -float(vo @ g) / gap
        if abs(no) > 1.0:
            continue
        nk = math.sqrt(1.0 - no * no)
        for sign in (1.0, -1.0):
            n = sign * nk * vk + no * vo
            fits.append(_fit(c, r, math.atan2(n[1], n[0])))
    if not fits:
        raise ValueError("no real root: degenerate circle set")
    return _sorted(fits)


def solve_approximate(centres: FloatArray, radii: FloatArray) -> tuple[TangentFit, ...]:
    """Approximate closed form: drop |n| = 1, solve S n0 = −g (4.53–4.55), normalise (4.49–4.50).

    Exact when n0 already is a unit vector (noise-free circles); fails (``ValueError``) for
    sensors on one straight line, where det S = 0 (4.56–4.57).
    """
    c, r, s = _centred(centres, radii)
    sm = s.T @ s
    g = s.T @ r
    det = float(sm[0, 0] * sm[1, 1] - sm[0, 1] ** 2)
    if det <= 1e-12 * float(np.trace(sm)) ** 2:
        raise ValueError("sensors on one straight line: the approximate solution is undefined")
    n0x = (sm[0, 1] * g[1] - sm[1, 1] * g[0]) / det  # 4.54
    n0y = (sm[0, 1] * g[0] - sm[0, 0] * g[1]) / det  # 4.55
    return (_fit(c, r, math.atan2(n0y, n0x)),)


def solve_1d(centres: FloatArray, radii: FloatArray) -> tuple[TangentFit, ...]:
    """1-D closed form (4.35–4.36) along the principal axis of the sensors.

    The sensors are taken as lying on their best-fit straight line (exact when they do):
    with x_i their coordinates along it, θ' = ±arccos(−(Σ m_i x_i − n m̄ x̄)/(Σ x_i² − n x̄²))
    relative to that line. Both mirror images are returned, sorted by F on the true centres.
    """
    c, r, s = _centred(centres, radii)
    evals, evecs = np.linalg.eigh(s.T @ s)
    u = evecs[:, 1]  # principal direction
    x = s @ u
    sxx = float(x @ x)
    if sxx <= 0.0:
        raise ValueError("all sensors at one point: the 1-D solution is undefined")
    cos_t = min(1.0, max(-1.0, -float(r @ x) / sxx))  # 4.36 (x centred: x̄ = 0)
    phi = math.atan2(u[1], u[0])
    alpha = math.acos(cos_t)
    return _sorted([_fit(c, r, phi + alpha), _fit(c, r, phi - alpha)])


# --- batched fits over windows of the ordered echo list -------------------------------------


@dataclass(frozen=True, slots=True)
class WindowFits:
    """Fits of K windows: chosen θ, ρ, F, validity, and the sums the covariance needs
    (n, Σx, Σy and the centred scatter a = Σx'², b = Σx'y', d = Σy'²)."""

    rho: FloatArray
    theta: FloatArray
    sse: FloatArray
    valid: BoolArray
    sums: FloatArray  # (K, 6): n, Σx, Σy, a, b, d

    def cov(self, k: int, sigma_min: float) -> FloatArray:
        """Cov(ρ, θ) of window k (see :func:`covariance`)."""
        nn, sx, sy, a, b, d = self.sums[k].tolist()
        return covariance(float(self.theta[k]), float(self.sse[k]), nn, sx, sy, a, b, d, sigma_min)


def _window_stats(pref: FloatArray, start: IntArray, length: IntArray) -> FloatArray:
    out: FloatArray = pref[start + length] - pref[start]
    return out


def fit_windows(
    centres: FloatArray,
    radii: FloatArray,
    start: IntArray,
    length: IntArray,
    lo: FloatArray,
    hi: FloatArray,
    rmin: FloatArray,
    cfg: TRConfig,
) -> WindowFits:
    """Fit and validate the windows [start, start + length) of an ordered circle list.

    ``lo``/``hi`` bound the intersection of the window's detection domains (unwrapped, rad):
    every perpendicular from a sensor to the line has direction θ, so the perpendicular falls
    inside all domains iff θ lies in it. ``rmin`` is the window's least radius. Vectorised over
    windows: the sums come from prefix sums. With the exact solver the compiled kernel
    (``_pscc.tr_fit``, issue 13) does it window by window, the operations of
    :func:`fit_windows_numpy` in their order (bit-identical fits); else numpy.
    """
    if _pscc is not None and cfg.solver == "exact":
        c = np.ascontiguousarray(centres, dtype=np.float64)
        k = int(np.shape(start)[0])
        rho, theta, sse = np.empty(k), np.empty(k), np.empty(k)
        valid = np.empty(k, dtype=np.bool_)
        sums = np.empty((k, 6))
        _pscc.tr_fit(
            c, np.ascontiguousarray(radii, dtype=np.float64),
            np.ascontiguousarray(start, dtype=np.int64),
            np.ascontiguousarray(length, dtype=np.int64),
            np.ascontiguousarray(lo, dtype=np.float64),
            np.ascontiguousarray(hi, dtype=np.float64),
            np.ascontiguousarray(rmin, dtype=np.float64), _GRID, cfg.rmse_max_m,
            _DOMAIN_EPS + math.radians(cfg.domain_tol_deg),
            math.radians(cfg.domain_tol_deg + 5.0), cfg.valid_side, rho, theta, sse,
            valid, sums,
        )
        return WindowFits(rho, theta, sse, valid, sums)
    return fit_windows_numpy(centres, radii, start, length, lo, hi, rmin, cfg)


def fit_windows_numpy(
    centres: FloatArray,
    radii: FloatArray,
    start: IntArray,
    length: IntArray,
    lo: FloatArray,
    hi: FloatArray,
    rmin: FloatArray,
    cfg: TRConfig,
) -> WindowFits:
    """:func:`fit_windows` in numpy (the reference of the compiled kernel, and the
    approximate and 1-D solvers)."""
    c = np.asarray(centres, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    x, y = c[:, 0], c[:, 1]
    cols = np.stack([np.ones_like(r), x, y, x * x, x * y, y * y, r, r * x, r * y, r * r], axis=1)
    pref = np.vstack([np.zeros((1, cols.shape[1])), np.cumsum(cols, axis=0)])
    st = _window_stats(pref, start, length)
    nn, sx, sy, sxx, sxy, syy, sr, srx, sry, srr = st.T
    mx, my, mr = sx / nn, sy / nn, sr / nn
    a = sxx - sx * mx
    b = sxy - sx * my
    d = syy - sy * my
    gx = srx - sr * mx
    gy = sry - sr * my
    q = np.maximum(srr - sr * mr, 0.0)
    # Eigenbasis of S: e1 ≤ e2, v2 = (cos φ, sin φ), v1 = (−sin φ, cos φ).
    rad = np.hypot(0.5 * (a - d), b)
    e1 = 0.5 * (a + d) - rad
    e2 = 0.5 * (a + d) + rad
    delta = 2.0 * rad
    phi = 0.5 * np.arctan2(2.0 * b, a - d)
    cp, sp = np.cos(phi), np.sin(phi)
    h1 = -sp * gx + cp * gy
    h2 = cp * gx + sp * gy
    n1a, n2a, n1b, n2b = _solve_batch(cfg.solver, e1, e2, delta, h1, h2)
    nx_a, ny_a = -sp * n1a + cp * n2a, cp * n1a + sp * n2a
    nx_b, ny_b = -sp * n1b + cp * n2b, cp * n1b + sp * n2b
    f_a = np.maximum(e1 * n1a**2 + e2 * n2a**2 + 2.0 * (h1 * n1a + h2 * n2a) + q, 0.0)
    f_b = np.maximum(e1 * n1b**2 + e2 * n2b**2 + 2.0 * (h1 * n1b + h2 * n2b) + q, 0.0)
    rho_a = nx_a * mx + ny_a * my + mr  # 4.69
    rho_b = nx_b * mx + ny_b * my + mr
    th_a, th_b = np.arctan2(ny_a, nx_a), np.arctan2(ny_b, nx_b)

    ok_a = _valid(th_a, rho_a, f_a, nn, lo, hi, rmin, cfg)
    ok_b = _valid(th_b, rho_b, f_b, nn, lo, hi, rmin, cfg)
    # Mirror candidates (1-D, collinear): the valid one; both valid or both not: lower F.
    use_b = (ok_b & ~ok_a) | ((ok_a == ok_b) & (f_b < f_a))
    theta = np.where(use_b, th_b, th_a)
    rho = np.where(use_b, rho_b, rho_a)
    sse = np.where(use_b, f_b, f_a)
    valid = np.where(use_b, ok_b, ok_a)
    # The other minimum (addition, docs/extraction-tr.md section 6): F(θ) on the unit circle
    # has up to two local minima, roughly the tangents on either side of a nearly straight
    # row of sensors. Along a 30° arc of the ring the row bends by only R (1 − cos 15°) ≈
    # 9 mm, so range noise of that size makes the far-side tangent (its perpendicular pointing
    # back at the robot, outside every domain) the global minimum and the window invalid,
    # although the near-side minimum meets both conditions. As for the 1-D mirror images
    # ("only one solution for θ may fulfill both conditions"), the window then uses the local
    # minimum inside the domains. Its F is no less than the least F, so only windows that
    # failed on the side of the line (not on the RMSE) are tried.
    kw = np.zeros(0, dtype=np.int64)
    if cfg.solver == "exact" and cfg.valid_side:
        kw = np.flatnonzero(~valid & (np.sqrt(sse / nn) < cfg.rmse_max_m) & (rmin > 0.0))
    if kw.size:
        th_c = _min_near(a[kw], b[kw], d[kw], gx[kw], gy[kw], lo[kw], hi[kw], cfg)
        cc, sc = np.cos(th_c), np.sin(th_c)
        f_c = np.maximum(
            a[kw] * cc * cc + 2.0 * b[kw] * cc * sc + d[kw] * sc * sc
            + 2.0 * (gx[kw] * cc + gy[kw] * sc) + q[kw],
            0.0,
        )
        rho_c = cc * mx[kw] + sc * my[kw] + mr[kw]  # 4.69
        ok_c = _valid(th_c, rho_c, f_c, nn[kw], lo[kw], hi[kw], rmin[kw], cfg)
        kk = kw[ok_c]
        theta[kk], rho[kk], sse[kk], valid[kk] = th_c[ok_c], rho_c[ok_c], f_c[ok_c], True
    # Half-plane n·c_i < ρ for each member: implied when min r_i > sqrt(F) ≥ |residual|;
    # check the rest member by member (rare: short ranges with large residuals).
    unsure = valid & ~(rmin > np.sqrt(sse))
    for k in np.flatnonzero(unsure):
        i0, i1 = int(start[k]), int(start[k] + length[k])
        fitted = rho[k] - (c[i0:i1, 0] * math.cos(theta[k]) + c[i0:i1, 1] * math.sin(theta[k]))
        valid[k] = bool(np.all(fitted > 0.0))
    return WindowFits(rho, theta, sse, valid, np.stack([nn, sx, sy, a, b, d], axis=1))


def _min_near(
    a: FloatArray,
    b: FloatArray,
    d: FloatArray,
    gx: FloatArray,
    gy: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    cfg: TRConfig,
) -> FloatArray:
    """θ of the local minimum of F(θ) = nᵀSn + 2gᵀn + q (4.30, centred) nearest the windows'
    domain intersection [lo, hi]: the least F on a grid over the intersection widened by the
    tolerance and 5°, then Newton steps on F'(θ) = 0 (kept where F'' > 0, clipped to one grid
    step). Vectorised over windows."""
    widen = math.radians(cfg.domain_tol_deg + 5.0)
    lo_w, hi_w = lo - widen, np.maximum(hi, lo) + widen
    th = lo_w[:, None] + (hi_w - lo_w)[:, None] * _GRID[None, :]
    c, s = np.cos(th), np.sin(th)
    f = (a[:, None] * c * c + 2.0 * b[:, None] * c * s + d[:, None] * s * s
         + 2.0 * (gx[:, None] * c + gy[:, None] * s))
    t: FloatArray = th[np.arange(th.shape[0]), np.argmin(f, axis=1)]
    step_max = (hi_w - lo_w) / 12.0
    for _ in range(4):
        c, s = np.cos(t), np.sin(t)
        c2, s2 = c * c - s * s, 2.0 * s * c
        # F(θ) = ½(a + d) + ½(a − d) cos 2θ + b sin 2θ + 2 gx cos θ + 2 gy sin θ + q
        f1 = -(a - d) * s2 + 2.0 * b * c2 - 2.0 * gx * s + 2.0 * gy * c
        f2 = -2.0 * (a - d) * c2 - 4.0 * b * s2 - 2.0 * gx * c - 2.0 * gy * s
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(f2 > 0.0, -f1 / np.where(f2 > 0.0, f2, 1.0), 0.0)
        t = t + np.clip(step, -step_max, step_max)
    out: FloatArray = wrap_angles(t)
    return out


def _solve_batch(
    solver: str,
    e1: FloatArray,
    e2: FloatArray,
    delta: FloatArray,
    h1: FloatArray,
    h2: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Unit normals (eigen-coordinates) of two candidates per window for each solver."""
    tiny = 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        if solver == "approximate":
            # 4.53–4.55 in the eigenbasis of S, normalised (4.49–4.50); singular S → NaN.
            sing = e1 <= 1e-12 * np.maximum(e2, tiny)
            n1 = np.where(sing, np.nan, -h1 / np.where(sing, 1.0, e1))
            n2 = -h2 / np.maximum(e2, tiny)
            norm = np.hypot(n1, n2)
            n1, n2 = n1 / norm, n2 / norm
            return n1, n2, n1, n2
        if solver == "1d":
            cos_t = np.clip(-h2 / np.maximum(e2, tiny), -1.0, 1.0)  # 4.36
            sin_t = np.sqrt(1.0 - cos_t * cos_t)
            return sin_t, cos_t, -sin_t, cos_t
        return _exact_batch(e1, e2, delta, h1, h2)


def _exact_batch(
    e1: FloatArray, e2: FloatArray, delta: FloatArray, h1: FloatArray, h2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Minimising critical point of the Lagrangian (4.58–4.68), vectorised.

    The candidate with the least F is the one at the largest real root λ* of the quartic; it
    satisfies S + λ*I ⪰ 0 (docs/extraction-tr.md). With μ = λ + e1 ≥ 0 the quartic reads
    h1²/μ² + h2²/(μ + δ)² = 1 and λ* lies in max(|h1|, |h2| − δ) ≤ μ ≤ |h|; Newton on
    1/|n(μ)| − 1 (concave, increasing) from the left bound converges monotonically (8 steps
    reach machine precision on ring windows; tested against :func:`solve_exact`).
    Hard case (h1 = 0, |h2| ≤ δ: S + λ*I singular): n1 = ±sqrt(1 − n2²), two candidates.
    """
    hn = np.hypot(h1, h2)
    scale = np.maximum(hn + e2, 1e-300)
    lo = np.maximum(np.maximum(np.abs(h1), np.abs(h2) - delta), 1e-15 * scale)
    mu = lo.copy()
    hi = np.maximum(hn, lo)
    h1s, h2s = h1 * h1, h2 * h2
    for _ in range(8):
        s1 = h1s / (mu * mu)
        md = mu + delta
        s2 = h2s / (md * md)
        nrm = np.sqrt(s1 + s2)
        psi = 1.0 / nrm - 1.0
        dpsi = (s1 / mu + s2 / md) / (nrm * nrm * nrm)
        step = np.where(dpsi > 0.0, -psi / np.where(dpsi > 0.0, dpsi, 1.0), 0.0)
        mu = np.clip(mu + step, lo, hi)
    hard = (np.abs(h1) <= 1e-10 * scale) & (np.abs(h2) <= delta)
    n1 = -h1 / mu
    n2 = -h2 / (mu + delta)
    norm = np.hypot(n1, n2)
    n1, n2 = n1 / norm, n2 / norm
    with np.errstate(divide="ignore", invalid="ignore"):
        n2h = np.where(delta > 0.0, -h2 / np.where(delta > 0.0, delta, 1.0), 0.0)
    n1h = np.sqrt(np.maximum(1.0 - n2h * n2h, 0.0))
    n1a = np.where(hard, n1h, n1)
    n2a = np.where(hard, n2h, n2)
    n1b = np.where(hard, -n1h, n1)
    return n1a, n2a, n1b, n2a


def _valid(
    theta: FloatArray,
    rho: FloatArray,
    sse: FloatArray,
    nn: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    rmin: FloatArray,
    cfg: TRConfig,
) -> BoolArray:
    """The validity conditions of 4.3.2 (RMSE, perpendicular in every domain, ρ ≥ 0)."""
    ref = 0.5 * (lo + hi)
    tu = ref + wrap_angles(theta - ref)
    tol = _DOMAIN_EPS + math.radians(cfg.domain_tol_deg)
    in_dom = (tu >= lo - tol) & (tu <= hi + tol)
    rmse_ok = np.sqrt(sse / nn) < cfg.rmse_max_m
    out: BoolArray = np.isfinite(theta) & np.isfinite(rho) & in_dom & rmse_ok & (rho >= 0.0)
    return out & (rmin > 0.0)


def covariance(
    theta: float,
    sse: float,
    nn: float,
    sx: float,
    sy: float,
    a: float,
    b: float,
    d: float,
    sigma_min: float,
) -> FloatArray:
    """Cov(ρ, θ) = σ² (JᵀJ)⁻¹ of the residuals e_i = c_i·n(θ) + r_i − ρ (Gauss–Newton).

    J rows (∂e/∂ρ, ∂e/∂θ) = (−1, t_i), t_i = c_i·(−sin θ, cos θ); σ² = F/(n − 2), floored at
    ``sigma_min``²; det JᵀJ = n·Σ(t_i − t̄)² with Σ(t_i − t̄)² from the centred scatter.
    """
    ct, st = math.cos(theta), math.sin(theta)
    t_sum = -st * sx + ct * sy
    spread = st * st * a - 2.0 * st * ct * b + ct * ct * d
    t2 = spread + t_sum * t_sum / nn
    sigma2 = max(sse / max(nn - 2.0, 1.0), sigma_min * sigma_min)
    det = max(nn * spread, 1e-12)
    k = sigma2 / det
    out: FloatArray = np.array([[k * t2, k * t_sum], [k * t_sum, k * nn]])
    return out


# --- the extraction procedure ---------------------------------------------------------------


def stack_echoes(sets: list[EchoSet], frames: list[Pose2] | None = None) -> EchoSet:
    """The echoes of several cycles as one set for TR (addition, docs/extraction-tr.md
    section 11).

    ``frames[k]`` is the robot frame of cycle k in the frame the lines are wanted in (the last
    cycle's, from odometry; None: all the same, the robot stood). Each echo keeps its circle:
    the (virtual) sensor's position and axis are moved into that frame, the range is unchanged,
    so 4.30 sums over the readings of every cycle. A (virtual) sensor stays one list entry
    (same sensor pair), so ``min_sensors`` still counts positions on the body, not readings;
    when the frames turn the body, the turned axes of one pair can sort apart and count twice,
    and the reciprocity check compares readings of one pair across cycles (tested standing and
    moved along a wall only).
    """
    if not sets:
        raise ValueError("no echo set to stack")
    if frames is not None and len(frames) != len(sets):
        raise ValueError("one frame per echo set")
    origins, axes = [], []
    for k, es in enumerate(sets):
        f = frames[k] if frames is not None else None
        if f is None:
            origins.append(es.origin)
            axes.append(es.axis)
        else:
            origins.append(f.to_world(es.origin))
            axes.append(wrap_angles(es.axis + f.theta))
    cat = np.concatenate
    return EchoSet(
        path=cat([es.path for es in sets]),
        tx=cat([es.tx for es in sets]),
        rx=cat([es.rx for es in sets]),
        rank=cat([es.rank for es in sets]),
        path_m=cat([es.path_m for es in sets]),
        range_m=cat([es.range_m for es in sets]),
        origin=cat(origins).reshape(-1, 2),
        axis=cat(axes),
        half_width=cat([es.half_width for es in sets]),
        half_separation=cat([es.half_separation for es in sets]),
    )



def extract_tr(echoes: EchoSet, ring: SensorRing, cfg: TRConfig) -> list[ExtractedLine]:
    """Lines of one cycle by tangential regression (4.3.2 "Process of Tangential Regression").

    Only first echoes take part (a later echo of a path is a second circle about the same
    sensor that cannot be tangent to the same line). With ``window_unit = "sensor"`` the
    list holds real and virtual sensors: the two cross paths (a, b) and (b, a) share one
    virtual sensor, both readings enter the fit and the window grows sensor by sensor.
    A window needs ``min_window`` readings from ``min_sensors`` distinct (virtual) sensors.
    """
    first = np.flatnonzero(echoes.rank == 0)
    # the sort key of every row, for both passes (the compiled list computes its own)
    ax_all = _axis_key(echoes.axis) if _pscc is None or cfg.solver != "exact" else None
    lines, used = _extract_rows(echoes, first, ring, cfg, ax_all)
    if cfg.second_echo_pass and lines is not None and bool((echoes.rank > 0).any()):
        # addition (docs/extraction-tr.md section 12): a near return (a rough wall's diffuse
        # echo, crosstalk, a spurious echo) can hide the echo of the wall behind it on a
        # path; the list again with each path's second echo where its first echo is used by
        # a line or has a second one behind it: lines with a second echo among their
        # readings, not found before, are added
        lay = _second_layer(echoes, first, np.concatenate(used) if used else first[:0])
        more, rows2 = _extract_rows(echoes, lay, ring, cfg, ax_all)
        # (flagged: a map starts no target from them, docs/mapping.md)
        lines += [replace(ln, second_echo=True) for ln, r in zip(more or [], rows2, strict=True)
                  if bool((echoes.rank[r] > 0).any()) and not _near_any(ln, lines)]
    if lines is None:
        return []
    if cfg.corner_radius_m > 0.0 and len(lines) >= 2:
        # addition (not in 4.3.2): corner phantoms, as in PSC (sonard.extraction.corners)
        drop = _corner_drop(lines, cfg.corner_radius_m)
        lines = [ln for ln, d in zip(lines, drop, strict=True) if not d]
    return lines


_SIN_CORNER, _SIN_OFF = math.sin(math.radians(60.0)), math.sin(math.radians(20.0))


def _corner_drop(lines: list[ExtractedLine], radius: float) -> list[bool]:
    """:func:`corner_phantoms` (both rules) of the lines: the compiled kernel's loop over line
    pairs (``_pscc.corners``, the same arithmetic as PSC uses) when it is built."""
    if _pscc is None:
        return [bool(d) for d in corner_phantoms(lines, radius)]
    geo = [v for ln in lines for v in (ln.line.theta, ln.line.rho, *ln.p1, *ln.p2)]
    return _pscc.corners(geo, radius, _SIN_CORNER, _SIN_OFF, True)


def _second_layer(echoes: EchoSet, first: IntArray, used: IntArray) -> IntArray:
    """Rows of the second list: per path its second echo where it has one (its first echo
    is then either used by a line or a nearer return hiding it), else its first echo if no
    line used it. The compiled kernel's (``_pscc.tr_second``) when it is built: the rows of
    :func:`_second_layer_numpy`."""
    if _pscc is None:
        return _second_layer_numpy(echoes, first, used)
    i64 = partial(np.ascontiguousarray, dtype=np.int64)
    f, u = i64(first), i64(used)
    out = np.empty(echoes.count + f.shape[0], dtype=np.int64)
    n = _pscc.tr_second(i64(echoes.path), i64(echoes.rank), f, u, out)
    return out[:n]


def _second_layer_numpy(echoes: EchoSet, first: IntArray, used: IntArray) -> IntArray:
    """:func:`_second_layer` in numpy (the reference of the compiled kernel)."""
    second = np.flatnonzero(echoes.rank == 1)
    has2 = np.zeros(int(echoes.path.max(initial=-1)) + 1, dtype=np.bool_)
    has2[echoes.path[second]] = True
    is_used = np.zeros(echoes.count, dtype=np.bool_)
    is_used[used] = True
    keep1 = first[~has2[echoes.path[first]] & ~is_used[first]]
    return np.sort(np.concatenate([keep1, second])).astype(np.int64)


def _near_any(ln: ExtractedLine, lines: list[ExtractedLine]) -> bool:
    """Whether a line of the second list repeats one of the first (5 cm, 5°)."""
    for o in lines:
        if abs(o.line.rho - ln.line.rho) <= _DUP_RHO_M and abs(
            math.remainder(o.line.theta - ln.line.theta, 2.0 * math.pi)
        ) <= _DUP_THETA_RAD:
            return True
    return False


def _extract_rows(
    echoes: EchoSet, use: IntArray, ring: SensorRing, cfg: TRConfig,
    ax_all: FloatArray | None = None,
) -> tuple[list[ExtractedLine] | None, list[IntArray]]:
    """TR over the readings ``use`` (one per path): the lines before the corner rule and the
    rows each uses (None: too few readings). ``ax_all``: :func:`_axis_key` of every row's
    axis when the caller has it (the compiled list computes the key itself).

    With the exact solver the compiled kernel (``_pscc.tr_rows``, issue 13) runs the list
    (reciprocity, sort key, order, units, windows, fits, search, fusion across the list's end) and
    gives each element's normalised line, covariance, end points and paths, the operations of
    :func:`_extract_rows_numpy` in their order (bit-identical lines); the refit of a window
    with outlying readings (:func:`_inlier_refit`, rare) stays here. Else numpy.
    """
    if _pscc is None or cfg.solver != "exact":
        return _extract_rows_numpy(echoes, use, ring, cfg, ax_all)
    i64, f64 = partial(np.ascontiguousarray, dtype=np.int64), partial(
        np.ascontiguousarray, dtype=np.float64)
    found = _pscc.tr_rows(
        i64(echoes.tx), i64(echoes.rx), i64(echoes.path), f64(echoes.range_m),
        f64(echoes.origin), f64(echoes.half_width), f64(echoes.axis), i64(use),
        (ring.count, ring.closed, cfg.min_window, cfg.min_sensors,
         cfg.window_unit == "sensor", cfg.valid_side, cfg.outlier_k > 0.0),
        (cfg.reciprocity_m, cfg.reciprocity_rel, cfg.rmse_max_m,
         _DOMAIN_EPS + math.radians(cfg.domain_tol_deg), math.radians(cfg.domain_tol_deg + 5.0),
         cfg.range_sigma_min_m, _TWO_PI_9),
        _GRID,
    )
    if found is None:
        return None, []
    lines: list[ExtractedLine] = []
    used: list[IntArray] = []
    for (rows_l, rho, theta, c_rr, c_rt, c_tt, p1x, p1y, p2x, p2y, paths, maybe_refit, rho0,
         theta0, sse0) in found:
        rows = np.array(rows_l, dtype=np.int64)
        line = Line(rho, theta)  # normalised by the kernel (Line.normalized)
        cov = np.array([[c_rr, c_rt], [c_rt, c_tt]])
        p1, p2 = (p1x, p1y), (p2x, p2y)
        refit = None
        if maybe_refit:
            refit = _inlier_refit(echoes.origin[rows], echoes.range_m[rows], rho0, theta0,
                                  sse0, cfg)
            if refit is not None:  # flagged: a map starts no target from it (docs/mapping.md)
                keep, line, cov = refit
                rows = rows[keep]
                p1, p2 = segment_endpoints(line, echoes, rows)
                paths = tuple(zip(echoes.tx[rows].tolist(), echoes.rx[rows].tolist(),
                                  strict=True))
        lines.append(ExtractedLine("tr", line, cov, p1, p2, paths, refit=refit is not None))
        used.append(rows)
    return lines, used


def _extract_rows_numpy(
    echoes: EchoSet, use: IntArray, ring: SensorRing, cfg: TRConfig,
    ax_all: FloatArray | None = None,
) -> tuple[list[ExtractedLine] | None, list[IntArray]]:
    """:func:`_extract_rows` in numpy (the reference of the compiled kernel, and the
    approximate and 1-D solvers)."""
    n0 = cfg.min_window
    none: tuple[None, list[IntArray]] = (None, [])
    if cfg.reciprocity_m > 0.0:
        use = use[reciprocal(echoes, use, ring.count, cfg.reciprocity_m, cfg.reciprocity_rel)]
    if use.size < 3:
        return none
    tx, rx = echoes.tx[use], echoes.rx[use]
    pair = np.minimum(tx, rx) * (ring.count + 1) + np.maximum(tx, rx)
    # Ascending axis angle; ties: the wider detection domain first, then the sensor pair.
    if ax_all is None:
        ax_all = _axis_key(echoes.axis)
    key = np.lexsort((echoes.path[use], pair, -echoes.half_width[use], ax_all[use]))
    order = use[key].astype(np.int64)
    e = int(order.size)
    pk = pair[key]
    new_sensor = np.ones(e, dtype=np.bool_)
    new_sensor[1:] = pk[1:] != pk[:-1]
    sid = np.cumsum(new_sensor) - 1  # (virtual) sensor of each entry, along the list
    n_sens = int(sid[-1]) + 1
    if cfg.window_unit == "sensor":
        ustart = np.flatnonzero(new_sensor).astype(np.int64)
    else:
        ustart = np.arange(e, dtype=np.int64)
    nu = int(ustart.size)
    if e < n0:
        return none
    closed = ring.closed
    reps = 2 if closed else 1
    idx = np.concatenate([order] * reps) if reps > 1 else order
    turns = np.repeat(np.arange(reps, dtype=np.float64), e) * (2.0 * math.pi)
    axis = ax_all[idx] + turns  # unwrapped over the doubled list
    hw = echoes.half_width[idx]
    centres = echoes.origin[idx]
    radii = echoes.range_m[idx]
    # Units (sensors or paths) over the doubled list: entry boundaries, domains, least radius.
    ub = np.concatenate([ustart + k * e for k in range(reps)] + [np.array([reps * e])])
    u_first = ub[:-1]
    u_lo = axis[u_first] - hw[u_first]
    u_hi = axis[u_first] + hw[u_first]
    u_r = np.minimum.reduceat(radii, u_first)
    u_axis = axis[u_first]

    # Longest window from each start whose detection domains still intersect: its axes span
    # at most two half-widths, which bounds the lengths worth looking at.
    span = nu if closed else 0
    starts = np.arange(nu, dtype=np.int64)
    cap = np.minimum(nu, (nu + span) - starts)
    # Initial window: the fewest units from each start holding n0 readings from at least
    # min_sensors distinct (virtual) sensors; nu + 1 where the rest of the list cannot.
    sid2 = np.concatenate([sid + k * n_sens for k in range(reps)])
    u_sid_last = sid2[ub[1:] - 1]
    l_read = np.searchsorted(ub, ub[:nu] + n0, side="left") - starts
    l_sens = np.searchsorted(u_sid_last, sid2[ub[:nu]] + cfg.min_sensors - 1, side="left") + 1
    l0 = np.maximum(l_read, l_sens - starts)
    l0 = np.where(l0 <= cap, l0, nu + 1)
    reach = np.searchsorted(u_axis, u_axis[:nu] + 2.0 * float(hw.max()) + 1e-6, side="right")
    width = int(min(nu, max(int((reach - starts).max()), int(l0.min()))))
    lmax, run_lo, run_hi, run_r = _running(
        u_lo, u_hi, u_r, starts, cap, width, _DOMAIN_EPS + math.radians(cfg.domain_tol_deg)
    )

    def fit(w_start: IntArray, w_len: IntArray) -> WindowFits:
        col = w_len - 1
        lo, hi, rm = run_lo[w_start, col], run_hi[w_start, col], run_r[w_start, col]
        e0 = ub[w_start]
        return fit_windows(centres, radii, e0, ub[w_start + w_len] - e0, lo, hi, rm, cfg)

    # Initial windows of n0 from every start, then growth n0 + 1 … lmax; growth stops at the
    # first invalid window (the last valid one is adopted). All lengths of every start are
    # fitted in one batch (a window's fit does not depend on the others; the few growth
    # windows of invalid starts cost less than a second batch).
    s1 = starts[lmax >= l0]
    cnt = lmax[s1] - l0[s1] + 1
    row0 = np.full(nu, -1, dtype=np.int64)
    grow = np.zeros(nu, dtype=np.int64)
    fa: WindowFits | None = None
    if s1.size:
        w_start = np.repeat(s1, cnt)
        first = np.cumsum(cnt) - cnt
        w_len = l0[w_start] + (np.arange(w_start.size) - np.repeat(first, cnt))
        fa = fit(w_start, w_len)
        big = _INT64_MAX
        first_bad = np.minimum.reduceat(np.where(fa.valid, big, w_len), first)
        ok1 = fa.valid[first]
        grow[s1[ok1]] = np.where(first_bad[ok1] == big, lmax[s1[ok1]], first_bad[ok1] - 1)
        row0[s1] = first

    def chosen(s: int, ln: int) -> tuple[WindowFits, int]:
        assert fa is not None
        return fa, int(row0[s]) + (ln - int(l0[s]))

    def scan(lo: int, hi: int) -> list[tuple[int, int]]:
        """4.3.2: search valid elements in the list positions [lo, hi) (hi ≤ lo + n)."""
        out: list[tuple[int, int]] = []
        i = lo
        while i < hi:
            g = min(int(grow[i % nu]), hi - i)
            if g >= l0[i % nu] and g > 0:
                out.append((i, g))
                i += g
            else:
                i += 1
        return out

    elements = scan(0, nu)
    if closed and not elements:
        # No element inside the list: only windows across its end are left. Search from the
        # first of them, so that none is cut by the end of the new list.
        cross = [
            i
            for i in range(max(nu - width, 0), nu)
            if grow[i] >= l0[i] and grow[i] > 0 and i + grow[i] > nu
        ]
        elements = _merge_wrap([], scan(cross[0], cross[0] + nu), nu) if cross else []
    elif closed:
        elements = _fuse(elements, scan, nu)

    lines: list[ExtractedLine] = []
    used: list[IntArray] = []
    for s, ln in elements:
        fits, k = chosen(s % nu, ln)
        e0 = int(ub[s % nu])
        rows = idx[e0 : int(ub[s % nu + ln])]
        line = Line.normalized(float(fits.rho[k]), float(fits.theta[k]))
        cov = fits.cov(k, cfg.range_sigma_min_m)
        refit = None
        if cfg.outlier_k > 0.0:
            refit = _inlier_refit(
                echoes.origin[rows], echoes.range_m[rows], float(fits.rho[k]),
                float(fits.theta[k]), float(fits.sse[k]), cfg,
            )
            if refit is not None:  # flagged: a map starts no target from it (docs/mapping.md)
                keep, line, cov = refit
                rows = rows[keep]
        p1, p2 = segment_endpoints(line, echoes, rows)
        paths = tuple(zip(echoes.tx[rows].tolist(), echoes.rx[rows].tolist(), strict=True))
        lines.append(ExtractedLine("tr", line, cov, p1, p2, paths, refit=refit is not None))
        used.append(rows)
    return lines, used


_DUP_RHO_M = 0.05
_DUP_THETA_RAD = math.radians(5.0)


def _inlier_refit(
    c: FloatArray, r: FloatArray, rho: float, theta: float, sse: float, cfg: TRConfig
) -> tuple[BoolArray, Line, FloatArray] | None:
    """The window's fit again without its outlying readings (addition, docs/extraction-tr.md
    section 11), or None when it has none.

    A reading is an outlier when its residual (4.29) exceeds both ``outlier_k`` robust σ
    (1.4826 × the median absolute deviation, at least ``range_sigma_min_m``) and twice the
    RMSE bound of test (a). Test (a) alone lets one reading 5–10 cm off pass in a window of
    many readings (stacked cycles: 30–40), where it turns the line by several degrees; no
    residual exceeds sqrt(F), so a window with sqrt(F) within the bound is not looked at.
    The refit minimises 4.30 over the inliers by Newton steps on F'(θ) = 0 from the window's
    θ (the local minimum on the valid side), ρ from 4.69; ``min_window`` readings must remain.
    """
    floor = 2.0 * cfg.rmse_max_m
    if sse <= floor * floor:
        return None
    n = np.array([math.cos(theta), math.sin(theta)])
    res = c @ n + r - rho
    sig = max(1.4826 * float(np.median(np.abs(res - np.median(res)))), cfg.range_sigma_min_m)
    keep = np.abs(res) <= max(cfg.outlier_k * sig, floor)
    if bool(keep.all()) or int(keep.sum()) < max(cfg.min_window, 3):
        return None
    ci, ri = c[keep], r[keep]
    sc = ci - ci.mean(axis=0)
    a, b, d = float(sc[:, 0] @ sc[:, 0]), float(sc[:, 0] @ sc[:, 1]), float(sc[:, 1] @ sc[:, 1])
    gx, gy = float(ri @ sc[:, 0]), float(ri @ sc[:, 1])
    t = theta
    for _ in range(6):  # F(θ) = nᵀSn + 2gᵀn + q (centred, section 1)
        ct, st = math.cos(t), math.sin(t)
        c2, s2 = ct * ct - st * st, 2.0 * st * ct
        f1 = -(a - d) * s2 + 2.0 * b * c2 - 2.0 * gx * st + 2.0 * gy * ct
        f2 = -2.0 * (a - d) * c2 - 4.0 * b * s2 - 2.0 * gx * ct - 2.0 * gy * st
        if f2 <= 0.0:
            break
        t -= max(-0.1, min(0.1, f1 / f2))
    vi = ci @ np.array([math.cos(t), math.sin(t)]) + ri
    rho_i = float(vi.mean())  # 4.69
    sse_i = float(np.sum((vi - rho_i) ** 2))
    nn, sx, sy = float(keep.sum()), float(ci[:, 0].sum()), float(ci[:, 1].sum())
    cov = covariance(t, sse_i, nn, sx, sy, a, b, d, cfg.range_sigma_min_m)
    return keep, Line.normalized(rho_i, t), cov


def _axis_key(axis: FloatArray) -> FloatArray:
    """Axis angles in [−π, π) rounded to 1e-9 rad, so that equal axes compare equal.

    Without it, the two paths (a, b) and (b, a) of one virtual sensor at ±π may sort apart
    (one at −π, one at π, other sensors between them) and count as two sensors.
    """
    a = np.round(np.mod(axis + math.pi, 2.0 * math.pi), 9)
    out: FloatArray = np.where(a >= _TWO_PI_9, 0.0, a) - math.pi
    return out


def reciprocal(
    echoes: EchoSet, rows: IntArray, count: int, tol: float, rel: float = 0.0
) -> BoolArray:
    """Which of ``rows`` pass the reciprocity check: direct echoes always; a cross echo
    (a, b) when the reverse path (b, a) is among ``rows`` too and the two ranges agree within
    ``tol`` + ``rel`` · range ("the two cross echoes should ideally provide identical distance
    measurements", 4.3.2; Song & Tang's pair consistency; the range noise grows with range).
    A cross reading without its confirmation (a spurious echo, or a path whose reverse found
    nothing) is left out of the list.
    """
    tx, rx = echoes.tx[rows], echoes.rx[rows]
    cross = tx != rx
    out: BoolArray = ~cross
    if not cross.any():
        return out
    key = np.minimum(tx, rx) * (count + 1) + np.maximum(tx, rx)
    ck = key[cross]
    order = np.argsort(ck, kind="stable")
    ks = ck[order]
    rs = echoes.range_m[rows][cross][order]
    same = ks[1:] == ks[:-1]
    lim = tol + rel * np.minimum(rs[1:], rs[:-1])  # range noise grows with the range
    agree = same & (np.abs(rs[1:] - rs[:-1]) <= lim)
    ok = np.zeros(ks.shape[0], dtype=np.bool_)
    ok[1:] |= agree
    ok[:-1] |= agree
    # two readings per virtual sensor and cycle (first echoes); with stacked cycles
    # (stack_echoes) a reading agreeing with a neighbour in this order is confirmed
    back = np.empty_like(ok)
    back[order] = ok
    out[cross] = back
    return out


def _fuse(
    elements: list[tuple[int, int]],
    scan: Callable[[int, int], list[tuple[int, int]]],
    e: int,
) -> list[tuple[int, int]]:
    """Data fusion between the last and the first sensors of the closed list (Fig. 4.28).

    The positions from the start of the last element to the end of the first one form a new
    list that is searched again; its one, two or three elements replace the former two. With
    one element the whole list is searched again starting at it and starting after it (the
    search covering more entries is kept). (With none, :func:`extract_tr` searches from the
    first valid window across the list's end.)
    """
    if len(elements) >= 2:
        (s_f, l_f), (s_l, _) = elements[0], elements[-1]
        return _merge_wrap(elements[1:-1], scan(s_l, e + s_f + l_f), e)
    if len(elements) == 1:
        # Starting at it lets it grow across the list's end; starting after it lets entries
        # before it (across the list's end) start a window that grows into it. Keep the
        # search that covers more entries (the first on a tie).
        s0, l0 = elements[0]
        at, after = scan(s0, s0 + e), scan(s0 + l0, s0 + l0 + e)
        best = after if sum(n for _, n in after) > sum(n for _, n in at) else at
        return _merge_wrap([], best, e)
    return []  # no element: extract_tr searches the windows across the end itself


def _merge_wrap(
    middle: list[tuple[int, int]], new: list[tuple[int, int]], e: int
) -> list[tuple[int, int]]:
    """Elements (start, length) ordered by their start position on the ring."""
    out = middle + [(s % e, ln) for s, ln in new]
    return sorted(out)


def _running(
    lo: FloatArray,
    hi: FloatArray,
    r: FloatArray,
    starts: IntArray,
    cap: IntArray,
    width: int,
    tol: float = _DOMAIN_EPS,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Per start: the largest length ≤ cap whose domains share a direction, and the running
    domain intersection [max lo, min hi] and least radius for lengths 1 … width."""
    idx = np.minimum(starts[:, None] + np.arange(width)[None, :], lo.shape[0] - 1)
    run_lo = np.maximum.accumulate(lo[idx], axis=1)
    run_hi = np.minimum.accumulate(hi[idx], axis=1)
    run_r = np.minimum.accumulate(r[idx], axis=1)
    ok = (run_lo <= run_hi + 2.0 * tol) & (np.arange(width)[None, :] < cap[:, None])
    # ok is a prefix of each row (running extrema only tighten): its count is the limit.
    lmax: IntArray = ok.sum(axis=1).astype(np.int64)
    return lmax, run_lo, run_hi, run_r
