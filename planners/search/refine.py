"""Trajectory refinement: a planned state sequence -> a smooth, dense trajectory (paper Sec. III).

The planner returns one state every 30 s. `refine` threads cubic Hermite splines through them,
one per axis in time. The derivatives at the knots are the Dubins velocities, so the curve
leaves every planned state on its planned heading:

    x'(t_k) = v_k cos(phi_k),  y'(t_k) = v_k sin(phi_k),  z'(t_k) = mean of the adjacent climbs

v_k is the horizontal speed the neighbouring legs imply: a constant-turn leg of duration T that
turns by dphi has chord v T sinc(dphi / 2), so v = chord / (T sinc(dphi / 2)) recovers the
model speed exactly on primitive plans and a sensible speed on any other sequence (a recorded
flight, say). The bearing of the dense trajectory is the direction of the spline's velocity.
On rollouts of random primitives the refined path stays within a few metres horizontally and
27 m vertically of the exact primitive samples (tests/planners/test_refine.py); the vertical
error is where the climb rate switches between primitives, which a C1 spline must round off (a
knot slope 6 m/s off bends a 30 s leg by up to 6 * 30 * 4/27 = 26.7 m, half a 50 m lattice
cell). `PlanResult.refined(dt)` (planners/search/result.py) refines a plan.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from atc_env.grid import wrap_angle


def _leg_speeds(states: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Horizontal speed of each leg from its chord and turn, m/s.  (K, 4), (K,) -> (K - 1,)"""
    chord = np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1)
    turn = wrap_angle(np.diff(states[:, 3]))
    return chord / (np.diff(times) * np.sinc(turn / (2 * np.pi)))  # np.sinc(x) = sin(pi x)/(pi x)


def _knot_mean(leg_values: np.ndarray) -> np.ndarray:
    """Per-knot mean of the legs on either side (one leg at the ends).  (K - 1,) -> (K,)"""
    out = np.empty(leg_values.shape[0] + 1)
    out[0], out[-1] = leg_values[0], leg_values[-1]
    out[1:-1] = 0.5 * (leg_values[:-1] + leg_values[1:])
    return out


def refine(states: np.ndarray, times: np.ndarray, dt: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth dense trajectory through planned states.

    states (K, 4) [x, y, z, phi] in m and rad, K >= 2; times (K,) s, strictly increasing;
    dt: spacing of the dense samples, s. Returns (dense_states (M, 4), dense_times (M,)) on
    times[0] + k dt, with every planned time included, so the planned states are rows of it.
    """
    s = np.asarray(states, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 4 or s.shape[0] < 2:
        raise ValueError(f"states must be (K, 4) with K >= 2, got shape {s.shape}")
    if t.shape != (s.shape[0],):
        raise ValueError(f"times must be ({s.shape[0]},) to match states, got shape {t.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(t))):
        raise ValueError("states and times must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("times must be strictly increasing")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt}")

    speed = _knot_mean(_leg_speeds(s, t))  # (K,)
    climb = _knot_mean(np.diff(s[:, 2]) / np.diff(t))  # (K,)
    splines = [
        CubicHermiteSpline(t, s[:, 0], speed * np.cos(s[:, 3])),
        CubicHermiteSpline(t, s[:, 1], speed * np.sin(s[:, 3])),
        CubicHermiteSpline(t, s[:, 2], climb),
    ]
    grid = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt)) + 1)
    # drop grid times that only differ from a planned time by rounding, then merge
    idx = np.clip(np.searchsorted(t, grid), 1, t.size - 1)
    nearest = np.minimum(np.abs(grid - t[idx - 1]), np.abs(grid - t[idx]))  # to a planned time
    dense_t = np.union1d(grid[nearest > 1e-6 * dt], t)  # sorted, the planned times exactly
    out = np.empty((dense_t.shape[0], 4))
    for axis, spline in enumerate(splines):
        out[:, axis] = spline(dense_t)
    vx, vy = splines[0](dense_t, 1), splines[1](dense_t, 1)
    out[:, 3] = np.arctan2(vy, vx)
    out[:, 3] = wrap_angle(out[:, 3])  # arctan2 can return +pi
    return out, dense_t
