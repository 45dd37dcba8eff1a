"""The cost of a state, J = J_a + J_o (paper eq. 7-9), as plain arrays and numba kernels.

The planner charges each motion primitive its path length times (1 + J), sampled along the
primitive; the environment's reward and drawing read the same values. Three pieces:

- `RoutingGrid` (J_a, atc_env/routing.py): learned weights on a sparse 4-D grid, at one
  resolution (the paper's) or several summed; every cell without a weight weighs its level's
  default (100 in all for the paper's grid).
- `SeparationCylinders` (J_o): the paper's cylinder around every other aircraft at the same
  time, u * max(v_z - |dz|, 0) / unit_z * max(v_xy - d_xy, 0) / unit_xy, distances counted in
  lattice cells as the paper's thresholds are (60 cells each at the initial 7.5 km / 3 km).
  Other aircraft move on a clock; their positions are interpolated linearly in time, and an
  aircraft contributes nothing where either bracketing sample is NaN or outside the clock.
  Optional hard minima (`hard_xy`, `hard_z`, e.g. the 3 NM / 1,000 ft of
  atc_env/separation.py): a position closer than both to aircraft k at a time >= `hard_from[k]`
  costs +inf, so the planner never expands it (a hard constraint under the soft cylinder).
  `hard_from` lets a plan leave a minimum it starts in (planners/agents/agent.py sets it); -inf
  (the default) makes it hard throughout.
- `Cost(routing=None, separation=None)`: the composition; `Cost()` is path length only.

`Cost.arrays()` flattens a cost into the tuple of arrays that `cost_rate_nb(x, y, z, phi, t,
*arrays)` takes, so a numba search loop evaluates J per sample point without Python objects.
It snapshots J_a into one open-addressing table whose rows hold a cell's key beside its value:
a search looks up J_a at every sample of every primitive (150 lookups an expansion), and one
cache line a lookup instead of three (key, row, weight) is what a learned-cost search runs at.
A learner's snapshot (`RoutingGrid.frozen`) carries that table ready, built once for every plan
that reads it.
No torch here: `irl` produces these types from its parameters through a frozen snapshot.
The paper's cylinder numbers are defined once below (its grid and unseen-cell weight in
atc_env/routing.py); every default that spells them imports them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np

from atc_env.routing import OFF_PARAMS, RoutingGrid, cell_table, empty_cell_table, routing_rate_nb

V_XY = 7500.0  # m, horizontal radius of the J_o cylinder (paper: 60 cells of UNIT_XY)
V_Z = 3000.0  # m, half-height of the J_o cylinder (paper: 60 cells of UNIT_Z)
UNIT_XY = 125.0  # m per horizontal distance unit of J_o (the lattice cell)
UNIT_Z = 50.0  # m per vertical distance unit of J_o (the lattice cell)
U = 1.0  # scale of J_o (dimensionless; a hyper-parameter in the paper)
# Slots of `sep_params`, the flat parameter array of `separation_rate_nb`. The hard-minimum
# slots exist only when hard minima are on; SEP_HARD_FROM is followed by one time per aircraft.
SEP_ON, SEP_V_XY, SEP_V_Z, SEP_U, SEP_UNIT_XY, SEP_UNIT_Z = range(6)
SEP_HARD_ON, SEP_HARD_XY, SEP_HARD_Z, SEP_HARD_FROM = 6, 7, 8, 9


@dataclass(frozen=True)
class SeparationCylinders:
    """J_o against other aircraft whose positions are known on a clock."""

    clock: np.ndarray  # (T,) UNIX s, strictly increasing
    positions: np.ndarray  # (K, T, 3) m, x y z of each other aircraft; NaN where not airborne
    v_xy: float = V_XY  # m, horizontal radius of the cylinder
    v_z: float = V_Z  # m, half-height of the cylinder
    u: float = U  # scale (a hyper-parameter in the paper)
    unit_xy: float = UNIT_XY  # m per horizontal distance unit (the lattice cell)
    unit_z: float = UNIT_Z  # m per vertical distance unit (the lattice cell)
    hard_xy: float | None = None  # m, hard horizontal minimum (None: no hard minima)
    hard_z: float | None = None  # m, hard vertical minimum
    hard_from: np.ndarray | None = None  # (K,) UNIX s from which each minimum is hard; None: always

    def __post_init__(self) -> None:
        clock = np.asarray(self.clock)
        pos = np.asarray(self.positions)
        if (self.hard_xy is None) != (self.hard_z is None):
            raise ValueError("give both hard_xy and hard_z (the hard minima) or neither")
        if self.hard_xy is not None and not (
            self.hard_xy >= 0 and self.hard_z >= 0 and math.isfinite(self.hard_xy + self.hard_z)
        ):
            raise ValueError(
                f"hard minima must be finite and >= 0 m, got {self.hard_xy}, {self.hard_z}"
            )
        if self.hard_from is not None:
            hf = np.asarray(self.hard_from, dtype=np.float64)
            if hf.shape != (pos.shape[0],) or np.any(np.isnan(hf)):
                raise ValueError(
                    "hard_from must hold one time (UNIX s, -inf allowed) per aircraft, "
                    f"got shape {hf.shape}"
                )
        if clock.ndim != 1 or clock.dtype != np.float64 or clock.shape[0] < 1:
            raise ValueError("clock must be a non-empty 1-D float64 array")
        if np.any(np.diff(clock) <= 0) or not np.all(np.isfinite(clock)):
            raise ValueError("clock must be finite and strictly increasing")
        if pos.ndim != 3 or pos.shape[1:] != (clock.shape[0], 3) or pos.dtype != np.float64:
            raise ValueError(
                f"positions must be float64 (K, {clock.shape[0]}, 3), got {pos.dtype} {pos.shape}"
            )
        for name in ("v_xy", "v_z", "u"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)}")
        if not (self.unit_xy > 0 and self.unit_z > 0):
            raise ValueError("unit_xy and unit_z must be positive")

    def params(self) -> np.ndarray:
        """[on, v_xy, v_z, u, unit_xy, unit_z] (6,), then with hard minima [1, hard_xy, hard_z,
        hard_from (K,)] (the SEP_* slots), for `cost_rate_nb`."""
        soft = [1.0, self.v_xy, self.v_z, self.u, self.unit_xy, self.unit_z]
        if self.hard_xy is None:
            return np.array(soft)
        k = self.positions.shape[0]
        hard_from = (
            np.full(k, -np.inf)
            if self.hard_from is None
            else np.asarray(self.hard_from, dtype=np.float64)
        )
        return np.concatenate([soft, [1.0, self.hard_xy, self.hard_z], hard_from])

    def values(self, states: np.ndarray, times: np.ndarray) -> np.ndarray:
        """J_o of states at times (UNIX s).  (N, >=3), (N,) -> (N,)"""
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        t = np.broadcast_to(np.asarray(times, dtype=np.float64), (s.shape[0],))
        return _separation_many(
            s, np.ascontiguousarray(t), self.params(), self.clock, self.positions
        )


class CostArrays(NamedTuple):
    """The flat arrays `cost_rate_nb` takes after (x, y, z, phi, t)."""

    route_params: (
        np.ndarray
    )  # (7 + 5 L,) atc_env.routing's ROUTE_* slots: on, base cell, defaults, levels
    cell_keys: np.ndarray  # (C,) int64, a view of column 0 of one (C, 2) table (EMPTY_KEY if free)
    cell_values: (
        np.ndarray
    )  # (C,) float64, column 1 of the same table: max(w, 0) of the slot's cell
    sep_params: np.ndarray  # (6,) [on, v_xy, v_z, u, unit_xy, unit_z], + hard minima (SEP_* slots)
    clock: np.ndarray  # (T,) float64
    positions: np.ndarray  # (K, T, 3) float64


@dataclass(frozen=True)
class Cost:
    """J = J_a + J_o; either part may be None. `Cost()` charges path length only.

    `planner_settings`: how the model that learned this cost searched (a JSON dict of
    `planners.search.config.PlannerConfig` fields, budgets excluded; `irl.load_cost` fills it),
    so planning under the cost searches as its training did. Plain data: atc_env knows no planner.
    `airport`: the ICAO code of the airport the cost was learned at (its cells lie in that
    airport's east-north-up frame; `irl.load_cost` fills it, and the environments refuse a cost
    of another airport); None: bound to no airport.
    """

    routing: RoutingGrid | None = None
    separation: SeparationCylinders | None = None
    planner_settings: dict | None = field(default=None, compare=False, hash=False)
    airport: str | None = field(default=None, compare=False, hash=False)

    @property
    def time_dependent(self) -> bool:
        """Whether J depends on time (a separation part with at least one other aircraft)."""
        return self.separation is not None and self.separation.positions.shape[0] > 0

    def rate(self, states: np.ndarray, times: np.ndarray | None = None) -> np.ndarray:
        """J at states (and times, UNIX s, needed with a separation cost).  (N, 4), (N,) -> (N,)"""
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        out = np.zeros(s.shape[0])
        if self.routing is not None:
            out += self.routing.values(s)
        if self.time_dependent:
            if times is None:
                raise ValueError("a separation cost depends on time: pass times")
            out += self.separation.values(s, times)
        return out

    def path_cost(self, states: np.ndarray, times: np.ndarray | None = None) -> float:
        """sum_i |p_{i+1} - p_i| (3-D) * (1 + J(s_{i+1}, t_{i+1})).  (M, 4), (M,) -> float"""
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        if s.shape[0] < 2:
            return 0.0
        step = np.linalg.norm(np.diff(s[:, :3], axis=0), axis=1)
        t_next = None if times is None else np.asarray(times, dtype=np.float64)[1:]
        return float(np.sum(step * (1.0 + self.rate(s[1:], t_next))))

    def arrays(self) -> CostArrays:
        """Flatten into the arrays `cost_rate_nb` reads (absent parts are switched off)."""
        r = self.routing
        if r is None:
            route, table = OFF_PARAMS.copy(), empty_cell_table()
        else:
            route = r.params()
            table = (
                r.cell_table
                if r.cell_table is not None
                else cell_table(r.table_keys, r.table_rows, r.weights)
            )
        keys, values = table[:, 0], table.view(np.float64)[:, 1]
        sep = self.separation
        if sep is None:
            sep_params = np.zeros(6)
            clock = np.zeros(1)
            positions = np.zeros((0, 1, 3))
        else:
            sep_params, clock, positions = sep.params(), sep.clock, sep.positions
        return CostArrays(route, keys, values, sep_params, clock, positions)


@numba.njit(cache=True, inline="always")
def separation_rate_nb(x, y, z, t, sep_params, clock, positions) -> float:
    """J_o at one position and time: the paper's cylinder summed over the other aircraft."""
    n_t = clock.shape[0]
    if t < clock[0] or t > clock[n_t - 1]:
        return 0.0
    i = np.searchsorted(clock, t, side="right") - 1
    if i >= n_t - 1:
        i = n_t - 2
    if i < 0:  # a one-sample clock: only its instant counts
        i = 0
        frac = 0.0
        j = 0
    else:
        j = i + 1
        frac = (t - clock[i]) / (clock[j] - clock[i])
    v_xy, v_z, u, unit_xy, unit_z = (
        sep_params[1],
        sep_params[2],
        sep_params[3],
        sep_params[4],
        sep_params[5],
    )
    hard = sep_params.shape[0] > SEP_HARD_ON and sep_params[SEP_HARD_ON] != 0.0
    total = 0.0
    for k in range(positions.shape[0]):
        ox = positions[k, i, 0] + frac * (positions[k, j, 0] - positions[k, i, 0])
        oy = positions[k, i, 1] + frac * (positions[k, j, 1] - positions[k, i, 1])
        oz = positions[k, i, 2] + frac * (positions[k, j, 2] - positions[k, i, 2])
        if not (math.isfinite(ox) and math.isfinite(oy) and math.isfinite(oz)):
            continue  # not airborne at one of the bracketing samples
        if hard and t >= sep_params[SEP_HARD_FROM + k] and abs(z - oz) < sep_params[SEP_HARD_Z]:
            if (x - ox) ** 2 + (y - oy) ** 2 < sep_params[SEP_HARD_XY] ** 2:
                return math.inf  # inside a hard minimum: never expanded
        gap_z = v_z - abs(z - oz)
        if gap_z <= 0.0:
            continue
        gap_xy = v_xy - math.sqrt((x - ox) ** 2 + (y - oy) ** 2)
        if gap_xy <= 0.0:
            continue
        total += u * (gap_z / unit_z) * (gap_xy / unit_xy)
    return total


