"""Learned costs in torch: the routing cost J_a and the separation cost J_o (paper eqs. ja, jo).

Both are linear in their features where they are positive, so the gradient of a trajectory's
cost is its feature counts and `loss = cost(expert) - cost(learner)` differentiates to expert
minus learner counts: a descent step is the paper's ascent step on the likelihood.

The planner never touches torch: `snapshot()` freezes the parameters into the array-backed
`atc_env.costs` types. `state_arrays` / `load_arrays` are the parameters as arrays (checked by
`validate_arrays`), what a checkpoint and a model folder's cost.npz hold; irl/cost_files.py
saves and loads a trained model's cost (npz plus JSON, both open formats) and gives its
planner-ready cost (`load_cost`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numba
import numpy as np
import torch
from torch import nn

from atc_env.costs import U, UNIT_XY, UNIT_Z, V_XY, V_Z, Cost, SeparationCylinders
from atc_env.errors import InputError
from atc_env.routing import DEFAULT_WEIGHT, CoarseLevel, RoutingGrid
from atc_env.grid import EMPTY_KEY, Grid, KeyIndex, key_levels
from irl.features import ROUTING_RESOLUTION, TrajectoryFeatures


class RoutingCost(nn.Module):
    """J_a: one weight per routing-grid cell seen so far; every other cell weighs `default`.

    Weights live in one dense float64 parameter (row i belongs to `index.keys[i]`); cells get
    rows through `register`, initialised to `default`, so a cell's value never jumps when it is
    first seen. The cost is clamp(w, min=0); `project_()` after each step keeps w >= 0, and since
    clamp passes the gradient at exactly 0, a weight at 0 can rise again (the authors' code made
    0 absorbing).

    The parameter is a view of the first rows of a longer buffer that doubles when full, so a
    flight's new cells cost those cells, not a copy of the millions already seen; `touch` and
    `cost_on` let a training step run on the rows a flight touches alone (irl/updates.py).
    """

    def __init__(
        self,
        resolution: tuple[float, float, float, float] = ROUTING_RESOLUTION,
        default: float = DEFAULT_WEIGHT,
        coarse: tuple[CoarseLevel, ...] = (),
    ) -> None:
        super().__init__()
        if default < 0:
            raise ValueError(f"the default routing weight must be >= 0, got {default}")
        self.grid = Grid(tuple(float(r) for r in resolution))
        self.default = float(default)
        # coarse levels (atc_env/routing.py): keys of level l carry l; a new row starts at its
        # level's default
        self.coarse = tuple(coarse)
        self.factors = np.array(
            [(1, 1, 1, 1), *(level.factor for level in self.coarse)], dtype=np.int64
        )  # (L, 4)
        self.defaults = np.array([self.default, *(level.default for level in self.coarse)])  # (L,)
        self.index = KeyIndex()
        self._buffer = torch.empty(0, dtype=torch.float64)  # (capacity,) rows 0..n-1 are `weight`
        self._mark = np.empty(0, dtype=np.int64)  # (capacity,) -1, scratch of `touch`
        self.weight = nn.Parameter(self._buffer[:0])

    def __len__(self) -> int:
        return len(self.index)

    def register(self, keys: np.ndarray) -> np.ndarray:
        """Give unseen cells a row at the default weight.  (N,) keys -> (N,) int64 rows

        Call before building a loss: growing replaces the parameter (a longer view), which would
        cut an existing autograd graph off from it.
        """
        n_old = len(self.index)
        rows = self.index.add(keys)
        if len(self.index) > n_old:
            self._extend(len(self.index))
        return rows

    def _extend(self, n: int) -> None:
        """Rows up to n, the new ones at `default`; the buffer doubles when full (amortised O(1) a
        row)."""
        w = self.weight.detach()
        n_old = w.shape[0]
        if (
            n > self._buffer.shape[0] or w.data_ptr() != self._buffer.data_ptr()
        ):  # full, or `weight` was replaced
            buffer = torch.empty(max(n, 2 * n_old, 1024), dtype=torch.float64)
            buffer[:n_old] = w
            self._buffer = buffer
            self._mark = np.full(buffer.shape[0], -1, dtype=np.int64)
        if self.coarse:
            self._buffer[n_old:n] = torch.from_numpy(
                self.defaults[key_levels(self.index.keys[n_old:n])]
            )
        else:
            self._buffer[n_old:n] = self.default
        self.weight = nn.Parameter(self._buffer[:n])

    def load(self, keys: np.ndarray, weights: np.ndarray) -> None:
        """Replace every cell: row i is `keys[i]` (unique) at `weights[i]` (copied).  (R,), (R,)"""
        self.index = KeyIndex.from_keys(keys)
        self._buffer = torch.from_numpy(np.array(weights, dtype=np.float64))
        self._mark = np.full(self._buffer.shape[0], -1, dtype=np.int64)
        self.weight = nn.Parameter(self._buffer)

    def rows(self, keys: np.ndarray) -> torch.Tensor:
        """Rows of registered keys.  (N,) int64 -> (N,) torch int64"""
        rows = self.index.find(keys)
        if np.any(rows < 0):
            raise ValueError(
                "routing cell not registered: call RoutingCost.register(keys) before the loss"
            )
        return torch.from_numpy(rows)

    def touch(self, trajectories: list[TrajectoryFeatures]) -> tuple[np.ndarray, list[np.ndarray]]:
        """Register the trajectories' cells (in order) and gather the distinct rows they touch.

        -> rows (U,) int64 in order of first use, and per trajectory (N_j,) int64 positions of
        its keys in `rows`: `cost_on(feats_j, weight[rows], local_j)` equals `forward(feats_j)`.
        O(keys), whatever the number of cells.
        """
        every = [self.register(f.keys) for f in trajectories]
        if self._mark.shape[0] < len(self):  # `weight` was given its rows without `register`
            self._extend(len(self))
        rows, local = _distinct_rows(np.concatenate(every), self._mark)
        return rows, np.split(local, np.cumsum([r.shape[0] for r in every])[:-1])

    def cost_on(
        self, feats: TrajectoryFeatures, weight: torch.Tensor, rows: np.ndarray | torch.Tensor
    ) -> torch.Tensor:
        """J_a along a trajectory, its key i weighing `weight[rows[i]]`: sum_i key_weight_i *
        max(weight[rows_i], 0).  weight (R,), rows (N,) -> scalar"""
        rows = torch.from_numpy(rows) if isinstance(rows, np.ndarray) else rows
        w = torch.clamp(weight[rows], min=0.0)
        return torch.dot(
            torch.from_numpy(np.ascontiguousarray(feats.key_weights, dtype=np.float64)), w
        )

    def forward(self, feats: TrajectoryFeatures) -> torch.Tensor:
        """J_a summed along a trajectory: sum_i key_weight_i * max(w[cell_i], 0).  -> scalar"""
        return self.cost_on(feats, self.weight, self.rows(feats.keys))

    @torch.no_grad()
    def write_rows_(self, rows: np.ndarray, values: torch.Tensor) -> None:
        """weight[rows] = values.  (U,) int64, (U,) float64"""
        self.weight[torch.from_numpy(rows)] = values

    def values(self, keys: np.ndarray) -> np.ndarray:
        """max(w, 0) at cells, their level's default where unseen.  (N,) -> (N,)"""
        rows = self.index.find(keys)
        w = self.weight.detach().numpy()
        out = self.defaults[key_levels(keys)] if self.coarse else np.full(rows.shape, self.default)
        seen = rows >= 0
        out[seen] = np.maximum(w[rows[seen]], 0.0)
        return out

    @torch.no_grad()
    def project_(self) -> None:
        self.weight.clamp_(min=0.0)

    def snapshot(self) -> RoutingGrid:
        """The frozen array-backed J_a the planner reads (a copy: later steps do not leak in).

        The index's own hash table is copied rather than rebuilt from the keys (a rebuild hashes
        every cell again: 0.05-0.12 s at 1.3-2.5 M cells); lookups are exact either way, so the
        planner reads the same costs. `RoutingGrid.frozen` adds the planner's cell table and the
        digest its heuristic tables are cached by, once a batch rather than once a plan.
        """
        w = self.weight.detach().numpy().copy()
        return RoutingGrid.frozen(
            self.index.table_keys.copy(),
            self.index.table_rows.copy(),
            w,
            self.grid,
            self.default,
            self.coarse,
        )


