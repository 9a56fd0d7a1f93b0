"""Song & Tang's ``similar`` and Kalman ``merge`` as a global-map fusion strategy.

``[mapping] fusion = "song-tang"``: inside each Delaunay region (6.3) movable segments are
merged pairwise while any two are ``similar`` (section III, conditions 1–4 with θs =
``theta_step_rad``, ds = ``rho_step_m``, dp = ``max_gap_m``), most observed first, by the DKF
merge in the (p, q) form of the lines (sonard.dualscan.merge). The (p, q) form is taken in
a local frame 1 m behind the first segment of the pair, so a wall through the world origin
is no singularity. A segment similar to a stationary prior segment is absorbed by it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from sonard.dualscan.merge import PQSegment, merge, merge_until_stable, similar
from sonard.dualscan.pq import hesse_cov, pq_cov
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.mapping.fusion import MapLine, floor_cov, outermost

_BEHIND_M = 1.0


def _local(m: MapLine, origin: Pose2) -> PQSegment:
    assert m.cov is not None
    line, cov = m.line.to_robot(origin, m.cov)
    assert cov is not None
    if line.rho <= 1e-6:
        raise ValueError("segment through the local origin")
    u, p = pq_cov(line, cov)
    ends = origin.inverse().to_world(np.array([m.p1, m.p2]))
    return PQSegment(u=u, cov=p, p1=(float(ends[0, 0]), float(ends[0, 1])),
                     p2=(float(ends[1, 0]), float(ends[1, 1])), observations=m.observations)


def _origin(m: MapLine) -> Pose2:
    mx, my = m.midpoint
    # on the origin's side of the line: ρ stays positive in the local frame
    return Pose2(mx - _BEHIND_M * math.cos(m.theta), my - _BEHIND_M * math.sin(m.theta), 0.0)


def pair_similar(a: MapLine, b: MapLine, ds: float, theta_s: float, dp: float) -> bool:
    """Section III ``similar`` between two map segments."""
    o = _origin(a)
    try:
        return similar(_local(a, o), _local(b, o), theta_s, ds, dp)
    except ValueError:
        return False


def pair_merge(a: MapLine, b: MapLine, new_id: int, floor: tuple[float, float]) -> MapLine:
    """Section III ``merge`` of two movable map segments into a new one."""
    o = _origin(a)
    m = merge(_local(a, o), _local(b, o))
    line_l, cov_l = hesse_cov(m.u, m.cov)
    line, cov = line_l.to_world(o, cov_l)
    assert cov is not None
    cov = floor_cov(cov, *floor)
    line = Line.normalized(line.rho, line.theta)
    ends = o.to_world(np.array([m.p1, m.p2]))
    d = np.array([-math.sin(line.theta), math.cos(line.theta)])
    if float(ends[0] @ d) > float(ends[1] @ d):
        ends = ends[::-1]
    return MapLine(
        id=new_id, rho=line.rho, theta=line.theta, cov=cov,
        p1=(float(ends[0, 0]), float(ends[0, 1])), p2=(float(ends[1, 0]), float(ends[1, 1])),
        observations=a.observations + b.observations, methods=a.methods | b.methods,
        first_t=min(a.first_t, b.first_t), last_t=max(a.last_t, b.last_t), prior=a.prior,
        ext=outermost(line, np.vstack([a.end_points, b.end_points])))


def song_tang_fusion(region: Sequence[MapLine], next_id: list[int], ds: float, theta_s: float,
                     dp: float, floor: tuple[float, float]) -> list[MapLine]:
    """Merge similar pairs in a region until none is left (section III step 6)."""
    fixed = [m for m in region if m.fixed]
    items = sorted((m for m in region if not m.fixed and m.cov is not None),
                   key=lambda m: (-m.observations, -m.length, m.id))
    absorbed: dict[int, MapLine] = {f.id: f for f in fixed}
    rest: list[MapLine] = []
    for m in items:
        for f in fixed:
            mf = replace(f, cov=np.diag([1e-8, 1e-8]))
            if pair_similar(mf, m, ds, theta_s, dp):
                g = absorbed[f.id]
                absorbed[f.id] = replace(g, observations=g.observations + m.observations,
                                         methods=g.methods | m.methods,
                                         last_t=max(g.last_t, m.last_t))
                break
        else:
            rest.append(m)
    def merged(a: MapLine, b: MapLine) -> MapLine:
        nid = next_id[0]
        next_id[0] += 1
        return pair_merge(a, b, nid, floor)

    rest = merge_until_stable(rest, lambda a, b: pair_similar(a, b, ds, theta_s, dp), merged)
    return list(absorbed.values()) + rest
