"""OPEN of the ARA* search: a 4-ary heap of (f, g, record) rows, and its key (numba).

`planners.search.kernels` pushes and pops it in the expansion loop and
`planners.search.open_list` rebuilds it between passes; ties in f go to the larger g (deeper)."""

from __future__ import annotations

import numba

from planners.search.memory_hints import prefetch_row


@numba.njit(cache=True, inline="always")
def _before(f1, g1, f2, g2):
    """Heap order: smaller f first, ties to the larger g (deeper)."""
    return f1 < f2 or (f1 == f2 and g1 > g2)


@numba.njit(cache=True, inline="always")
def _move(heap, dst, src):
    """Copy heap row src (f, g, record) to row dst."""
    heap[dst, 0] = heap[src, 0]
    heap[dst, 1] = heap[src, 1]
    heap[dst, 2] = heap[src, 2]


@numba.njit(cache=True, nogil=True)
def heap_push(heap, size, f, g, r):
    """Push record r with key f. Rows of `heap` are (f, g, record): a comparison reads one
    cache line instead of chasing the record index into the record arrays. The heap is 4-ary
    (children of i at 4i+1..4i+4): half the levels of a binary heap, and the children of a
    node share cache lines, which is what a sift through a million rows pays for."""
    pos = size
    while pos > 0:
        parent = (pos - 1) >> 2
        if not _before(f, g, heap[parent, 0], heap[parent, 1]):
            break
        _move(heap, pos, parent)
        pos = parent
    heap[pos, 0] = f
    heap[pos, 1] = g
    heap[pos, 2] = r
    return size + 1


@numba.njit(cache=True, nogil=True)
def sift_down(heap, size, pos):
    f, g, r = heap[pos, 0], heap[pos, 1], heap[pos, 2]
    while True:
        first = 4 * pos + 1
        if first >= size:
            break
        grandchild = 4 * first + 1
        if grandchild + 15 < size:
            prefetch_row(heap, grandchild)
            prefetch_row(heap, grandchild + 4)
            prefetch_row(heap, grandchild + 8)
            prefetch_row(heap, grandchild + 12)
        child = first
        for k in range(first + 1, min(first + 4, size)):
            if _before(heap[k, 0], heap[k, 1], heap[child, 0], heap[child, 1]):
                child = k
        if not _before(heap[child, 0], heap[child, 1], f, g):
            break
        _move(heap, pos, child)
        pos = child
    heap[pos, 0] = f
    heap[pos, 1] = g
    heap[pos, 2] = r


@numba.njit(cache=True, nogil=True)
def heap_pop(heap, size):
    """Remove the top; returns the new size (read the top before calling)."""
    size -= 1
    if size > 0:
        _move(heap, 0, size)
        sift_down(heap, size, 0)
    return size


@numba.njit(cache=True, inline="always")
def open_key(g, h, length, eps, weight):
    """OPEN key: g + eps max(h, weight x metres to go). weight 0: plain ARA*; weight > 0 (the
    greedy first pass) prices every remaining metre at `weight`, not a lower bound."""
    return g + eps * max(h, weight * length)
