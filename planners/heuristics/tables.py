"""What both cost-to-go tables share: their caches, the routing cost's digest that keys them,
the rounding of their cells to whole routing cells, and the binary heap of their Dijkstras."""

from __future__ import annotations

from collections import OrderedDict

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


def routing_digest(routing: RoutingGrid) -> str:
    """A digest of a routing cost's contents: tables are cached by what the cost is, not by the
    object (a caller may reuse arrays it changed in place). A frozen snapshot carries its own."""
    return routing.content_digest()


# The binary heap of both backward Dijkstras: values beside items, pushed once each (no
# decrease-key).


@numba.njit(cache=True, inline="always")
def dijkstra_push(heap_v, heap_i, size, value, item):
    pos = size
    while pos > 0:
        parent = (pos - 1) >> 1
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
        child = 2 * pos + 1
        if child >= size:
            break
        if child + 1 < size and heap_v[child + 1] < heap_v[child]:
            child += 1
        if heap_v[child] >= value:
            break
        heap_v[pos] = heap_v[child]
        heap_i[pos] = heap_i[child]
        pos = child
    if size > 0:
        heap_v[pos] = value
        heap_i[pos] = item
    return size
