"""The motion primitives as the search sees them: body-frame sample offsets and their chords.

An expansion rotates these offsets by the node's bearing (two trig calls per expansion, none
per sample), so the search, `PlanResult.dense` and the tests share one table and one rotation.
"""

from __future__ import annotations

import math

import numpy as np

from atc_env.dynamics import DubinsAirplane
from atc_env.grid import wrap_angle


def primitive_offsets(model: DubinsAirplane, n: int) -> np.ndarray:
    """Body-frame offsets (dx, dy, dz, dphi) of each primitive's n sample points.  -> (A, n, 4)"""
    zero = np.zeros((model.n_actions, 4))
    pts = model.sample(zero, np.arange(model.n_actions), n)
    # dphi unwrapped (the turn of a primitive is below pi): rotation needs the raw increment
    pts[:, :, 3] = model.controls[:, 0][:, None] * (model.dt * np.arange(1, n + 1) / n)[None, :]
    return np.ascontiguousarray(pts)


def sample_chords(offsets: np.ndarray) -> np.ndarray:
    """(A,) 3-D chord between consecutive sample points of each primitive, metres.

    All chords of a primitive are equal (a helix is uniform), so charging chord x (1 + J) per
    sample is exactly `Cost.path_cost` on the dense path. A chord is shorter than its arc by
    (w dt / n)^2 / 24 relative at most (2.3e-4 on the hard turn); the Dubins bound is scaled
    by the smallest chord-to-arc ratio so it stays below what is charged.
    """
    return np.linalg.norm(offsets[:, 0, :3], axis=1)


def rotate_offsets(state: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Sample states of one primitive from `state`, the same arithmetic as the search.
    (4,), (n, 4)"""
    c, s = math.cos(state[3]), math.sin(state[3])
    out = np.empty_like(offsets)
    out[:, 0] = state[0] + (c * offsets[:, 0] - s * offsets[:, 1])
    out[:, 1] = state[1] + (s * offsets[:, 0] + c * offsets[:, 1])
    out[:, 2] = state[2] + offsets[:, 2]
    out[:, 3] = wrap_angle(state[3] + offsets[:, 3])
    return out
