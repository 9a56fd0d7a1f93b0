"""Echoes beyond the first-order specular model: what real rings hear besides it (issue 14).

The harsh level of the benches (``sonard.sim.noise.HARSH``, docs/simulation.md section 2)
adds these to the echo geometry of :mod:`sonard.sim.acoustics` (which stays the first-order
model of 7.2 and is not changed); each one is off when its ``[sim]`` key is 0, the default:

- **Two-bounce ghosts** (``ghost_gain``): the specular second order tx → wall A → wall B → rx
  by the image method (mirror tx in A, then the image in B: the path length is
  |tx_AB − rx|; the reflection points Q1 on A and Q2 on B are where rx → tx_AB crosses B and
  Q2 → tx_A crosses A), both points on their segments, tx → Q1 in tx's cone, rx → Q2 in rx's
  cone, no leg occluded, and the amplitude limit of the first order with both
  reflectivities: L ≤ 2·range_max·ρA·ρB·P(αt)·P(αr)·ghost_gain (eq. 2.3, image-source 1/L
  spreading). Two walls forming a concave corner are left out: their double reflection is
  the corner's retro-reflection, which the first-order model already has.
- **Rough-surface returns at high incidence** (``rough_gain``): where a wall gives no specular
  echo on a path because its specular point lies outside a cone (or off the segment), a rough
  wall still scatters back diffusely from the nearest point it has inside both cones (the
  minimum of |tx − P| + |P − rx| over the cones' footprint on the segment: the specular point
  clamped to it). Heard when |tx − P|·|P − rx| ≤ range_max²·ρ·rough_gain·P(αt)·P(αr)·
  sqrt(cos βt · cos βr)·a (a point scatterer's 1/(lt·lr) spreading, Lambert's cosine of the
  incidences βt, βr at P, a Rayleigh speckle amplitude of mean 1 drawn per path and wall;
  with rough_gain = 1 a point at normal incidence on the axis is heard up to range_max, like
  the specular echo). Not occluded.
- **Crosstalk in a firing group** (``crosstalk_prob``): sensors of one group fire together
  (3.2); with this probability per path and cycle the receiver also hears a random other
  member m of the transmitter's group by way of m's own first echo: the path length
  L_mm/2 + |Q_m − rx| (Q_m the reflecting point of m's direct echo: the foot of the
  perpendicular on its wall, or its corner), within the measuring window. It arrives as an
  additional echo, or as an early one when it is shorter than the path's own.

Pure and vectorised over (path × wall pair) and (path × wall); the random draws come from the
caller's generator, a fixed number per cycle. The rough-surface returns run in the compiled
kernel (``_acousticsc.rough``: the numpy code's operations in its order, bit-identical; the
numpy code is the reference and the fallback). The fault model asks what *may* be heard:
:func:`crosstalk_candidates` is the crosstalk of every group member on the paths it is asked
for (the same geometry, no draws); :func:`possible_rows_compiled` is the fault model's whole
"may be heard" table (a widened cone's echoes, the crosstalk, the rough returns) in one
compiled pass over the same code (``_acousticsc.possible``, the per-path simulation of
``_acousticsc.simulate`` and the loop of ``_acousticsc.rough``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonard.cycles.model import MAX_ECHOES
from sonard.geometry.ring import SensorRing
from sonard.sim import acoustics
from sonard.sim.acoustics import (
    PathEchoes,
    Radiation,
    _blocked,
    _merge,
    _mount_tables,
    _wrap,
)
from sonard.sim.environment import Environment

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_EDGE = 0.5 * math.pi - 1e-9  # bearings along the wall line (tan → ±∞) are clipped here


@dataclass(frozen=True, slots=True)
class Multipath:
    """The three effects' parameters ([sim] keys of the same names); all 0 = off."""

    ghost_gain: float = 0.0
    rough_gain: float = 0.0
    crosstalk_prob: float = 0.0

    @property
    def active(self) -> bool:
        return self.ghost_gain > 0.0 or self.rough_gain > 0.0 or self.crosstalk_prob > 0.0

    def apply(
        self,
        ring: SensorRing,
        env: Environment,
        poses: FloatArray,
        geo: PathEchoes,
        group_of: IntArray,
        radiation: Radiation,
        pulse_us: float,
        rng: np.random.Generator,
    ) -> FloatArray:
        """(P, MAX_ECHOES) path lengths: ``geo``'s with the extra echoes, merged as 3.3."""
        w = _World.of(ring, poses)
        rows: list[IntArray] = []
        lengths: list[FloatArray] = []
        if self.ghost_gain > 0.0:
            r, ln = ghost_echoes(ring, env, w, radiation, self.ghost_gain)
            rows.append(r)
            lengths.append(ln)
        if self.rough_gain > 0.0:
            r, ln = rough_echoes(ring, env, w, geo, radiation, self.rough_gain, rng)
            rows.append(r)
            lengths.append(ln)
        if self.crosstalk_prob > 0.0:
            r, ln = crosstalk_echoes(ring, env, w, geo, group_of, self.crosstalk_prob, rng)
            rows.append(r)
            lengths.append(ln)
        npath, k = geo.length_m.shape
        extra = _dense(npath, np.concatenate(rows) if rows else np.zeros(0, np.int64),
                       np.concatenate(lengths) if lengths else np.zeros(0))
        merged = _merge(np.concatenate([geo.length_m, extra], axis=1),
                        pulse_us * 1e-6 * ring.speed_of_sound, k, geo.segment_count)
        return merged.length_m


