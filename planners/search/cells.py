"""The cell table of the ARA* search: where a lattice cell's current record is found (numba).

Rows of the table are (cell key, record + 1); a time-dependent search tells cells of one key
apart by the step depth (mixed into the key's hash). Also the slot rule of the expansion
loop's memo of routing-cell weights (`planners.search.kernels`)."""

from __future__ import annotations

import numba
import numpy as np

from atc_env.grid import hash_key

DEPTH_MIX = np.int64(-7046029254386353131)  # 0x9E3779B97F4A7C15 as int64: spreads depths over keys


@numba.njit(cache=True, inline="always")
def home_slot(key, depth, timed, mask):
    """The slot where the probe for (key, depth) starts."""
    mixed = key ^ (np.int64(depth) * DEPTH_MIX) if timed else key
    return hash_key(mixed, mask)


@numba.njit(cache=True, nogil=True)
def table_slot(table, rdepth, key, depth, timed, mask):
    """Slot of (key, depth) in the cell table: its record there, or the empty slot to use.

    Rows of `table` are (cell key, record + 1), 0 marking an empty slot so that the table can
    be lazily zeroed memory (`np.zeros`: the kernel maps pages in as probes first touch them);
    the key sits beside the record so a probe reads one cache line, and only a time-dependent
    search looks up the record's depth."""
    return probe_from(table, rdepth, key, depth, timed, mask, home_slot(key, depth, timed, mask))


@numba.njit(cache=True, inline="always")
def probe_from(table, rdepth, key, depth, timed, mask, slot):
    """`table_slot` from its home slot `slot` (`home_slot`, computed once by the expansion)."""
    while True:
        r = table[slot, 1] - 1
        if r < 0:
            return slot
        if table[slot, 0] == key and (not timed or rdepth[r] == depth):
            return slot
        slot = (slot + 1) & mask


MEMO_SIZE = 1024  # entries of the routing-cell memo of `improve` (16 KB)


@numba.njit(cache=True, inline="always")
def memo_slot(cell):
    """Memo entry of a packed routing cell: the low bits of its four indices, mixed."""
    return np.int64((cell ^ (cell >> 13) ^ (cell >> 29) ^ (cell >> 45)) & (MEMO_SIZE - 1))
