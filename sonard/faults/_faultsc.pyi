"""The compiled numeric parts of the fault assessment (``_faultsc.c``): arrays are C-contiguous
numpy arrays."""

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]
_I = NDArray[np.int64]
_B = NDArray[np.bool_]

def within(
    x: float, y: float, p1: _F, p2: _F, corners: _F, corner_segments: _I, radius: float,
    keep_out: _B, corner_keep_out: _B, /,
) -> int: ...
def delta_rho(
    dist: _F, u_ref: _I, u_test: _I, dc: _F, theta_term: _F, row_u: _I, row_flip: _B,
    scale: float, ordered: bool, out: _F, /,
) -> None: ...
def matched(
    rows: int, echoes: int, others: int, x: _F, y: _F, tol: float, out: _B, /,
) -> None: ...
def segment_distance(x: float, y: float, p1: _F, p2: _F, out: _F, /) -> None: ...
def supporters(paths: object, n: int, /) -> list[int]: ...
def none_of(columns: int, flags: _B, others: _I, out: _B, /) -> None: ...
def max_of(columns: int, values: _F, others: _I, fill: float, out: _F, /) -> None: ...
def any_by(index: _I, value: _B, out: _B, /) -> None: ...
def lengths(
    rows: int, echoes: int, tx: _I, rx: _I, tof: _F, index: _I, factor: float,
    first_only: bool, out: _F, listened_out: _B, /,
) -> None: ...
def verdicts(
    n: int, nop: int, columns: int, flags: int, op: _I, src: _I, cats: _I, others: _I,
    declared: _B, corr_nb: _B, quiet_nb: _B, owner_op: _I, quiet_op: _B, lost_op: _B,
    gap_op: _B, excused_le: _B, excused_x: _B, ni_out: _I, nb_out: _I, cats_out: _I,
    nbm_out: _I, dis_out: _I, keep_out: _B, verdict_out: _I, /,
) -> None: ...