@dataclass(frozen=True, slots=True)
class _World:
    """Per path: transmitter and receiver positions and headings in the world (the pose of
    the transmitter's firing, as in acoustics); per sensor the same for its own firing."""

    tpos: FloatArray
    rpos: FloatArray
    th: FloatArray
    rh: FloatArray
    direct: BoolArray
    spos: FloatArray  # (N, 2) every sensor at its own firing pose

    @staticmethod
    def of(ring: SensorRing, poses: FloatArray) -> _World:
        """The world of ``ring``'s paths at the firing ``poses`` (N, 3); in the compiled
        kernel (acoustics' own: the same arithmetic) when it is built."""
        tx, rx = ring.paths.tx, ring.paths.rx
        mpos, head = _mount_tables(ring)
        kernel = acoustics.compiled_kernel()
        if kernel is not None:
            arr = np.ascontiguousarray(poses, np.float64)
            out = []
            for t, r in ((tx, rx), (_sensor_indices(ring.count), _sensor_indices(ring.count))):
                npath = t.shape[0]
                tpos, rpos = np.empty((npath, 2)), np.empty((npath, 2))
                th, rh = np.empty(npath), np.empty(npath)
                direct = np.empty(npath, dtype=np.bool_)
                kernel.world(npath, arr.shape[0], mpos.shape[0], arr, mpos, head,
                             np.ascontiguousarray(t, np.int64),
                             np.ascontiguousarray(r, np.int64), tpos, rpos, th, rh, direct)
                out.append((tpos, rpos, th, rh, direct))
            (tpos, rpos, th, rh, direct), spos = out[0], out[1][0]
            return _World(tpos, rpos, th, rh, direct, spos)
        pp = poses[tx]
        c, s = np.cos(pp[:, 2]), np.sin(pp[:, 2])

        def world(m: FloatArray, x: FloatArray, cc: FloatArray, ss: FloatArray) -> FloatArray:
            return np.stack([x[:, 0] + cc * m[:, 0] - ss * m[:, 1],
                             x[:, 1] + ss * m[:, 0] + cc * m[:, 1]], axis=1)

        spos = world(mpos, poses, np.cos(poses[:, 2]), np.sin(poses[:, 2]))
        return _World(world(mpos[tx], pp, c, s), world(mpos[rx], pp, c, s),
                      head[tx] + pp[:, 2], head[rx] + pp[:, 2], tx == rx, spos)


@dataclass(frozen=True, slots=True)
class _Walls:
    """The sonar-visible segments (local index k ↔ environment index ``idx[k]``)."""

    idx: IntArray
    p1: FloatArray
    p2: FloatArray
    d: FloatArray
    length: FloatArray
    nrm: FloatArray
    off: FloatArray
    refl: FloatArray

    @staticmethod
    def of(env: Environment) -> _Walls:
        """The walls of ``env``, kept for the last environments seen (the same object with
        the same arrays: the fault model's unchanged local part)."""
        for e, p1, p2, walls in _WALLS:
            if e is env and p1 is env.p1 and p2 is env.p2:
                return walls
        walls = _Walls._build(env)
        _WALLS.insert(0, (env, env.p1, env.p2, walls))
        del _WALLS[4:]
        return walls

    @staticmethod
    def _build(env: Environment) -> _Walls:
        idx = np.flatnonzero(env.sonar_visible).astype(np.int64)
        p1, p2 = env.p1[idx], env.p2[idx]
        d = p2 - p1
        ln = np.hypot(d[:, 0], d[:, 1])
        nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(ln, 1e-300)[:, None]
        return _Walls(idx, p1, p2, d, ln, nrm, np.einsum("ij,ij->i", nrm, p1),
                      env.reflectivity[idx])


