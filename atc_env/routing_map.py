"""What drawings read of a routing cost: each level's weighted cells, and J_a's cheapest value
above x-y columns (the background of the rendered J_a map, atc_env/envs/render.py)."""

from __future__ import annotations

import numpy as np

from atc_env.grid import EMPTY_KEY, unpack_level_keys
from atc_env.routing import RoutingGrid


def level_cells(routing: RoutingGrid) -> list[np.ndarray]:
    """Cells (in each level's own indices) and max(w, 0) of each level's weighted cells.
    -> [(R_l, 5) float64: ix, iy, iz, iphi, value, per level]"""
    keys, rows = np.asarray(routing.table_keys), np.asarray(routing.table_rows)
    used = keys != EMPTY_KEY
    levels, cells = unpack_level_keys(keys[used], routing.n_levels)
    w = np.maximum(np.asarray(routing.weights, dtype=np.float64)[rows[used]], 0.0)
    table = np.column_stack([cells.astype(np.float64), w])
    return [table[levels == level] for level in range(routing.n_levels)]


def column_cheapest(routing: RoutingGrid, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
    """J_a's cheapest value over heights and bearings above base x-y columns, summed over the
    levels (each level's smallest weight above the column, or its default): the background of
    drawings. ix (W,), iy (H,) base column indices -> (H, W)"""
    ix, iy = np.asarray(ix, dtype=np.int64), np.asarray(iy, dtype=np.int64)
    value = None
    for cells, factor, default in zip(level_cells(routing), routing.factors, routing.defaults):
        lx, ly = ix // factor[0], iy // factor[1]  # the level's columns
        lo_x, lo_y = lx.min(), ly.min()
        best = np.full((lx.max() - lo_x + 1, ly.max() - lo_y + 1), float(default))
        cx, cy = cells[:, 0].astype(np.int64), cells[:, 1].astype(np.int64)
        inside = (cx >= lo_x) & (cx <= lx.max()) & (cy >= lo_y) & (cy <= ly.max())
        np.minimum.at(best, (cx[inside] - lo_x, cy[inside] - lo_y), cells[inside, 4])
        part = best[lx[None, :] - lo_x, ly[:, None] - lo_y]  # (H, W)
        value = part if value is None else value + part
    return value
