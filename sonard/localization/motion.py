"""Motion of the robot while one cycle's sensor groups fire (dissertation 3.2).

The groups fire ``slot`` seconds apart, so the echoes of one line were measured from
different robot positions. Driving at v towards a wall, a sensor firing τ later measures
the wall (n·v)·τ closer; neighbouring sensors fire in consecutive slots, so the fitted line
is tilted (about 3.5° at 0.2 m/s for the XR4000 ring) as well as shifted. :func:`deskew`
moves every supporting range back to the cycle start and refits the common tangent
(docs/localization.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line

try:  # the compiled deskew (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler at install time
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]

MIN_SPREAD_M = 0.01  # tangent points closer than this give no direction
GAUSS_NEWTON_STEPS = 3
KERNEL_MAX_PATHS = 4096  # the compiled deskew's paths per line (_laserc.c, DESKEW_MAX_PATHS)


def deskew(
    line: ExtractedLine,
    origins: FloatArray,
    taus: FloatArray,
    velocity: FloatArray,
    turn: float = 0.0,
) -> ExtractedLine:
    """``line`` as seen from the cycle-start position of a robot translating at ``velocity``
    (and then :func:`rotated` by ``turn``, in the same record).

    ``origins`` (K, 2) are the (virtual) sensor positions of the line's echo paths, ``taus``
    (K,) their firing times after the cycle start, ``velocity`` the robot-frame (vx, vy) in
    m/s. The line is the common tangent of the echo circles, ρ − n(θ)·o_k = r_k; at the
    cycle start every range was longer by δ_k = (n·v)·τ_k. The start-time tangent is the
    least-squares solution of ρ − n(θ)·o_k = r_k + δ_k, by Gauss-Newton from the measured
    line (Jacobian [1, −t·o_k], t the line direction; each step's 2 × 2 normal equations solved
    in closed form from the data's moments). At rest the line is returned unchanged.
    """
    if origins.shape[0] == 0:
        return rotated(line, turn)
    rho, th = line.line.rho, line.line.theta
    vx, vy = float(velocity[0]), float(velocity[1])
    c, s = math.cos(th), math.sin(th)
    ranges = rho - origins @ np.array([c, s])  # of the paths on the measured line
    k = origins.shape[0]
    if k >= 2:
        along = (origins @ np.array([-s, c])).tolist()
        spread = max(along) - min(along)  # the figures of along.max() - along.min()
    else:
        spread = 0.0
    if spread < MIN_SPREAD_M:
        new = Line.normalized(rho + (c * vx + s * vy) * mean_of(taus), th)
    else:
        # Gauss-Newton on r_k = ρ − n·o_k − ranges_k − (n·v) τ_k, Jacobian row [1, −a_k],
        # a_k = t·o_k, with every sum from the data's means and centred second moments (one
        # product for the whole fit, the steps in closed form). With o_k = ō + o′_k and the
        # same for ranges and τ: a_k = A + a′_k, r_k = R + e_k (Σa′ = Σe = 0), so the normal
        # equations [[K, −KA], [−KA, KA² + Q]] δ = −[KR, −(KAR + P)], Q = Σa′², P = Σa′e,
        # give δθ = P / Q, δρ = Aδθ − R (Q = K var(a) > 0: the spread).
        data = np.empty((k, 4))
        data[:, :2] = origins
        data[:, 2] = ranges
        data[:, 3] = taus
        mean = np.add.reduce(data, axis=0) / k  # what ndarray.mean computes
        cen = data - mean
        g = (cen.T @ cen).tolist()  # centred second moments of (x, y, range, τ)
        mx, my, mr, mt = mean.tolist()
        sxx, sxy, syy, sxr, syr, sxt, syt = (
            g[0][0], g[0][1], g[1][1], g[0][2], g[1][2], g[0][3], g[1][3])
        for _ in range(GAUSS_NEWTON_STEPS):  # the tangent condition is non-linear in θ
            c, s = math.cos(th), math.sin(th)
            w = c * vx + s * vy  # n·v
            big_a = c * my - s * mx  # t·ō
            big_r = rho - (c * mx + s * my) - mr - w * mt
            q = c * c * syy - 2.0 * c * s * sxy + s * s * sxx  # Σ (t·o′)²
            # P = Σ a′_k e_k, e_k = −n·o′_k − range′_k − w τ′_k
            p = -(c * s * (syy - sxx) + (c * c - s * s) * sxy) - (c * syr - s * sxr) \
                - w * (c * syt - s * sxt)
            if not q > 0.0:
                break
            d_th = p / q
            rho += big_a * d_th - big_r
            th += d_th
        new = Line.normalized(rho, th)
    out, p1, p2 = _turned(new, _foot(new, line.p1), _foot(new, line.p2), turn)
    return replace(line, line=out, p1=p1, p2=p2)


def deskew_all(
    lines: Sequence[ExtractedLine],
    origins: FloatArray,
    taus: FloatArray,
    velocity: FloatArray,
    omega: float,
) -> list[ExtractedLine]:
    """:func:`deskew` of each of ``lines`` (every one with echo paths; its rows of ``origins``
    (K, 2) and ``taus`` (K,) follow the previous line's, in the order of its paths), turned by
    ``omega`` · its mean τ. Compiled when the kernel is built (``_laserc.deskew_lines``:
    :func:`deskew` operation for operation, numpy's small products as OpenBLAS forms them on
    this machine; tests/localization/test_deskew_kernel.py), else line by line."""
    counts = [len(ln.paths) for ln in lines]
    if _laserc is None or not lines or min(counts) < 1 or max(counts) > KERNEL_MAX_PATHS:
        out, end = [], 0
        for ln, k in zip(lines, counts, strict=True):
            start, end = end, end + k
            t = taus[start:end]
            out.append(deskew(ln, origins[start:end], t, velocity, omega * mean_of(t)))
        return out
    geo = np.array([[ln.line.rho, ln.line.theta, ln.p1[0], ln.p1[1], ln.p2[0], ln.p2[1]]
                    for ln in lines], dtype=np.float64)
    res = np.empty((len(lines), 6))
    _laserc.deskew_lines(
        geo, np.array(counts, dtype=np.int64), np.ascontiguousarray(origins, dtype=np.float64),
        np.ascontiguousarray(taus, dtype=np.float64),
        np.array([float(velocity[0]), float(velocity[1]), omega]), res,
    )
    return [replace(ln, line=Line(r[0], r[1]), p1=(r[2], r[3]), p2=(r[4], r[5]))
            for ln, r in zip(lines, res.tolist(), strict=True)]


def mean_of(a: FloatArray) -> float:
    """``float(a.mean())`` of a 1-D array: the same sum (np.add.reduce, pairwise) over the
    same count, without ndarray.mean's wrapper."""
    return float(np.add.reduce(a)) / int(a.shape[0])


def _foot(line: Line, p: tuple[float, float]) -> tuple[float, float]:
    """The foot of ``p`` on ``line``: :meth:`Segment.on_line`'s projection of one end point
    (:meth:`Line.project`), in the same operations on floats."""
    c, s = math.cos(line.theta), math.sin(line.theta)
    d = p[0] * c + p[1] * s - line.rho
    return (p[0] - d * c, p[1] - d * s)


def rotated(line: ExtractedLine, angle: float) -> ExtractedLine:
    """``line`` measured in a frame turned by ``angle`` about the robot centre, in the
    unturned frame: θ + angle, ρ unchanged (end points turned likewise)."""
    if angle == 0.0:
        return line
    new, p1, p2 = _turned(line.line, line.p1, line.p2, angle)
    return replace(line, line=new, p1=p1, p2=p2)


def _turned(
    line: Line, p1: tuple[float, float], p2: tuple[float, float], angle: float
) -> tuple[Line, tuple[float, float], tuple[float, float]]:
    """The line and end points turned by ``angle`` about the robot centre (:func:`rotated`)."""
    if angle == 0.0:
        return line, p1, p2
    c, s = math.cos(angle), math.sin(angle)
    return (
        Line.normalized(line.rho, line.theta + angle),
        (c * p1[0] - s * p1[1], s * p1[0] + c * p1[1]),
        (c * p2[0] - s * p2[1], s * p2[0] + c * p2[1]),
    )
