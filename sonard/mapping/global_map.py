"""The incrementally built global line map (dissertation chapter 6, docs/mapping.md).

Each cycle :meth:`GlobalMap.integrate` moves the new segments to the world frame (6.2) and
merges each into a neighbouring map segment it is ``similar`` to (Song & Tang's ``similar``
and Kalman ``merge``), found through a spatial hash, or keeps it as a new segment; the cost is
bounded by the number of lines times the few segments near them. :meth:`consolidate`, run at a
lower rate, is the chapter's full fusion over the map: regions by Delaunay triangulation (6.3),
then clustering (6.4.1) or regression (6.4.2) fusion inside every region touched since the last
run; unmergeable sonar segments are kept, unmergeable laser segments discarded (6.5.3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from sonard.config.mapping import MappingConfig
from sonard.extraction.types import ExtractedLine
from sonard.geometry.lines import Line
from sonard.geometry.pose import Pose2
from sonard.landmarks.corners import CornerRule, WallArrays, absorbs, corner_phantoms_among
from sonard.landmarks.transform import segment_to_world, segments_to_world
from sonard.landmarks.types import MapTarget, PoseWithCovariance
from sonard.mapping.fusion import (
    FloatArray,
    MapLine,
    _fuse_group,
    cluster_fusion,
    extent,
    merge_into,
    regions,
    regression_fusion,
    robust_extent,
    similar,
    similar_merge,
)
from sonard.mapping.song_tang import song_tang_fusion
from sonard.maps.model import LineMap, MapSegment

_LASER = frozenset({"laser"})
_PRIOR = "prior"


class GlobalMap:
    """World-frame line map with (ρ, θ) covariances and observation counts."""

    def __init__(self, cfg: MappingConfig | None = None) -> None:
        self.cfg = cfg or MappingConfig()
        self._lines: dict[int, MapLine] = {}
        self._hash: dict[tuple[int, int], set[int]] = {}
        self._cells: dict[int, list[tuple[int, int]]] = {}
        self._next_id = [0]
        self._dirty: set[int] = set()
        self._pub: dict[int, tuple[MapLine, MapLine]] = {}  # published form, by map line
        self._priors: list[MapSegment] = []
        self._last_pose: Pose2 | None = None
        self._max_step = 0.0
        self._t = 0.0
        self._last_consolidate: float | None = None
        self.revision = 0  # bumps whenever the map changes (the daemon publishes on change)
        self.comparisons = 0  # map segments compared with new ones, in total (cost probe)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_line_map(cls, line_map: LineMap, cfg: MappingConfig | None = None) -> GlobalMap:
        """Start from a prior map; segments without ``cov`` are stationary (never move)."""
        gm = cls(cfg)
        for k, seg in enumerate(line_map.segments):
            gm._priors.append(seg)
            line = seg.line
            cov: FloatArray | None = None
            if seg.cov is not None:
                cov = np.array(seg.cov, dtype=np.float64)
                r, th = seg.extra.get("rho_m"), seg.extra.get("theta_rad")
                if isinstance(r, int | float) and isinstance(th, int | float):
                    line = Line.normalized(float(r), float(th))
            q1, q2 = extent(line, np.array([seg.p1, seg.p2], dtype=np.float64))
            methods = frozenset(seg.source.split("+")) if seg.source else frozenset({_PRIOR})
            gm._put(MapLine(
                id=gm._take_id(), rho=line.rho, theta=line.theta, cov=cov, p1=q1, p2=q2,
                observations=seg.observations or 0, methods=methods, first_t=0.0, last_t=0.0,
                prior=k,
            ))
        gm._dirty.clear()
        return gm

    # ------------------------------------------------------------------ per cycle

    def integrate(self, estimate: PoseWithCovariance, lines: Sequence[ExtractedLine],
                  t: float) -> None:
        """Add one cycle's robot-frame lines seen from ``estimate`` (laser pseudo lines skipped).

        Runs :meth:`consolidate` itself once ``consolidate_period_s`` has passed since the last
        run (0: only when called).
        """
        pose = estimate.pose
        if self._last_pose is not None:
            step = math.hypot(pose.x - self._last_pose.x, pose.y - self._last_pose.y)
            self._max_step = max(self._max_step, step)
        self._last_pose = pose
        self._t = max(self._t, t)
        pose_cov: FloatArray | None = np.asarray(estimate.cov, dtype=np.float64)
        if pose_cov is not None and (
                pose_cov.shape != (3, 3) or not np.all(np.isfinite(pose_cov))):
            pose_cov = None
        cfg = self.cfg
        floor = (cfg.min_sigma_rho_m, cfg.min_sigma_theta_rad)
        real = [ln for ln in lines if not ln.pseudo]
        # 6.2, all lines at once when the pose has a covariance (the same results)
        seen_all = (segments_to_world(real, [pose] * len(real), pose_cov, floor)
                    if pose_cov is not None else
                    [segment_to_world(ln, pose, pose_cov, floor) for ln in real])
        for ln, seen in zip(real, seen_all, strict=True):
            if seen is None:
                continue
            line_w, cov_w, ends = seen
            methods = frozenset({ln.method})
            best: tuple[float, int] | None = None
            near = self._near(ends)
            self.comparisons += len(near)
            for sid in near:
                score = similar(self._lines[sid], line_w, cov_w, ends, cfg.rho_step_m,
                                cfg.theta_step_rad, cfg.max_gap_m, cfg.merge_gate_chi2)
                if score is not None and (best is None or score < best[0]):
                    best = (score, sid)
            if best is not None:
                merged = merge_into(self._lines[best[1]], line_w.rho, line_w.theta, cov_w, ends,
                                    1, methods, t, floor)
                self._put(merged)
            elif ln.seeds_map:  # second-echo and refit lines start none (docs/mapping.md)
                q1, q2 = extent(line_w, ends)
                self._put(MapLine(
                    id=self._take_id(), rho=line_w.rho, theta=line_w.theta, cov=cov_w,
                    p1=q1, p2=q2, observations=1, methods=methods, first_t=t, last_t=t,
                    ext=ends,
                ))
        period = cfg.consolidate_period_s
        if self._last_consolidate is None:
            self._last_consolidate = t
        elif period > 0.0 and t - self._last_consolidate >= period:
            self.consolidate(t)

    def consolidate(self, t: float | None = None) -> None:
        """The full fusion pass (6.3–6.4) over regions touched since the last call."""
        now = self._t if t is None else t
        self._last_consolidate = now
        cfg = self.cfg
        self._prune(now)
        if not self._dirty or len(self._lines) < 2:
            self._dirty.clear()
            self._max_step = 0.0
            return
        # only the neighbourhood of what changed: segments sharing a hash cell with a changed
        # one (cells cover the extent grown by max_gap_m + rho_step_m); everything else was
        # consolidated before, so the cost follows the local map, not the whole map
        near: set[int] = set()
        for d in self._dirty:
            for cell in self._cells.get(d, ()):
                near |= self._hash.get(cell, set())
        ids = sorted(near)
        segs = [self._lines[i] for i in ids]
        ends = np.array([[s.p1, s.p2] for s in segs], dtype=np.float64)
        link = max(cfg.link_min_m, cfg.link_motion_factor * self._max_step)
        labels = regions(ends, link)
        touched = {int(labels[k]) for k, i in enumerate(ids) if i in self._dirty}
        floor = (cfg.min_sigma_rho_m, cfg.min_sigma_theta_rad)
        for lab in touched:
            members = [segs[k] for k in np.flatnonzero(labels == lab)]
            if len(members) < 2:
                continue
            if cfg.fusion == "clustering":
                fused = cluster_fusion(members, self._next_id, cfg.rho_step_m,
                                       cfg.theta_step_rad, floor, cfg.max_gap_m,
                                       cfg.merge_gate_chi2)
            elif cfg.fusion == "song-tang":  # Song & Tang section III (docs/song-tang.md)
                fused = song_tang_fusion(members, self._next_id, cfg.rho_step_m,
                                         cfg.theta_step_rad, cfg.max_gap_m, floor)
            else:
                fused = regression_fusion(members, self._next_id, cfg.regression_rmse_m,
                                          floor, cfg.max_gap_m)
            if cfg.fusion != "song-tang":
                fused = similar_merge(fused, self._next_id, cfg.rho_step_m,
                                      1.5 * cfg.theta_step_rad, cfg.max_gap_m, floor)
            keep = {m.id for m in fused}
            for m in members:
                if m.id not in keep:
                    self._drop(m.id)
            for m in fused:
                if self._lines.get(m.id) is not m:
                    self._put(m)
        self._cleanup(near)
        self._dirty.clear()
        self._max_step = 0.0

    # ------------------------------------------------------------------ outputs

    def __len__(self) -> int:
        return len(self._lines)

    def segments(self) -> list[MapLine]:
        """Every map segment, published or not, by id."""
        return [self._lines[i] for i in sorted(self._lines)]

    def published(self) -> list[MapLine]:
        """Segments observed at least ``min_observations`` times (prior segments always),
        corner phantoms left out; extents robust to stray end points (``extent_stray_m``)."""
        cfg = self.cfg
        out = []
        for m in self.segments():
            if m.prior is None and (m.observations < cfg.min_observations or m.corner):
                continue
            if m.prior is None and cfg.extent_stray_m > 0.0:
                hit = self._pub.get(m.id)
                if hit is None or hit[0] is not m:  # map lines are replaced when they change
                    q1, q2 = robust_extent(m.line, m.end_points, cfg.extent_stray_m)
                    hit = (m, replace(m, p1=q1, p2=q2))
                    self._pub[m.id] = hit
                m = hit[1]
            if m.length >= cfg.min_length_m and m.length > 0.0:
                out.append(m)
        return out

    def targets(self) -> list[MapTarget]:
        """World-frame targets for the localizer; ``cov`` None for stationary prior segments."""
        return [m.as_target() for m in self.published()]

    def to_line_map(self) -> LineMap:
        """The published map as a :class:`LineMap` (round-trips through the map file)."""
        out = []
        for m in self.published():
            seg = m.as_segment()
            if m.prior is not None:  # what the prior said that the map does not estimate
                prior = self._priors[m.prior]
                kept = {k: v for k, v in prior.extra.items() if k not in ("rho_m", "theta_rad")}
                seg = replace(
                    seg, laser_visible=prior.laser_visible, sonar_visible=prior.sonar_visible,
                    reflectivity=prior.reflectivity, extra={**kept, **seg.extra},
                    source=None if m.methods == {_PRIOR} and prior.source is None
                    else seg.source,
                    observations=None if prior.observations is None and m.observations == 0
                    else seg.observations,
                )
            out.append(seg)
        return LineMap(tuple(out))

    # ------------------------------------------------------------------ internals

    def _take_id(self) -> int:
        self._next_id[0] += 1
        return self._next_id[0] - 1

    def _cells_for(self, pts: FloatArray | Sequence[tuple[float, float]],
                   margin: float | None = None) -> list[tuple[int, int]]:
        """The hash cells of the box around ``pts`` (an (n, 2) array or (x, y) pairs) grown by
        ``margin`` (default ``max_gap_m + rho_step_m``)."""
        if margin is None:
            margin = self.cfg.max_gap_m + self.cfg.rho_step_m
        c = self.cfg.hash_cell_m
        # a few end points: the bounds in floats, as numpy would (no array for a segment's two)
        rows = pts.tolist() if isinstance(pts, np.ndarray) else pts
        xs, ys = [r[0] for r in rows], [r[1] for r in rows]
        if not all(map(math.isfinite, xs + ys)):  # (not reached: what numpy made of it)
            arr = np.asarray(pts, dtype=np.float64)
            lo = np.floor((arr.min(axis=0) - margin) / c).astype(int)
            hi = np.floor((arr.max(axis=0) + margin) / c).astype(int)
            return [(i, j) for i in range(lo[0], hi[0] + 1) for j in range(lo[1], hi[1] + 1)]
        i0, i1 = math.floor((min(xs) - margin) / c), math.floor((max(xs) + margin) / c)
        j0, j1 = math.floor((min(ys) - margin) / c), math.floor((max(ys) + margin) / c)
        return [(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]

    def _near(self, ends: FloatArray | Sequence[tuple[float, float]],
              margin: float | None = None) -> set[int]:
        return self._in_cells(self._cells_for(ends, margin))

    def _in_cells(self, cells: list[tuple[int, int]]) -> set[int]:
        """The map segments hashed into any of ``cells``."""
        out: set[int] = set()
        get = self._hash.get
        for cell in cells:
            bucket = get(cell)
            if bucket:  # (a union with an empty set changes nothing, not even the order)
                out |= bucket
        return out

    def _put(self, m: MapLine) -> None:
        if m.id in self._lines:
            self._unhash(m.id)
        self._lines[m.id] = m
        cells = self._cells_for((m.p1, m.p2))
        self._cells[m.id] = cells
        for cell in cells:
            self._hash.setdefault(cell, set()).add(m.id)
        self._dirty.add(m.id)
        self.revision += 1

    def _unhash(self, sid: int) -> None:
        for cell in self._cells.pop(sid, []):
            bucket = self._hash.get(cell)
            if bucket is not None:
                bucket.discard(sid)
                if not bucket:
                    del self._hash[cell]

    def _drop(self, sid: int) -> None:
        self._unhash(sid)
        del self._lines[sid]
        self._pub.pop(sid, None)
        self._dirty.discard(sid)
        self.revision += 1

    def _cleanup(self, near: set[int]) -> None:
        """Short duplicates absorbed, corner phantoms flagged (docs/mapping.md, *Cleanup*).

        Runs over the segments of the consolidated neighbourhood ``near`` (those still there
        and the ones fusion made from them); the walls they are judged against come from the
        spatial hash around each, so the cost stays local.
        """
        cfg = self.cfg
        ids = {i for i in near if i in self._lines} | {i for i in self._dirty if i in self._lines}
        floor = (cfg.min_sigma_rho_m, cfg.min_sigma_theta_rad)
        # 1. a short segment lying along a longer, better observed one is merged into it
        for sid in sorted(ids, key=lambda i: self._lines[i].length if i in self._lines else 0):
            s = self._lines.get(sid)
            if s is None or s.fixed:
                continue
            # the segments near s: those in its own cells (_put hashed s by its end points
            # with the default margin; a map line is put again whenever its ends change)
            hosts = [self._lines[i] for i in self._in_cells(self._cells[sid])
                     if i != sid and i in self._lines]
            hosts = [a for a in hosts if not a.fixed
                     and absorbs(a, s, cfg.rho_step_m, 3.0 * cfg.theta_step_rad)]
            if not hosts:
                continue
            a = max(hosts, key=lambda h: (h.observations, h.length))
            fused = _fuse_group([a, s], a.id, floor)
            self._drop(sid)
            self._put(replace(fused, corner=a.corner))
        if not cfg.corner_phantoms:
            return
        # 2. corner phantoms: kept (and merging) but not published; every short segment of
        # the neighbourhood against the walls near any of them at once (the arrays once)
        rule = CornerRule.from_config(cfg)
        reach = cfg.corner_reach_m + cfg.corner_radius_m
        movable = [i for i in sorted(ids) if i in self._lines and not self._lines[i].fixed]
        short = {i for i in movable if self._lines[i].length <= rule.max_length_m}
        flags = dict.fromkeys(movable, False)
        if short:
            pool = set(short)
            for sid in short:
                s = self._lines[sid]
                pool |= {i for i in self._near((s.p1, s.p2), reach) if i in self._lines}
            order = sorted(pool)
            segs = [self._lines[i] for i in order]
            is_wall = np.array([not w.corner and (
                w.prior is not None or w.observations >= cfg.min_observations) for w in segs],
                dtype=np.bool_)
            hits = corner_phantoms_among(WallArrays.of(segs), [i not in short for i in order],
                                         rule, is_wall)
            for k in hits:
                flags[order[k]] = True
        for sid, flag in flags.items():
            s = self._lines[sid]
            if flag != s.corner:
                self._lines[sid] = replace(s, corner=flag)
                self.revision += 1

    def _prune(self, now: float) -> None:
        """6.5.3 for laser segments, then the size cap (oldest once-seen segments first)."""
        ttl = self.cfg.laser_unmerged_ttl_s
        for m in list(self._lines.values()):
            if (m.prior is None and m.observations <= 1 and m.methods == _LASER
                    and now - m.last_t > ttl):
                self._drop(m.id)
        excess = len(self._lines) - self.cfg.max_segments
        if excess > 0:
            victims = sorted((m for m in self._lines.values() if m.prior is None),
                             key=lambda m: (m.observations, m.last_t))
            for m in victims[:excess]:
                self._drop(m.id)