_WALLS: list[tuple[Environment, FloatArray, FloatArray, _Walls]] = []


def _sensor_indices(n: int) -> IntArray:
    """0 … n−1 (kept: the sensors of a ring)."""
    a = _ARANGES.get(n)
    if a is None:
        a = np.arange(n, dtype=np.int64)
        a.flags.writeable = False
        _ARANGES[n] = a
    return a


_ARANGES: dict[int, IntArray] = {}


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1], dtype=np.float64)


def _bearing(v: FloatArray) -> FloatArray:
    return np.asarray(np.arctan2(v[:, 1], v[:, 0]), dtype=np.float64)


def _dense(npath: int, rows: IntArray, lengths: FloatArray) -> FloatArray:
    """(P, K) NaN-padded array of the (row, length) pairs, K the most any row has."""
    if rows.size == 0:
        return np.full((npath, 0), np.nan)
    order = np.lexsort((lengths, rows))
    rows, lengths = rows[order], lengths[order]
    first = np.searchsorted(rows, rows, side="left")
    rank = np.arange(rows.size) - first
    out = np.full((npath, int(rank.max()) + 1), np.nan)
    out[rows, rank] = lengths
    return out


def ghost_echoes(
    ring: SensorRing, env: Environment, w: _World, rad: Radiation, gain: float
) -> tuple[IntArray, FloatArray]:
    """(path, length) of every audible two-bounce echo tx → A → B → rx (module doc)."""
    walls = _Walls.of(env)
    ns = walls.idx.size
    empty = (np.zeros(0, np.int64), np.zeros(0))
    if ns < 2:
        return empty
    local = np.full(env.segment_count, -1, dtype=np.int64)
    local[walls.idx] = np.arange(ns)
    pair_ok = ~np.eye(ns, dtype=np.bool_)
    for a, b in env.corner_segments:
        la, lb = local[a], local[b]
        if la >= 0 and lb >= 0:
            pair_ok[la, lb] = pair_ok[lb, la] = False
    lmax = 2.0 * ring.range_max * gain
    half = 0.5 * ring.cone
    # exact pre-tests per (path, wall): A must have a point inside tx's cone within lmax of
    # it, B one inside rx's cone (Q1 and Q2 are such points); then the pairs of both
    fa = _reachable(w.tpos, w.th, half, walls, lmax)
    fb = _reachable(w.rpos, w.rh, half, walls, lmax)
    pi, ai, bi = np.nonzero(fa[:, :, None] & fb[:, None, :] & pair_ok[None, :, :])
    # images: tx in A, then in B; the path length is |tx_AB − rx| (exact pre-test on range)
    tp, rp = w.tpos[pi], w.rpos[pi]
    na, nb = walls.nrm[ai], walls.nrm[bi]
    da_t = _dot(tp, na) - walls.off[ai]
    tx_a = tp - 2.0 * da_t[:, None] * na
    db_ta = _dot(tx_a, nb) - walls.off[bi]
    tx_ab = tx_a - 2.0 * db_ta[:, None] * nb
    length = np.hypot(tx_ab[:, 0] - rp[:, 0], tx_ab[:, 1] - rp[:, 1])
    lim = lmax * walls.refl[ai] * walls.refl[bi]
    db_r = _dot(rp, nb) - walls.off[bi]
    keep = (length <= lim) & (db_r * db_ta > 0.0) & (np.abs(da_t) > 0.0)
    keep &= ~(w.direct[pi] & (length < 2.0 * ring.range_min))
    sel = np.flatnonzero(keep)
    pi, ai, bi, tp, rp, tx_a, tx_ab = pi[sel], ai[sel], bi[sel], tp[sel], rp[sel], tx_a[sel], \
        tx_ab[sel]
    da_t, db_ta, db_r, length, lim = da_t[sel], db_ta[sel], db_r[sel], length[sel], lim[sel]
    # Q2 on B: rx → tx_AB crosses B's line (rx and tx_AB on opposite sides: db_r·db_ta > 0)
    u = db_r / (db_r + db_ta)
    q2 = rp + u[:, None] * (tx_ab - rp)
    wq2 = _dot(q2 - walls.p1[bi], walls.d[bi]) / (walls.length[bi] ** 2)
    # Q1 on A: Q2 → tx_A crosses A's line (Q2 on tx's side of A)
    da_q2 = _dot(q2, walls.nrm[ai]) - walls.off[ai]
    front = da_q2 * da_t > 0.0
    v = np.where(front, da_q2, 0.0) / np.where(front, da_q2 + da_t, 1.0)
    q1 = q2 + v[:, None] * (tx_a - q2)
    wq1 = _dot(q1 - walls.p1[ai], walls.d[ai]) / (walls.length[ai] ** 2)
    keep = (wq2 >= 0.0) & (wq2 <= 1.0) & (wq1 >= 0.0) & (wq1 <= 1.0) & front
    at = _wrap(_bearing(q1 - tp) - w.th[pi])
    ar = _wrap(_bearing(q2 - rp) - w.rh[pi])
    keep &= (np.abs(at) <= half) & (np.abs(ar) <= half)
    keep &= length <= lim * rad.gain(at) * rad.gain(ar)
    sel = np.flatnonzero(keep)
    if sel.size == 0:
        return empty
    pi, ai, bi, tp, rp, q1, q2 = pi[sel], ai[sel], bi[sel], tp[sel], rp[sel], q1[sel], q2[sel]
    length = length[sel]
    cols = np.arange(ns)[None, :]
    ex_a, ex_b = cols == ai[:, None], cols == bi[:, None]
    hit = _blocked(tp, q1, walls.p1, walls.p2, ex_a, end_b=True)
    hit |= _blocked(q1, q2, walls.p1, walls.p2, ex_a | ex_b, end_b=True)
    hit |= _blocked(rp, q2, walls.p1, walls.p2, ex_b, end_b=True)
    return pi[~hit], length[~hit]


