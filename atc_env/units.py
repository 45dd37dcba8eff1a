"""Units and the angle wrap in one place.

SI inside the code (metres, seconds, radians); feet, knots and nautical miles only at the
edges (recorded altitudes, runway tables, labels). The separation minima and the rules built on
them live in atc_env/separation.py. The bearing wrap keeps [-pi, pi) (DESIGN.md
"Units and conventions") and is compiled, so numba kernels and numpy code share it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

NM = 1852.0  # m per nautical mile
FT = 0.3048  # m per foot
KT = NM / 3600.0  # m/s per knot
TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, inline="always")
def wrap(phi: float) -> float:
    """One angle (rad) wrapped to [-pi, pi); angles already in range come back bit-exact.

    A bearing plus one turn lies within a turn of the range: one add or subtract, not the float
    modulo (a few ns against ~30; the planner wraps a few times per successor)."""
    if -math.pi <= phi < math.pi:
        return phi
    if math.pi <= phi < 3.0 * math.pi:
        w = phi - TWO_PI
    elif -3.0 * math.pi <= phi < -math.pi:
        w = phi + TWO_PI
    else:
        w = (phi + math.pi) % TWO_PI - math.pi
    if w < -math.pi:  # rounding at the edges
        w += TWO_PI
    # For phi a hair below -pi the float modulo rounds up to 2 pi and w would be +pi.
    if w >= math.pi:
        w -= TWO_PI
    return w


@numba.vectorize(["float64(float64)"], cache=True)
def _wrap_ufunc(phi):
    return wrap(phi)


def wrap_angle(phi: np.ndarray | float) -> np.ndarray | float:
    """Radians wrapped to [-pi, pi), elementwise (the same rule as `wrap` in numba code)."""
    return _wrap_ufunc(np.asarray(phi, dtype=np.float64))
