"""The routing cost J_a: learned weights on a sparse 4-D grid, at one or several resolutions.

The paper's J_a is one weight per cell of a 4-D grid (x, y, z, bearing): J_a(s) = max(w, 0) of
the cell s falls in, `default` (100) for every cell without a weight. A grid at one resolution
can only learn the cells the training tracks crossed; a flight a kilometre beside them sees the
default everywhere. So the grid may carry coarser levels (`CoarseLevel`): level l's cell is
`factor` base cells per axis, the base cell's index floor-divided by the factor, so the cells
nest and the base cell of a state fixes its cell at every level. J_a is the sum over levels,
each level's cell weighing max(w, 0) or that level's own default; the paper's grid is the
one-level case (docs/design.md, "The routing cost").

All levels share one exact hash table: a coarse level's keys carry the level in the bearing
index (`atc_env.grid.pack_level_cell`), so level-0 keys are those of a one-level grid and one
probe rule serves every lookup. `Cost.arrays()` snapshots the table into rows that hold a
cell's key beside its value (one cache line a lookup); `routing_total_nb` is J_a of a base
cell in numba code, which the planner memoises per base cell.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from atc_env.grid import (
    EMPTY_KEY,
    KEY_OFFSET,
    LEVEL_SPAN,
    MAX_LEVELS,
    Grid,
    KeyIndex,
    find_slot,
    key_level_nb,
    lookup_rows,
    pack_cell,
    pack_cells,
    pack_level_cell,
    pack_level_cells,
)
from atc_env.units import wrap

# m, m, m, rad: the routing grid's cell (paper)
PAPER_ROUTING_RESOLUTION = (250.0, 250.0, 125.0, 0.125)
DEFAULT_WEIGHT = 100.0  # J_a of a cell without a weight (dimensionless; the paper's initial value)
# Slots of `route_params`, the flat parameter array of the routing kernels: on, the base cell
# (4), the base level's default, the number of coarse levels, then per coarse level its factor
# (4) and default.
ROUTE_ON, ROUTE_RES, ROUTE_DEFAULT, ROUTE_N_COARSE, ROUTE_COARSE = 0, 1, 5, 6, 7
ROUTE_PER_LEVEL = 5


@dataclass(frozen=True)
class CoarseLevel:
    """A coarser level of a routing grid: its cell is `factor` base cells along x, y, z and
    bearing (the base cell index floor-divided by it), and `default` is its J_a where it has no
    weight."""

    factor: tuple[int, int, int, int]  # base cells per cell, x y z bearing (whole numbers >= 1)
    default: float  # J_a of this level's cells without a weight (dimensionless, >= 0)

    def __post_init__(self) -> None:
        f = tuple(self.factor)
        if len(f) != 4 or not all(
            isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1 for v in f
        ):
            raise ValueError(
                "a coarse level's factor must be four whole numbers >= 1 (x, y, z, bearing), "
                f"got {self.factor!r}"
            )
        object.__setattr__(self, "factor", tuple(int(v) for v in f))
        if not (math.isfinite(self.default) and self.default >= 0):
            raise ValueError(
                f"a coarse level's default weight must be finite and >= 0, got {self.default!r}"
            )


@dataclass(frozen=True)
class RoutingGrid:
    """J_a: sparse grid weights. Build it with `RoutingGrid.from_weights` (or `frozen`).

    `weights` may be a zero-copy float64 view of a learner's parameter; values are read at
    call time, so in-place updates show up in the next lookup. A `frozen` grid (a learner's
    snapshot) instead holds read-only arrays and carries what every plan would otherwise rebuild
    from them: the planner's cell table and the content digest its heuristic tables are cached by.
    """

    table_keys: np.ndarray  # (C,) int64, KeyIndex open-addressing slots (EMPTY_KEY if free)
    table_rows: np.ndarray  # (C,) int64, row of the key in each slot
    weights: np.ndarray  # (R,) float64, one weight per row (values below 0 read as 0)
    grid: Grid = field(
        default_factory=lambda: Grid(PAPER_ROUTING_RESOLUTION)
    )  # the base level's cell
    default: float = DEFAULT_WEIGHT  # weight of every base cell without a row
    coarse: tuple[CoarseLevel, ...] = ()  # levels 1, 2, ... (keys tagged with their level)
    # Set by `frozen` alone; not init fields, so `dataclasses.replace` (new arrays) drops them.
    cell_table: np.ndarray | None = field(
        default=None, init=False, compare=False, repr=False
    )  # (C, 2), `cell_table`
    digest: str | None = field(
        default=None, init=False, compare=False, repr=False
    )  # `content_digest()`
    extremes: tuple[np.ndarray, np.ndarray] | None = field(
        default=None, init=False, compare=False, repr=False
    )  # `level_extremes()`, once asked
    keys_by_row: np.ndarray | None = field(
        default=None, init=False, compare=False, repr=False
    )  # (R,) `row_keys()`, once asked

    def __post_init__(self) -> None:
        keys = np.asarray(self.table_keys)
        rows = np.asarray(self.table_rows)
        if keys.ndim != 1 or keys.shape != rows.shape or keys.shape[0] & (keys.shape[0] - 1):
            raise ValueError(
                "table_keys and table_rows must be equal 1-D arrays of power-of-two length"
            )
        if keys.dtype != np.int64 or rows.dtype != np.int64:
            raise ValueError("table_keys and table_rows must be int64 (KeyIndex tables)")
        w = np.asarray(self.weights)
        if w.ndim != 1 or w.dtype != np.float64:
            raise ValueError(f"weights must be a 1-D float64 array, got {w.dtype} {w.shape}")
        if rows.size and rows.max() >= w.shape[0]:
            raise ValueError(f"table refers to row {rows.max()} but there are {w.shape[0]} weights")
        if not math.isfinite(self.default) or self.default < 0:
            raise ValueError(f"default weight must be finite and >= 0, got {self.default}")
        object.__setattr__(self, "coarse", tuple(self.coarse))
        if not all(isinstance(level, CoarseLevel) for level in self.coarse):
            raise ValueError(
                f"coarse must be a tuple of atc_env.routing.CoarseLevel, got {self.coarse!r}"
            )
        if len(self.coarse) >= MAX_LEVELS:
            raise ValueError(f"at most {MAX_LEVELS - 1} coarse levels, got {len(self.coarse)}")
        if self.coarse and 2.0 * math.pi / self.grid.resolution[3] >= LEVEL_SPAN:
            raise ValueError(
                f"a bearing cell of {self.grid.resolution[3]} rad is too fine for coarse levels"
            )

    @classmethod
    def from_weights(
        cls,
        keys: np.ndarray,
        weights: np.ndarray,
        grid: Grid | None = None,
        default: float = DEFAULT_WEIGHT,
        coarse: tuple[CoarseLevel, ...] = (),
    ) -> "RoutingGrid":
        """A grid whose cell `keys[i]` (packed with `grid.key`, or `level_keys` for a coarse
        level's cells) weighs `weights[i]`.  (R,), (R,)"""
        keys = np.ascontiguousarray(keys, dtype=np.int64).ravel()
        w = np.ascontiguousarray(weights, dtype=np.float64).ravel()
        if keys.shape != w.shape:
            raise ValueError(f"{keys.shape[0]} keys but {w.shape[0]} weights")
        _require_finite(w)
        index = KeyIndex.from_keys(keys)
        return cls(
            index.table_keys,
            index.table_rows,
            w,
            grid or Grid(PAPER_ROUTING_RESOLUTION),
            float(default),
            tuple(coarse),
        )

    @classmethod
    def frozen(
        cls,
        table_keys: np.ndarray,
        table_rows: np.ndarray,
        weights: np.ndarray,
        grid: Grid | None = None,
        default: float = DEFAULT_WEIGHT,
        coarse: tuple[CoarseLevel, ...] = (),
    ) -> "RoutingGrid":
        """A grid over `KeyIndex` table arrays nobody else holds (a snapshot's copies), made
        read-only, with its cell table and digest computed once here instead of in every plan
        that reads it (both O(table); a batch's plans all read one snapshot).  (C,), (C,), (R,)"""
        routing = cls(
            table_keys,
            table_rows,
            weights,
            grid or Grid(PAPER_ROUTING_RESOLUTION),
            float(default),
            tuple(coarse),
        )
        _require_finite(routing.weights)
        for a in (routing.table_keys, routing.table_rows, routing.weights):
            a.flags.writeable = False  # in-place edits would leave the table and digest stale
        object.__setattr__(
            routing,
            "cell_table",
            cell_table(routing.table_keys, routing.table_rows, routing.weights),
        )
        object.__setattr__(routing, "digest", routing.content_digest())
        return routing

    # --- the levels ---------------------------------------------------------------------------

    @property
    def n_levels(self) -> int:
        return 1 + len(self.coarse)

    @property
    def defaults(self) -> tuple[float, ...]:
        """Each level's weight where it has none: (base, coarse 1, ...)."""
        return (float(self.default), *(float(level.default) for level in self.coarse))

    @property
    def factors(self) -> np.ndarray:
        """(L, 4) int64: base cells per cell of each level (the base level's row is ones)."""
        return np.array([(1, 1, 1, 1), *(level.factor for level in self.coarse)], dtype=np.int64)

    @property
    def unseen(self) -> float:
        """J_a where no level has a weight (the default of the whole grid)."""
        return float(sum(self.defaults))

    def level_keys(self, states: np.ndarray) -> np.ndarray:
        """Keys of the states' cells at every level.  (N, 4) -> (L, N) int64"""
        return level_keys_of_cells(self.grid.cell(np.atleast_2d(states)), self.factors)

    def row_keys(self) -> np.ndarray:
        """(R,) int64: the key of each weight's row (EMPTY_KEY for a row no slot names), in row
        order. Scans of every weighted cell read these instead of the hashed slots: rows come in
        the order the cells were first met, along tracks, so what a scan writes per cell stays
        in cache (5-7x faster at a million cells, docs/design.md "Search speed"). A frozen
        grid computes them once."""
        if self.keys_by_row is not None:
            return self.keys_by_row
        keys = _row_keys(
            np.asarray(self.table_keys), np.asarray(self.table_rows), self.weights.shape[0]
        )
        keys.flags.writeable = False
        return self._keep("keys_by_row", keys)

    def level_extremes(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest max(w, 0) of each level's weighted cells (+inf and 0 where a
        level has none); a frozen grid computes them once.  -> (L,), (L,)"""
        if self.extremes is not None:
            return self.extremes
        found = _level_extremes(
            self.row_keys(), np.asarray(self.weights, dtype=np.float64), self.n_levels
        )
        return self._keep("extremes", found)

    def _keep(self, name: str, value):
        """`value`, kept in field `name` if this grid is frozen (its arrays are read-only, so
        the answer stays; `frozen` sets the cell table first)."""
        if self.cell_table is not None:
            object.__setattr__(self, name, value)
        return value

    def cheapest_rate(self) -> float:
        """A lower bound of J_a anywhere: the sum over levels of min(default, smallest weight)."""
        smallest, _ = self.level_extremes()
        return float(sum(min(d, float(w)) for d, w in zip(self.defaults, smallest)))

    def largest_rate(self) -> float:
        """An upper bound of J_a anywhere: the sum over levels of max(default, largest weight)."""
        _, largest = self.level_extremes()
        return float(sum(max(d, float(w)) for d, w in zip(self.defaults, largest)))

    # --- contents -----------------------------------------------------------------------------

    def content_digest(self) -> str:
        """A digest of what this cost is (each row's cell and weight, defaults, grid, levels):
        heuristic tables are cached by it, not by the object, since a caller may reuse arrays it
        changed in place. The rows' cells, not the hashed slots (4x the bytes at the trainer's
        load): the same cells with the same weights are the same cost whatever the slots."""
        if self.digest is not None:
            return self.digest
        digest = hashlib.blake2b(digest_size=16)
        for arr in (self.row_keys(), self.weights):
            digest.update(np.ascontiguousarray(arr).view(np.uint8))
        digest.update(np.array([self.default, *self.grid.resolution]).view(np.uint8))
        for (
            level
        ) in self.coarse:  # nothing is added for the one-level grid: its digest is the paper grid's
            digest.update(np.array([*level.factor, level.default], dtype=np.float64).view(np.uint8))
        return digest.hexdigest()

    def rows(self, states: np.ndarray) -> np.ndarray:
        """Row of each state's base cell, -1 where the cell has no weight.  (N, 4) -> (N,)"""
        keys = self.grid.key(np.atleast_2d(states))
        return lookup_rows(self.table_keys, self.table_rows, np.ascontiguousarray(keys))

    def values(self, states: np.ndarray) -> np.ndarray:
        """J_a of states: the sum over levels.  (N, 4) -> (N,)"""
        out = self._level_values(self.rows(states), self.default)
        if self.coarse:
            keys = self.level_keys(states)
            for level, default in zip(range(1, self.n_levels), self.defaults[1:]):
                out += self._level_values(
                    lookup_rows(self.table_keys, self.table_rows, keys[level]), default
                )
        return out

    def _level_values(self, rows: np.ndarray, default: float) -> np.ndarray:
        out = np.full(rows.shape[0], default)
        seen = rows >= 0
        out[seen] = np.maximum(self.weights[rows[seen]], 0.0)
        return out

    def params(self) -> np.ndarray:
        """The `route_params` of the routing kernels (the ROUTE_* slots)."""
        levels = [v for level in self.coarse for v in (*level.factor, level.default)]
        return np.array(
            [1.0, *self.grid.resolution, self.default, float(len(self.coarse)), *levels]
        )


OFF_PARAMS = np.array([0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0])  # `route_params` without a routing cost


def level_keys_of_cells(cells: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """Keys at every level of base cells (the cell rule of the levels: the base index
    floor-divided by the level's factor).  (N, 4) int, (L, 4) -> (L, N) int64"""
    cells = np.asarray(cells, dtype=np.int64)
    out = np.empty((factors.shape[0], cells.shape[0]), dtype=np.int64)
    out[0] = pack_cells(cells)
    for level in range(1, factors.shape[0]):
        out[level] = pack_level_cells(level, cells // factors[level])
    return out


def _require_finite(weights: np.ndarray) -> None:
    if not np.all(np.isfinite(weights)):
        raise ValueError("routing weights contain NaN or infinite values")


def cell_table(table_keys: np.ndarray, table_rows: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The `KeyIndex` slots with each key's value max(w, 0) beside it.  (C,), (C,), (R,) -> (C, 2)
    int64: column 0 the slot's key, column 1 the float64 bits of its value (0 in free slots)."""
    table = np.empty((table_keys.shape[0], 2), dtype=np.int64)
    _fill_cell_table(
        table_keys,
        table_rows,
        np.ascontiguousarray(weights, dtype=np.float64),
        table,
        table.view(np.float64),
    )
    return table


def empty_cell_table() -> np.ndarray:
    """The cell table of no routing cost (every slot free)."""
    return cell_table(
        np.full(16, EMPTY_KEY, dtype=np.int64), np.full(16, -1, dtype=np.int64), np.zeros(1)
    )


@numba.njit(cache=True, nogil=True)
def _row_keys(table_keys, table_rows, n_rows):
    """(R,) the key each slot holds, at its row (EMPTY_KEY where no slot names the row)."""
    out = np.full(n_rows, EMPTY_KEY, dtype=np.int64)
    for s in range(table_keys.shape[0]):
        if table_keys[s] != EMPTY_KEY:
            out[table_rows[s]] = table_keys[s]
    return out


@numba.njit(cache=True, nogil=True)
def _level_extremes(row_keys, weights, n_levels):
    """(smallest, largest) max(w, 0) per level over the rows that hold a cell.  -> (L,), (L,)"""
    smallest = np.full(n_levels, np.inf)
    largest = np.zeros(n_levels)
    for r in range(row_keys.shape[0]):
        if row_keys[r] == EMPTY_KEY:
            continue
        level = key_level_nb(row_keys[r], n_levels)
        w = weights[r]
        w = 0.0 if w < 0.0 else w
        smallest[level] = min(smallest[level], w)
        largest[level] = max(largest[level], w)
    return smallest, largest


@numba.njit(cache=True, nogil=True)
def _fill_cell_table(table_keys, table_rows, weights, table, values):
    """One pass over the slots (`values` is `table` seen as float64); max(w, 0) as np.maximum
    has it (NaN stays NaN)."""
    for s in range(table_keys.shape[0]):
        table[s, 0] = table_keys[s]
        row = table_rows[s]
        w = weights[row] if row >= 0 else 0.0
        values[s, 1] = 0.0 if w < 0.0 else w


@numba.njit(cache=True, inline="always")
def routing_key_nb(x, y, z, phi, route_params) -> np.int64:
    """The packed base cell of one state (the same cell rule as `Grid.cell`)."""
    return pack_cell(
        int(math.floor(x / route_params[1])),
        int(math.floor(y / route_params[2])),
        int(math.floor(z / route_params[3])),
        int(math.floor(wrap(phi) / route_params[4])),
    )


@numba.njit(cache=True, inline="always")
def routing_value_nb(key, route_params, cell_keys, cell_values) -> float:
    """The base level's J_a of one packed cell: its value in the table, or the level's default."""
    slot = find_slot(cell_keys, key, np.int64(cell_keys.shape[0] - 1))
    return cell_values[slot] if slot >= 0 else route_params[ROUTE_DEFAULT]


@numba.njit(cache=True, inline="always")
def routing_total_nb(key, route_params, cell_keys, cell_values) -> float:
    """J_a of one packed base cell over every level: the base value, then each coarse level's
    (its cell the base indices floor-divided by its factor), in level order."""
    j = routing_value_nb(key, route_params, cell_keys, cell_values)
    n = int(route_params[ROUTE_N_COARSE])
    if n == 0:
        return j
    ix = ((key >> 48) & 0xFFFF) - KEY_OFFSET
    iy = ((key >> 32) & 0xFFFF) - KEY_OFFSET
    iz = ((key >> 16) & 0xFFFF) - KEY_OFFSET
    iphi = (key & 0xFFFF) - KEY_OFFSET
    mask = np.int64(cell_keys.shape[0] - 1)
    for level in range(n):
        b = ROUTE_COARSE + ROUTE_PER_LEVEL * level
        k = pack_level_cell(
            level + 1,
            ix // int(route_params[b]),
            iy // int(route_params[b + 1]),
            iz // int(route_params[b + 2]),
            iphi // int(route_params[b + 3]),
        )
        slot = find_slot(cell_keys, k, mask)
        j += cell_values[slot] if slot >= 0 else route_params[b + 4]
    return j


@numba.njit(cache=True, inline="always")
def routing_rate_nb(x, y, z, phi, route_params, cell_keys, cell_values) -> float:
    """J_a at one state."""
    return routing_total_nb(
        routing_key_nb(x, y, z, phi, route_params), route_params, cell_keys, cell_values
    )