def _reachable(
    x: FloatArray, h: FloatArray, half: float, walls: _Walls, lmax: float
) -> BoolArray:
    """(P, S): whether wall s has a point within ±half of bearing h[p] from x[p], nearer
    than lmax (the cone's footprint on the segment is not empty)."""
    npath, ns = x.shape[0], walls.idx.size
    pi, si = np.divmod(np.arange(npath * ns, dtype=np.int64), ns)
    e = walls.d[si] / walls.length[si][:, None]
    lo, hi = _cone_interval(x[pi], h[pi], half, walls.p1[si], e, walls.nrm[si], walls.off[si])
    delta = np.abs(_dot(x[pi], walls.nrm[si]) - walls.off[si])
    ok = (np.maximum(lo, 0.0) <= np.minimum(hi, walls.length[si])) & (delta <= lmax)
    return np.asarray(ok.reshape(npath, ns), dtype=np.bool_)


def _cone_interval(
    x: FloatArray, h: FloatArray, half: float, p1: FloatArray, e: FloatArray, nrm: FloatArray,
    off: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """[lo, hi] along each wall line (metres from p1 along the unit direction e) of the
    points whose bearing from x lies within ±half of h (empty: lo > hi). The bearing from x
    runs monotonically along the line, through the perpendicular's at its foot."""
    delta = _dot(x, nrm) - off
    dist = np.abs(delta)
    toward = -np.sign(delta)[:, None] * nrm  # unit vector from x to its foot on the line
    t_foot = _dot(x - delta[:, None] * nrm - p1, e)
    side = np.sign(toward[:, 0] * e[:, 1] - toward[:, 1] * e[:, 0])  # bearing grows with t?
    c0 = _wrap(h - _bearing(toward))
    lo = np.maximum(c0 - half, -_EDGE)
    hi = np.minimum(c0 + half, _EDGE)
    t1 = t_foot + side * dist * np.tan(lo)
    t2 = t_foot + side * dist * np.tan(hi)
    out_lo, out_hi = np.minimum(t1, t2), np.maximum(t1, t2)
    empty = lo >= hi
    out_lo[empty], out_hi[empty] = np.inf, -np.inf
    return out_lo, out_hi


def rough_echoes(
    ring: SensorRing, env: Environment, w: _World, geo: PathEchoes, rad: Radiation,
    gain: float, rng: np.random.Generator,
) -> tuple[IntArray, FloatArray]:
    """(path, length) of the diffuse returns of walls without a specular echo (module doc).
    Draws one speckle amplitude per (path, sonar-visible wall)."""
    walls = _Walls.of(env)
    ns, npath = walls.idx.size, w.tpos.shape[0]
    speckle = rng.rayleigh(math.sqrt(2.0 / math.pi), (npath, ns))
    empty = (np.zeros(0, np.int64), np.zeros(0))
    if ns == 0:
        return empty
    spec = np.zeros((npath, env.segment_count), dtype=np.bool_)
    fr, fc = np.nonzero((geo.feature >= 0) & (geo.feature < geo.segment_count))
    spec[fr, geo.feature[fr, fc]] = True
    if acoustics.compiled_kernel() is not None:
        return _rough_compiled(ring, w, walls, spec[:, walls.idx], speckle, rad, gain)
    pi, si = np.nonzero(~spec[:, walls.idx])
    tp, rp = w.tpos[pi], w.rpos[pi]
    nrm, off = walls.nrm[si], walls.off[si]
    dt, dr = _dot(tp, nrm) - off, _dot(rp, nrm) - off
    keep = dt * dr > 0.0
    # exact pre-test: lt·lr ≥ |dt|·|dr| and the radiation and cosine factors are at most 1
    keep &= np.abs(dt * dr) <= ring.range_max**2 * walls.refl[si] * gain * speckle[pi, si]
    sel = np.flatnonzero(keep)
    pi, si, tp, rp, nrm, off, dt, dr = pi[sel], si[sel], tp[sel], rp[sel], nrm[sel], off[sel], \
        dt[sel], dr[sel]
    p1 = walls.p1[si]
    e = walls.d[si] / walls.length[si][:, None]
    mirror = rp - 2.0 * dr[:, None] * nrm
    q = tp + (dt / (dt + dr))[:, None] * (mirror - tp)
    t_star = _dot(q - p1, e)
    half = 0.5 * ring.cone
    lo_t, hi_t = _cone_interval(tp, w.th[pi], half, p1, e, nrm, off)
    lo_r, hi_r = _cone_interval(rp, w.rh[pi], half, p1, e, nrm, off)
    lo = np.maximum(np.maximum(lo_t, lo_r), 0.0)
    hi = np.minimum(np.minimum(hi_t, hi_r), walls.length[si])
    feasible = lo <= hi
    t_c = np.where(feasible, np.clip(t_star, np.minimum(lo, hi), hi), 0.0)
    keep = feasible & (np.abs(t_c - t_star) > 1e-6)  # beyond the specular condition only
    pt = p1 + t_c[:, None] * e
    vt, vr = pt - tp, pt - rp
    lt, lr = np.hypot(vt[:, 0], vt[:, 1]), np.hypot(vr[:, 0], vr[:, 1])
    length = lt + lr
    keep &= ~(w.direct[pi] & (length < 2.0 * ring.range_min))
    at = _wrap(_bearing(vt) - w.th[pi])
    ar = _wrap(_bearing(vr) - w.rh[pi])
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_in = np.sqrt(np.abs(dt) / lt * np.abs(dr) / lr)
    amp = (walls.refl[si] * gain * rad.gain(at) * rad.gain(ar) * cos_in * speckle[pi, si])
    keep &= lt * lr <= ring.range_max**2 * amp
    sel = np.flatnonzero(keep)
    if sel.size == 0:
        return empty
    pi, si, tp, rp, pt, length = pi[sel], si[sel], tp[sel], rp[sel], pt[sel], length[sel]
    ex = np.arange(ns)[None, :] == si[:, None]
    hit = _blocked(tp, pt, walls.p1, walls.p2, ex, end_b=True)
    hit |= _blocked(rp, pt, walls.p1, walls.p2, ex, end_b=True)
    return pi[~hit], length[~hit]


def _rough_compiled(
    ring: SensorRing, w: _World, walls: _Walls, spec: BoolArray, speckle: FloatArray,
    rad: Radiation, gain: float,
) -> tuple[IntArray, FloatArray]:
    """:func:`rough_echoes` after its draws in the compiled kernel (``_acousticsc.c``): the
    same operations in the same order, bit-identical returns."""
    npath, ns = w.tpos.shape[0], walls.idx.size
    c, f64 = np.ascontiguousarray, np.float64
    rows = np.empty(npath * ns, dtype=np.int64)
    length = np.empty(npath * ns)
    kernel = acoustics.compiled_kernel()
    assert kernel is not None
    m = kernel.rough(
        npath, ns, c(w.tpos, f64), c(w.rpos, f64), c(w.th, f64), c(w.rh, f64),
        c(w.direct, np.bool_), c(spec, np.bool_), c(speckle, f64), c(walls.p1, f64),
        c(walls.p2, f64), c(walls.d, f64), c(walls.length, f64), c(walls.nrm, f64),
        c(walls.off, f64), c(walls.refl, f64), rows, length, ring.range_max**2, float(gain),
        0.5 * ring.cone, ring.range_min, rad.ka, _EDGE,
    )
    return rows[:m], length[:m]


def crosstalk_echoes(
    ring: SensorRing, env: Environment, w: _World, geo: PathEchoes, group_of: IntArray,
    prob: float, rng: np.random.Generator,
) -> tuple[IntArray, FloatArray]:
    """(path, length) of the group neighbours' echoes heard on the paths (module doc).
    Draws two uniforms per path."""
    paths = ring.paths
    npath = paths.count
    hit = rng.random(npath) < prob
    pick = rng.random(npath)
    table, count = _group_table(ring.count, group_of)
    tx = paths.tx
    rows = np.flatnonzero(hit & (count[tx] > 0))
    if rows.size == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    slot = np.minimum((pick[rows] * count[tx[rows]]).astype(np.int64), count[tx[rows]] - 1)
    m = table[tx[rows], slot]
    l_mm, q, ok = crosstalk_sources(ring, env, w, geo, m)
    return crosstalk_heard(ring, w, rows[ok], l_mm[ok], q[ok])


def crosstalk_candidates(
    ring: SensorRing, env: Environment, w: _World, geo: PathEchoes, group_of: IntArray,
    rows: IntArray,
) -> tuple[IntArray, FloatArray]:
    """(path, length) of every group neighbour's echo that may be heard on the paths
    ``rows`` (indices into ``ring.paths``): :func:`crosstalk_echoes` with every path hit by
    every member of its transmitter's group in turn (member-major, the members ascending).
    ``geo`` needs only the direct paths of those members."""
    r, m = crosstalk_pairs(ring, group_of, rows)
    l_mm, q, ok = crosstalk_sources(ring, env, w, geo, m)
    return crosstalk_heard(ring, w, r[ok], l_mm[ok], q[ok])


def crosstalk_pairs(
    ring: SensorRing, group_of: IntArray, rows: IntArray
) -> tuple[IntArray, IntArray]:
    """(path, member) of every group member ≠ tx that may be heard on the paths ``rows``,
    member-major (the members ascending), paths in the order given."""
    table, _ = _group_table(ring.count, group_of)
    rows = np.asarray(rows, dtype=np.int64)
    members = table[ring.paths.tx[rows]].T.ravel()  # (G·R,) −1: none
    r = np.tile(rows, table.shape[1])
    ok = members >= 0
    return r[ok], members[ok]


def crosstalk_sources(
    ring: SensorRing, env: Environment, w: _World, geo: PathEchoes, m: IntArray,
    own: IntArray | None = None,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Per sensor of ``m``: the length L_mm of its own first echo, that echo's reflecting
    point Q_m (the foot of the perpendicular from the sensor at its firing on the wall, or
    the corner) and whether it has one (``geo``: the echoes of its direct path, row
    ``own`` of ``geo``, default the direct path's index; −1: none)."""
    if own is None:
        own = ring.paths.lookup(m, m)
    ok = own >= 0
    l_mm = np.full(m.shape[0], np.nan)
    f = np.full(m.shape[0], -1, dtype=np.int64)
    l_mm[ok] = geo.length_m[own[ok], 0]
    f[ok] = geo.feature[own[ok], 0]
    src = w.spos[m]
    kernel = acoustics.compiled_kernel()
    if kernel is not None:
        c, f64 = np.ascontiguousarray, np.float64
        q = np.empty((m.shape[0], 2))
        ok = np.empty(m.shape[0], dtype=np.bool_)
        kernel.xt_sources(m.shape[0], geo.segment_count, env.corner_count, l_mm, f,
                          c(src, f64), c(env.p1, f64), c(env.p2, f64), c(env.corners, f64),
                          q, ok)
        return l_mm, q, ok
    ok &= np.isfinite(l_mm) & (f >= 0)
    q = np.full((m.shape[0], 2), np.nan)
    seg = ok & (f < geo.segment_count)
    if np.any(seg):
        s = f[seg]
        d = env.p2[s] - env.p1[s]
        nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.hypot(d[:, 0], d[:, 1])[:, None]
        delta = _dot(src[seg] - env.p1[s], nrm)
        q[seg] = src[seg] - delta[:, None] * nrm
    corner = ok & ~seg
    if np.any(corner):
        q[corner] = env.corners[f[corner] - geo.segment_count]
    return l_mm, q, ok


def crosstalk_heard(
    ring: SensorRing, w: _World, rows: IntArray, l_mm: FloatArray, q: FloatArray
) -> tuple[IntArray, FloatArray]:
    """(path, length) of a member's echo (L_mm, Q_m) heard on path ``rows``:
    L_mm/2 + |Q_m − rx|, within the measuring window (module doc)."""
    rpos = w.rpos[rows]
    length = 0.5 * l_mm + np.hypot(q[:, 0] - rpos[:, 0], q[:, 1] - rpos[:, 1])
    ok = length <= 2.0 * ring.range_max
    return rows[ok], length[ok]


def crosstalk_heard_by(
    ring: SensorRing, w: _World, group_of: IntArray, rows: IntArray, l_src: FloatArray,
    q_src: FloatArray, ok_src: BoolArray,
) -> tuple[IntArray, FloatArray]:
    """:func:`crosstalk_pairs` then :func:`crosstalk_heard` with every sensor's source given
    (N,) (:func:`crosstalk_sources` of all of them; ``ok_src`` false: none or not needed):
    the same entries in the same order, in the compiled kernel when it is built."""
    rows = np.asarray(rows, dtype=np.int64)
    kernel = acoustics.compiled_kernel()
    if kernel is None:
        r, m = crosstalk_pairs(ring, group_of, rows)
        keep = ok_src[m]
        r, m = r[keep], m[keep]
        return crosstalk_heard(ring, w, r, l_src[m], q_src[m])
    table, _ = _group_table(ring.count, group_of)
    c, f64 = np.ascontiguousarray, np.float64
    g = table.shape[1]
    out_r = np.empty(rows.size * g, dtype=np.int64)
    out_l = np.empty(rows.size * g)
    k = kernel.xt_heard(rows.size, ring.count, g, ring.paths.count, c(rows), c(table),
                        c(ring.paths.tx, np.int64), c(w.rpos, f64), c(l_src, f64),
                        c(q_src, f64), c(ok_src, np.bool_), out_r, out_l,
                        2.0 * ring.range_max)
    return out_r[:k], out_l[:k]


def _group_table(n: int, group_of: IntArray) -> tuple[IntArray, IntArray]:
    """(N, G) the other members of each sensor's firing group, ascending (−1 padded), and
    their number (kept for the last grouping seen: a ring's is fixed)."""
    group_of = np.asarray(group_of, dtype=np.int64)
    key = (n, group_of.tobytes())
    if _GROUPS and _GROUPS[0][0] == key:
        return _GROUPS[0][1], _GROUPS[0][2]
    others = [np.flatnonzero((group_of == group_of[k]) & (np.arange(n) != k)) for k in range(n)]
    count = np.array([o.size for o in others], dtype=np.int64)
    table = np.full((n, max(int(count.max(initial=0)), 1)), -1, dtype=np.int64)
    for k, o in enumerate(others):
        table[k, : o.size] = o
    table.flags.writeable = False
    count.flags.writeable = False
    _GROUPS[:] = [(key, table, count)]
    return table, count


_GROUPS: list[tuple[tuple[int, bytes], IntArray, IntArray]] = []


def possible_rows_compiled(
    ring: SensorRing, wide: SensorRing, local: Environment, near: Environment | None,
    w: _World, sel: IntArray, wide_rad: Radiation, rad: Radiation, rough_gain: float,
    group_of: IntArray | None, sources: tuple[FloatArray, FloatArray, BoolArray] | None,
    ascending: bool = False,
) -> FloatArray | None:
    """What may be heard on the paths ``sel`` (ascending, distinct) in one compiled pass
    (``_acousticsc.possible``; ``None``: no kernel, or rings the pass does not cover): per
    row the distances (eq. 4.94) of the widened ring's echoes in ``local``
    (:func:`acoustics.simulate_pairs` with ``wide_rad``), then of every group member's own
    echo heard on the path (:func:`crosstalk_heard_by` with the ``sources``; none without
    ``group_of``), then of the diffuse returns of ``near``'s walls without a specular echo
    in ``ring``'s cone (:func:`rough_echoes` with unit speckle; none without ``near``) —
    ``ascending``: the caller knows ``sel`` ascends (not checked again) —
    the columns of ``sonard.faults.model._with_columns``, NaN padded. The same operations
    as those functions in their order (the planes' signed distances numpy's products, as
    there): bit-identical, the numpy composition the reference (tests/sim)."""
    kernel = acoustics.compiled_kernel()
    merge = acoustics.PULSE_US * 1e-6 * ring.speed_of_sound
    if (kernel is None or wide.range_max != ring.range_max or wide.range_min != ring.range_min
            or acoustics.PULSE_US * 1e-6 * wide.speed_of_sound != merge):
        return None
    if not ascending and sel.size > 1 and not bool(np.all(sel[1:] > sel[:-1])):
        return None
    f64, c = np.float64, np.ascontiguousarray
    k = MAX_ECHOES
    n = sel.shape[0]
    sel = c(sel, np.int64)
    tp, rp = w.tpos[sel], w.rpos[sel]
    tw = acoustics._env_tables(local)
    wdt, wdr = tp @ tw.nrm.T, rp @ tw.nrm.T
    if near is not None:
        tn = acoustics._env_tables(near)
        walls = _Walls.of(near)
        ndt, ndr = tp @ tn.nrm.T, rp @ tn.nrm.T
        near_arrays = _scene_arrays(tn)
        wall_arrays: tuple[NDArray[np.generic], ...] = (
            walls.idx, walls.p1, walls.p2, walls.d, walls.length, walls.nrm, walls.off,
            walls.refl,
        )
        nns, nnc, nno, nw = near.segment_count, near.corner_count, tn.occ.shape[0], \
            walls.idx.shape[0]
    else:
        ndt = ndr = _EMPTY_F
        near_arrays = _EMPTY_SCENE
        wall_arrays = (_EMPTY_F,) * 8
        nns = nnc = nno = nw = 0
    if group_of is not None and sources is not None:
        table, _ = _group_table(ring.count, group_of)
        l_src, q_src, ok_src = sources
        g = table.shape[1]
    else:
        table = np.zeros(0, dtype=np.int64)
        l_src, q_src = np.full(ring.count, np.nan), np.full((ring.count, 2), np.nan)
        ok_src = np.zeros(ring.count, dtype=np.bool_)
        g = 0
    width = k + g + (nw if near is not None else 0)
    out = np.empty((n, width))
    arrays = (
        sel, tp, rp, c(w.th[sel], f64), c(w.rh[sel], f64), c(w.direct[sel], np.bool_),
        c(ring.paths.half_separation, f64), c(wdt, f64), c(wdr, f64), c(ndt, f64),
        c(ndr, f64), *_scene_arrays(tw), *near_arrays, *(c(a) for a in wall_arrays),
        c(ring.paths.tx, np.int64), c(table, np.int64), c(l_src, f64), c(q_src, f64),
        c(ok_src, np.bool_), out,
    )
    used = kernel.possible(
        arrays, n, ring.paths.count, local.segment_count, local.corner_count,
        tw.occ.shape[0], nns, nnc, nno, nw, ring.count, g, width, k, 0.5 * wide.cone,
        wide_rad.ka, 0.5 * ring.cone, rad.ka, 2.0 * ring.range_max, ring.range_min, merge,
        ring.range_max**2, float(rough_gain), _EDGE, 2.0 * ring.range_max,
        near is not None, g > 0,
    )
    return out[:, :used]


def _scene_arrays(t: acoustics._EnvTables) -> tuple[NDArray[np.generic], ...]:
    """An environment's kernel tables in the order ``_acousticsc.possible`` takes them."""
    return (t.p1, t.d, t.seglen, t.nrm, t.off, t.refl, t.visible, t.corners, t.bisector,
            t.half_opening, t.corner_segments, t.corner_refl, t.occ, t.q1, t.q2)


_EMPTY_F = np.zeros(0)
_EMPTY_SCENE = (_EMPTY_F,) * 6 + (np.zeros(0, dtype=np.bool_),) + (_EMPTY_F,) * 8
