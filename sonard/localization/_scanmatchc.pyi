"""The point-to-line ICP of the laser scan alignment (``_scanmatchc.c``): arrays are
C-contiguous float64 numpy arrays."""

import numpy as np
from numpy.typing import NDArray

_F = NDArray[np.float64]

def icp(
    scan_points: _F, scan_normals: _F, ref_points: _F, ref_normals: _F, starts: _F,
    max_dist: float, min_dist: float, iterations: int, cos_max: float, huber: float,
    x_out: _F, a_out: _F, e_out: _F, /,
) -> tuple[int, float] | None: ...
