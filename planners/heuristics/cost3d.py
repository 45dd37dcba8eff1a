"""The 3-D cost-to-go: a lower bound of the cost to a goal *region* that knows the routing cost.

`cost_to_go` is the cost-aware bound (Hybrid A*'s "holonomic with obstacles" idea, in 3-D with
the climb limit): a backward Dijkstra from the goal over a coarse x-y-z grid. Any path is cut
into pieces of horizontal length a (the coarse cell side) minus one sample spacing; a piece
that starts in cell C stays inside C's neighbour block (+-1 cell in x and y, +-k in z where k
cells cover the climb over a), and the planner charges each of its samples at least (1 + J) of
the cheapest routing cell in that block over every bearing. So
h(C) = min over neighbour chains of sum (a - spacing) * min_block(1 + J_a), with h = 0 on the
goal cells (the cells `planners.heuristics.region.goal_box` touches) dilated by one block, is
a lower bound on the planner's charge. The separation cost is >= 0 and is left out (still a
bound). The planner combines it by max with the other bounds (`planners.heuristics.kernels`).

It is computed once per (goal, cost) and cached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from atc_env.airspace import Airspace
from atc_env.routing import RoutingGrid
from atc_env.dynamics import DubinsAirplane
from atc_env.grid import EMPTY_KEY, KEY_OFFSET, key_level_nb
from planners.heuristics.region import goal_box
from planners.heuristics.tables import (
    TableCache,
    dijkstra_pop,
    dijkstra_push,
    multiple_of,
    nested_count,
    routing_digest,
    side_by_side,
    square_cell_side,
)


@dataclass(frozen=True)
class CostToGoConfig:
    """The coarse grid of the cost-aware heuristic."""

    cell_xy: float = 2000.0  # m, horizontal cell side (rounded to a multiple of the routing cell)
    cell_z: float = 250.0  # m, vertical cell side (rounded to a multiple of the routing cell)
    margin_xy: float = 20_000.0  # m, around the start-goal box
    margin_z: float = 1_500.0  # m, above and below the start and goal heights


@dataclass(frozen=True)
class CostToGo:
    """Lower bounds of the cost to go on a coarse grid; cell (i, j, k) covers
    [(i0 + i) a, (i0 + i + 1) a) x [...] x [(k0 + k) b, ...)."""

    values: np.ndarray  # (nx, ny, nz) float64, cost units (metres x (1 + J))
    origin: np.ndarray  # (3,) int64, global index of cell (0, 0, 0)
    cell: np.ndarray  # (3,) float64, m (a, a, b)
    # The same Dijkstra with each piece priced at its own cell (no neighbour block, a whole
    # cell side): an estimate, not a bound, for the greedy first pass (`greedy_guide`).
    guide: np.ndarray | None = None  # (nx, ny, nz) float64, cost units

    def lookup(self, states: np.ndarray) -> np.ndarray:
        """h at states (0 outside the grid).  (N, >=3) -> (N,)"""
        s = np.atleast_2d(states)
        idx = np.floor(s[:, :3] / self.cell).astype(np.int64) - self.origin
        inside = np.all((idx >= 0) & (idx < np.array(self.values.shape)), axis=1)
        out = np.zeros(s.shape[0])
        i = idx[inside]
        out[inside] = self.values[i[:, 0], i[:, 1], i[:, 2]]
        return out


def cost_to_go(
    routing: RoutingGrid,
    goal: np.ndarray,
    tolerance: np.ndarray,
    start: np.ndarray,
    model: DubinsAirplane = DubinsAirplane(),
    airspace: Airspace = Airspace(),
    config: CostToGoConfig = CostToGoConfig(),
    digest: str | None = None,
) -> CostToGo:
    """The cost-aware lower bound for one goal region and routing cost (cached; `digest`:
    `routing_digest(routing)` if the caller has it already)."""
    goal = np.asarray(goal, dtype=np.float64)
    start = np.asarray(start, dtype=np.float64)
    tol = np.asarray(tolerance, dtype=np.float64)
    rho = routing.grid.rho
    a = square_cell_side(routing, config.cell_xy, "cost-to-go grid")
    b = multiple_of(config.cell_z, rho[2])
    digest = digest or routing_digest(routing)
    key = (digest, tuple(goal), tuple(tol), tuple(np.round(start[:3], -3)), model, airspace, config)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit

    cell = np.array([a, a, b])
    (xlo, xhi), (ylo, yhi), (zlo, zhi) = airspace.box
    lo = np.minimum(start[:3], goal[:3]) - np.array(
        [config.margin_xy, config.margin_xy, config.margin_z]
    )
    hi = np.maximum(start[:3], goal[:3]) + np.array(
        [config.margin_xy, config.margin_xy, config.margin_z]
    )
    lo = np.maximum(lo, [xlo, ylo, zlo])
    hi = np.minimum(hi, [xhi, yhi, zhi])
    origin = np.floor(lo / cell).astype(np.int64)
    shape = np.floor(hi / cell).astype(np.int64) - origin + 1

    # The region's part of the airspace-wide table (one per routing cost, shared by its plans)
    whole, whole_origin = airspace_cheapest(routing, cell, airspace, digest)
    at = origin - whole_origin
    # (nx, ny, nz)
    unit = 1.0 + whole[at[0] : at[0] + shape[0], at[1] : at[1] + shape[1], at[2] : at[2] + shape[2]]
    assert unit.shape == tuple(shape), (
        "the region lies inside the airspace box (lo and hi are clipped to it)"
    )

    # 1.001: the charged polyline of chords climbs a hair faster per horizontal metre than the arc
    climb_per_piece = 1.001 * a / model.steepest_climb
    kz = int(math.ceil(climb_per_piece / b - 1e-12))
    # horizontal metres between charged samples (at most)
    spacing = model.speed * model.dt / model.samples
    piece = max(a - spacing, 0.0)
    box_lo, box_hi = goal_box(goal, tol)
    goal_lo = np.floor(box_lo / cell).astype(np.int64) - origin
    goal_hi = np.floor(box_hi / cell).astype(np.int64) - origin
    values, guide = side_by_side(
        lambda: _backward_dijkstra(unit, goal_lo, goal_hi, kz, piece),
        lambda: _backward_dijkstra(unit, goal_lo, goal_hi, kz, a, False),
    )
    result = CostToGo(values, origin, cell, guide)
    _CACHE.put(key, result)
    return result


def airspace_cheapest(
    routing: RoutingGrid, cell: np.ndarray, airspace: Airspace, digest: str
) -> tuple[np.ndarray, np.ndarray]:
    """Cheapest routing weight per coarse cell of the whole airspace box, over every bearing and
    the routing cells inside; a level's `default` where one of its cells may be unseen, summed
    over the levels (a sum of minima is at most the minimum of the sums: still a lower bound).
    It depends on the routing cost and the cell only, so it is built once per cost (one pass
    over the routing table per level) and every plan's region is a slice of it.
    -> ((nx, ny, nz) float64 read-only, (3,) int64 global index of cell (0, 0, 0))"""
    key = (digest, tuple(cell), airspace)
    hit = _WHOLE.get(key)
    if hit is not None:
        return hit
    rho = routing.grid.rho
    lo, hi = np.array(airspace.box).T
    origin = np.floor(lo / cell).astype(np.int64)
    shape = tuple(np.floor(hi / cell).astype(np.int64) - origin + 1)
    ratio = (cell / rho[:3]).round().astype(np.int64)
    phi_lo, phi_hi = (
        math.floor(-math.pi / rho[3]),
        math.floor(math.nextafter(math.pi, 0.0) / rho[3]),
    )
    total = None
    for level, (factor, default) in enumerate(zip(routing.factors, routing.defaults)):
        per_axis = [nested_count(int(r), int(f)) for r, f in zip(ratio, factor[:3])]
        n_phi = phi_hi // int(factor[3]) - phi_lo // int(factor[3]) + 1
        per_cell = int(np.prod(per_axis)) * n_phi
        cheapest = np.full(shape, np.inf)
        count = np.zeros(shape, dtype=np.int64)
        _scatter_cheapest(
            routing.row_keys(),
            routing.weights,
            ratio,
            origin,
            cheapest,
            count,
            level,
            routing.n_levels,
            factor[:3].copy(),
        )
        cheapest = np.where(count < per_cell, np.minimum(cheapest, default), cheapest)
        total = cheapest if total is None else total + cheapest
    total.flags.writeable = False
    _WHOLE.put(key, (total, origin))
    return total, origin


_CACHE = TableCache(32)
_WHOLE = TableCache(2)  # ~9 MB each: the current snapshot and the one before


@numba.njit(cache=True, nogil=True)
def _scatter_cheapest(row_keys, weights, ratio, origin, cheapest, count, level, n_levels, factor):
    """Per coarse cell: the smallest max(w, 0) of routing level `level`'s cells that meet it, and
    how many meet it (one pass over the routing cost's rows, `RoutingGrid.row_keys`; keys as
    `atc_env.grid.unpack_level_keys` does). A level cell `factor` base cells wide covers base
    cells i f .. i f + f - 1, so the coarse cells (i f) // ratio .. (i f + f - 1) // ratio."""
    nx, ny, nz = cheapest.shape
    for n in range(row_keys.shape[0]):
        key = row_keys[n]
        if key == EMPTY_KEY or key_level_nb(key, n_levels) != level:
            continue
        i = ((key >> 48) & 0xFFFF) - KEY_OFFSET
        j = ((key >> 32) & 0xFFFF) - KEY_OFFSET
        k = ((key >> 16) & 0xFFFF) - KEY_OFFSET
        w = max(weights[n], 0.0)
        for ci in range(
            i * factor[0] // ratio[0] - origin[0],
            (i * factor[0] + factor[0] - 1) // ratio[0] - origin[0] + 1,
        ):
            for cj in range(
                j * factor[1] // ratio[1] - origin[1],
                (j * factor[1] + factor[1] - 1) // ratio[1] - origin[1] + 1,
            ):
                for ck in range(
                    k * factor[2] // ratio[2] - origin[2],
                    (k * factor[2] + factor[2] - 1) // ratio[2] - origin[2] + 1,
                ):
                    if 0 <= ci < nx and 0 <= cj < ny and 0 <= ck < nz:
                        if w < cheapest[ci, cj, ck]:
                            cheapest[ci, cj, ck] = w
                        count[ci, cj, ck] += 1


