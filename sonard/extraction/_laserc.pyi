"""The laser front end's kernels (``_laserc.c``): the scan alignment's point-to-line ICP, the
laser extraction's split, the corner-phantom rules and the coupled SLAM's explore loop with
its geometry (lines to the world frame, point-to-segment distances), and the EKF step's deskew,
target prediction, corner rule and validation gates; arrays are C-contiguous numpy arrays."""

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]
_I = NDArray[np.int64]

def icp(
    scan_points: _F, scan_normals: _F, ref_points: _F, ref_normals: _F, starts: _F,
    max_dist: float, min_dist: float, iterations: int, cos_max: float, huber: float,
    x_out: _F, a_out: _F, e_out: _F, /,
) -> tuple[int, float] | None: ...
def split_groups(points: _F, rmse_max: float, split_first: bool, out: _I, /) -> int: ...
def corner_flags(
    ids: _I, theta: _F, rho: _F, seg: _F, length: _F, centre: _F, is_wall: NDArray[np.bool_],
    cand: _I, wall_ratio: float, reach: float, line_tol: float, radius: float,
    min_angle: float, one_max: float, wall_angle_min: float, slack: float,
    flag_out: NDArray[np.bool_], /,
) -> None: ...
def explore(
    items: _F, walls: _F, n_walls: int, pool: _F, ext: _F, ints: _I, n_pool: int, start: int,
    params: _F, act: _I, /,
) -> tuple[int, int]: ...
def lines_to_world(
    lines: _F, poses: _F, cov: _F, ends: _F, pose_cov: _F, floor_rho: float,
    floor_theta: float, out: _F, /,
) -> None: ...
def segment_distances(pos: _F, seg: _F, out: _F, /) -> None: ...
def corner_refused(
    corners: _F, bisector: _F, half_opening: _F, on: NDArray[np.int8], sensors: _F, pose: _F,
    theta_l: _F, idx: _I, theta_pred: _F, counts: _I, out: NDArray[np.bool_], half_cone: float,
    range_max: float, share: float, min_turn: float, /,
) -> int: ...
def gate(
    p1: _F, ab: _F, ab_long: NDArray[np.bool_], ab_div: _F, z_pred: _F, hph: _F, r_t: _F,
    direction: _F, at: _F, t_lo: _F, t_hi: _F, z: _F, r: _F, ends: _F,
    refused: NDArray[np.bool_] | None, params: _F, ok_out: NDArray[np.bool_], d2_out: _F,
    cost_out: _F, /,
) -> int: ...
def deskew_lines(lines: _F, counts: _I, origins: _F, taus: _F, motion: _F, out: _F, /) -> None: ...
def predict_targets(
    rho: _F, theta: _F, cos: _F, sin: _F, pose: _F, z_out: _F, h_out: _F, sign_out: _F, /,
) -> None: ...
