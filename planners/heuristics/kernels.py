"""The planner's heuristic, compiled: lower bounds of the cost from a state to the goal region.

h(s) is the max of
- the straight line to the goal box, the climb bound (the height still to lose or gain takes
  |dz| / climb rate seconds of flight) and the turn bound (R per radian still to turn), each
  times (1 + the cheapest J_a anywhere);
- the Dubins airplane lower bound to a virtual target ahead of the region
  (`planners.heuristics.region.region_target`), likewise scaled; evaluated lazily by the
  search, when a record reaches the top of OPEN (most generated records never do);
- with a routing cost, the coarse cost-to-go tables: the 3-D (x, y, z) one
  (`planners.heuristics.cost3d`) and the heading-aware (x, y, bearing) one
  (`planners.heuristics.heading`), as `PlannerConfig.heuristic` selects.

Every piece is a lower bound, so their max is one. The parameters travel to the compiled search
as one flat float64 array; `H_*` names its slots.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from atc_env.costs import Cost
from atc_env.units import wrap
from planners.heuristics.cost3d import cost_to_go
from planners.heuristics.dubins import dubins_airplane_lower_bound_nb
from planners.heuristics.heading import heading_cost_to_go, heading_lookup_nb
from planners.heuristics.region import region_target
from planners.heuristics.tables import routing_digest
from planners.primitives import primitive_offsets, sample_chords

# Slots of the flat heuristic parameter array `hp`.
H_GOAL = 0  # 4: goal x, y, z, phi
H_TOL = 4  # 4: goal tolerance x, y, z, phi
H_TARGET = 8  # 4: virtual Dubins target ahead of the region
H_REGION_C = 12  # max over the region of the Dubins length to the target (m)
H_SPEED, H_TURN, H_CLIMB = 13, 14, 15  # model: m/s, rad/s, m/s
H_GRID3D_ON = 16  # 1.0 when the 3-D cost-to-go is on
H_GRID3D_CELL = 17  # 3: its cell sides, m
H_GRID3D_ORIGIN = 20  # 3: global index of its cell (0, 0, 0)
H_DUBINS_SCALE = 23  # (1 + cheapest J) x the smallest chord-to-arc ratio
H_LINE_SCALE = 24  # (1 + cheapest J)
H_M_PER_M_Z = 25  # horizontal metres flown per metre of height change
H_M_PER_RAD = 26  # horizontal metres flown per radian of turn
H_HCHORD_SCALE = 27  # (1 + cheapest J) x the smallest horizontal chord-to-arc ratio
H_HEADING_ON = 28  # 1.0 when the heading table is on
H_HEADING_CELL = 29  # its cell side, m
H_HEADING_ORIGIN = 30  # 2: global index of its cell (0, 0)
H_HEADING_BINS = 32  # its bearing bins
H_GUIDE_ON = 33  # 1.0 during the guided pass: the rest is priced by the tables' guides, not metres
N_HP = 34

HEURISTICS = ("geometric", "cost3d", "heading")  # PlannerConfig.heuristic choices


@numba.njit(cache=True, inline="always")
def goal_gaps(x, y, z, phi, hp):
    """Straight-line metres to the goal box, and the height (m) and bearing (rad) still outside
    its bands: the shared start of `cheap_heuristic` and `length_bound`."""
    ex = max(abs(x - hp[H_GOAL]) - hp[H_TOL], 0.0)
    ey = max(abs(y - hp[H_GOAL + 1]) - hp[H_TOL + 1], 0.0)
    ez = max(abs(z - hp[H_GOAL + 2]) - hp[H_TOL + 2], 0.0)
    ephi = max(abs(wrap(phi - hp[H_GOAL + 3])) - hp[H_TOL + 3], 0.0)
    return math.sqrt(ex * ex + ey * ey + ez * ez), ez, ephi


@numba.njit(cache=True, inline="always")
def cheap_heuristic(x, y, z, phi, hp, grid3d, heading):
    """Straight line to the goal box, the climb and turn bounds, and the cost-to-go tables.

    Climb and turn: the aircraft flies `speed` horizontally while its height changes at most
    `climb` and its bearing at most `turn`, so reaching the region's height band takes at least
    ez / climb seconds and its bearing band dphi / turn seconds: that many seconds of flight,
    v t horizontal metres, each charged at least (1 + cheapest J). Near the goal these are
    16.7x (height) and R x (bearing) stronger than the straight line."""
    line, ez, ephi = goal_gaps(x, y, z, phi, hp)
    h = line * hp[H_LINE_SCALE]
    if ez > 0.0:
        h = max(h, ez * hp[H_M_PER_M_Z] * hp[H_HCHORD_SCALE])
    if ephi > 0.0:
        h = max(h, ephi * hp[H_M_PER_RAD] * hp[H_HCHORD_SCALE])
    if hp[H_GRID3D_ON] != 0.0:
        h = max(h, _grid3d_lookup(x, y, z, hp, grid3d))
    if hp[H_HEADING_ON] != 0.0:
        v = heading_lookup_nb(
            x,
            y,
            phi,
            heading,
            int(hp[H_HEADING_ORIGIN]),
            int(hp[H_HEADING_ORIGIN + 1]),
            hp[H_HEADING_CELL],
            int(hp[H_HEADING_BINS]),
        )
        h = max(h, v)
    return h


@numba.njit(cache=True, inline="always")
def dubins_heuristic(x, y, z, phi, hp):
    """The Dubins airplane bound to the region (see planners.heuristics.region.region_target)."""
    d = (
        dubins_airplane_lower_bound_nb(
            x,
            y,
            z,
            phi,
            hp[H_TARGET],
            hp[H_TARGET + 1],
            hp[H_TARGET + 2],
            hp[H_TARGET + 3],
            hp[H_SPEED],
            hp[H_TURN],
            hp[H_CLIMB],
        )
        - hp[H_REGION_C]
    )
    return d * hp[H_DUBINS_SCALE]


@numba.njit(cache=True, nogil=True)
def full_heuristic(x, y, z, phi, hp, grid3d, heading):
    """The full heuristic: max of the cheap bounds and the Dubins bound."""
    return max(
        cheap_heuristic(x, y, z, phi, hp, grid3d, heading), dubins_heuristic(x, y, z, phi, hp)
    )


@numba.njit(cache=True, inline="always")
def _grid3d_lookup(x, y, z, hp, table):
    i = int(math.floor(x / hp[H_GRID3D_CELL])) - int(hp[H_GRID3D_ORIGIN])
    j = int(math.floor(y / hp[H_GRID3D_CELL + 1])) - int(hp[H_GRID3D_ORIGIN + 1])
    k = int(math.floor(z / hp[H_GRID3D_CELL + 2])) - int(hp[H_GRID3D_ORIGIN + 2])
    if 0 <= i < table.shape[0] and 0 <= j < table.shape[1] and 0 <= k < table.shape[2]:
        return table[i, j, k]
    return 0.0


@numba.njit(cache=True, inline="always")
def greedy_guide(x, y, z, phi, hp, guide, guide3d):
    """What the greedy first pass prices the rest at: with the tables' guides on, the larger of
    the heading guide (knows bearing) and the 3-D guide (knows height), in cost units; else the
    metres still to fly (`length_bound`; the pass multiplies them by its weight)."""
    if hp[H_GUIDE_ON] != 0.0:
        v = heading_lookup_nb(
            x,
            y,
            phi,
            guide,
            int(hp[H_HEADING_ORIGIN]),
            int(hp[H_HEADING_ORIGIN + 1]),
            hp[H_HEADING_CELL],
            int(hp[H_HEADING_BINS]),
        )
        return max(v, _grid3d_lookup(x, y, z, hp, guide3d))
    return length_bound(x, y, z, phi, hp)


@numba.njit(cache=True, inline="always")
def length_bound(x, y, z, phi, hp):
    """Metres still to fly (straight line, climb and turn bounds; no cost): the greedy pass's
    guide."""
    d, ez, ephi = goal_gaps(x, y, z, phi, hp)
    if ez > 0.0:
        d = max(d, ez * hp[H_M_PER_M_Z])
    if ephi > 0.0:
        d = max(d, ephi * hp[H_M_PER_RAD])
    return d


def heuristic_params(
    start: np.ndarray, goal: np.ndarray, cost: Cost, config
) -> tuple[np.ndarray, ...]:
    """The flat parameters the compiled heuristic reads, the 3-D table, the heading table and
    its guide ((1, 1, 1) arrays when off).  `config` is a `planners.search.config.PlannerConfig`."""
    model = config.model
    tol = np.asarray(config.goal_tolerance, dtype=np.float64)
    target, region_c = region_target(goal, tol, model)
    offsets = primitive_offsets(model, model.samples)
    seg = sample_chords(offsets)
    hp = np.zeros(N_HP)
    hp[H_GOAL : H_GOAL + 4], hp[H_TOL : H_TOL + 4] = goal, tol
    hp[H_TARGET : H_TARGET + 4], hp[H_REGION_C] = target, region_c
    # a slow primitive flies the same arc and gradient (atc_env/dynamics.py): the same bounds
    hp[H_SPEED], hp[H_TURN], hp[H_CLIMB] = model.speed, model.max_turn_rate, model.max_climb_rate
    hp[H_M_PER_M_Z] = model.steepest_climb
    hp[H_M_PER_RAD] = model.min_turn_radius if model.max_turn_rate > 0 else math.inf
    # Every charged metre costs at least (1 + the cheapest J_a anywhere): scale the length
    # bounds by it (101x for an untrained cost where every cell weighs the default 100).
    floor = 1.0
    if cost.routing is not None:
        floor += cost.routing.cheapest_rate()
    hp[H_DUBINS_SCALE] = floor * float(np.min(seg * model.samples / model.primitive_lengths()))
    hp[H_LINE_SCALE] = floor  # the straight line is never longer than the chords
    # v t horizontal metres are flown as horizontal chords, shorter than the arcs by this ratio
    hchord = np.linalg.norm(offsets[:, 0, :2], axis=1)
    hp[H_HCHORD_SCALE] = floor * float(
        np.min(hchord * model.samples / (model.controls[:, 2] * model.dt))
    )
    grid3d = np.zeros((1, 1, 1))
    heading = guide = guide3d = np.zeros((1, 1, 1))
    tables = cost.routing is not None and (config.heuristic != "geometric" or config.guided_pass)
    digest = routing_digest(cost.routing) if tables else None  # one per plan, for both tables
    if tables:
        ctg = cost_to_go(
            cost.routing, goal, tol, start, model, config.airspace, config.cost_to_go, digest
        )
        grid3d, guide3d = ctg.values, ctg.guide
        hp[H_GRID3D_ON] = (
            1.0 if config.heuristic != "geometric" else 0.0
        )  # the bound; the guide either way
        hp[H_GRID3D_CELL : H_GRID3D_CELL + 3] = ctg.cell
        hp[H_GRID3D_ORIGIN : H_GRID3D_ORIGIN + 3] = ctg.origin
    if tables and (config.heuristic == "heading" or config.guided_pass):
        table = heading_cost_to_go(
            cost.routing, goal, tol, model, config.airspace, config.heading_table, digest
        )
        heading = table.values
        hp[H_HEADING_ON] = (
            1.0 if config.heuristic == "heading" else 0.0
        )  # the bound; the guide either way
        hp[H_HEADING_CELL] = table.cell
        hp[H_HEADING_ORIGIN : H_HEADING_ORIGIN + 2] = table.origin
        hp[H_HEADING_BINS] = table.bins
        guide = table.guide  # the search switches it on for the guided pass (H_GUIDE_ON)
    return hp, grid3d, heading, guide, guide3d