@numba.njit(cache=True, nogil=True)
def _backward_dijkstra(unit, goal_lo, goal_hi, kz, piece, dilate=True):
    """(nx, ny, nz) cell costs -> (nx, ny, nz) lower bounds of the cost to the goal
    (`dilate` False: each piece priced at its own cell, an estimate instead of a bound)."""
    nx, ny, nz = unit.shape
    # Dilated cheapest cost: a piece starting in a cell only reaches its neighbour block.
    block = unit.copy()
    for i in range(nx if dilate else 0):  # undilated: each cell's own cost
        for j in range(ny):
            for k in range(nz):
                best = np.inf
                for di in range(max(i - 1, 0), min(i + 2, nx)):
                    for dj in range(max(j - 1, 0), min(j + 2, ny)):
                        for dk in range(max(k - kz, 0), min(k + kz + 1, nz)):
                            best = min(best, unit[di, dj, dk])
                block[i, j, k] = best
    # The edge into a cell costs piece x its block minimum whichever neighbour it comes from,
    # and Dijkstra settles cells in increasing h, so the first settled neighbour fixes a
    # cell's h: every cell is pushed once, no decrease-key.
    h = np.full(unit.shape, np.inf)
    n = nx * ny * nz
    heap_v = np.empty(n + 1)
    heap_i = np.empty(n + 1, dtype=np.int64)
    size = 0
    # Sources: the goal cells dilated by one block (a last partial piece reaches the goal).
    for i in range(max(goal_lo[0] - 1, 0), min(goal_hi[0] + 2, nx)):
        for j in range(max(goal_lo[1] - 1, 0), min(goal_hi[1] + 2, ny)):
            for k in range(max(goal_lo[2] - kz, 0), min(goal_hi[2] + kz + 1, nz)):
                h[i, j, k] = 0.0
                size = dijkstra_push(heap_v, heap_i, size, 0.0, (i * ny + j) * nz + k)
    while size > 0:
        v = heap_v[0]
        c = heap_i[0]
        size = dijkstra_pop(heap_v, heap_i, size)
        i = c // (ny * nz)
        j = (c // nz) % ny
        k = c % nz
        for di in range(max(i - 1, 0), min(i + 2, nx)):
            for dj in range(max(j - 1, 0), min(j + 2, ny)):
                for dk in range(max(k - kz, 0), min(k + kz + 1, nz)):
                    if h[di, dj, dk] == np.inf:
                        h[di, dj, dk] = v + piece * block[di, dj, dk]
                        size = dijkstra_push(
                            heap_v, heap_i, size, h[di, dj, dk], (di * ny + dj) * nz + dk
                        )
    return h
