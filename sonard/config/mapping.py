"""``[mapping]``: global map building (dissertation chapter 6; docs/mapping.md)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from sonard.config.base import Section


class MappingConfig(Section):
    """Keys of the global line map.

    - ``rho_step_m``, ``theta_step_rad``: cell of the clustering-fusion grid in parameter space
      (6.4.1: 0.10 m × 0.0628 rad); also the ``similar`` thresholds (Song & Tang: ds, θs) of the
      incremental merge of a new segment into a map segment.
    - ``merge_gate_chi2``: a segment whose midpoint is within ``rho_step_m`` of a map line
      also merges when the two lines agree within this χ² (2 dof; 9.21 = 99 %), since sonar
      lines are noisy in angle; 0 keeps only the grid thresholds.
    - ``fusion``: ``clustering`` (6.4.1), ``regression`` (6.4.2) or ``song-tang`` (Song & Tang
      section III: pairwise ``similar`` and DKF ``merge`` in (p, q); docs/song-tang.md) for
      :meth:`consolidate`.
    - ``regression_rmse_m``: RMSE threshold of the cumulative regression fusion (6.4.2: 0.02 m).
    - ``link_min_m``, ``link_motion_factor``: Delaunay edges of the region formation (6.3) link
      two segments when shorter than max(link_min_m, link_motion_factor × distance moved
      between successive scans).
    - ``max_gap_m``: collinear pieces further apart along the line stay separate segments
      (Song & Tang's dp, "the minimum width the mobile robot can pass through").
    - ``min_observations``: a segment is published (targets, map file) once observed this
      often; prior-map segments always are.
    - ``min_length_m``: shorter segments are not published.
    - ``min_sigma_rho_m``, ``min_sigma_theta_rad``: floor of a map segment's (ρ, θ) standard
      deviations; repeated observations from poses with correlated errors are not independent.
    - ``laser_unmerged_ttl_s``: laser-only segments observed once are discarded after this
      (6.5.3: unmergeable laser segments are discarded, unmergeable sonar segments are kept).
    - ``max_segments``: cap of the map size; the oldest once-observed segments go first.
    - ``hash_cell_m``: cell of the spatial hash used to find a new segment's neighbours.
    - ``consolidate_period_s``: how often the full fusion pass runs; ``integrate`` starts it
      itself when this long (cycle time ``t``) has passed since the last run; 0 = only when
      ``consolidate`` is called.
    - ``extent_stray_m``: a published segment's outermost observed end point is dropped
      when the next one is further than this inside (repeatedly, at most 7 per side): one
      stray echo does not stretch it; 0 = the outermost (6.4.1).
    - ``promote_observations``: coupled SLAM (``localization.slam``): a candidate line is
      observed this often before it becomes a target in the state.
    - ``candidate_ttl_s``: coupled SLAM: a candidate not observed for this long is dropped.
    - ``max_landmarks``: coupled SLAM: most targets in the filter's state at once, the
      nearest to the robot (its size is 6 + 2 × this with the odometry calibration, 3 + 2 ×
      this without; the update costs O(size²)); the others wait in the stored map and come
      back when they are among the nearest again. The map itself has no size limit.
    - ``active_radius_m``: coupled SLAM: targets within this of the robot are in the state,
      stored targets come back into it within this; lines further away start no target.
    - ``active_hysteresis_m``: coupled SLAM: a target leaves the state (marginalised into the
      stored map with its marginal covariance) beyond ``active_radius_m`` + this.
    - ``corner_phantoms``: flag short segments that are corner echoes and leave them out of
      the published map (they stay in the map and keep merging); false = 6.5.3 as written.
    - ``corner_max_length_m``: longest segment that can be a corner phantom.
    - ``corner_wall_ratio``: the walls forming the corner are at least this many times longer.
    - ``corner_reach_m``: two walls' lines meet at a corner within this of both segments.
    - ``corner_line_tol_m``: the phantom's line passes within this of the corner (and a
      phantom crossing a single wall does so within this of the wall segment).
    - ``corner_radius_m``: the phantom segment lies within this of the corner.
    - ``corner_min_angle_rad``: the phantom is at least this oblique to the walls (20°).
    """

    rho_step_m: Annotated[float, Field(gt=0.0)] = 0.10  # grid ρ cell (6.4.1); ds of similar
    theta_step_rad: Annotated[float, Field(gt=0.0, lt=1.6)] = 0.0628  # grid θ cell (6.4.1); θs
    merge_gate_chi2: Annotated[float, Field(ge=0.0)] = 9.21  # χ² alternative of similar; 0 = off
    fusion: Literal["clustering", "regression", "song-tang"] = "clustering"  # 6.4.1/6.4.2/S&T
    regression_rmse_m: Annotated[float, Field(gt=0.0)] = 0.02  # RMSE threshold of 6.4.2
    link_min_m: Annotated[float, Field(gt=0.0)] = 0.5  # smallest Delaunay link (6.3)
    link_motion_factor: Annotated[float, Field(ge=0.0)] = 2.0  # × motion between scans (6.3)
    max_gap_m: Annotated[float, Field(ge=0.0)] = 0.4  # further apart: separate (dp)
    min_observations: Annotated[int, Field(ge=1)] = 2  # observations before publishing
    min_length_m: Annotated[float, Field(ge=0.0)] = 0.05  # shorter: not published
    min_sigma_rho_m: Annotated[float, Field(ge=0.0)] = 0.005  # floor of a segment σρ
    min_sigma_theta_rad: Annotated[float, Field(ge=0.0)] = 0.005  # floor of a segment σθ
    laser_unmerged_ttl_s: Annotated[float, Field(gt=0.0)] = 10.0  # once-seen laser dropped (6.5.3)
    max_segments: Annotated[int, Field(ge=1)] = 5000  # map size cap
    hash_cell_m: Annotated[float, Field(gt=0.0)] = 1.0  # spatial hash cell
    consolidate_period_s: Annotated[float, Field(ge=0.0)] = 1.0  # fusion period; 0 = on call
    extent_stray_m: Annotated[float, Field(ge=0.0)] = 0.05  # lone end this far out: dropped
    promote_observations: Annotated[int, Field(ge=1)] = 3  # coupled: candidate → target
    candidate_ttl_s: Annotated[float, Field(gt=0.0)] = 10.0  # coupled: unseen candidate dropped
    max_landmarks: Annotated[int, Field(ge=1)] = 80  # coupled: most targets in the state
    active_radius_m: Annotated[float, Field(gt=0.0)] = 8.0  # coupled: targets in the state
    active_hysteresis_m: Annotated[float, Field(ge=0.0)] = 2.0  # coupled: leave beyond r + this
    corner_phantoms: bool = True  # unpublish corner phantoms; false = 6.5.3
    corner_max_length_m: Annotated[float, Field(ge=0.0)] = 0.6  # longest corner phantom
    corner_wall_ratio: Annotated[float, Field(ge=1.0)] = 1.25  # walls ≥ this × phantom length
    corner_reach_m: Annotated[float, Field(ge=0.0)] = 1.5  # corner within this of both walls
    corner_line_tol_m: Annotated[float, Field(gt=0.0)] = 0.05  # phantom line to corner
    corner_radius_m: Annotated[float, Field(ge=0.0)] = 0.30  # phantom segment to corner
    corner_min_angle_rad: Annotated[float, Field(gt=0.0, lt=0.785)] = 0.35  # oblique to the walls
