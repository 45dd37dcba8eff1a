"""Learned costs in torch: the routing cost J_a and the separation cost J_o (paper eqs. ja, jo).

Both are linear in their features where they are positive, so the gradient of a trajectory's
cost is its feature counts and `loss = cost(expert) - cost(learner)` differentiates to expert
minus learner counts: a descent step is the paper's ascent step on the likelihood.

The planner never touches torch: `snapshot()` freezes the parameters into the array-backed
`atc_env.costs` types. `save` / `load_cost` keep a trained model as npz (cell keys, weights)
plus JSON (grid, frame, thresholds, config), both open formats.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from atc_env.costs import Cost, RoutingGrid, SeparationCylinders
from atc_env.grid import Grid, KeyIndex
from irl.features import ROUTING_RESOLUTION, TrajectoryFeatures

COST_WEIGHTS_FILE = "cost.npz"
COST_META_FILE = "cost.json"
FORMAT_VERSION = 1


class RoutingCost(nn.Module):
    """J_a: one weight per routing-grid cell seen so far; every other cell weighs `default`.

    Weights live in one dense float64 parameter (row i belongs to `index.keys[i]`); cells get
    rows through `register`, initialised to `default`, so a cell's value never jumps when it is
    first seen. The cost is clamp(w, min=0); `project_()` after each step keeps w >= 0, and since
    clamp passes the gradient at exactly 0, a weight at 0 can rise again (the authors' code made
    0 absorbing).
    """

    def __init__(self, resolution: tuple[float, float, float, float] = ROUTING_RESOLUTION, default: float = 100.0) -> None:
        super().__init__()
        if default < 0:
            raise ValueError(f"the default routing weight must be >= 0, got {default}")
        self.grid = Grid(tuple(float(r) for r in resolution))
        self.default = float(default)
        self.index = KeyIndex()
        self.weight = nn.Parameter(torch.empty(0, dtype=torch.float64))

    def __len__(self) -> int:
        return len(self.index)

    def register(self, keys: np.ndarray) -> None:
        """Give unseen cells a row at the default weight.

        Call before building a loss: growing replaces the parameter, which would cut an existing
        autograd graph off from it.
        """
        n_old = len(self.index)
        self.index.add(keys)
        n_new = len(self.index)
        if n_new > n_old:
            extra = torch.full((n_new - n_old,), self.default, dtype=torch.float64)
            self.weight = nn.Parameter(torch.cat([self.weight.detach(), extra]))

    def rows(self, keys: np.ndarray) -> torch.Tensor:
        """Rows of registered keys.  (N,) int64 -> (N,) torch int64"""
        rows = self.index.find(keys)
        if np.any(rows < 0):
            raise ValueError("routing cell not registered: call RoutingCost.register(keys) before the loss")
        return torch.from_numpy(rows)

    def forward(self, feats: TrajectoryFeatures) -> torch.Tensor:
        """J_a summed along a trajectory: sum_i key_weight_i * max(w[cell_i], 0).  -> scalar"""
        w = torch.clamp(self.weight[self.rows(feats.keys)], min=0.0)
        return torch.dot(torch.from_numpy(np.ascontiguousarray(feats.key_weights, dtype=np.float64)), w)

    def values(self, keys: np.ndarray) -> np.ndarray:
        """max(w, 0) at cells, `default` where unseen.  (N,) -> (N,)"""
        rows = self.index.find(keys)
        w = self.weight.detach().numpy()
        out = np.full(rows.shape, self.default)
        seen = rows >= 0
        out[seen] = np.maximum(w[rows[seen]], 0.0)
        return out

    @torch.no_grad()
    def project_(self) -> None:
        self.weight.clamp_(min=0.0)

    def snapshot(self) -> RoutingGrid:
        """The frozen array-backed J_a the planner reads (a copy: later steps do not leak in)."""
        return RoutingGrid.from_weights(
            self.index.keys.copy(), self.weight.detach().numpy().copy(), grid=self.grid, default=self.default
        )


class SeparationCost(nn.Module):
    """J_o: the paper's linear drop-off cylinder around each other aircraft.

    J_o = u * max(v_z - |dz|, 0) * max(v_xy - d_xy, 0), with distances and thresholds in lattice
    cells (unit_xy = 125 m, unit_z = 50 m), the units of the paper's initial thresholds of 60 and
    60 cells (7.5 km, 3 km). v_xy and v_z are parameters (cells); u is a hyperparameter.
    """

    def __init__(self, v_xy_m: float = 7500.0, v_z_m: float = 3000.0, u: float = 1.0, unit_xy: float = 125.0, unit_z: float = 50.0) -> None:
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
        """J_o summed along a trajectory and over aircraft.  weights (M,), d_xy (M, K) m, d_z (M, K) m -> scalar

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

    def __init__(self, routing: RoutingCost | None = None, separation: SeparationCost | None = None) -> None:
        super().__init__()
        self.routing = routing if routing is not None else RoutingCost()
        self.separation = separation if separation is not None else SeparationCost()

    def snapshot(self, clock: np.ndarray | None = None, positions: np.ndarray | None = None) -> Cost:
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
            "thresholds_cells": np.array([float(self.separation.v_xy.detach()), float(self.separation.v_z.detach())]),
        }

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        keys = np.asarray(arrays["keys"], dtype=np.int64)
        weights = np.asarray(arrays["weights"], dtype=np.float64)
        if keys.shape != weights.shape:
            raise ValueError(f"keys {keys.shape} and weights {weights.shape} differ in shape")
        self.routing.index = KeyIndex.from_keys(keys)
        self.routing.weight = nn.Parameter(torch.from_numpy(weights.copy()))
        v = np.asarray(arrays["thresholds_cells"], dtype=np.float64)
        with torch.no_grad():
            self.separation.v_xy.copy_(torch.tensor(v[0]))
            self.separation.v_z.copy_(torch.tensor(v[1]))

    def metadata(self) -> dict[str, Any]:
        r, s = self.routing, self.separation
        return {
            "format_version": FORMAT_VERSION,
            "routing": {
                "grid_resolution": list(r.grid.resolution),  # m, m, m, rad
                "grid_origin": [0.0, 0.0, 0.0, 0.0],  # cell = floor((s - origin) / resolution), ENU of the airport
                "default_weight": r.default,
                "n_cells": len(r),
            },
            "separation": {
                "v_xy_m": s.v_xy_m,
                "v_z_m": s.v_z_m,
                "v_xy_cells": float(s.v_xy.detach()),
                "v_z_cells": float(s.v_z.detach()),
                "u": s.u,
                "unit_xy_m": s.unit_xy,
                "unit_z_m": s.unit_z,
            },
        }

    def save(self, folder: str | Path, extra: dict[str, Any] | None = None) -> Path:
        """Write cost.npz and cost.json into `folder` (atomically); `extra` goes into the JSON
        (airport, ENU frame, training config)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        atomic_savez(folder / COST_WEIGHTS_FILE, self.state_arrays())
        meta = self.metadata()
        meta.update(extra or {})
        atomic_write_text(folder / COST_META_FILE, json.dumps(meta, indent=2))
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "LearnedCost":
        folder = Path(folder)
        npz_path, json_path = folder / COST_WEIGHTS_FILE, folder / COST_META_FILE
        for path in (npz_path, json_path):
            if not path.exists():
                raise FileNotFoundError(f"{path} not found: is {folder} a folder written by `atc-irl train`?")
        meta = json.loads(json_path.read_text())
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{json_path}: unsupported format_version {meta.get('format_version')!r}")
        r, s = meta["routing"], meta["separation"]
        model = cls(
            RoutingCost(resolution=tuple(r["grid_resolution"]), default=r["default_weight"]),
            SeparationCost(v_xy_m=s["v_xy_m"], v_z_m=s["v_z_m"], u=s["u"], unit_xy=s["unit_xy_m"], unit_z=s["unit_z_m"]),
        )
        with np.load(npz_path) as arrays:
            model.load_arrays(dict(arrays))
        return model


def load_metadata(folder: str | Path) -> dict[str, Any]:
    """The JSON side of a saved model (grid, thresholds, airport, frame, config)."""
    path = Path(folder) / COST_META_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: is {folder} a folder written by `atc-irl train`?")
    return json.loads(path.read_text())


def trained_planner(folder: str | Path):
    """The `planners.config.PlannerConfig` a model was trained with (budgets included)."""
    from irl.maxent import TrainConfig  # irl.maxent imports this module

    meta = load_metadata(folder)
    return TrainConfig.from_json(meta.get("train", {})).planner


def load_cost(folder: str | Path) -> Cost:
    """The planner-ready cost of a trained model: `planners.arastar.plan(start, goal, load_cost(DIR))`.

    J_a as a `RoutingGrid`; the learned separation thresholds ride along as `SeparationCylinders`
    with no other aircraft yet (K = 0): put other aircraft in with `with_traffic`.
    """
    model = LearnedCost.load(folder)
    cost = model.snapshot()
    # The learned cost is shaped by the planner that trained it: it plans the same way.
    settings = trained_planner(folder).search_settings()
    return Cost(routing=cost.routing, separation=model.separation.snapshot(np.zeros(1), np.zeros((0, 1, 3))),
                planner_settings=settings)


def with_traffic(cost: Cost, clock: np.ndarray, positions: np.ndarray) -> Cost:
    """The same cost with other aircraft (positions (K, T, 3) m on clock (T,) UNIX s) in its cylinders."""
    if cost.separation is None:
        raise ValueError("this cost has no separation part (path length or J_a only)")
    s = cost.separation
    cylinders = SeparationCylinders(
        clock=np.asarray(clock, dtype=np.float64), positions=np.asarray(positions, dtype=np.float64),
        v_xy=s.v_xy, v_z=s.v_z, u=s.u, unit_xy=s.unit_xy, unit_z=s.unit_z,
    )
    return dataclasses.replace(cost, separation=cylinders)


# --- atomic files ------------------------------------------------------------------------------


def atomic_write_text(path: Path, text: str) -> None:
    """Write then rename, so a crash never leaves half a file where a good one was."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
