"""The compiled echo geometry (``_acousticsc.c``): arrays are C-contiguous numpy arrays."""

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]
_I = NDArray[np.int64]
_B = NDArray[np.bool_]

def world(
    paths: int, poses_count: int, mounts: int, poses: _F, positions: _F, headings: _F,
    tx: _I, rx: _I, tpos_out: _F, rpos_out: _F, th_out: _F, rh_out: _F, direct_out: _B, /,
) -> None: ...
def simulate(
    paths: int, segments: int, corners: int, occluders: int, tpos: _F, rpos: _F, th: _F,
    rh: _F, direct: _B, p1: _F, d: _F, seglen: _F, nrm: _F, dt: _F, dr: _F, refl: _F,
    visible: _B, corner_xy: _F, bisector: _F, half_opening: _F, corner_segments: _I,
    corner_reflectivity: _F, occ: _I, q1: _F, q2: _F, length_out: _F, feature_out: _I,
    half_cone: float, lmax0: float, range_min: float, attenuation: bool, ka: float,
    merge_m: float, max_echoes: int, /,
) -> None: ...
def rough(
    paths: int, walls: int, tpos: _F, rpos: _F, th: _F, rh: _F, direct: _B, spec: _B,
    speckle: _F, p1: _F, p2: _F, d: _F, length: _F, nrm: _F, off: _F, refl: _F,
    rows_out: _I, length_out: _F, range_max_sq: float, gain: float, half_cone: float,
    range_min: float, ka: float, edge: float, /,
) -> int: ...
def xt_sources(
    members: int, segments: int, corners: int, length: _F, feature: _I, src: _F, p1: _F,
    p2: _F, corner_xy: _F, q_out: _F, ok_out: _B, /,
) -> None: ...
def xt_heard(
    rows: int, sensors: int, group_slots: int, paths: int, path_rows: _I, table: _I, tx: _I,
    rpos: _F, length: _F, q: _F, ok: _B, rows_out: _I, length_out: _F, lmax: float, /,
) -> int: ...
def possible(
    arrays: tuple[NDArray[np.generic], ...], rows: int, paths: int, wide_segments: int,
    wide_corners: int, wide_occluders: int, near_segments: int, near_corners: int,
    near_occluders: int, walls: int, sensors: int, group_slots: int, width: int,
    max_echoes: int, wide_half_cone: float, wide_ka: float, half_cone: float, ka: float,
    lmax0: float, range_min: float, merge_m: float, range_max_sq: float, rough_gain: float,
    edge: float, crosstalk_lmax: float, near: bool, crosstalk: bool, /,
) -> int: ...
def first_radius(
    rows: int, cols: int, col: int, lengths: _F, half_separation: _F, out: _F, /,
) -> None: ...
def j1(x: float, /) -> float: ...
def wrap(a: float, /) -> float: ...
