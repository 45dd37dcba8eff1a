"""The goal region as the heuristics see it: its box, and the Dubins target ahead of it.

`goal_box` is the region's x-y-z box; both cost-to-go tables find their source cells (h = 0)
from it: the 3-D table (`planners.heuristics.cost3d`) as the cells the box touches, dilated
by one neighbour block, the heading table (`planners.heuristics.heading`) as the cells within
one piece of it.

`region_target`: the Dubins airplane distance to the goal *state* is not a lower bound on the
distance to the goal *region* (an aircraft already 400 m abeam the goal, same heading, is
inside the region, yet needs a 25 km loop to reach the exact goal state). By the triangle
inequality of the true shortest-path length D, for any state g' in the region and any target
t, D(s, g') >= D(s, t) - D(g', t). Put t a distance L = 2 R ahead of the goal along its
heading: every g' reaches t on a gentle S-curve whose exact length (the climb of at most the
region's height fits) is sqrt(d_car^2 + dz^2). So h(s) = LB(s, t) - C with C = max over the
region of D(g', t), taken over a dense sample of the region plus a margin for the spacing
(Dubins length moves at most ~1 m per metre of position and ~R m per radian of heading), and
LB the admissible Dubins airplane bound.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from atc_env.dynamics import DubinsAirplane
from planners.heuristics.dubins import dubins_airplane_lower_bound_nb


def goal_box(goal: np.ndarray, tolerance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The goal region's x-y-z box: its lower and upper corners, m.  (4,), (4,) -> (3,), (3,)"""
    goal = np.asarray(goal, dtype=np.float64)
    tol = np.asarray(tolerance, dtype=np.float64)
    return goal[:3] - tol[:3], goal[:3] + tol[:3]


def region_target(
    goal: np.ndarray, tolerance: np.ndarray, model: DubinsAirplane
) -> tuple[np.ndarray, float]:
    """The virtual target t ahead of the goal and C = max_region D(g', t) (m).  (4,), (4,)"""
    goal = np.asarray(goal, dtype=np.float64)
    tol = np.asarray(tolerance, dtype=np.float64)
    radius = model.min_turn_radius
    lead = 2.0 * radius
    target = goal.copy()
    target[0] += lead * math.cos(goal[3])
    target[1] += lead * math.sin(goal[3])
    n_xy, n_z, n_phi = 21, 3, 17
    worst = _region_max(
        goal, tol, target, n_xy, n_z, n_phi, model.speed, model.max_turn_rate, model.max_climb_rate
    )
    # Between samples the length can exceed the sampled maximum by the spacing times its slope.
    spacing_xy = 2.0 * max(tol[0], tol[1]) / (n_xy - 1)
    spacing_phi = 2.0 * tol[3] / (n_phi - 1)
    margin = math.sqrt(2.0) * spacing_xy / 2.0 + radius * spacing_phi / 2.0 + tol[2] / (n_z - 1)
    return target, worst + margin


@numba.njit(cache=True, nogil=True)
def _region_max(goal, tol, target, n_xy, n_z, n_phi, speed, turn, climb):
    worst = 0.0
    for i in range(n_xy):
        x = goal[0] - tol[0] + 2.0 * tol[0] * i / (n_xy - 1)
        for j in range(n_xy):
            y = goal[1] - tol[1] + 2.0 * tol[1] * j / (n_xy - 1)
            for k in range(n_z):
                z = goal[2] - tol[2] + 2.0 * tol[2] * k / (n_z - 1)
                for m in range(n_phi):
                    phi = goal[3] - tol[3] + 2.0 * tol[3] * m / (n_phi - 1)
                    d = dubins_airplane_lower_bound_nb(
                        x, y, z, phi, target[0], target[1], target[2], target[3], speed, turn, climb
                    )
                    worst = max(worst, d)
    return worst