@numba.njit(cache=True, nogil=True)
def _distinct_rows(rows: np.ndarray, mark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows in order of first appearance, and each entry's position among them.

    `mark` (capacity,) holds -1 everywhere and is left so: it maps a row to its position while
    the rows are scanned. A flight's 650,000 keys on 100,000 rows take 1 ms this way, against
    18 ms through a `KeyIndex` sized to them and 27 ms through `np.unique` (a sort).
    rows (N,) -> (U,), (N,)
    """
    local = np.empty(rows.shape[0], dtype=np.int64)
    distinct = np.empty(rows.shape[0], dtype=np.int64)
    n = 0
    for i in range(rows.shape[0]):
        j = mark[rows[i]]
        if j < 0:
            j = n
            mark[rows[i]] = n
            distinct[n] = rows[i]
            n += 1
        local[i] = j
    for k in range(n):
        mark[distinct[k]] = -1
    return distinct[:n].copy(), local


class SeparationCost(nn.Module):
    """J_o: the paper's linear drop-off cylinder around each other aircraft.

    J_o = u * max(v_z - |dz|, 0) * max(v_xy - d_xy, 0), with distances and thresholds in lattice
    cells (unit_xy = 125 m, unit_z = 50 m), the units of the paper's initial thresholds of 60 and
    60 cells (7.5 km, 3 km). v_xy and v_z are parameters (cells); u is a hyperparameter.
    """

    def __init__(
        self,
        v_xy_m: float = V_XY,
        v_z_m: float = V_Z,
        u: float = U,
        unit_xy: float = UNIT_XY,
        unit_z: float = UNIT_Z,
    ) -> None:
        super().__init__()
        if min(v_xy_m, v_z_m) < 0 or min(unit_xy, unit_z) <= 0 or u < 0:
            raise ValueError("thresholds and u must be >= 0 and units > 0")
        self.u = float(u)
        self.unit_xy = float(unit_xy)
        self.unit_z = float(unit_z)
        self.v_xy = nn.Parameter(torch.tensor(v_xy_m / unit_xy, dtype=torch.float64))
        self.v_z = nn.Parameter(torch.tensor(v_z_m / unit_z, dtype=torch.float64))

    @property
    def v_xy_m(self) -> float:
        return float(self.v_xy.detach()) * self.unit_xy

    @property
    def v_z_m(self) -> float:
        return float(self.v_z.detach()) * self.unit_z

    def forward(self, weights: np.ndarray, d_xy: np.ndarray, d_z: np.ndarray) -> torch.Tensor:
        """J_o summed along a trajectory and over aircraft.
        weights (M,), d_xy (M, K) m, d_z (M, K) m -> scalar

        Infinite distances (aircraft not airborne) contribute 0.
        """
        if d_xy.shape[1] == 0:
            return torch.zeros((), dtype=torch.float64)
        dxy = torch.from_numpy(np.minimum(d_xy, 1e12) / self.unit_xy)
        dz = torch.from_numpy(np.minimum(d_z, 1e12) / self.unit_z)
        pair = self.u * torch.relu(self.v_z - dz) * torch.relu(self.v_xy - dxy)  # (M, K)
        return torch.dot(torch.from_numpy(np.asarray(weights, dtype=np.float64)), pair.sum(dim=1))

    @torch.no_grad()
    def project_(self) -> None:
        self.v_xy.clamp_(min=0.0)
        self.v_z.clamp_(min=0.0)

    def snapshot(self, clock: np.ndarray, positions: np.ndarray) -> SeparationCylinders:
        """Frozen cylinders around other aircraft with known positions (K, T, 3) on `clock` (T,)."""
        return SeparationCylinders(
            clock=np.asarray(clock, dtype=np.float64),
            positions=np.asarray(positions, dtype=np.float64),
            v_xy=self.v_xy_m,
            v_z=self.v_z_m,
            u=self.u,
            unit_xy=self.unit_xy,
            unit_z=self.unit_z,
        )


class LearnedCost(nn.Module):
    """J = J_a + J_o, the two learned parts."""

    def __init__(
        self, routing: RoutingCost | None = None, separation: SeparationCost | None = None
    ) -> None:
        super().__init__()
        self.routing = routing if routing is not None else RoutingCost()
        self.separation = separation if separation is not None else SeparationCost()

    def snapshot(
        self, clock: np.ndarray | None = None, positions: np.ndarray | None = None
    ) -> Cost:
        """The planner-ready cost: J_a alone, or J_a + J_o around the given other aircraft."""
        separation = None
        if positions is not None and positions.shape[0] > 0:
            separation = self.separation.snapshot(clock, positions)
        return Cost(routing=self.routing.snapshot(), separation=separation)

    def project_(self) -> None:
        self.routing.project_()
        self.separation.project_()

    # --- persistence ---------------------------------------------------------------------------

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Everything numeric, for npz."""
        return {
            "keys": self.routing.index.keys.copy(),
            "weights": self.routing.weight.detach().numpy().copy(),
            "thresholds_cells": np.array(
                [float(self.separation.v_xy.detach()), float(self.separation.v_z.detach())]
            ),
        }

    def load_arrays(self, arrays: dict[str, np.ndarray], source: str | Path = "arrays") -> None:
        """Restore the parameters from `state_arrays()` output, validated (InputError naming
        `source`)."""
        keys, weights, thresholds = validate_arrays(arrays, source)
        self.routing.load(keys, weights)
        with torch.no_grad():
            self.separation.v_xy.copy_(torch.tensor(thresholds[0]))
            self.separation.v_z.copy_(torch.tensor(thresholds[1]))


def validate_arrays(
    arrays: dict[str, np.ndarray], source: str | Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(keys int64 (R,), weights float64 (R,), thresholds_cells (2,)) of saved parameters,
    checked."""
    for name in ("keys", "weights", "thresholds_cells"):
        if name not in arrays:
            raise InputError(
                f"array {name!r} is missing (found {', '.join(sorted(arrays)) or 'none'})", source
            )
    keys, weights, thresholds = arrays["keys"], arrays["weights"], arrays["thresholds_cells"]
    if keys.dtype.kind not in "iu" or keys.ndim != 1:
        raise InputError(
            f"keys must be a 1-D integer array, found {keys.dtype} {keys.shape}", source
        )
    for name, a in (("weights", weights), ("thresholds_cells", thresholds)):
        if a.dtype.kind not in "iuf":
            raise InputError(f"{name} must be numbers, found dtype {a.dtype}", source)
    if weights.shape != keys.shape:
        raise InputError(f"keys {keys.shape} and weights {weights.shape} differ in shape", source)
    if thresholds.shape != (2,):
        raise InputError(
            f"thresholds_cells must hold 2 values (v_xy, v_z), found shape {thresholds.shape}",
            source,
        )
    weights, thresholds = weights.astype(np.float64), thresholds.astype(np.float64)
    if not (np.all(np.isfinite(weights)) and np.all(weights >= 0)):
        raise InputError("weights must be finite and >= 0 (training projects them there)", source)
    if not (np.all(np.isfinite(thresholds)) and np.all(thresholds >= 0)):
        raise InputError(
            f"thresholds_cells must be finite and >= 0, found {thresholds.tolist()}", source
        )
    if keys.dtype.kind == "u" and keys.size and keys.max() > np.iinfo(np.int64).max:
        raise InputError("keys beyond int64", source)
    keys = keys.astype(np.int64)
    if np.any(keys == EMPTY_KEY) or np.unique(keys).shape != keys.shape:
        raise InputError("keys must be distinct routing-grid cells", source)
    return keys, weights, thresholds


def with_traffic(cost: Cost, clock: np.ndarray, positions: np.ndarray) -> Cost:
    """The same cost with other aircraft (positions (K, T, 3) m on clock (T,) UNIX s) in its
    cylinders."""
    if cost.separation is None:
        raise ValueError("this cost has no separation part (path length or J_a only)")
    s = cost.separation
    cylinders = SeparationCylinders(
        clock=np.asarray(clock, dtype=np.float64),
        positions=np.asarray(positions, dtype=np.float64),
        v_xy=s.v_xy,
        v_z=s.v_z,
        u=s.u,
        unit_xy=s.unit_xy,
        unit_z=s.unit_z,
    )
    return dataclasses.replace(cost, separation=cylinders)
