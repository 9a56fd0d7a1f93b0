"""``[mapping] fusion = "song-tang"``: Song & Tang's similar and DKF merge in the global map."""

from __future__ import annotations

import math

import numpy as np

from sonard.config.mapping import MappingConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.localization.types import PoseEstimate
from sonard.mapping.fusion import MapLine
from sonard.mapping.global_map import GlobalMap
from sonard.mapping.song_tang import pair_merge, pair_similar, song_tang_fusion

COV = np.diag([1e-4, 1e-4])


def _seen(wall: tuple[tuple[float, float], tuple[float, float]], pose: Pose2,
          rng: np.random.Generator) -> ExtractedLine:
    inv = pose.inverse()
    pts = inv.to_world(np.array(wall))
    line = Line.through((pts[0, 0], pts[0, 1]), (pts[1, 0], pts[1, 1]))
    line = Line.normalized(line.rho + rng.normal(0, 0.01), line.theta + rng.normal(0, 0.01))
    q = line.project(pts)
    return ExtractedLine("edkf", line, COV, (q[0, 0], q[0, 1]), (q[1, 0], q[1, 1]))


def test_song_tang_strategy_fuses_one_wall_and_keeps_others_apart() -> None:
    rng = np.random.default_rng(4)
    cfg = MappingConfig(fusion="song-tang", consolidate_period_s=0.0)
    gm = GlobalMap(cfg)
    walls = [((3.0, -1.0), (3.0, 1.0)), ((3.0, 1.8), (3.0, 3.0)), ((-1.0, 2.0), (2.0, 2.0))]
    poses = [Pose2(0.0, 0.0, 0.0), Pose2(0.3, 0.2, 0.2), Pose2(0.5, -0.1, -0.3),
             Pose2(0.1, 0.4, 0.5)]
    for k, p in enumerate(poses):
        # small pieces of the first wall from each position: ends vary, so they overlap
        lines = [_seen(w, p, rng) for w in walls]
        gm.integrate(PoseEstimate(p, np.diag([1e-6, 1e-6, 1e-7])), lines, float(k))
    gm.consolidate(10.0)
    segs = gm.segments()
    assert len(segs) == 3  # the gap of 0.8 m between the collinear walls is above dp = 0.4
    for w in walls:
        ref = Line.through(*w)
        match = [s for s in segs
                 if abs(math.remainder(s.theta - ref.theta, math.pi)) < math.radians(2)
                 and float(np.abs(s.line.distance(np.array(w))).max()) < 0.03
                 and math.dist(s.midpoint, np.mean(w, axis=0)) < 0.3]
        assert len(match) == 1
        assert match[0].observations == len(poses)


def _ml(i: int, rho: float, theta: float, a: float, b: float, sig: float = 0.01) -> MapLine:
    ln = Line(rho, theta)
    f = np.array(ln.foot())
    d = np.array([-math.sin(theta), math.cos(theta)])
    p1, p2 = f + a * d, f + b * d
    return MapLine(id=i, rho=rho, theta=theta, cov=np.diag([sig**2, sig**2]),
                   p1=(p1[0], p1[1]), p2=(p2[0], p2[1]), observations=1,
                   methods=frozenset({"edkf"}), first_t=0.0, last_t=0.0)


def test_pairwise_similar_merge_through_the_world_origin() -> None:
    # a wall through the world origin has no (p, q) form there; the local frame handles it
    a = _ml(0, 0.0, 0.5, -1.0, 1.0)
    b = _ml(1, 0.01, 0.51, 0.5, 2.0)
    assert pair_similar(a, b, 0.1, 0.0628, 0.4)
    m = pair_merge(a, b, 7, (0.0, 0.0))
    assert abs(m.rho) < 0.02
    assert abs(math.remainder(m.theta - 0.505, math.pi)) < 0.01
    assert m.cov is not None
    assert np.trace(m.cov) < np.trace(a.cov)  # type: ignore[arg-type]
    assert m.observations == 2
    assert not pair_similar(a, _ml(2, 0.3, 0.5, -1, 1), 0.1, 0.0628, 0.4)
    out = song_tang_fusion([a, b, _ml(3, 2.0, 2.0, 0, 1)], [10], 0.1, 0.0628, 0.4, (0.0, 0.0))
    assert len(out) == 2
