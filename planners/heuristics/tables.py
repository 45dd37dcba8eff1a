"""What both cost-to-go tables share: their caches, the routing cost's digest that keys them,
the rounding of their cells to whole routing cells, and the heap of their Dijkstras."""

from __future__ import annotations

from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor

import numba

from atc_env.routing import RoutingGrid


def square_cell_side(routing: RoutingGrid, cell_xy: float, table: str) -> float:
    """A coarse table's horizontal cell side: `cell_xy` rounded to whole routing cells, which
    must be square in x-y (each coarse cell then covers whole routing cells)."""
    rho = routing.grid.rho
    if rho[0] != rho[1]:
        raise ValueError(f"the {table} needs a routing grid with square x-y cells")
    return multiple_of(cell_xy, float(rho[0]))


def nested_count(ratio: int, factor: int) -> int:
    """How many cells of a level `factor` base cells wide meet one table cell `ratio` base cells
    wide, both aligned at 0 (one divides the other: the cells nest)."""
    if ratio % factor and factor % ratio:
        raise ValueError(
            f"a routing level {factor} base cells wide does not nest in a heuristic cell "
            f"{ratio} base cells wide: choose level factors that divide or are multiples of it "
            "(powers of two)"
        )
    return max(ratio // factor, 1)


def multiple_of(value: float, unit: float) -> float:
    """`value` rounded to a whole number (>= 1) of `unit`s."""
    return max(1, round(value / unit)) * unit


class TableCache:
    """The most recently used tables, by key (a least-recently-used dict of bounded size)."""

    every: list["TableCache"] = []  # all of the process's caches, for `clear_table_caches`

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict = OrderedDict()
        TableCache.every.append(self)

    def get(self, key):
        hit = self._items.get(key)
        if hit is not None:
            self._items.move_to_end(key)
        return hit

    def put(self, key, value) -> None:
        self._items[key] = value
        while len(self._items) > self.size:
            self._items.popitem(last=False)

    def clear(self) -> None:
        self._items.clear()


def clear_table_caches() -> None:
    """Forget every cached heuristic table (a benchmark timing cold builds)."""
    for cache in TableCache.every:
        cache.clear()


_HELPER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tables")  # its thread: on use


def side_by_side(first, second):
    """(first(), second()), `second` on a helper thread while `first` runs in this one. Each
    table's bound and guide are two Dijkstras over the same cells, compiled `nogil`, so on a
    machine with a free core a plan's tables take the time of one (a plain call's clock
    includes them); the values do not depend on it."""
    later = _HELPER.submit(second)
    return first(), later.result()


def routing_digest(routing: RoutingGrid) -> str:
    """A digest of a routing cost's contents: tables are cached by what the cost is, not by the
    object (a caller may reuse arrays it changed in place). A frozen snapshot carries its own."""
    return routing.content_digest()


# The heap of both backward Dijkstras: values beside items, pushed once each (no decrease-key).
# Four children a node, as OPEN's (planners/search/heap.py): half the levels of a binary heap,
# and a node's children share a cache line; 20% faster on the heading table's 412,000 cells.
# Both Dijkstras fix a cell's value from its first settled neighbour, so their tables do not
# depend on the order in which equal values leave the heap.


@numba.njit(cache=True, inline="always")
def dijkstra_push(heap_v, heap_i, size, value, item):
    pos = size
    while pos > 0:
        parent = (pos - 1) >> 2
        if heap_v[parent] <= value:
            break
        heap_v[pos] = heap_v[parent]
        heap_i[pos] = heap_i[parent]
        pos = parent
    heap_v[pos] = value
    heap_i[pos] = item
    return size + 1


@numba.njit(cache=True, inline="always")
def dijkstra_pop(heap_v, heap_i, size):
    size -= 1
    value = heap_v[size]
    item = heap_i[size]
    pos = 0
    while True:
        first = 4 * pos + 1
        if first >= size:
            break
        best = first
        best_v = heap_v[first]
        for child in range(first + 1, min(first + 4, size)):
            if heap_v[child] < best_v:
                best_v = heap_v[child]
                best = child
        if best_v >= value:
            break
        heap_v[pos] = best_v
        heap_i[pos] = heap_i[best]
        pos = best
    if size > 0:
        heap_v[pos] = value
        heap_i[pos] = item
    return size
