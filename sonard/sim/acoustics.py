"""Specular echo geometry of a sensor ring in a polygonal world (dissertation 2.1.3, 3.3, 7.2).

Pure and vectorised over (echo path × feature). Features are planes (segments) and concave
corners; convex edges give diffuse reflections and are ignored (7.2). For every echo path
of ``ring.paths`` the module returns the true acoustic path lengths tx → feature → rx of up
to four echoes, ascending, merged when they arrive within one pulse duration.

- Plane: the specular point Q is where the line tx → mirror(rx) meets the plane (mirror
  construction; for a direct path Q is the perpendicular foot). It must lie on the segment,
  tx and rx on the same side, the outgoing direction tx → Q inside tx's cone and the
  incoming direction rx → Q inside rx's cone (3.3, Figs. 3.7/3.8).
- Corner: retro-reflects along |tx − C| + |C − rx| when the directions C → tx and C → rx lie
  strictly inside the corner's opening (not along one of its walls) and C in both cones.
- Occlusion: each leg (tx → Q, Q → rx) is tested against every sonar-visible segment.
- Range: the maximal detectable path shrinks off-axis with the piston radiation
  characteristic (eq. 2.3) of transmitter and receiver: L_max = 2·range_max·P(αt)·P(αr)·ρ
  (image-source 1/L spreading against a fixed threshold; ρ the wall reflectivity).
  docs/simulation.md derives it.
- Dead time (3.3): a direct echo nearer than ``sensors.range_min_m`` is not measured; cross
  echoes are. range_min governs, not the 1.2 ms of 3.3 (c·1.2 ms/2 = 0.206 m: docs).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq
from scipy.special import j1

from sonard.cycles.model import MAX_ECHOES
from sonard.geometry.pose import Pose2
from sonard.geometry.ring import EchoPaths, SensorRing
from sonard.geometry.sound import cross_circle_radius
from sonard.sim.environment import Environment

try:  # the compiled geometry (sonard/sim/_acousticsc.c, built by setup.py; optional)
    from sonard.sim import _acousticsc
except ImportError:  # pragma: no cover - no compiler at install time: the numpy code runs
    _acousticsc = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def compiled_kernel() -> ModuleType | None:
    """The compiled module (``None``: the numpy code runs), looked up at each call: the
    parity tests switch it off here for every user (sonard.sim.multipath too)."""
    return _acousticsc

PULSE_US = 300.0  # typical transmit pulse duration (3.3)
LEG_EPS_M = 1e-3  # legs stop this short of the reflecting feature in the occlusion test
OPENING_EPS_RAD = 1e-9  # a sensor exactly on a corner's opening boundary (grazing) hears none
_FIRST_ZERO_J1 = 3.8317059702075125


@dataclass(frozen=True, slots=True)
class Radiation:
    """Piston radiation characteristic P(θ) = |2 J1(ka sin θ) / (ka sin θ)| (eq. 2.3)."""

    ka: float

    @staticmethod
    def for_cone(half_cone: float, edge_db: float = -3.0) -> Radiation:
        """ka so that the one-way characteristic is ``edge_db`` at the cone edge."""
        target = 10.0 ** (edge_db / 20.0)
        if not 0.0 < target < 1.0:
            raise ValueError(f"edge_db {edge_db} must be negative")
        x = brentq(lambda v: _piston(np.array([v]))[0] - target, 1e-9, _FIRST_ZERO_J1)
        return Radiation(float(x) / math.sin(min(half_cone, 0.5 * math.pi)))

    def gain(self, off_axis: ArrayLike) -> FloatArray:
        x = self.ka * np.sin(np.minimum(np.abs(np.asarray(off_axis, dtype=np.float64)), np.pi / 2))
        return _piston(x)


def _piston(x: FloatArray) -> FloatArray:
    out = np.ones_like(x)
    nz = np.abs(x) > 1e-12
    out[nz] = np.abs(2.0 * j1(x[nz]) / x[nz])
    return out


@dataclass(frozen=True, slots=True)
class PathEchoes:
    """Echoes of every path (ring.paths order): lengths ascending, NaN padded."""

    length_m: FloatArray  # (P, MAX_ECHOES) total acoustic path tx → feature → rx
    feature: IntArray  # (P, MAX_ECHOES) segment index, S + corner index, or −1
    segment_count: int

    def tof_us(self, speed_of_sound: float) -> FloatArray:
        """Time of flight, tof = L / c (µs)."""
        return self.length_m / speed_of_sound * 1e6

    @property
    def is_corner(self) -> BoolArray:
        return self.feature >= self.segment_count

    @property
    def n_echoes(self) -> IntArray:
        out: IntArray = np.count_nonzero(np.isfinite(self.length_m), axis=1).astype(np.int64)
        return out


@dataclass(frozen=True, slots=True)
class _PathSubset:
    tx: IntArray
    rx: IntArray

    @property
    def count(self) -> int:
        return int(self.tx.shape[0])


def sensor_poses(ring: SensorRing, pose: Pose2 | ArrayLike) -> FloatArray:
    """Robot pose per sensor (N, 3) from one pose or one per sensor."""
    if isinstance(pose, Pose2):
        arr = pose.as_array()
    else:
        arr = np.asarray(pose, dtype=np.float64)
    if arr.shape == (3,):
        return np.broadcast_to(arr, (ring.count, 3)).copy()
    if arr.shape != (ring.count, 3):
        raise ValueError(f"pose must be (3,) or ({ring.count}, 3), got {arr.shape}")
    return arr


def simulate_echoes(
    ring: SensorRing,
    env: Environment,
    pose: Pose2 | ArrayLike,
    *,
    radiation: Radiation | None = None,
    edge_db: float = -3.0,
    pulse_us: float = PULSE_US,
    attenuation: bool = True,
    max_echoes: int = MAX_ECHOES,
    subset: IntArray | None = None,
) -> PathEchoes:
    """Echo path lengths of every path of ``ring`` in ``env``.

    ``pose`` is the robot's world pose, or an (N, 3) array with the robot pose at each
    sensor's firing time; path (tx, rx) uses the pose of its transmitter's firing.
    ``subset``: only these paths (indices into ``ring.paths``), rows in that order — the
    same results as the full call's rows, for a fraction of the cost.
    """
    paths = ring.paths if subset is None else _PathSubset(ring.paths.tx[subset],
                                                          ring.paths.rx[subset])
    return _simulate(ring, env, pose, paths, radiation, edge_db, pulse_us, attenuation,
                     max_echoes)


def simulate_pairs(
    ring: SensorRing,
    env: Environment,
    pose: Pose2 | ArrayLike,
    tx: IntArray,
    rx: IntArray,
    *,
    radiation: Radiation | None = None,
) -> PathEchoes:
    """Echoes of arbitrary (tx, rx) sensor pairs of ``ring`` (rows in that order), with
    the geometry of :func:`simulate_echoes`: e.g. the paths of one sensor at several
    trial headings in one call (the fault assessment's squint search)."""
    return _simulate(ring, env, pose, _PathSubset(np.asarray(tx, np.int64),
                                                  np.asarray(rx, np.int64)),
                     radiation, -3.0, PULSE_US, True, MAX_ECHOES)


def _simulate(
    ring: SensorRing,
    env: Environment,
    pose: Pose2 | ArrayLike,
    paths: EchoPaths | _PathSubset,
    radiation: Radiation | None,
    edge_db: float,
    pulse_us: float,
    attenuation: bool,
    max_echoes: int,
) -> PathEchoes:
    poses = sensor_poses(ring, pose)
    rad = radiation or Radiation.for_cone(0.5 * ring.cone, edge_db)
    if _acousticsc is not None:
        return _simulate_compiled(ring, env, poses, paths, rad, pulse_us, attenuation,
                                  max_echoes)
    pp = poses[paths.tx]  # (P, 3)
    c, s = np.cos(pp[:, 2]), np.sin(pp[:, 2])
    mpos = ring.positions
    head = ring.headings

    def world(k: IntArray) -> FloatArray:
        m = mpos[k]
        return np.stack(
            [pp[:, 0] + c * m[:, 0] - s * m[:, 1], pp[:, 1] + s * m[:, 0] + c * m[:, 1]], axis=1
        )

    tpos = world(paths.tx)
    rpos = world(paths.rx)
    th = head[paths.tx] + pp[:, 2]
    rh = head[paths.rx] + pp[:, 2]
    half = 0.5 * ring.cone
    lmax0 = 2.0 * ring.range_max
    direct = paths.tx == paths.rx

    occ = np.flatnonzero(env.sonar_visible)
    q1, q2 = env.p1[occ], env.p2[occ]

    # ---- planes (P, S) -------------------------------------------------------------
    cand_len: list[FloatArray] = []
    nseg = env.segment_count
    if nseg:
        p1, p2 = env.p1, env.p2
        d = p2 - p1
        seglen = np.hypot(d[:, 0], d[:, 1])
        nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / seglen[:, None]
        off = np.einsum("ij,ij->i", nrm, p1)
        dt = tpos @ nrm.T - off  # signed distances of tx, rx to each line
        dr = rpos @ nrm.T - off
        same = (dt * dr > 0.0) & env.sonar_visible[None, :]
        # the specular path is at least |dt + dr| long and the radiation characteristic at
        # most 1: farther planes cannot echo (an exact pre-test, no result changes)
        same &= np.abs(dt + dr) <= (lmax0 * env.reflectivity)[None, :]
        # the remaining tests on the candidates only (tx and rx on the same side): most
        # (path, segment) combinations fail there, and the angles and the radiation
        # characteristic are the costly part
        pi, si = np.nonzero(same)
        dtc, drc = dt[pi, si], dr[pi, si]
        u = dtc / (dtc + drc)
        ns = nrm[si]
        tp, rp = tpos[pi], rpos[pi]
        mirror = rp - 2.0 * drc[:, None] * ns  # (M, 2)
        q = tp + u[:, None] * (mirror - tp)
        dd = d[si]
        w = ((q[:, 0] - p1[si, 0]) * dd[:, 0] + (q[:, 1] - p1[si, 1]) * dd[:, 1]) / (
            seglen[si] * seglen[si]
        )
        keep = (w >= 0.0) & (w <= 1.0)
        pi, si, q, mirror, tp, rp = pi[keep], si[keep], q[keep], mirror[keep], tp[keep], rp[keep]
        length = np.hypot(mirror[:, 0] - tp[:, 0], mirror[:, 1] - tp[:, 1])
        at = _wrap(np.arctan2(q[:, 1] - tp[:, 1], q[:, 0] - tp[:, 0]) - th[pi])
        ar = _wrap(np.arctan2(q[:, 1] - rp[:, 1], q[:, 0] - rp[:, 0]) - rh[pi])
        keep = (np.abs(at) <= half + 1e-12) & (np.abs(ar) <= half + 1e-12)
        keep &= ~(direct[pi] & (length < 2.0 * ring.range_min))
        pi, si, q, length, at, ar = pi[keep], si[keep], q[keep], length[keep], at[keep], ar[keep]
        lim = lmax0 * env.reflectivity[si]
        if attenuation:
            lim = lim * rad.gain(at) * rad.gain(ar)
        keep = length <= lim
        pi, si, q, length = pi[keep], si[keep], q[keep], length[keep]
        if pi.size:
            excl = occ[None, :] == si[:, None]
            hit = _blocked(tpos[pi], q, q1, q2, excl, end_b=True)
            hit |= _blocked(rpos[pi], q, q1, q2, excl, end_b=True)
            pi, si, length = pi[~hit], si[~hit], length[~hit]
        plane = np.full((paths.count, nseg), np.nan)
        plane[pi, si] = length
        cand_len.append(plane)

    # ---- corners (P, C) --------------------------------------------------------------
    nc = env.corner_count
    if nc:
        cp = env.corners
        vt = cp[None, :, :] - tpos[:, None, :]
        vr = cp[None, :, :] - rpos[:, None, :]
        lt = np.hypot(vt[..., 0], vt[..., 1])
        lr = np.hypot(vr[..., 0], vr[..., 1])
        length = lt + lr
        # the range limit at the radiation maximum first (exact pre-test), then the angles
        # on the candidates only
        ok = length <= lmax0 * env.corner_reflectivity[None, :]
        ok &= ~(direct[:, None] & (length < 2.0 * ring.range_min))
        pi, ci = np.nonzero(ok)
        vtc, vrc, lc = vt[pi, ci], vr[pi, ci], length[pi, ci]
        at = _wrap(np.arctan2(vtc[:, 1], vtc[:, 0]) - th[pi])
        ar = _wrap(np.arctan2(vrc[:, 1], vrc[:, 0]) - rh[pi])
        bis = env.corner_bisector[ci]
        bt = _wrap(np.arctan2(-vtc[:, 1], -vtc[:, 0]) - bis)
        br = _wrap(np.arctan2(-vrc[:, 1], -vrc[:, 0]) - bis)
        ho = env.corner_half_opening[ci]
        keep = (np.abs(at) <= half + 1e-12) & (np.abs(ar) <= half + 1e-12)
        keep &= (np.abs(bt) < ho - OPENING_EPS_RAD) & (np.abs(br) < ho - OPENING_EPS_RAD)
        pi, ci, at, ar, lc = pi[keep], ci[keep], at[keep], ar[keep], lc[keep]
        lim = lmax0 * env.corner_reflectivity[ci]
        if attenuation:
            lim = lim * rad.gain(at) * rad.gain(ar)
        keep = lc <= lim
        pi, ci, lc = pi[keep], ci[keep], lc[keep]
        if pi.size:
            pt = cp[ci]
            excl = (occ[None, :] == env.corner_segments[ci, 0:1]) | (
                occ[None, :] == env.corner_segments[ci, 1:2]
            )
            hit = _blocked(tpos[pi], pt, q1, q2, excl, end_b=True)
            hit |= _blocked(rpos[pi], pt, q1, q2, excl, end_b=True)
            pi, ci, lc = pi[~hit], ci[~hit], lc[~hit]
        corner = np.full((paths.count, nc), np.nan)
        corner[pi, ci] = lc
        cand_len.append(corner)

    npath = paths.count
    if not cand_len:
        return PathEchoes(
            np.full((npath, max_echoes), np.nan), np.full((npath, max_echoes), -1, np.int64), nseg
        )
    allc = np.concatenate(cand_len, axis=1)
    return _merge(allc, pulse_us * 1e-6 * ring.speed_of_sound, max_echoes, nseg)


def _mount_tables(ring: SensorRing) -> tuple[FloatArray, FloatArray]:
    """``ring.positions`` and ``ring.headings`` (built from the mounts on every access),
    kept for the last ring seen (the same object with the same mounts)."""
    hit = _MOUNTS.get(id(ring))
    if hit is not None and hit[0] is ring and hit[1] is ring.mounts:
        return hit[2], hit[3]
    pos = np.ascontiguousarray(ring.positions, dtype=np.float64)
    head = np.ascontiguousarray(ring.headings, dtype=np.float64)
    if len(_MOUNTS) >= 8:
        _MOUNTS.clear()
    _MOUNTS[id(ring)] = (ring, ring.mounts, pos, head)
    return pos, head


_MOUNTS: dict[int, tuple[SensorRing, tuple[object, ...], FloatArray, FloatArray]] = {}


@dataclass(frozen=True, slots=True)
class _EnvTables:
    """Per-environment arrays of the compiled kernel (C-contiguous), the planes' unit normals
    and offsets computed as the numpy code computes them."""

    p1: FloatArray
    d: FloatArray
    seglen: FloatArray
    nrm: FloatArray
    off: FloatArray
    refl: FloatArray
    visible: BoolArray
    occ: IntArray
    q1: FloatArray
    q2: FloatArray
    corners: FloatArray
    bisector: FloatArray
    half_opening: FloatArray
    corner_segments: IntArray
    corner_refl: FloatArray


def _env_tables(env: Environment) -> _EnvTables:
    """The kernel's tables of ``env``, kept for the last few environments used (the same
    object with the same arrays: the simulator's world, an unchanged local model; the least
    recently used one goes first: a model built anew every cycle does not evict the map's)."""
    hit = _ENVS.get(id(env))
    if hit is not None and hit[0] is env and hit[1] is env.p1 and hit[2] is env.p2:
        _ENVS.move_to_end(id(env))
        return hit[3]
    f64, c = np.float64, np.ascontiguousarray
    p1 = c(env.p1, f64)
    d = env.p2 - p1
    seglen = np.hypot(d[:, 0], d[:, 1])
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / seglen[:, None]
    off = np.einsum("ij,ij->i", nrm, p1)
    vis = c(env.sonar_visible, np.bool_)
    occ = np.flatnonzero(vis).astype(np.int64)
    t = _EnvTables(
        p1, c(d, f64), c(seglen, f64), c(nrm, f64), c(off, f64), c(env.reflectivity, f64),
        vis, occ, c(p1[occ], f64), c(env.p2[occ], f64), c(env.corners, f64),
        c(env.corner_bisector, f64), c(env.corner_half_opening, f64),
        c(env.corner_segments, np.int64), c(env.corner_reflectivity, f64),
    )
    _ENVS[id(env)] = (env, env.p1, env.p2, t)
    _ENVS.move_to_end(id(env))
    while len(_ENVS) > ENV_MEMO:
        _ENVS.popitem(last=False)
    return t


ENV_MEMO = 8  # environments whose tables are kept
_ENVS: OrderedDict[int, tuple[Environment, FloatArray, FloatArray, _EnvTables]] = OrderedDict()


def _simulate_compiled(
    ring: SensorRing,
    env: Environment,
    poses: FloatArray,
    paths: EchoPaths | _PathSubset,
    rad: Radiation,
    pulse_us: float,
    attenuation: bool,
    max_echoes: int,
) -> PathEchoes:
    """The numpy code of :func:`_simulate` in the compiled kernel (``_acousticsc.c``): the
    same operations in the same order, every (path, feature) in one pass, bit-identical
    echoes. The signed distances to the planes stay numpy's (a matrix product: BLAS's
    rounding)."""
    npath, nseg, nc = paths.count, env.segment_count, env.corner_count
    f64, c = np.float64, np.ascontiguousarray
    pos, head = _mount_tables(ring)
    tx, rx = c(paths.tx, np.int64), c(paths.rx, np.int64)
    tpos, rpos = np.empty((npath, 2)), np.empty((npath, 2))
    th, rh = np.empty(npath), np.empty(npath)
    direct = np.empty(npath, dtype=np.bool_)
    _acousticsc.world(npath, poses.shape[0], pos.shape[0], c(poses, f64), pos, head, tx, rx,
                      tpos, rpos, th, rh, direct)
    t = _env_tables(env)
    dt = tpos @ t.nrm.T - t.off
    dr = rpos @ t.nrm.T - t.off
    length = np.empty((npath, max_echoes))
    feature = np.empty((npath, max_echoes), dtype=np.int64)
    _acousticsc.simulate(
        npath, nseg, nc, t.occ.shape[0], tpos, rpos, th, rh, direct, t.p1, t.d, t.seglen,
        t.nrm, c(dt, f64), c(dr, f64), t.refl, t.visible, t.corners, t.bisector,
        t.half_opening, t.corner_segments, t.corner_refl, t.occ, t.q1, t.q2, length, feature,
        0.5 * ring.cone, 2.0 * ring.range_max, ring.range_min, attenuation, rad.ka,
        pulse_us * 1e-6 * ring.speed_of_sound, max_echoes,
    )
    return PathEchoes(length, feature, nseg)


def _merge(cand: FloatArray, merge_m: float, k: int, nseg: int) -> PathEchoes:
    """Ascending echoes; one arriving within a pulse length of the previous one merges."""
    npath = cand.shape[0]
    order = np.argsort(cand, axis=1, kind="stable")  # NaN last
    ls = np.take_along_axis(cand, order, axis=1)
    fin = np.isfinite(ls)
    keep = fin.copy()
    if ls.shape[1] > 1:
        with np.errstate(invalid="ignore"):
            keep[:, 1:] &= (ls[:, 1:] - ls[:, :-1]) > merge_m
    rank = np.cumsum(keep, axis=1) - 1
    sel = keep & (rank < k)
    pi, ci = np.nonzero(sel)
    out = np.full((npath, k), np.nan)
    feat = np.full((npath, k), -1, dtype=np.int64)
    out[pi, rank[pi, ci]] = ls[pi, ci]
    feat[pi, rank[pi, ci]] = order[pi, ci]
    return PathEchoes(out, feat, nseg)


def _blocked(
    a: FloatArray, b: FloatArray, q1: FloatArray, q2: FloatArray, excl: BoolArray, end_b: bool
) -> BoolArray:
    """Whether leg a → b (M legs) crosses any of the segments q1 → q2 (not excluded ones)."""
    if q1.shape[0] == 0:
        return np.zeros(a.shape[0], dtype=np.bool_)
    r = b - a
    if end_b:
        ln = np.hypot(r[:, 0], r[:, 1])
        scale = np.where(ln > LEG_EPS_M, (ln - LEG_EPS_M) / np.maximum(ln, 1e-300), 0.0)
        r = r * scale[:, None]
    sv = q2 - q1
    den = r[:, None, 0] * sv[None, :, 1] - r[:, None, 1] * sv[None, :, 0]
    wx = q1[None, :, 0] - a[:, None, 0]
    wy = q1[None, :, 1] - a[:, None, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (wx * sv[None, :, 1] - wy * sv[None, :, 0]) / den
        uu = (wx * r[:, None, 1] - wy * r[:, None, 0]) / den
    hit = (np.abs(den) > 1e-15) & (t > 0.0) & (t < 1.0) & (uu >= 0.0) & (uu <= 1.0) & ~excl
    return np.asarray(hit.any(axis=1), dtype=np.bool_)


def shortest_distances(
    ring: SensorRing, echoes: PathEchoes, fill: float | None = None
) -> FloatArray:
    """Shortest detectable distance per path (7.2): c·t/2 direct, eq. 4.94 cross.

    Paths with no echo get ``fill`` (the dissertation draws them at d_max; default NaN).
    """
    d = first_echo_distances(echoes, ring.paths.half_separation)
    if fill is not None:
        d = np.where(np.isfinite(d), d, fill)
    return np.asarray(d, dtype=np.float64)


def first_echo_distances(echoes: PathEchoes, half_separation: FloatArray) -> FloatArray:
    """(P,) the distance of each path's first echo, eq. 4.94 with the path's half sensor
    separation (:func:`sonard.geometry.sound.cross_circle_radius`; NaN: none); in the
    compiled kernel when it is built (the same operations, sqrt correctly rounded in both)."""
    length = echoes.length_m
    hs = np.ascontiguousarray(half_separation, dtype=np.float64)
    if _acousticsc is None or length.ndim != 2 or length.shape[1] == 0 \
            or hs.shape != (length.shape[0],):
        return np.asarray(cross_circle_radius(length[:, 0], half_separation), np.float64)
    out = np.empty(length.shape[0])
    _acousticsc.first_radius(length.shape[0], length.shape[1], 0,
                             np.ascontiguousarray(length, np.float64), hs, out)
    return out


def _wrap(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def simulated_distances(
    ring: SensorRing,
    env: Environment,
    pose: Pose2 | ArrayLike,
    *,
    edge_db: float = -3.0,
    fill: float | None = None,
    attenuation: bool = True,
) -> FloatArray:
    """The simulation model of 7.2: shortest detectable distance of every path at ``pose``."""
    echoes = simulate_echoes(ring, env, pose, edge_db=edge_db, attenuation=attenuation)
    return shortest_distances(ring, echoes, fill)
