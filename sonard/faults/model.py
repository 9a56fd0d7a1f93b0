"""The simulation model of the ultrasonic sensing system (dissertation 7.2).

A polygonal model — the prior map, else the map being built (SLAM), else the laser lines of
the current cycle — and the current pose give the shortest detectable distance of every
direct and cross echo path: planes and corners, edges ignored, occlusion. The geometry is the
simulator's (:func:`sonard.sim.acoustics.simulate_echoes`, one copy): what the simulator would
measure in that model is what step 1 expects.

Only the part of the model within reach is simulated (segments and corners closer than the
detection range plus the body's extent): the result is the same, the cost bounded on big maps.
Pure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.faults import kernels
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.geometry.sound import cross_circle_radius
from sonard.maps.model import LineMap, MapSegment
from sonard.sim.acoustics import (
    Radiation,
    shortest_distances,
    simulate_echoes,
    simulate_pairs,
)
from sonard.sim.environment import Environment

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _point_segment_distance(pt: FloatArray, p1: FloatArray, p2: FloatArray) -> FloatArray:
    d = p2 - p1
    ll = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    w = np.minimum(np.maximum(((pt[None, :] - p1) * d).sum(axis=1) / ll, 0.0), 1.0)
    q = p1 + w[:, None] * d
    return np.asarray(np.hypot(q[:, 0] - pt[0], q[:, 1] - pt[1]), dtype=np.float64)


def nearby(env: Environment, xy: FloatArray, radius: float) -> Environment:
    """The segments and corners of ``env`` within ``radius`` of ``xy`` (indices remapped)."""
    if env.segment_count == 0:
        return env
    keep = _point_segment_distance(xy, env.p1, env.p2) <= radius
    if keep.all():
        return env
    new = np.full(env.segment_count, -1, dtype=np.int64)
    new[keep] = np.arange(int(keep.sum()))
    ck = np.zeros(env.corner_count, dtype=np.bool_)
    if env.corner_count:
        ck = np.hypot(*(env.corners - xy[None, :]).T) <= radius
        ck &= keep[env.corner_segments[:, 0]] & keep[env.corner_segments[:, 1]]
    return Environment(
        env.p1[keep], env.p2[keep], env.laser_visible[keep], env.sonar_visible[keep],
        env.reflectivity[keep], env.corners[ck].reshape(-1, 2), env.corner_bisector[ck],
        env.corner_half_opening[ck], new[env.corner_segments[ck]].reshape(-1, 2),
        env.corner_reflectivity[ck],
    )


@dataclass(frozen=True, slots=True)
class SimulationModel:
    """Shortest detectable distance of every path of ``ring`` in a polygonal model (7.2)."""

    ring: SensorRing
    radiation: Radiation
    reach: float  # model elements farther than this from the robot cannot echo

    @staticmethod
    def for_ring(ring: SensorRing, cone_edge_db: float = -3.0) -> SimulationModel:
        body = float(np.max(np.hypot(*ring.positions.T))) if ring.count else 0.0
        return SimulationModel(
            ring, Radiation.for_cone(0.5 * ring.cone, cone_edge_db), ring.range_max + body + 0.1
        )

    def distances(
        self, env: Environment, poses: FloatArray | Pose2, subset: IntArray | None = None
    ) -> FloatArray:
        """(P,) shortest detectable distance per path (NaN: no detectable echo).

        ``poses``: the robot pose, or (N, 3) the pose at each sensor's firing (world frame of
        ``env``); ``subset``: only these paths (the others NaN)."""
        arr = poses.as_array() if isinstance(poses, Pose2) else np.asarray(poses, np.float64)
        centre = arr[:2] if arr.ndim == 1 else arr.mean(axis=0)[:2]
        spread = 0.0 if arr.ndim == 1 else float(np.ptp(arr[:, :2], axis=0).max())
        local = kernels.nearby(env, centre, self.reach + spread)
        if local.segment_count == 0:
            return np.full(self.ring.paths.count, np.nan)
        echoes = simulate_echoes(self.ring, local, arr, radiation=self.radiation, subset=subset)
        if subset is None:
            return shortest_distances(self.ring, echoes)
        out = np.full(self.ring.paths.count, np.nan)
        out[subset] = cross_circle_radius(
            echoes.length_m[:, 0], self.ring.paths.half_separation[subset]
        )
        return out


    def pair_distances(
        self,
        env: Environment,
        poses: FloatArray,
        tx: IntArray,
        rx: IntArray,
        half_separation: FloatArray,
        ring: SensorRing | None = None,
    ) -> FloatArray:
        """Shortest detectable distance of arbitrary (tx, rx) pairs of ``ring`` (default the
        model's; NaN: no echo); ``poses`` (ring.count, 3) or (3,)."""
        ring = self.ring if ring is None else ring
        arr = np.asarray(poses, np.float64)
        centre = arr[:2] if arr.ndim == 1 else arr.mean(axis=0)[:2]
        spread = 0.0 if arr.ndim == 1 else float(np.ptp(arr[:, :2], axis=0).max())
        local = kernels.nearby(env, centre, self.reach + spread)
        if local.segment_count == 0:
            return np.full(tx.shape[0], np.nan)
        echoes = simulate_pairs(ring, local, arr, tx, rx, radiation=self.radiation)
        return np.asarray(cross_circle_radius(echoes.length_m[:, 0], half_separation))


def environment_from_map(m: LineMap) -> Environment:
    """The prior map as a simulated world (pseudo features have no place in a map file)."""
    return Environment.from_map(m)


Point = tuple[float, float]


def environment_from_segments(segments: Sequence[tuple[Point, Point]]) -> Environment:
    """A model from bare segments (SLAM targets, laser lines): sonar-visible, reflectivity 1."""
    return Environment.from_segments([MapSegment(a, b) for a, b in segments])


def firing_poses(pose: Pose2, velocity: FloatArray, offsets_s: FloatArray) -> FloatArray:
    """(N, 3) robot pose at each sensor's firing: the cycle-start pose moved on by the robot
    frame velocity (vx, vy, ω) for each sensor's firing offset."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    dx = velocity[0] * offsets_s
    dy = velocity[1] * offsets_s
    out = np.empty((offsets_s.shape[0], 3))
    out[:, 0] = pose.x + c * dx - s * dy
    out[:, 1] = pose.y + s * dx + c * dy
    out[:, 2] = pose.theta + velocity[2] * offsets_s
    return out
