"""The compiled PSC kernel (``_pscc.c``): arrays are C-contiguous numpy arrays."""

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]
_I = NDArray[np.int64]

def arcs(
    path: _I, path_m: _F, range_m: _F, origin: _F, cos_psi: _F, sin_psi: _F, direction: _F,
    beta: _F, n_points: int, pts_out: _F, rho_out: _F, theta_out: _F, sin_out: _F,
    cos_out: _F, /,
) -> None: ...
def grid(
    rho: _F, theta: _F, rows: int, cols: int, rstep: float, tstep: float,
    target: NDArray[np.intp], taps: _F, level: float,
    cell_out: _I, counts_out: _I, b_out: _F, labels_out: _I, /,
) -> int: ...
def label(
    b: _F, level: float, prev: _I | None, mixed: NDArray[np.uint8] | None, rows: int,
    cols: int, labels_out: _I, /,
) -> int: ...
def clusters(
    cell: _I, labels: _I, count: int, n_points: int, rho: _F, theta: _F, sin: _F, cos: _F,
    weight: _F | None, path: _I, tx: _I, rx: _I, path_m: _F, origin: _F, positions: _F,
    later: bool, min_paths: int, max_residual: float, tan_residual: float, refine: bool, /,
) -> tuple[
    list[tuple[int, float, float, float, float, float, float, float, float, float,
               tuple[tuple[int, int], ...] | None, int, list[int] | None,
               list[float] | None, float]],
    list[int],
]: ...
def corners(
    geometry: list[float], radius: float, sin_min_angle: float, sin_off: float,
    one_wall: bool, /,
) -> list[bool]: ...
def extract(
    path: _I, tx: _I, rx: _I, path_m: _F, range_m: _F, origin: _F, later: bool,
    cos_psi: _F, sin_psi: _F, direction: _F, beta: _F, positions: _F,
    target: NDArray[np.intp], taps: _F, ints: tuple[int | bool, ...],
    floats: tuple[float, ...], /,
) -> list[tuple[float, float, float, float, float, float, float, float, float, float,
                tuple[tuple[int, int], ...]]]: ...
def tr_fit(
    centres: _F, radii: _F, start: _I, length: _I, lo: _F, hi: _F, rmin: _F, grid: _F,
    rmse_max: float, tol: float, widen: float, valid_side: bool, rho_out: _F, theta_out: _F,
    sse_out: _F, valid_out: NDArray[np.bool_], sums_out: _F, /,
) -> None: ...
def tr_rows(
    tx: _I, rx: _I, path: _I, range_m: _F, origin: _F, half_width: _F,
    axis_key: _F, use: _I, ints: tuple[int | bool, ...], floats: tuple[float, ...],
    grid: _F, /,
) -> list[tuple[list[int], float, float, float, float, float, float, float, float, float,
                tuple[tuple[int, int], ...], bool, float, float, float]] | None: ...
def echoes(
    tx: _I, rx: _I, tof: _F, index: _I, half_separation: _F, origin: _F, axis: _F,
    half_width: _F, exclude: NDArray[np.bool_] | None, later: bool, c_scale: float,
    range_cap: float, path_out: _I, tx_out: _I, rx_out: _I, rank_out: _I, path_m_out: _F,
    range_out: _F, origin_out: _F, axis_out: _F, half_width_out: _F,
    half_separation_out: _F, /,
) -> int: ...
def tr_second(path: _I, rank: _I, first: _I, used: _I, out: _I, /) -> int: ...
