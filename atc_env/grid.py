"""Regular 4-D grids over (x, y, z, phi), packed integer cell keys, and an exact hash index.

Two grids share this code: the planner's lattice (125 m, 125 m, 50 m, 0.05 rad), used for
duplicate detection, and the coarser routing-cost grid (250 m, 250 m, 125 m, 0.125 rad) that
holds the learned weights. A cell is `floor(s / rho)` per axis (paper eq. 5), after wrapping
the bearing to [-pi, pi).

A cell packs into one int64 key, 16 bits per axis with an offset of 2**15, so any cell within
+-32,767 cells of the origin is exact (about +-4,000 km at 125 m). `KeyIndex` maps keys to
dense rows with open addressing; it never shares a row between two cells (hashing cells into
buckets did, docs/architecture.md, "Design facts"). Its arrays are plain numpy so numba loops
read them directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from atc_env.units import wrap_angle  # noqa: F401  (re-exported: the one bearing wrap)

KEY_OFFSET = 1 << 15
# A coarse level of a routing grid (atc_env/routing.py) tags its keys with the level in the
# bearing index: index + (level << LEVEL_SHIFT). Bearing indices of one level then lie in
# [-LEVEL_SPAN / 2, LEVEL_SPAN / 2), so any bearing cell of at least 2 pi / 1024 rad fits, and
# level 0 keys are the plain keys of `pack_cell`.
LEVEL_SHIFT = 10
LEVEL_SPAN = 1 << LEVEL_SHIFT
MAX_LEVELS = 16
EMPTY_KEY = np.int64(
    np.iinfo(np.int64).min
)  # unreachable: would need x = 0 with y, z, phi = -32768


@numba.njit(cache=True, inline="always")
def pack_cell(ix: int, iy: int, iz: int, iphi: int) -> np.int64:
    """Pack four signed cell indices into one int64 key."""
    return (
        (np.int64(ix + KEY_OFFSET) << 48)
        | (np.int64(iy + KEY_OFFSET) << 32)
        | (np.int64(iz + KEY_OFFSET) << 16)
        | np.int64(iphi + KEY_OFFSET)
    )


@numba.njit(cache=True, inline="always")
def pack_level_cell(level: int, ix: int, iy: int, iz: int, iphi: int) -> np.int64:
    """The key of a cell of routing level `level` (0: the plain `pack_cell` key)."""
    return pack_cell(ix, iy, iz, iphi + (level << LEVEL_SHIFT))


@numba.njit(cache=True, inline="always")
def hash_key(key: np.int64, mask: np.int64) -> np.int64:
    """Mix a key (splitmix64 finaliser) and reduce it to a slot."""
    h = np.uint64(key)
    h ^= h >> np.uint64(30)
    h *= np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(27)
    h *= np.uint64(0x94D049BB133111EB)
    h ^= h >> np.uint64(31)
    return np.int64(h & np.uint64(mask))


@numba.njit(cache=True, nogil=True)
def lookup_rows(table_keys: np.ndarray, table_rows: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Rows of `keys` in an open-addressing table; -1 where a key is absent.  (N,) -> (N,)"""
    mask = np.int64(table_keys.shape[0] - 1)
    out = np.empty(keys.shape[0], dtype=np.int64)
    for i in range(keys.shape[0]):
        out[i] = lookup_row(table_keys, table_rows, keys[i], mask)
    return out


@numba.njit(cache=True, inline="always")
def find_slot(table_keys: np.ndarray, key: np.int64, mask: np.int64) -> np.int64:
    """Slot of one key in an open-addressing table, or -1 (the one probe rule of every table
    keyed by packed cells). `mask` is capacity - 1 (capacity is a power of two)."""
    slot = hash_key(key, mask)
    while True:
        k = table_keys[slot]
        if k == key:
            return slot
        if k == EMPTY_KEY:
            return np.int64(-1)
        slot = (slot + 1) & mask


@numba.njit(cache=True, inline="always")
def lookup_row(
    table_keys: np.ndarray, table_rows: np.ndarray, key: np.int64, mask: np.int64
) -> np.int64:
    """Row of one key, or -1."""
    slot = find_slot(table_keys, key, mask)
    return table_rows[slot] if slot >= 0 else np.int64(-1)