@numba.njit(cache=True, nogil=True)
def cost_rate_nb(
    x, y, z, phi, t, route_params, cell_keys, cell_values, sep_params, clock, positions
) -> float:
    """J = J_a + J_o at one state (x, y, z, phi) and time t, from `Cost.arrays()`."""
    j = 0.0
    if route_params[0] != 0.0:
        j += routing_rate_nb(x, y, z, phi, route_params, cell_keys, cell_values)
    if sep_params[0] != 0.0:
        j += separation_rate_nb(x, y, z, t, sep_params, clock, positions)
    return j


@numba.njit(cache=True, nogil=True)
def _separation_many(states, times, sep_params, clock, positions):
    out = np.empty(states.shape[0])
    for n in range(states.shape[0]):
        out[n] = separation_rate_nb(
            states[n, 0], states[n, 1], states[n, 2], times[n], sep_params, clock, positions
        )
    return out


@numba.njit(cache=True, nogil=True)
def cost_rates_nb(
    states, times, route_params, cell_keys, cell_values, sep_params, clock, positions
):
    """`cost_rate_nb` over many states.  (N, 4), (N,) -> (N,)"""
    out = np.empty(states.shape[0])
    for n in range(states.shape[0]):
        out[n] = cost_rate_nb(
            states[n, 0],
            states[n, 1],
            states[n, 2],
            states[n, 3],
            times[n],
            route_params,
            cell_keys,
            cell_values,
            sep_params,
            clock,
            positions,
        )
    return out
