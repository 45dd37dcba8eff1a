"""Planned paths shown in frames: what `ArrivalsParallelEnv.set_planned_path` keeps and what
`ArrivalsParallelEnv.scene` hands the renderer.

The env knows nothing of planners: a planner (planners.agents.PlannerAgent) passes its plan's
states, with their times if it has them, and each frame draws the part from the clock on.
"""

from __future__ import annotations

import numpy as np

Path = tuple[np.ndarray, np.ndarray | None]  # (N, 2) x, y m; (N,) UNIX s or None


def check_path(agent: str, states, times=None) -> Path | None:
    """A planned path as kept: (N, 2) x, y (m) of (N, >=2) states, and (N,) increasing UNIX s or
    None; None when there is nothing to draw (states None or no rows)."""
    if states is None:
        return None
    xy = np.array(states, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise ValueError(
            f"planned path of {agent}: states must be (N, >=2) with x, y first, got shape "
            f"{xy.shape}"
        )
    if xy.shape[0] == 0:
        return None
    if not np.all(np.isfinite(xy[:, :2])):
        raise ValueError(f"planned path of {agent}: x, y must be finite")
    if times is None:
        return xy[:, :2].copy(), None
    t = np.array(times, dtype=np.float64)
    if t.shape != (xy.shape[0],) or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError(
            f"planned path of {agent}: times must be ({xy.shape[0]},) finite and non-decreasing, "
            f"got shape {t.shape}"
        )
    return xy[:, :2].copy(), t


def path_from(path: Path, now: float) -> np.ndarray:
    """(N', 2) the polyline to draw at UNIX s `now`: a path without times whole; with times the
    part from `now` on, starting at its position interpolated at `now` (empty once it ended)."""
    xy, t = path
    if t is None:
        return xy
    if now > t[-1]:
        return np.zeros((0, 2))
    later = t > now
    if now <= t[0]:
        return xy
    here = [np.interp(now, t, xy[:, 0]), np.interp(now, t, xy[:, 1])]
    return np.vstack([here, xy[later]])
