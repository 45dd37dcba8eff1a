"""A cost-to-go lower bound that knows bearing: backward Dijkstra over (x, y, bearing) cells.

Why: the 3-D cost-to-go (`planners.heuristics.cost3d.cost_to_go`) takes the cheapest routing
cell over every bearing, so a corridor flown the other way (a downwind leg beside the final
approach) looks as cheap to it as the corridor the aircraft must fly. This table keeps the
bearing and the Dubins-airplane turn limit, and it is still a lower bound of what the planner
charges.

The argument (each step is a test in tests/planners/test_heading_table.py):
- Cut any flown path into pieces of horizontal arc length `piece` (= the cell side a).
- A piece that starts in cell (i, j) with bearing in bin m (width beta) turns at most
  piece / R (R the minimum turn radius, slow primitives' too): its bearing stays in the bins
  m - k .. m + k, k = ceil(piece / (R beta)).
- Its displacement is piece times an average of unit vectors with bearings in that range,
  so it lies in piece x conv(arc); the end state lies in the cell square plus that set and the
  samples charged on the way in the cell square plus conv({0}, piece x arc). Both sets are
  convex polygons (the arc circumscribed by a polygon); the cells they touch are the piece's
  successors and its footprint (`_piece_geometry`, exact separating-axis tests).
- The planner charges samples at most `spacing` metres of horizontal arc apart (the fastest
  primitive's), each charging its chord x (1 + J) (J >= the routing weight of the sample's
  cell, the separation part >= 0), so a piece is charged at least `_charged_metres` x (1 + the
  cheapest routing weight in its footprint over its bearing bins and every height).
- From a cell within `piece` (plus the bearing a piece can turn) of the goal region the rest
  may be shorter than a piece: those cells are the sources (h = 0).
So h(i, j, m) = min over successor chains of the pieces' lower bounds is admissible, by
induction over the number of whole pieces. Height is left out (every height counts as the
cheapest); the planner takes the max of this table and the 3-D one, both lower bounds.

The table covers the whole airspace box and depends on the goal only through its source
cells, so it is cached per (routing cost contents, source cells) and shared by every flight
whose goal region has the same source cells.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np

from atc_env.airspace import Airspace
from atc_env.routing import RoutingGrid
from atc_env.dynamics import DubinsAirplane
from atc_env.grid import EMPTY_KEY, KEY_OFFSET, LEVEL_SHIFT, key_level_nb
from atc_env.units import TWO_PI, wrap, wrap_angle
from planners.heuristics.region import goal_box
from planners.heuristics.tables import (
    TableCache,
    dijkstra_pop,
    dijkstra_push,
    nested_count,
    routing_digest,
    side_by_side,
    square_cell_side,
)


@dataclass(frozen=True)
class HeadingTableConfig:
    """The coarse (x, y, bearing) grid of the heading-aware cost-to-go."""

    # m, cell side and piece length (rounded to a multiple of the routing cell)
    cell_xy: float = 2000.0
    bins: int = 24  # bearing bins over the circle (0.26 rad each)

    def __post_init__(self) -> None:
        if not (self.cell_xy > 0 and math.isfinite(self.cell_xy)):
            raise ValueError(f"cell_xy must be a positive number of metres, got {self.cell_xy}")
        if int(self.bins) != self.bins or self.bins < 4:
            raise ValueError(f"bins must be an integer >= 4, got {self.bins}")


@dataclass(frozen=True)
class HeadingCostToGo:
    """Lower bounds of the cost to go on (x, y, bearing) cells; cell (i, j, m) covers
    [(i0 + i) a, (i0 + i + 1) a) x [(j0 + j) a, ...) x [-pi + m beta, -pi + (m + 1) beta).

    `guide` is the same Dijkstra with each piece priced at its own cell and bin (a x (1 + the
    cheapest J_a there), no footprint, no neighbouring bins): an estimate, not a bound, that
    the greedy first pass follows along the learned corridors."""

    values: np.ndarray  # (nx, ny, bins) float64, cost units (metres x (1 + J))
    guide: np.ndarray  # (nx, ny, bins) float64, cost units
    origin: np.ndarray  # (2,) int64, global index of cell (0, 0)
    cell: float  # m, a
    bins: int

    def lookup(self, states: np.ndarray) -> np.ndarray:
        """h at states (0 outside the table).  (N, 4) -> (N,)"""
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        out = np.empty(s.shape[0])
        for n in range(s.shape[0]):
            out[n] = heading_lookup_nb(
                s[n, 0],
                s[n, 1],
                s[n, 3],
                self.values,
                self.origin[0],
                self.origin[1],
                self.cell,
                self.bins,
            )
        return out


@numba.njit(cache=True, inline="always")
def heading_lookup_nb(x, y, phi, values, i0, j0, cell, bins):
    """Table value at one state (0 outside)."""
    i = int(math.floor(x / cell)) - i0
    j = int(math.floor(y / cell)) - j0
    if i < 0 or j < 0 or i >= values.shape[0] or j >= values.shape[1]:
        return 0.0
    m = int((wrap(phi) + math.pi) * bins / TWO_PI)  # bin m: [-pi + m beta, -pi + (m + 1) beta)
    if m >= bins:
        m = bins - 1
    return values[i, j, m]


def heading_cost_to_go(
    routing: RoutingGrid,
    goal: np.ndarray,
    tolerance: np.ndarray,
    model: DubinsAirplane = DubinsAirplane(),
    airspace: Airspace = Airspace(),
    config: HeadingTableConfig = HeadingTableConfig(),
    digest: str | None = None,
) -> HeadingCostToGo:
    """The heading-aware lower bound for one goal region and routing cost (cached; `digest`:
    `routing_digest(routing)` if the caller has it already)."""
    goal = np.asarray(goal, dtype=np.float64)
    tol = np.asarray(tolerance, dtype=np.float64)
    a = square_cell_side(routing, config.cell_xy, "heading cost-to-go")
    bins = int(config.bins)
    (xlo, xhi), (ylo, yhi), _ = airspace.box
    origin = np.array([math.floor(xlo / a), math.floor(ylo / a)], dtype=np.int64)
    shape = (int(math.floor(xhi / a)) - origin[0] + 1, int(math.floor(yhi / a)) - origin[1] + 1)
    radius = model.min_turn_radius
    spread, ends, swept = _piece_geometry(a, radius, bins)
    sources = _source_cells(goal, tol, a, radius, bins, origin, shape)
    digest = digest or routing_digest(routing)
    key = (digest, a, bins, radius, sources.tobytes(), airspace, model)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit

    cheapest = _cheapest_by_column_and_bin(
        routing, a, bins, origin, shape, digest
    )  # (nx, ny, bins)
    charged = _charged_metres(PIECE_FRACTION * a, model)
    values, guide = side_by_side(
        lambda: _backward_dijkstra(
            _piece_lower_bounds(cheapest, swept, spread, charged), ends, spread, sources
        ),
        lambda: _backward_dijkstra(PIECE_FRACTION * a * (1.0 + cheapest), ends, spread, sources),
    )
    result = HeadingCostToGo(values, guide, origin, a, bins)
    _CACHE.put(key, result)
    return result


_CACHE = TableCache(16)
_COLUMNS = TableCache(2)  # ~3 MB each: the current snapshot and the one before


def _charged_metres(piece: float, model: DubinsAirplane) -> float:
    """The fewest horizontal chord metres the planner charges along a piece of `piece` metres
    of horizontal arc, the larger of two bounds:
    - at least floor(piece / spacing) sample points lie on it (consecutive points are at most
      `spacing`, the fastest primitive's, apart), each charging its chord, at least the shortest
      chord of any primitive;
    - the chords of the points on it span the arc from the point before the first one, at least
      piece - spacing metres, each chord at least its arc times the smallest chord-to-arc ratio.
    With one speed the first is the larger (and the one the default tables use)."""
    spacing = model.speed * model.dt / model.samples
    t = model.dt / model.samples
    controls = model.controls
    w = np.abs(controls[:, 0]) * t
    ratio = np.where(w > 1e-12, np.sin(w / 2) / np.maximum(w / 2, 1e-300), 1.0)  # chord / arc
    by_count = math.floor(piece / spacing) * float(np.min(controls[:, 2] * t * ratio))
    return max(by_count, max(piece - spacing, 0.0) * float(np.min(ratio)))


# --------------------------------------------------------------------------- geometry of a piece


# A piece is a hair shorter than the cell side, so that flying exactly along a cell row never
# reaches the cell after next (it would, at the limit, with pieces exactly one side long).
PIECE_FRACTION = 0.999


@functools.lru_cache(maxsize=8)
def _piece_geometry(a: float, radius: float, bins: int) -> tuple[int, np.ndarray, np.ndarray]:
    """Bin spread k, and per bearing bin the cell offsets a piece can end in and pass through.

    -> k, ends (bins, E, 2) int64 padded with a sentinel of 2**30, swept (bins, S, 2) likewise."""
    beta = 2.0 * math.pi / bins
    piece = PIECE_FRACTION * a
    turn = piece / radius
    k = int(math.ceil(turn / beta - 1e-12))
    ends, swept = [], []
    for m in range(bins):
        arc = piece * _arc_polygon(-math.pi + m * beta - turn, -math.pi + (m + 1) * beta + turn)
        ends.append(_reachable_cells(_convex_hull(arc), a))
        swept.append(_reachable_cells(_convex_hull(np.vstack([arc, [[0.0, 0.0]]])), a))
    return k, _pad(ends), _pad(swept)


def _arc_polygon(lo: float, hi: float, pieces: int = 256) -> np.ndarray:
    """Vertices of a polygon containing the unit arc from bearing lo to hi (circumscribed)."""
    delta = (hi - lo) / pieces
    mids = lo + delta * (np.arange(pieces) + 0.5)
    scale = 1.0 / math.cos(delta / 2.0)
    pts = [[math.cos(lo), math.sin(lo)]]
    pts += [[scale * math.cos(t), scale * math.sin(t)] for t in mids]
    pts.append([math.cos(hi), math.sin(hi)])
    return np.array(pts)


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain, counter-clockwise, no repeated end point."""
    pts = sorted(set(map(tuple, points)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _reachable_cells(displacements: np.ndarray, a: float) -> np.ndarray:
    """Cell offsets (i, j) a start anywhere in cell (0, 0) reaches with a displacement in the
    convex polygon: p + d lies in cell (i, j) for some p in [0, a)^2 exactly when d lies in the
    open box ((i - 1) a, (i + 1) a) x ((j - 1) a, (j + 1) a). Separating-axis test against
    that open box (strict: a polygon that only touches it does not count)."""
    lo = np.floor(displacements.min(axis=0) / a).astype(int)
    hi = np.floor(displacements.max(axis=0) / a).astype(int) + 1
    edges = np.roll(displacements, -1, axis=0) - displacements
    axes = np.vstack([np.stack([edges[:, 1], -edges[:, 0]], axis=1), [[1.0, 0.0], [0.0, 1.0]]])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    proj = displacements @ axes.T  # (V, A)
    pmin, pmax = proj.min(axis=0), proj.max(axis=0)
    out = []
    for i in range(lo[0], hi[0] + 1):
        for j in range(lo[1], hi[1] + 1):
            box = a * np.array(
                [[i - 1, j - 1], [i + 1, j - 1], [i + 1, j + 1], [i - 1, j + 1]], dtype=float
            )
            bproj = box @ axes.T
            if np.all(bproj.min(axis=0) < pmax) and np.all(bproj.max(axis=0) > pmin):
                out.append((i, j))
    return np.array(out, dtype=np.int64)


_PAD = 1 << 30  # pads the offset tables: rows of fewer offsets end at the first _PAD


def _pad(rows: list[np.ndarray]) -> np.ndarray:
    n = max(len(r) for r in rows)
    out = np.full((len(rows), n, 2), _PAD, dtype=np.int64)
    for m, r in enumerate(rows):
        out[m, : len(r)] = r
    return out


def _source_cells(goal, tol, a, radius, bins, origin, shape) -> np.ndarray:
    """(nx, ny, bins) bool: cells from which the goal region may be less than one piece away.

    The goal's own region, not the goal's whole table cell: widened to the cell (so that goals
    on one runway end share a table) the bound is looser near the goal, and the default model
    trained with it imitated its held-out flights less well
    (docs/design.md, "Heuristics and their admissibility")."""
    beta = 2.0 * math.pi / bins
    box_lo, box_hi = goal_box(goal, tol)
    gx = np.array([box_lo[0], box_hi[0]])
    gy = np.array([box_lo[1], box_hi[1]])
    xs = (origin[0] + np.arange(shape[0])) * a  # cell lower edges
    ys = (origin[1] + np.arange(shape[1])) * a
    # distance between each cell square and the goal box, per axis, then Euclidean
    dx = np.maximum(np.maximum(gx[0] - (xs + a), xs - gx[1]), 0.0)
    dy = np.maximum(np.maximum(gy[0] - (ys + a), ys - gy[1]), 0.0)
    piece = PIECE_FRACTION * a
    near = np.hypot(dx[:, None], dy[None, :]) < piece * (1.0 + 1e-9)
    # bearing: a piece turns at most piece / R; the region's bearing band is goal phi +- tol
    reach = piece / radius + tol[3] + 1e-9
    centre = -math.pi + beta * (np.arange(bins) + 0.5)
    gap = np.abs(wrap_angle(centre - goal[3])) - beta / 2.0
    turnable = gap <= reach
    return near[:, :, None] & turnable[None, None, :]


# --------------------------------------------------------------------------- costs and the search


def _cheapest_by_column_and_bin(
    routing: RoutingGrid, a: float, bins: int, origin, shape, digest: str
) -> np.ndarray:
    """Cheapest J_a per (x-y cell, bearing bin) over every height, summed over the routing
    levels: each level's smallest weight meeting the column and bin, or its `default` wherever
    one of its cells there may be unseen (always, in practice: columns span the whole airspace).
    It does not depend on the goal: built once per routing cost (`digest`) for all its goals,
    read-only."""
    key = (digest, a, bins, tuple(origin), tuple(shape))
    hit = _COLUMNS.get(key)
    if hit is not None:
        return hit
    rho = routing.grid.rho
    ratio = int(round(a / rho[0]))
    out = None
    for level, (factor, default) in enumerate(zip(routing.factors, routing.defaults)):
        for f in factor[:2]:
            nested_count(ratio, int(f))  # the level's cells must nest in the columns
        part = np.full((shape[0], shape[1], bins), float(default))
        _scatter_min(
            part,
            routing.row_keys(),
            routing.weights,
            ratio,
            float(rho[3]),
            origin[0],
            origin[1],
            level,
            routing.n_levels,
            factor.copy(),
        )
        out = part if out is None else out + part
    out.flags.writeable = False
    _COLUMNS.put(key, out)
    return out


@numba.njit(cache=True, nogil=True)
def _scatter_min(out, row_keys, weights, ratio, rho_phi, i0, j0, level, n_levels, factor):
    """One pass over the routing cost's rows (`RoutingGrid.row_keys`, keys unpacked as
    `atc_env.grid.unpack_level_keys` does), level `level`'s cells only: a cell factor[0] base
    cells wide covers columns (i f) // ratio .. (i f + f - 1) // ratio, and its bearing
    interval, base cells p f .. p f + f - 1 ([p f rho, (p f + f) rho) within [-pi, pi)), meets
    bins m_lo..m_hi."""
    nx, ny, bins = out.shape
    beta = 2.0 * math.pi / bins
    for n in range(row_keys.shape[0]):
        key = row_keys[n]
        if key == EMPTY_KEY or key_level_nb(key, n_levels) != level:
            continue
        p = (key & 0xFFFF) - KEY_OFFSET - (level << LEVEL_SHIFT)
        i = ((key >> 48) & 0xFFFF) - KEY_OFFSET
        j = ((key >> 32) & 0xFFFF) - KEY_OFFSET
        lo = max(p * factor[3] * rho_phi, -math.pi)
        hi = min((p * factor[3] + factor[3]) * rho_phi, math.pi)
        m_lo = max(int(math.floor((lo + math.pi) / beta)), 0)
        m_hi = min(int(math.ceil((hi + math.pi) / beta)) - 1, bins - 1)
        w = max(weights[n], 0.0)
        for ci in range(
            i * factor[0] // ratio - i0, (i * factor[0] + factor[0] - 1) // ratio - i0 + 1
        ):
            for cj in range(
                j * factor[1] // ratio - j0, (j * factor[1] + factor[1] - 1) // ratio - j0 + 1
            ):
                if not (0 <= ci < nx and 0 <= cj < ny):
                    continue
                for m in range(m_lo, m_hi + 1):
                    if w < out[ci, cj, m]:
                        out[ci, cj, m] = w


@numba.njit(cache=True, nogil=True)
def _piece_lower_bounds(cheapest, swept, spread, charged):
    """(nx, ny, bins): charged x (1 + cheapest J_a over the piece's footprint and bearing bins)."""
    nx, ny, nb = cheapest.shape
    out = np.empty_like(cheapest)
    for i in range(nx):
        for j in range(ny):
            for m in range(nb):
                best = np.inf
                for q in range(swept.shape[1]):
                    di = swept[m, q, 0]
                    if di == _PAD:
                        break
                    ii = i + di
                    jj = j + swept[m, q, 1]
                    for dm in range(-spread, spread + 1):
                        mm = (m + dm) % nb
                        if 0 <= ii < nx and 0 <= jj < ny:
                            v = cheapest[ii, jj, mm]
                        else:
                            v = 0.0  # outside the table: nothing known, charge nothing
                        if v < best:
                            best = v
                out[i, j, m] = charged * (1.0 + best)
    return out


@numba.njit(cache=True, nogil=True)
def _backward_dijkstra(piece, ends, spread, sources):
    """h(C) = piece(C) + min over successors h(C'); h = 0 on sources.  -> (nx, ny, bins)

    The edge into C costs piece(C) whichever successor it comes from, and Dijkstra settles
    cells in increasing h, so the first settled successor of C fixes h(C): every cell is
    pushed once, no decrease-key."""
    nx, ny, nb = piece.shape
    h = np.full(piece.shape, np.inf)
    n = nx * ny * nb
    heap_v = np.empty(n + 1)
    heap_i = np.empty(n + 1, dtype=np.int64)
    size = 0
    for i in range(nx):
        for j in range(ny):
            for m in range(nb):
                if sources[i, j, m]:
                    h[i, j, m] = 0.0
                    size = dijkstra_push(heap_v, heap_i, size, 0.0, (i * ny + j) * nb + m)
    while size > 0:
        v = heap_v[0]
        c = heap_i[0]
        size = dijkstra_pop(heap_v, heap_i, size)
        i2 = c // (ny * nb)
        j2 = (c // nb) % ny
        m2 = c % nb
        # predecessors: bins m whose pieces can end in bin m2, cells whose end offsets reach
        # (i2, j2)
        for dm in range(-spread, spread + 1):
            m = (m2 + dm) % nb
            for q in range(ends.shape[1]):
                di = ends[m, q, 0]
                if di == _PAD:
                    break
                i = i2 - di
                j = j2 - ends[m, q, 1]
                if i < 0 or j < 0 or i >= nx or j >= ny or h[i, j, m] != np.inf:
                    continue
                h[i, j, m] = v + piece[i, j, m]
                size = dijkstra_push(heap_v, heap_i, size, h[i, j, m], (i * ny + j) * nb + m)
    return h
