"""WallArrays.within: the corner-phantom rules' cheap reach test never drops a wall that is
within reach (sonard.landmarks.corners)."""

from __future__ import annotations

import numpy as np

from sonard.landmarks.corners import WallArrays, _point_segments


def test_within_keeps_every_wall_whose_segment_is_within_reach() -> None:
    rng = np.random.default_rng(5)
    a = rng.uniform(-6.0, 6.0, (60, 2))
    seg = np.stack([a, a + rng.uniform(-3.0, 3.0, (60, 2))], axis=1)
    seg[:5, 1] = seg[:5, 0]  # some degenerate (zero-length) segments
    d = seg[:, 1] - seg[:, 0]
    walls = WallArrays(np.arange(60, dtype=np.int64), np.zeros(60), np.zeros(60), seg,
                       np.hypot(d[:, 0], d[:, 1]))
    pts = rng.uniform(-8.0, 8.0, (40, 2))
    reach = rng.uniform(0.1, 3.0, 40)
    got = walls.within(pts, reach)  # (40, 60)
    exact = np.stack([_point_segments(np.broadcast_to(p, (60, 2)), seg) for p in pts])
    assert got.shape == (40, 60)
    assert not ((exact <= reach[:, None]) & ~got).any()
    assert got.sum() < got.size  # it does reject walls out of reach
    one = walls.within(pts[0], float(reach[0]))  # one point: (60,)
    assert one.shape == (60,)
    assert np.array_equal(one, got[0])