@numba.njit(cache=True, nogil=True)
def _insert(table_keys, table_rows, keys, next_row):
    """Insert keys not yet present; return their rows and the new row count."""
    mask = np.int64(table_keys.shape[0] - 1)
    out = np.empty(keys.shape[0], dtype=np.int64)
    for i in range(keys.shape[0]):
        key = keys[i]
        slot = hash_key(key, mask)
        while True:
            k = table_keys[slot]
            if k == key:
                out[i] = table_rows[slot]
                break
            if k == EMPTY_KEY:
                table_keys[slot] = key
                table_rows[slot] = next_row
                out[i] = next_row
                next_row += 1
                break
            slot = (slot + 1) & mask
    return out, next_row


class KeyIndex:
    """Exact map from int64 cell keys to dense rows 0..n-1, in insertion order.

    The table doubles when it is half full, so probes stay short.
    """

    def __init__(self, capacity: int = 1 << 12) -> None:
        capacity = 1 << max(4, int(np.ceil(np.log2(max(capacity, 16)))))
        self.table_keys = np.full(capacity, EMPTY_KEY, dtype=np.int64)
        self.table_rows = np.full(capacity, -1, dtype=np.int64)
        # Row keys with spare room at the end, doubled when full: adding a flight's few new cells
        # to millions costs the new cells, not a copy of every key.
        self._keys = np.empty(16, dtype=np.int64)
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def keys(self) -> np.ndarray:
        """(n,) int64 key of each row, a read-only view (rows never change, so it stays valid)."""
        view = self._keys[: self._n]
        view.flags.writeable = False
        return view

    def _grow_to(self, needed: int) -> None:
        capacity = self.table_keys.shape[0]
        if needed * 2 <= capacity:
            return
        while needed * 2 > capacity:
            capacity *= 2
        old_keys = self._keys[: self._n]
        self.table_keys = np.full(capacity, EMPTY_KEY, dtype=np.int64)
        self.table_rows = np.full(capacity, -1, dtype=np.int64)
        _, self._n = _insert(self.table_keys, self.table_rows, old_keys, 0)

    def add(self, keys: np.ndarray) -> np.ndarray:
        """Rows of `keys`, inserting unseen ones (new rows follow the existing ones)."""
        keys = np.ascontiguousarray(keys, dtype=np.int64).ravel()
        if np.any(keys == EMPTY_KEY):
            raise ValueError("KeyIndex cannot store EMPTY_KEY: it marks empty slots")
        needed = self._n + keys.shape[0]
        if needed * 2 > self.table_keys.shape[0]:
            # A flight's keys repeat and are mostly seen: size for the ones really missing, or
            # the table would double for cells that are never added.
            needed = self._n + np.unique(keys[self.find(keys) < 0]).shape[0]
        self._grow_to(needed)
        rows, n_new = _insert(self.table_keys, self.table_rows, keys, self._n)
        if n_new > self._n:
            if n_new > self._keys.shape[0]:  # double: amortised O(1) a key
                grown = np.empty(max(int(n_new), 2 * self._keys.shape[0]), dtype=np.int64)
                grown[: self._n] = self._keys[: self._n]
                self._keys = grown
            fresh = rows >= self._n
            self._keys[rows[fresh]] = keys[fresh]  # later duplicates write the same key again
            self._n = int(n_new)
        return rows

    def find(self, keys: np.ndarray) -> np.ndarray:
        """Rows of `keys`; -1 for keys never added."""
        keys = np.ascontiguousarray(keys, dtype=np.int64).ravel()
        return lookup_rows(self.table_keys, self.table_rows, keys)

    @classmethod
    def from_keys(cls, keys: np.ndarray) -> "KeyIndex":
        """An index whose row i is keys[i] (keys must be unique)."""
        keys = np.ascontiguousarray(keys, dtype=np.int64).ravel()
        index = cls(capacity=2 * max(len(keys), 8))
        rows = index.add(keys)
        if not np.array_equal(rows, np.arange(len(keys))):
            raise ValueError("KeyIndex.from_keys needs unique keys")
        return index


