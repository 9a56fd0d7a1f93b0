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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonard.faults import kernels
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import SensorRing
from sonard.geometry.sound import cross_circle_radius
from sonard.maps.model import LineMap, MapSegment
from sonard.sim import acoustics
from sonard.sim.acoustics import (
    Radiation,
    first_echo_distances,
    shortest_distances,
    simulate_echoes,
    simulate_pairs,
)
from sonard.sim.environment import Environment
from sonard.sim.multipath import (
    _World,
    crosstalk_heard_by,
    crosstalk_sources,
    possible_rows_compiled,
    rough_echoes,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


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


def _centre_spread(arr: FloatArray) -> tuple[FloatArray, float]:
    """The centre of the poses ``arr`` ((3,) or (N, 3)) and their spread (the largest extent
    of their positions): where the model's elements within reach are looked for. Kept for
    the last poses seen (the map model, what may be heard and the pessimistic model of a
    cycle ask for the same)."""
    if arr.ndim == 1:
        return arr[:2], 0.0
    key = arr.tobytes()
    for i, (k, centre, spread) in enumerate(_SPREAD):
        if k == key:
            if i:
                _SPREAD.insert(0, _SPREAD.pop(i))
            return centre, spread
    # the ufuncs of ``arr.mean(axis=0)`` and ``np.ptp`` without their Python layers: the
    # same sums and extremes, the same division
    centre = (np.add.reduce(arr, axis=0) / arr.shape[0])[:2]
    centre.flags.writeable = False
    xy = arr[:, :2]
    spread = float((np.maximum.reduce(xy, axis=0) - np.minimum.reduce(xy, axis=0)).max())
    _SPREAD.insert(0, (key, centre, spread))
    del _SPREAD[SPREAD_MEMO:]
    return centre, spread


SPREAD_MEMO = 4  # poses kept (the map's firing poses, the robot frame's, the squint search's)


_SPREAD: list[tuple[bytes, FloatArray, float]] = []


def _direct_paths(ring: SensorRing) -> tuple[IntArray, IntArray, IntArray]:
    """Every sensor of ``ring``, the direct paths of those that have one and, per sensor,
    its row among them (−1: none); kept for the last rings seen (a ring's are fixed)."""
    hit = _DIRECT.get(id(ring))
    if hit is not None and hit[0] is ring and hit[1] is ring.paths:
        return hit[2]
    every = np.arange(ring.count, dtype=np.int64)
    direct = ring.paths.lookup(every, every)
    has = direct >= 0
    own = np.full(ring.count, -1, dtype=np.int64)
    own[has] = np.arange(int(has.sum()))
    out = (every, direct[has], own)
    for a in out:
        a.flags.writeable = False
    if len(_DIRECT) >= 8:
        _DIRECT.clear()
    _DIRECT[id(ring)] = (ring, ring.paths, out)
    return out


_DIRECT: dict[int, tuple[SensorRing, object, tuple[IntArray, IntArray, IntArray]]] = {}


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
        centre, spread = _centre_spread(arr)
        local = kernels.nearby(env, centre, self.reach + spread)
        if local.segment_count == 0:
            return np.full(self.ring.paths.count, np.nan)
        echoes = simulate_echoes(self.ring, local, arr, radiation=self.radiation, subset=subset)
        if subset is None:
            return shortest_distances(self.ring, echoes)
        out = np.full(self.ring.paths.count, np.nan)
        out[subset] = first_echo_distances(echoes, self.ring.paths.half_separation[subset])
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
        centre, spread = _centre_spread(arr)
        local = kernels.nearby(env, centre, self.reach + spread)
        if local.segment_count == 0:
            return np.full(tx.shape[0], np.nan)
        echoes = simulate_pairs(ring, local, arr, tx, rx, radiation=self.radiation)
        return first_echo_distances(echoes, half_separation)


class _UnitSpeckle(np.random.Generator):
    """A generator whose Rayleigh draws are all the mean (1): the rough-wall model's
    amplitude without its random speckle."""

    def rayleigh(self, scale: object = 1.0, size: object = None) -> Any:  # noqa: ARG002
        return np.ones(size if size is not None else ())


_UNIT_SPECKLE = _UnitSpeckle(np.random.PCG64(0))


def possible_distances(
    model: SimulationModel, wide: SimulationModel, env: Environment, poses: FloatArray,
    subset: IntArray | None = None, rough_gain: float = 0.3,
) -> FloatArray:
    """(P, K) distances at which a healthy sensor *may* hear an echo on each path (NaN
    padded): every echo of ``wide`` (a widened cone: a wall at a cone's edge is heard or not
    as the pose estimate moves by millimetres) and the diffuse return of every wall without
    a specular echo from its nearest point inside both cones of ``model`` (the simulator's
    rough-wall geometry and amplitude, :func:`sonard.sim.multipath.rough_echoes`, for walls
    as rough as ``rough_gain`` with unit speckle: whether a wall is that rough no map knows,
    but a diffuse return is weak, so only near walls give one). What may be heard is not
    evidence against a sensor (docs/faults.md); ``subset``: only these paths."""
    return PossibleEchoes(model, wide, env, poses, rough_gain).table(subset)


class PossibleEchoes:
    """:func:`possible_distances` on demand: simulated only for the paths asked for (a
    cycle's doubtful readings are a few of its paths) and kept (standing still: the same
    model and poses, the same object)."""

    def __init__(
        self, model: SimulationModel, wide: SimulationModel, env: Environment,
        poses: FloatArray, rough_gain: float, group_of: IntArray | None = None,
        like: PossibleEchoes | None = None,
    ) -> None:
        ring = model.ring
        arr = np.asarray(poses, np.float64)
        self.poses = np.broadcast_to(arr, (ring.count, 3)) if arr.ndim == 1 else arr
        self.model, self.wide, self.env, self.rough_gain = model, wide, env, rough_gain
        self.group_of = group_of
        # ``like``: what may be heard in the same model at the same poses (another rough
        # gain, no crosstalk): its model within reach and its world poses are these
        if like is not None and not (like.model is model and like.wide is wide
                                     and like.env is env and like.poses is self.poses):
            like = None
        self._like = like
        self._reach: tuple[Environment, float, FloatArray, _World] | None = None
        # the paths simulated so far and their possible distances (NaN padded)
        self._have = np.zeros(0, dtype=np.bool_)
        self._kept = np.zeros((0, 1))
        # the members' own first echoes (the crosstalk's sources), simulated once each
        # per sensor its own first echo as a crosstalk source (L_mm, Q_m, whether it has one)
        self._sources: tuple[FloatArray, FloatArray, BoolArray] | None = None
        self._local: tuple[Environment, Environment | None, _World] | None = None

    def _within_reach(self) -> tuple[Environment, float, FloatArray, _World]:
        """The model within the widened cone's reach of the poses, their spread and centre,
        the world poses of the ring's paths (shared with ``like``)."""
        if self._like is not None:
            return self._like._within_reach()
        if self._reach is None:
            centre, spread = _centre_spread(self.poses)
            local = kernels.nearby(self.env, centre, self.wide.reach + spread)
            self._reach = (local, spread, centre, _World.of(self.model.ring, self.poses))
        return self._reach

    def _prepare(self) -> tuple[Environment, Environment | None, _World]:
        if self._local is None:
            ring = self.model.ring
            local, spread, centre, world = self._within_reach()
            # a diffuse return is heard only if lt·lr ≤ range_max²·amplitude (amplitude ≤
            # reflectivity·gain): only walls that near, and what may occlude them, count
            near = None
            if self.rough_gain > 0.0 and local.segment_count:
                refl = max(1.0, float(local.reflectivity.max()))
                body = self.model.reach - ring.range_max - 0.1
                r = ring.range_max * math.sqrt(self.rough_gain * refl) + body + spread
                near = kernels.nearby(local, centre, r)
                near = near if near.segment_count else None
            self._local = (local, near, world)
        return self._local

    def table(self, subset: IntArray | None = None) -> FloatArray:
        """(P, K) every path's possible distances (NaN padded; ``subset``: only these)."""
        ring, arr = self.model.ring, self.poses
        npath = ring.paths.count
        local, near, world = self._prepare()
        if local.segment_count == 0:
            return np.full((npath, 1), np.nan)
        sel = np.arange(npath) if subset is None else np.asarray(subset, np.int64)
        rows = self._rows_compiled(local, near, world, sel)
        if rows is not None:
            out = np.full((npath, rows.shape[1]), np.nan)
            out[sel] = rows
            return out
        hs = ring.paths.half_separation
        # the widened ring may have more paths (cones that overlap only when widened):
        # simulate this ring's (tx, rx) pairs with the wide cone
        spec = simulate_pairs(self.wide.ring, local, arr, ring.paths.tx[sel],
                              ring.paths.rx[sel], radiation=self.wide.radiation)
        d_spec = np.full((npath, spec.length_m.shape[1]), np.nan)
        d_spec[sel] = cross_circle_radius(spec.length_m, hs[sel][:, None])
        extra_p: list[IntArray] = []
        extra_l: list[FloatArray] = []  # path lengths of the extra entries
        if self.group_of is not None:
            # crosstalk in a firing group: a member's own (direct) first echo heard on the
            # path; every sensor's first echo simulated once
            xp, xl = self._crosstalk(local, world, sel)
            extra_p.append(xp)
            extra_l.append(xl)
        if near is not None:
            # the diffuse returns: walls with a specular echo on the path in the configured
            # cone give none there (the simulator's rule)
            geo = simulate_echoes(ring, near, arr, radiation=self.model.radiation, subset=sel)
            w = world
            w = _World(w.tpos[sel], w.rpos[sel], w.th[sel], w.rh[sel], w.direct[sel], w.spos)
            pi, ln = rough_echoes(ring, near, w, geo, self.model.radiation, self.rough_gain,
                                  _UNIT_SPECKLE)
            extra_p.append(sel[pi])
            extra_l.append(ln)
        if not extra_p:
            return np.asarray(d_spec, np.float64)
        # the crosstalk's columns, then the diffuse returns' (a stable sort by path)
        xp, xl = np.concatenate(extra_p), np.concatenate(extra_l)
        return _with_columns(d_spec, xp, cross_circle_radius(xl, hs[xp]))

    def _rows(self, sel: IntArray) -> FloatArray:
        """(len(sel), K) the rows ``sel`` (ascending, distinct) of :meth:`table`."""
        local, near, world = self._prepare()
        if local.segment_count:
            rows = self._rows_compiled(local, near, world, sel, ascending=True)
            if rows is not None:
                return rows
        return np.asarray(self.table(sel)[sel], np.float64)

    def _rows_compiled(self, local: Environment, near: Environment | None, world: _World,
                       sel: IntArray, ascending: bool = False) -> FloatArray | None:
        """The rows ``sel`` of :meth:`table` in one compiled pass
        (:func:`sonard.sim.multipath.possible_rows_compiled`; ``None``: not available;
        ``ascending``: ``sel`` is known to ascend strictly)."""
        if acoustics.compiled_kernel() is None:
            return None
        sources = None if self.group_of is None else self._crosstalk_sources(local, world)
        return possible_rows_compiled(
            self.model.ring, self.wide.ring, local, near, world, sel, self.wide.radiation,
            self.model.radiation, self.rough_gain, self.group_of, sources, ascending,
        )

    def _crosstalk_sources(self, local: Environment, world: _World
                           ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Every sensor's own first echo as a crosstalk source
        (:func:`sonard.sim.multipath.crosstalk_sources`), simulated once, when first needed."""
        if self._sources is None:
            ring = self.model.ring
            every, direct, own = _direct_paths(ring)
            geo = simulate_echoes(ring, local, self.poses, radiation=self.model.radiation,
                                  subset=direct)
            self._sources = crosstalk_sources(ring, local, world, geo, every, own)
        return self._sources

    def _crosstalk(self, local: Environment, world: _World, sel: IntArray
                   ) -> tuple[IntArray, FloatArray]:
        """:func:`sonard.sim.multipath.crosstalk_candidates` of the paths ``sel``; every
        sensor's own first echo (the sources) simulated once, when first needed."""
        assert self.group_of is not None
        sources = self._crosstalk_sources(local, world)
        return crosstalk_heard_by(self.model.ring, world, self.group_of, sel, *sources)

    def at(self, paths: IntArray) -> FloatArray:
        """(len(paths), K) the possible distances of these paths (NaN where none: padding,
        and between a path's entries)."""
        p = np.asarray(paths, np.int64).ravel()
        if self._have.size == 0:
            self._have = np.zeros(self.model.ring.paths.count, dtype=np.bool_)
        todo = ((np.bincount(p, minlength=self._have.size) > 0) & ~self._have).nonzero()[0]
        if todo.size:
            d = self._rows(todo)
            if self._kept.shape[0] == 0:
                self._kept = np.full((self._have.size, max(d.shape[1], 1)), np.nan)
            elif d.shape[1] > self._kept.shape[1]:
                wider = np.full((self._kept.shape[0], d.shape[1]), np.nan)
                wider[:, : self._kept.shape[1]] = self._kept
                self._kept = wider
            self._kept[todo, : d.shape[1]] = d
            self._have[todo] = True
        if self._kept.shape[0] == 0:  # nothing asked yet
            self._kept = np.full((self._have.size, 1), np.nan)
        return np.asarray(self._kept[p], np.float64)


def _with_columns(table: FloatArray, path: IntArray, value: FloatArray) -> FloatArray:
    """``table`` (P, K) with the (path, value) entries appended as further columns."""
    if path.size == 0:
        return np.asarray(table, np.float64)
    order = np.argsort(path, kind="stable")
    path, value = path[order], value[order]
    col = np.arange(path.size) - np.searchsorted(path, path, side="left")
    extra = np.full((table.shape[0], int(col.max()) + 1), np.nan)
    extra[path, col] = value
    return np.asarray(np.concatenate([table, extra], axis=1), np.float64)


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
