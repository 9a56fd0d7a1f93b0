"""Small dense solves without numpy.linalg's per-call overhead.

``numpy.linalg.solve`` and ``inv`` factor with LAPACK's ``dgesv`` behind a layer of Python
checks and an ``errstate`` context (about 20 µs on a 2 × 2 or 3 × 3 system, against 5 µs for
the routine). The SLAM front end solves thousands of such systems per second (the ``similar``
χ² gate, Kalman merges, the gates of the coupled filter, ICP's normal equations); these call
``dgesv`` through scipy's LAPACK wrapper directly, as :mod:`sonard.localization.ekf` calls
``dpotrf``. Same routine, same partial pivoting: the same figures as numpy.linalg (checked to
the bit on the replays), :class:`numpy.linalg.LinAlgError` when the matrix is singular.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

FloatArray = NDArray[np.float64]
_gesv = lapack.dgesv
_EYE = {n: np.eye(n) for n in range(1, 7)}


def solve(a: FloatArray, b: FloatArray) -> FloatArray:
    """``numpy.linalg.solve(a, b)`` for one square ``a`` (b a vector or a matrix)."""
    _, _, x, info = _gesv(a, b)
    if info != 0:
        raise np.linalg.LinAlgError("Singular matrix" if info > 0 else f"dgesv: argument {-info}")
    # C order, as numpy.linalg returns it (a later product's BLAS path follows the layout)
    return np.ascontiguousarray(x, dtype=np.float64)


def inv(a: FloatArray) -> FloatArray:
    """``numpy.linalg.inv(a)`` for one square ``a`` (``dgesv`` against the identity)."""
    n = a.shape[0]
    eye = _EYE.get(n)
    return solve(a, np.eye(n) if eye is None else eye)