@dataclass(frozen=True)
class Grid:
    """A regular grid over (x, y, z, phi); `resolution` in metres, metres, metres, radians."""

    resolution: tuple[float, float, float, float]

    @property
    def rho(self) -> np.ndarray:
        return np.asarray(self.resolution, dtype=np.float64)

    def cell(self, states: np.ndarray) -> np.ndarray:
        """Integer cells of states.  (..., 4) float -> (..., 4) int64"""
        s = np.asarray(states, dtype=np.float64).copy()
        s[..., 3] = wrap_angle(s[..., 3])
        return np.floor(s / self.rho).astype(np.int64)

    def center(self, cells: np.ndarray) -> np.ndarray:
        """The representative (centre) state of cells.  (..., 4) int -> (..., 4) float"""
        s = (np.asarray(cells, dtype=np.float64) + 0.5) * self.rho
        s[..., 3] = wrap_angle(s[..., 3])
        return s

    def key(self, states: np.ndarray) -> np.ndarray:
        """Packed int64 keys of the cells of states.  (..., 4) -> (...)"""
        return pack_cells(self.cell(states))


def pack_cells(cells: np.ndarray) -> np.ndarray:
    """Packed int64 keys of integer cells.  (..., 4) -> (...)"""
    c = np.asarray(cells, dtype=np.int64)
    if np.any(np.abs(c) >= KEY_OFFSET):
        raise ValueError(f"cell index beyond +-{KEY_OFFSET - 1}: the grid cannot pack it")
    c = c + KEY_OFFSET
    return (c[..., 0] << 48) | (c[..., 1] << 32) | (c[..., 2] << 16) | c[..., 3]


def unpack_keys(keys: np.ndarray) -> np.ndarray:
    """Inverse of `pack_cells`.  (...) -> (..., 4)"""
    k = np.asarray(keys, dtype=np.int64)
    fields = [(k >> shift) & 0xFFFF for shift in (48, 32, 16, 0)]
    return np.stack(fields, axis=-1) - KEY_OFFSET


def pack_level_cells(level: int, cells: np.ndarray) -> np.ndarray:
    """Keys of integer cells of routing level `level`.  (..., 4) -> (...)"""
    c = np.array(cells, dtype=np.int64, copy=True)
    if np.any((c[..., 3] < -LEVEL_SPAN // 2) | (c[..., 3] >= LEVEL_SPAN // 2)):
        raise ValueError(
            f"bearing cell index outside [-{LEVEL_SPAN // 2}, {LEVEL_SPAN // 2}): "
            "too fine a bearing cell for a routing level"
        )
    c[..., 3] += level << LEVEL_SHIFT
    return pack_cells(c)


# The level of a key of a grid of `n_levels` levels. A one-level grid's keys are all level 0:
# without coarse levels its bearing cells may be finer than the tag allows (`RoutingGrid` checks
# the bearing cell only when there are coarse levels), so its bearing index is not read as a tag.


@numba.njit(cache=True, inline="always")
def key_level_nb(key, n_levels) -> int:
    """The routing level of one packed key (the rule of `key_levels`)."""
    if n_levels == 1:
        return 0
    return (((key & 0xFFFF) - KEY_OFFSET) + LEVEL_SPAN // 2) >> LEVEL_SHIFT


def key_levels(keys: np.ndarray, n_levels: int = MAX_LEVELS) -> np.ndarray:
    """The routing level of each key (`pack_level_cells`) of a grid of `n_levels` levels.
    (...) -> (...) int64"""
    keys = np.asarray(keys, dtype=np.int64)
    if n_levels == 1:
        return np.zeros(keys.shape, dtype=np.int64)
    phi = (keys & 0xFFFF) - KEY_OFFSET
    return (phi + LEVEL_SPAN // 2) >> LEVEL_SHIFT


def unpack_level_keys(
    keys: np.ndarray, n_levels: int = MAX_LEVELS
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `pack_level_cells`: (levels (...), cells (..., 4)) of level-tagged keys of a
    grid of `n_levels` levels."""
    levels = key_levels(keys, n_levels)
    cells = unpack_keys(keys)
    cells[..., 3] -= levels << LEVEL_SHIFT
    return levels, cells
