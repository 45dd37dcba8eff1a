"""Sweeps 0 and 2 of an expansion (numba, inlined into `planners.search.kernels.improve`'s
loop), the two that only gather and prefetch: the routing cell of every sample of every
primitive, and the records the successors' cells hold. Each prefetches what the next sweep
reads, so an expansion's cache misses overlap (planners/search/memory_hints.py)."""

from __future__ import annotations

import numba
import numpy as np

from atc_env.grid import hash_key
from atc_env.routing import routing_key_nb
from atc_env.units import wrap
from planners.search.cells import memo_slot
from planners.search.memory_hints import prefetch_row
from planners.search.slots import SUCCESSOR


@numba.njit(cache=True, inline="always")
def sample_cells(x, y, z, phi, c, s, first, offsets, route_params, memo_keys, cell_keys, cells):
    """Sweep 0 of an expansion: cells[a, k] <- the routing cell of primitive a's sample k from
    (x, y, z, phi) (c, s its bearing's cosine and sine), and a prefetch of the weight table's
    slot of every cell the memo does not hold."""
    mask = np.int64(cell_keys.shape[0] - 1)
    for a in range(offsets.shape[0]):
        for k in range(first, offsets.shape[1]):
            bx = offsets[a, k, 0]
            by = offsets[a, k, 1]
            cell = routing_key_nb(
                x + (c * bx - s * by),
                y + (s * bx + c * by),
                z + offsets[a, k, 2],
                wrap(phi + offsets[a, k, 3]),
                route_params,
            )
            cells[a, k] = cell
            if memo_keys[memo_slot(cell)] != cell:
                prefetch_row(cell_keys, hash_key(cell, mask))


@numba.njit(cache=True, inline="always")
def prefetch_held_records(kinds, homes, table, rs, rflag):
    """Sweep 2: a prefetch of the record at each successor's home slot in the cell table (most
    often the cell's current record, whose g the successor is compared with)."""
    for a in range(kinds.shape[0]):
        if kinds[a] == SUCCESSOR:
            held = table[homes[a], 1] - 1
            if held >= 0:
                prefetch_row(rs, held)
                prefetch_row(rflag, held)
