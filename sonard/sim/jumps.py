"""Standing-scan paths with large motions between the stops (issue #14, "odometry jumps").

The robot stands at a location for a few cycles, then is moved ``min_step_m``–``max_step_m``
and turned by up to ``max_turn_rad`` to the next one, with no cycle in between: the filter
sees one large, badly known odometry motion per stop. Locations keep ``clearance_m`` from
every wall of the map. Used by tests/localization and tools/bench_localization.py.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sonard.geometry.lines import wrap_angle
from sonard.geometry.pose import Pose2
from sonard.maps.model import LineMap
from sonard.sim.scenarios import Scenario


def _clearance(m: LineMap, x: float, y: float) -> float:
    a = np.array([s.p1 for s in m.segments], dtype=np.float64)
    b = np.array([s.p2 for s in m.segments], dtype=np.float64)
    ab = b - a
    ll = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", np.array([x, y]) - a, ab) / np.maximum(ll, 1e-12), 0, 1)
    foot = a + t[:, None] * ab
    return float(np.min(np.hypot(foot[:, 0] - x, foot[:, 1] - y)))


def _inside(m: LineMap, x: float, y: float) -> bool:
    """Inside the map's outer bounding box (the room)."""
    pts = m.endpoints().reshape(-1, 2)
    return bool(pts[:, 0].min() < x < pts[:, 0].max() and pts[:, 1].min() < y < pts[:, 1].max())


def jump_locations(
    m: LineMap,
    start: Pose2,
    count: int = 17,
    seed: int = 0,
    *,
    min_step_m: float = 0.3,
    max_step_m: float = 0.5,
    max_turn_rad: float = math.radians(20.0),
    clearance_m: float = 0.4,
) -> tuple[Pose2, ...]:
    """``count`` stops from ``start``: each a translation of ``min_step_m``–``max_step_m``
    mostly along the heading (within ±60°, a holonomic robot may move sideways) and a turn of
    up to ``max_turn_rad``, each stop at least ``clearance_m`` from every wall."""
    rng = np.random.default_rng([seed, 0x1A])
    out = [start]
    pose = start
    while len(out) < count:
        for _attempt in range(500):
            step = float(rng.uniform(min_step_m, max_step_m))
            # after many failures any direction (a dead end), else mostly forward
            spread = math.pi if _attempt > 100 else math.radians(60.0)
            direction = pose.theta + float(rng.uniform(-spread, spread))
            turn = float(rng.uniform(-max_turn_rad, max_turn_rad))
            x = pose.x + step * math.cos(direction)
            y = pose.y + step * math.sin(direction)
            if _inside(m, x, y) and _clearance(m, x, y) >= clearance_m:
                pose = Pose2(x, y, wrap_angle(pose.theta + turn))
                out.append(pose)
                break
        else:
            raise ValueError("no free location within reach; lower clearance_m")
    return tuple(out)


def jump_scenario(sc: Scenario, count: int = 17, seed: int = 0, **kw: float) -> Scenario:
    """``sc`` with its locations replaced by :func:`jump_locations` from its start pose."""
    return replace(sc, locations=jump_locations(sc.map, sc.start, count, seed, **kw))
