"""OPEN and INCONS as a whole, between the compiled loop's chunks and passes (numba): re-keyed
for the next pass (`next_pass`), the guides recomputed when a guided pass starts
(`refresh_guides`), and min over both of g + h, the denominator of the proven bound
(`open_lower_bound`). `rekey`, `refresh` and `lower_bound` call them on a
`planners.search.memory.SearchArrays`. OPEN itself, a 4-ary heap, is `planners.search.heap`.
"""

from __future__ import annotations

import numba
import numpy as np

from planners.heuristics.kernels import greedy_guide
from planners.search.heap import open_key, sift_down
from planners.search.slots import (
    F_EPS,
    F_WEIGHT,
    HEAP_N,
    IN_INCONS,
    INCONS_N,
    PASS_ID,
    REOPEN,
    SUPERSEDED,
)


@numba.njit(cache=True, nogil=True)
def next_pass(rg, rh, rlen, rflag, rclosed, heap, incons, ctr, fctr, eps, weight, reopen):
    """OPEN <- OPEN + INCONS re-keyed with the new eps and weight; CLOSED and INCONS emptied."""
    size = 0
    for i in range(ctr[HEAP_N]):
        r = np.int64(heap[i, 2])
        if not (rflag[r] & SUPERSEDED):
            heap[size, 2] = r
            size += 1
    for i in range(ctr[INCONS_N]):
        r = incons[i]
        if not (rflag[r] & SUPERSEDED):
            rflag[r] &= ~IN_INCONS
            rclosed[r] = -1
            heap[size, 2] = r
            size += 1
    ctr[INCONS_N] = 0
    for i in range(size):
        r = np.int64(heap[i, 2])
        heap[i, 1] = rg[r]
        heap[i, 0] = open_key(rg[r], rh[r], rlen[r], eps, weight)
    for pos in range((size - 2) // 4, -1, -1):  # the last parent of a 4-ary heap down to the root
        sift_down(heap, size, pos)
    ctr[HEAP_N] = size
    ctr[PASS_ID] += 1
    ctr[REOPEN] = 1 if reopen else 0
    fctr[F_EPS] = eps
    fctr[F_WEIGHT] = weight


@numba.njit(cache=True, nogil=True)
def refresh_guides(rs, rlen, rflag, heap, incons, ctr, hp, guide, guide3d):
    """rlen of every record in OPEN and INCONS recomputed for the pass about to start (the
    guide switched on or off in hp); `next_pass` then keys them."""
    for i in range(ctr[HEAP_N]):
        r = np.int64(heap[i, 2])
        if not (rflag[r] & SUPERSEDED):
            rlen[r] = greedy_guide(rs[r, 0], rs[r, 1], rs[r, 2], rs[r, 3], hp, guide, guide3d)
    for i in range(ctr[INCONS_N]):
        r = incons[i]
        if not (rflag[r] & SUPERSEDED):
            rlen[r] = greedy_guide(rs[r, 0], rs[r, 1], rs[r, 2], rs[r, 3], hp, guide, guide3d)


@numba.njit(cache=True, nogil=True)
def open_lower_bound(rg, rh, rflag, heap, incons, ctr):
    """min over OPEN and INCONS of g + h (inf when both are empty)."""
    best = np.inf
    for i in range(ctr[HEAP_N]):
        r = np.int64(heap[i, 2])
        if not (rflag[r] & SUPERSEDED):
            best = min(best, rg[r] + rh[r])
    for i in range(ctr[INCONS_N]):
        r = incons[i]
        if not (rflag[r] & SUPERSEDED):
            best = min(best, rg[r] + rh[r])
    return best


def rekey(s, eps: float, weight: float, reopen: bool) -> None:
    """`next_pass` on the arrays of `s` (a SearchArrays): the next pass keyed with eps and
    weight, re-opening improved states (A*) when `reopen`."""
    next_pass(
        s.rg, s.rh, s.rlen, s.rflag, s.rclosed, s.heap, s.incons, s.ctr, s.fctr, eps, weight, reopen
    )


def refresh(s, hp, guide, guide3d) -> None:
    """`refresh_guides` on the arrays of `s` (a SearchArrays)."""
    refresh_guides(s.rs, s.rlen, s.rflag, s.heap, s.incons, s.ctr, hp, guide, guide3d)


def lower_bound(s) -> float:
    """`open_lower_bound` on the arrays of `s` (a SearchArrays)."""
    return open_lower_bound(s.rg, s.rh, s.rflag, s.heap, s.incons, s.ctr)
