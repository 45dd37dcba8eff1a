"""The search's memory: flat record arrays allocated once per search, kept per thread for the
next one (`planners.search.anytime` builds a `SearchArrays` per plan; the compiled loop,
`planners.search.kernels`, reads and writes them)."""

from __future__ import annotations

import threading

import numpy as np

from planners.search.slots import N_CTR


def _aligned_rows(raw: np.ndarray, n: int, width: int, dtype) -> np.ndarray:
    """(n, width) rows of `dtype` inside a byte buffer, starting on a 64-byte cache line."""
    itemsize = np.dtype(dtype).itemsize
    start = -raw.ctypes.data % 64
    return raw[start : start + n * width * itemsize].view(dtype).reshape(n, width)


class _Buffers:
    """The memory of the last search of this thread, kept for the next one: pages a search
    has touched stay mapped, and mapping fresh ones is a quarter of a 1M-expansion search's
    time (kernel time; benchmarks/bench_planner.py). Grows to the largest search seen."""

    def __init__(self) -> None:
        self.floats = self.ints = np.empty(0, dtype=np.uint8)
        self.heap = np.empty((0, 3))
        self.incons = np.empty(0, dtype=np.int64)
        self.table = np.zeros((0, 2), dtype=np.int64)
        self.in_use = False

    def take(self, capacity: int, table_rows: int) -> "_Buffers":
        """These buffers, large enough; a fresh set while a search in this thread holds them."""
        if self.in_use:
            return _Buffers().take(capacity, table_rows)
        row_bytes = 8 * 8 * capacity + 64
        if self.floats.shape[0] < row_bytes:
            self.floats = np.empty(row_bytes, dtype=np.uint8)
            self.ints = np.empty(8 * 4 * capacity + 64, dtype=np.uint8)
            self.heap = np.empty((capacity, 3))
            self.incons = np.empty(capacity, dtype=np.int64)
        if self.table.shape[0] < table_rows:
            self.table = np.zeros((table_rows, 2), dtype=np.int64)  # lazily zeroed pages
        else:
            self.table[:table_rows] = 0
        self.in_use = True
        return self


_BUFFERS = threading.local()


def release_search_memory() -> None:
    """Drop this thread's kept search memory (up to ~160 bytes per record of the largest search
    it ran, `PlannerConfig.max_records` at most); the next plan allocates afresh."""
    if hasattr(_BUFFERS, "buffers") and not _BUFFERS.buffers.in_use:
        del _BUFFERS.buffers


class SearchArrays:
    """Flat record arrays of one search, at their full capacity from the start: a search never
    grows, copies or rehashes (growing by doubling took a quarter of a 1M-expansion search).
    Pages are mapped in as the search first writes them, so a short search stays cheap, and
    the next search in the thread reuses them (`_Buffers`); `release()` hands them back."""

    def __init__(self, capacity: int, timed: bool) -> None:
        self.timed = timed
        # (key, record + 1), 0: empty; a power of two at most half full (the probe masks)
        table_rows = 1 << (2 * capacity - 1).bit_length()
        if not hasattr(_BUFFERS, "buffers"):
            _BUFFERS.buffers = _Buffers()
        self.buffers = _BUFFERS.buffers.take(capacity, table_rows)
        b = self.buffers
        # What an expansion reads of one record sits in one 64-byte row of floats and one of
        # ints: the top of OPEN and a cell's current record are random accesses, and separate
        # arrays would cost a cache miss per field.
        floats = _aligned_rows(b.floats, capacity, 8, np.float64)
        self.rs = floats[:, 0:4]  # x, y, z, phi
        self.rg = floats[:, 4]  # g
        self.rh = floats[:, 5]  # h, a lower bound of the cost to go
        self.rlen = floats[:, 6]  # metres still to fly, a lower bound (greedy pass only)
        ints = _aligned_rows(b.ints, capacity, 8, np.int32)
        self.rparent = ints[:, 0]
        self.raction = ints[:, 1]
        self.rdepth = ints[:, 2]
        self.rflag = ints[:, 3]
        self.rclosed = ints[:, 4]
        self.heap = b.heap[:capacity]  # OPEN: 4-ary heap rows (f, g, record), lazy deletion
        self.incons = b.incons[:capacity]
        self.table = b.table[:table_rows]
        self.ctr = np.zeros(N_CTR, dtype=np.int64)
        self.fctr = np.array([np.inf, 1.0, 0.0])  # F_INCUMBENT, F_EPS, F_WEIGHT

    def release(self) -> None:
        self.buffers.in_use = False

    @property
    def capacity(self) -> int:
        return self.rs.shape[0]

    def path(self, goal_parent: int) -> tuple[list[int], list[int]]:
        records, actions = [], []
        r = goal_parent
        while r >= 0:
            records.append(r)
            actions.append(int(self.raction[r]))
            r = int(self.rparent[r])
        records.reverse()
        actions.reverse()
        return records, actions[1:]  # the root has no action
