"""``[localization]``: the EKF (dissertation chapter 5).

Noise keys are standard deviations. The dissertation gives no numbers for Q(k); the defaults
cover an odometry drift of about 5 % of the translation and 3°/m heading (docs/localization.md).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from sonard.config.base import Section, StrictFloat, TomlTuple

PosFloat = Annotated[float, Field(gt=0.0)]
NonNegFloat = Annotated[float, Field(ge=0.0)]
NonNegItem = Annotated[StrictFloat, Field(ge=0.0)]
Triple = Annotated[tuple[StrictFloat, StrictFloat, StrictFloat], TomlTuple]
NonNegTriple = Annotated[tuple[NonNegItem, NonNegItem, NonNegItem], TomlTuple]


class ScanMatchConfig(Section):
    """Laser scan matching as the motion prior of coupled SLAM (docs/real-data.md, *Scan
    matching*; :mod:`sonard.localization.scanmatch`): the scan's laser lines aligned to those
    of the last ``history_scans`` scans, fused with the odometry by information."""

    mode: Literal["auto", "off"] = "auto"  # auto: on when a cycle has laser lines; off: never
    history_scans: Annotated[int, Field(ge=1)] = 5  # scans in the local reference
    spacing_m: PosFloat = 0.1  # lines are sampled every this along their length
    max_dist_m: PosFloat = 0.6  # first correspondence distance (halved each round) …
    min_dist_m: PosFloat = 0.15  # … down to this (also the inlier distance)
    huber_m: PosFloat = 0.03  # Huber threshold of the point-to-line residual
    max_angle_rad: PosFloat = 0.26  # paired samples' segments parallel within this (15°)
    rotation_search_rad: NonNegFloat = 0.35  # direction-histogram search around the odometry
    iterations: Annotated[int, Field(ge=1)] = 4  # Gauss–Newton steps per distance round
    min_inliers: Annotated[int, Field(ge=3)] = 20  # fewer inlier samples: odometry only
    min_inlier_share: Annotated[float, Field(ge=0.0, le=1.0)] = 0.2  # of the samples' weight
    point_sigma_m: PosFloat = 0.03  # floor of a sample's residual σ for the covariance
    correlation_m: PosFloat = 2.0  # one independent sample per this length of a line


class LocalizationConfig(Section):
    # SLAM without a prior map (5.4): pose and targets in one state with all cross-covariances
    # (5.51–5.52, loop closing) or the decoupled strategy (targets never move once placed)
    slam: Literal["coupled", "decoupled"] = "coupled"  # no prior map: 5.51–5.52 or 5.4 decoupled
    # the filter also estimates the odometry's systematic errors, in every mode (state after
    # the pose)
    odom_calibration: bool = True  # translation scale, rotation scale, heading drift per metre
    odom_scale_std: NonNegFloat = 0.05  # prior σ of the translation scale error (5 %)
    odom_rot_scale_std: NonNegFloat = 0.02  # prior σ of the rotation scale error
    odom_heading_bias_std_rad_per_m: NonNegFloat = 0.0524  # prior σ of the drift per metre (3°)
    odom_calibration_walk_per_m: NonNegFloat = 0.001  # σ of each error's change per √m
    odom_calibrated_noise_scale: NonNegFloat = 1.0  # variance of Q's motion terms × this
    slam_calibrated_noise_scale: NonNegFloat = 0.25  # the same in coupled SLAM
    plant: Literal["holonomic", "differential"] = "holonomic"  # XR4000 (5.35) or wheelchair
    wheel_base_m: PosFloat = 0.55  # differential drive: distance between the driven wheels
    gate_chi2: PosFloat = 9.21  # χ²(2 dof) at 99 %, per match
    lost_after_s: PosFloat = 5.0  # lost when lines met targets but none matched this long
    # a cycle whose motion came from a laser scan alignment (coupled SLAM) pauses that clock
    # while the pose σ grown since the last match stays within both bounds (docs/real-data.md)
    lost_held_position_sigma_m: NonNegFloat = 0.5  # σ of the position grown since a match
    lost_held_heading_sigma_rad: NonNegFloat = 0.087  # σ of the heading grown since (5°)
    initial_pose: Triple = (0.0, 0.0, 0.0)  # x m, y m, θ rad (world)
    initial_std: NonNegTriple = (0.05, 0.05, 0.035)  # σ x, y, θ
    # process noise Q(k), variances growing linearly with the motion between odometry poses
    trans_noise_frac: NonNegFloat = 0.05  # σ of a translation after 1 m, per metre (5 %)
    rot_noise_frac: NonNegFloat = 0.05  # σ of a rotation after 1 rad, per radian
    heading_noise_rad_per_m: NonNegFloat = 0.0524  # σ of the heading after 1 m (3°)
    trans_noise_floor_m: NonNegFloat = 0.001  # σ added every prediction
    rot_noise_floor_rad: NonNegFloat = 0.001  # σ added every prediction
    idle_trans_noise_m_per_s: NonNegFloat = 0.01  # σ after 1 s without odometry
    idle_rot_noise_rad_per_s: NonNegFloat = 0.01  # σ after 1 s without odometry
    max_odom_step_m: PosFloat = 1.0  # larger jumps are odometry resets, not motion
    # a motion faster than this between two cycles is a jump (robot moved between standing
    # scans, carried, a late cycle): not a velocity during the cycle, lines not deskewed
    max_speed_m_s: PosFloat = 1.0  # translation per second between two cycles
    max_turn_rate_rad_s: PosFloat = 1.0  # rotation per second between two cycles
    # echoes are fired group by group (3.2): line i is measured along the motion of the cycle
    firing_groups: Annotated[int, Field(ge=1)] = 8  # sensor s fires in slot s mod groups
    firing_slot_s: NonNegFloat = 0.020  # time between groups; 0 = no motion compensation
    # matching (5.3.1): which targets are detectable from the predicted pose
    max_range_m: PosFloat = 6.0  # closest point of the target segment
    min_range_m: NonNegFloat = 0.05  # the robot must be clearly on one side of the target
    max_angle_diff_rad: PosFloat = 0.5  # coarse pre-gate on the wall normal
    overlap_margin_m: NonNegFloat = 0.3  # allowed gap between projected segment and target
    lost_nis_per_dof: PosFloat = 3.0  # lost when the smoothed NIS per dof exceeds this
    # direct echoes against the simulation model at the pose (7.3's f): a wrong place is lost
    lost_echo_agreement: Annotated[float, Field(ge=0.0, le=1.0)] = 0.65  # 0: no echo test
    lost_echo_every: Annotated[int, Field(ge=1)] = 4  # cycles between two echo tests
    # … relative to what this run showed while localised (noisier rings and rooms agree less
    # at the right pose): lost also needs the smoothed agreement this many standard deviations
    # of a test below the run's mean agreement; never above lost_echo_agreement, never below
    # lost_echo_floor
    lost_echo_sigmas: Annotated[float, Field(ge=0.0)] = 4.0  # test std devs below the run's mean
    lost_echo_floor: Annotated[float, Field(ge=0.0, le=1.0)] = 0.4  # lowest threshold
    nis_smoothing: Annotated[float, Field(gt=0.0, le=1.0)] = 0.2  # EMA weight of a cycle
    # relocalisation (global localisation against the map, docs/localization.md)
    relocalise_at_start: bool = False  # find the pose from the map first, not initial_pose
    relocalise_when_lost: bool = True  # start a relocalisation when the lost flag is raised
    reloc_pair_angle_rad: PosFloat = 0.5  # two lines of a hypothesis pair differ this much
    reloc_angle_tol_rad: PosFloat = 0.14  # θ tolerance of a line against a target (8°)
    reloc_rho_tol_m: PosFloat = 0.05  # ρ tolerance of a line against a target
    reloc_miss_share: Annotated[float, Field(ge=0.0, le=1.0)] = 0.4  # of the lines unexplained
    reloc_confirm_cycles: Annotated[int, Field(ge=1)] = 3  # cycles the same best pose
    reloc_min_lines: Annotated[int, Field(ge=2)] = 6  # lines the best pose explains
    reloc_margin: PosFloat = 3.0  # score ahead of every rival pose (lines, echoes)
    reloc_distinct_m: PosFloat = 0.25  # rival poses differ by this much in position …
    reloc_distinct_rad: PosFloat = 0.17  # … or in heading
    reloc_expect_m: NonNegFloat = 1.0  # a wall this close on its normal must be seen …
    reloc_miss_weight: NonNegFloat = 2.0  # … or costs a pose this many explained lines
    reloc_echo_hypotheses: Annotated[int, Field(ge=1)] = 12  # best poses scored by echoes
    reloc_echo_cycles: Annotated[int, Field(ge=1)] = 3  # cycles of echoes they are scored on
    reloc_echo_weight: NonNegFloat = 2.0  # per sensor: weight of the echo confidence (7.3)
    reloc_window_cycles: Annotated[int, Field(ge=1)] = 10  # cycles of lines in the local scan
    # only parallel lines in view: hypotheses from single lines, sampled along the target
    reloc_line_step_m: NonNegFloat = 0.05  # sample step along a wall (m); 0 = pairs only
    eig_floor: PosFloat = 1e-12  # smallest eigenvalue a covariance keeps (guard)
    # laser scan matching as the motion prior of coupled SLAM ([localization.scan_match])
    scan_match: ScanMatchConfig = Field(default_factory=ScanMatchConfig)
