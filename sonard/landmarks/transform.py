"""Robot-frame segments and their (ρ, θ) covariance in the world frame (dissertation 6.2)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line, wrap_angle
from sonard.geometry.pose import Pose2
from sonard.landmarks.segments import floor_cov

try:  # the compiled transform (sonard/extraction/_laserc.c, built by setup.py; optional)
    from sonard.extraction import _laserc
except ImportError:  # pragma: no cover - no compiler: the numpy reference runs
    _laserc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]


def jacobian_to_world_wrt_pose(line_r: Line, pose: Pose2) -> FloatArray:
    """∂(ρw, θw)/∂(X, Y, Φ) of :meth:`Line.to_world` (2×3).

    θw = θr + Φ, ρw = ρr + X cos θw + Y sin θw, hence
    ∂ρw/∂X = cos θw, ∂ρw/∂Y = sin θw, ∂ρw/∂Φ = −X sin θw + Y cos θw, ∂θw/∂Φ = 1.
    The ρ row changes sign when the world line is flipped to ρ ≥ 0 (θ + π).
    """
    tw = line_r.theta + pose.theta
    c, s = math.cos(tw), math.sin(tw)
    j = np.array([[c, s, -pose.x * s + pose.y * c], [0.0, 0.0, 1.0]])
    if line_r.rho + pose.x * c + pose.y * s < 0.0:
        j[0] = -j[0]
    return j


def line_to_world(
    line_r: Line, cov_r: FloatArray, pose: Pose2, pose_cov: FloatArray | None
) -> tuple[Line, FloatArray]:
    """World line and covariance: Σw = J_l Σr J_lᵀ + J_p P J_pᵀ (Song & Tang: P' = J P Jᵀ).

    ``J_l`` comes from :meth:`Line.to_world`; ``J_p`` from :func:`jacobian_to_world_wrt_pose`.
    Line and pose errors are taken as independent.
    """
    line_w, cov_w = line_r.to_world(pose, cov_r)
    assert cov_w is not None
    if pose_cov is not None:
        jp = jacobian_to_world_wrt_pose(line_r, pose)
        cov_w = cov_w + jp @ np.asarray(pose_cov, dtype=np.float64) @ jp.T
        cov_w = 0.5 * (cov_w + cov_w.T)
    return line_w, cov_w


def segment_to_world(
    ln: ExtractedLine, pose: Pose2, pose_cov: FloatArray | None, floor: tuple[float, float]
) -> tuple[Line, FloatArray, FloatArray] | None:
    """An extracted segment seen from ``pose`` in the world frame (6.2): its line, the
    covariance (with the pose's, raised to the σ ``floor``) and its end points (eq. 6.2)
    projected onto the line; ``None`` when its covariance or end points are not usable."""
    cov_r = np.asarray(ln.cov, dtype=np.float64)
    ends_r = np.array([ln.p1, ln.p2], dtype=np.float64)
    if (cov_r.shape != (2, 2) or not np.all(np.isfinite(cov_r))
            or not np.all(np.isfinite(ends_r))):
        return None
    line_w, cov_w = line_to_world(ln.line, cov_r, pose, pose_cov)
    return line_w, floor_cov(cov_w, *floor), line_w.project(pose.to_world(ends_r))


def points_to_world(pose: Pose2, p1: tuple[float, float], p2: tuple[float, float]) -> FloatArray:
    """End points (eq. 6.2) as a (2, 2) array."""
    return pose.to_world(np.array([p1, p2], dtype=np.float64))


def segments_to_world(
    lines: Sequence[ExtractedLine], poses: Sequence[Pose2], pose_cov: FloatArray,
    floor: tuple[float, float],
) -> list[tuple[Line, FloatArray, FloatArray] | None]:
    """:func:`segment_to_world` of many segments, each seen from its own pose, at once.

    The same operations in the same order, element by element (the 2×2 products stacked):
    the same results to the bit.
    """
    out: list[tuple[Line, FloatArray, FloatArray] | None] = [None] * len(lines)
    use, rows = segments_to_world_rows(lines, poses, pose_cov, floor)
    for m, k in enumerate(use):
        r = rows[m]
        out[k] = (Line(float(r[0]), float(r[1])), r[2:6].reshape(2, 2), r[6:10].reshape(2, 2))
    return out


def segments_to_world_rows(
    lines: Sequence[ExtractedLine], poses: Sequence[Pose2], pose_cov: FloatArray,
    floor: tuple[float, float],
) -> tuple[list[int], FloatArray]:
    """:func:`segments_to_world` as the indices of the usable segments and one row each:
    world ρ, θ, covariance (4), end points (4) — by ``_laserc.lines_to_world`` when the
    kernel is built (numpy's stacked products formed as OpenBLAS's kernel forms them: the
    same figures to the bit here, tests/landmarks/test_transform_kernel.py), else
    :func:`_world_rows_numpy`."""
    use: list[int] = []
    for k, ln in enumerate(lines):
        c = np.asarray(ln.cov, dtype=np.float64)
        if (c.shape == (2, 2) and all(map(math.isfinite, c.ravel().tolist()))
                and all(map(math.isfinite, (*ln.p1, *ln.p2)))):
            use.append(k)
    if not use:
        return use, np.zeros((0, 10))
    n = len(use)
    cov_r = np.array([lines[k].cov for k in use], dtype=np.float64).reshape(n, 2, 2)
    ends_r = np.array([[lines[k].p1, lines[k].p2] for k in use], dtype=np.float64)
    lr = np.array([(lines[k].line.rho, lines[k].line.theta) for k in use], dtype=np.float64)
    ps = np.array([(poses[k].x, poses[k].y, poses[k].theta) for k in use], dtype=np.float64)
    pc = np.ascontiguousarray(pose_cov, dtype=np.float64)
    if _laserc is None:
        return use, _world_rows_numpy(lr, ps, cov_r, ends_r, pc, floor)
    rows = np.empty((n, 10))
    _laserc.lines_to_world(lr, ps, cov_r, ends_r, pc, floor[0], floor[1], rows)
    return use, rows


def _world_rows_numpy(lr: FloatArray, ps: FloatArray, cov_r: FloatArray, ends_r: FloatArray,
                      pose_cov: FloatArray, floor: tuple[float, float]) -> FloatArray:
    """:func:`segments_to_world_rows`'s arithmetic in numpy (the reference and fallback)."""
    n = lr.shape[0]
    rho_r, th_r = lr[:, 0], lr[:, 1]
    px, py, ph = ps[:, 0], ps[:, 1], ps[:, 2]
    # Line.to_world and its _finish
    tw = th_r + ph
    c, s = np.cos(tw), np.sin(tw)
    rw = rho_r + px * c + py * s
    flip = rw < 0.0
    j = np.zeros((n, 2, 2))
    j[:, 0, 0] = 1.0
    j[:, 0, 1] = -px * s + py * c
    j[:, 1, 1] = 1.0
    j[flip, 0] = -j[flip, 0]
    rho_w = np.where(flip, -rw, rw)
    th_w = np.array([wrap_angle(v) for v in np.where(flip, tw + math.pi, tw).tolist()])
    cw = j @ cov_r @ np.swapaxes(j, 1, 2)
    cw = 0.5 * (cw + np.swapaxes(cw, 1, 2))
    # line_to_world: the pose's covariance by jacobian_to_world_wrt_pose
    jp = np.zeros((n, 2, 3))
    jp[:, 0, 0] = c
    jp[:, 0, 1] = s
    jp[:, 0, 2] = -px * s + py * c
    jp[:, 1, 2] = 1.0
    jp[flip, 0] = -jp[flip, 0]
    cw = cw + jp @ pose_cov @ np.swapaxes(jp, 1, 2)
    cw = 0.5 * (cw + np.swapaxes(cw, 1, 2))
    # floor_cov
    cw[:, 0, 0] = np.maximum(cw[:, 0, 0], floor[0] * floor[0])
    cw[:, 1, 1] = np.maximum(cw[:, 1, 1], floor[1] * floor[1])
    # Pose2.to_world of the end points, then Line.project onto the world line
    cp, sp = np.cos(ph)[:, None], np.sin(ph)[:, None]
    ex = px[:, None] + cp * ends_r[..., 0] - sp * ends_r[..., 1]
    ey = py[:, None] + sp * ends_r[..., 0] + cp * ends_r[..., 1]
    cn, sn = np.cos(th_w)[:, None], np.sin(th_w)[:, None]
    d = ex * cn + ey * sn - rho_w[:, None]
    ends = np.stack([ex - d * cn, ey - d * sn], axis=-1)  # (n, 2, 2)
    return np.concatenate([rho_w[:, None], th_w[:, None], cw.reshape(n, 4),
                           ends.reshape(n, 4)], axis=1)
