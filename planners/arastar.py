"""ARA* (Likhachev, Gordon & Thrun 2004) over the Dubins airplane primitives, compiled with numba.

The search, in the manner of Hybrid A*:
- States are continuous and propagated exactly; the lattice cell (`atc_env.dynamics.Lattice`,
  125 m, 125 m, 50 m, 0.05 rad), plus the step depth when the cost depends on time, only
  detects duplicates. A cheaper arrival in a cell *replaces* the cell's state. Every arrival
  is an immutable record (state, g, parent record, action), and the cell table points at the
  cell's current record, so a path read back through parents is always an exact rollout.
- An expansion rotates precomputed body-frame offsets of the primitives' sample points by the
  node's bearing (two trig calls per expansion, none per sample).
- Edge cost: the sum over the primitive's `samples` sample intervals of the exact 3-D chord
  between consecutive sample points times (1 + J) at the interval's end, exactly the rule of
  `Cost.path_cost` on `PlanResult.dense()`. Chords of the exact arc (not rounded endpoints):
  the hard turn's chords are 2.3e-4 shorter than its arc, and the Dubins bound is scaled by
  that ratio to stay below the charge.
- Goal region (default +-500 m, +-500 m, +-25 m, +-0.125 rad) tested at every sample point.
  When a sample of a primitive is inside, the path ends at that sample: the last action of a
  plan is flown for `final_samples` of its `samples` sample intervals.
- Heuristic: max of the straight-line distance to the goal box, the climb bound (the height
  still to lose or gain takes |dz| / 6 m/s of flight, 16.7 horizontal m per m) and the turn
  bound (R per radian of bearing still to turn), the Dubins airplane lower bound to a virtual
  target ahead of the region (all times 1 + the cheapest J_a anywhere), and (with a routing
  cost and `cost_aware_heuristic`) the coarse 3-D cost-to-go (`planners.heuristics`). The
  Dubins bound is evaluated lazily, when a record reaches the top of OPEN (most generated
  records never do). Ties in f = g + eps h go to the larger g.
- Greedy first pass (under a routing cost, by default): keyed g + 5 max(h, (1 + default) L),
  L the metres still to fly. Under a learned cost any lower bound sees the cheap corridors at
  ~1 per metre, while a lattice path, which cannot stay inside 4-D corridor cells, pays ~101
  per metre; plain ARA* at eps 151.5 then floods near the goal (42% of LFPG arrivals had no
  plan at 5 s), the greedy pass finishes like the path-length planner. It proves only
  cost / min over OPEN and INCONS of (g + h) (recorded as that pass's epsilon).
- ARA* passes eps_initial -> eps_final by eps_decrement (SBPL's 5.0 / 0.2 / 1.0; "auto"
  starts at 1.5 (1 + default) and shrinks geometrically under a routing cost); states
  improved after their expansion wait in INCONS and join OPEN at the next pass. The last pass
  (eps = 1) re-opens them instead, so it is plain A* with re-expansions, which stays optimal
  with the cell-wise (not consistent) cost-to-go bound.
- Budgets: the compiled loop runs chunks of expansions; Python checks the wall clock between
  chunks. An expansion budget makes a plan deterministic.

The proven bound `epsilon` is min(eps of the last finished pass, cost / min over OPEN and
INCONS of g + h) (as SBPL reports it). Like every Hybrid A*, the optimum it refers to is
that of the search with cell-wise replacement; on a lattice fine enough that only identical
states share a cell, it is the exact optimum over primitive sequences (tests check this
against a plain Dijkstra).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from atc_env.costs import Cost, cost_rate_nb
from atc_env.dynamics import DubinsAirplane, Lattice
from atc_env.grid import hash_key, pack_cell, wrap_angle
from planners.dubins import dubins_airplane_lower_bound_nb
from planners.heuristics import CostToGoConfig, cost_to_go, region_target

# Search status codes returned by the compiled loop.
PASS_DONE, CHUNK_DONE, EXHAUSTED, FULL = 0, 1, 2, 3
# ctr slots
N_REC, HEAP_N, INCONS_N, EXPANSIONS, PASS_ID, GOAL_PARENT, GOAL_ACTION, GOAL_K, REOPEN = range(9)
# flag bits
SUPERSEDED, IN_INCONS, H_FULL = 1, 2, 4
DEPTH_MIX = np.int64(-7046029254386353131)  # 0x9E3779B97F4A7C15 as int64: spreads depths over keys
DEFAULT_TOLERANCE = (500.0, 500.0, 25.0, 0.125)  # m, m, m, rad


@dataclass
class PassRecord:
    """One finished (or interrupted) ARA* pass with a solution."""

    epsilon: float  # inflation of the pass
    cost: float  # cost of its solution
    seconds: float  # wall time since the start of the plan
    expansions: int  # expansions since the start of the plan
    actions: np.ndarray  # (K,) primitive indices of its solution
    final_samples: int  # sample intervals flown of the last primitive


@dataclass
class PlanResult:
    """A plan: `states[k]` at `times[k]`; the last primitive may stop early (`final_samples`)."""

    states: np.ndarray  # (K+1, 4) x, y, z m, phi rad; the last row is where the goal is reached
    actions: np.ndarray  # (K,) int64 primitive indices
    times: np.ndarray  # (K+1,) UNIX s: t0 + k dt, the last one t0 + (K - 1 + final_samples / samples) dt
    cost: float  # sum of length x (1 + J) charged; inf when timed out
    epsilon: float  # proven suboptimality bound (inf when timed out)
    expansions: int
    seconds: float  # wall time of the plan
    timed_out: bool  # the budget ended before any solution
    passes: list[PassRecord] = field(default_factory=list)
    time_to_first: float = math.inf  # s until the first solution
    final_samples: int = 0  # sample intervals of the last primitive flown (== model.samples if whole)
    status: str = ""  # "optimal", "time", "expansions", "memory", "exhausted", "passes" (max_passes)
    model: DubinsAirplane = field(default_factory=DubinsAirplane)

    def dense(self, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """States and times at the primitives' sample points, start included.  -> (M, 4), (M,)

        With n = model.samples (the default) these are exactly the points the planner charged.
        """
        m = self.model
        n = m.samples if n is None else int(n)
        if n < 1:
            raise ValueError("n must be >= 1")
        if self.states.shape[0] == 0:
            return np.empty((0, 4)), np.empty(0)
        table = _primitive_table(m, n)
        out = [self.states[:1]]
        times = [self.times[:1]]
        last = len(self.actions) - 1
        for k, a in enumerate(self.actions):
            s = self.states[k]
            pts = _rotate(s, table[a])  # (n, 4)
            ts = self.times[k] + m.dt * np.arange(1, n + 1) / n
            if k == last and self.final_samples < m.samples:
                flown = m.dt * self.final_samples / m.samples
                keep = ts < self.times[k] + flown - 1e-9
                pts = np.vstack([pts[keep], self.states[k + 1][None]])
                ts = np.append(ts[keep], self.times[k + 1])
            out.append(pts)
            times.append(ts)
        return np.vstack(out), np.concatenate(times)


def _primitive_table(model: DubinsAirplane, n: int) -> np.ndarray:
    """Body-frame offsets (dx, dy, dz, dphi) of each primitive's n sample points.  -> (A, n, 4)"""
    zero = np.zeros((model.n_actions, 4))
    pts = model.sample(zero, np.arange(model.n_actions), n)
    # dphi unwrapped (the turn of a primitive is below pi): rotation needs the raw increment
    pts[:, :, 3] = model.controls[:, 0][:, None] * (model.dt * np.arange(1, n + 1) / n)[None, :]
    return np.ascontiguousarray(pts)


def _sample_chords(offsets: np.ndarray) -> np.ndarray:
    """(A,) 3-D chord between consecutive sample points of each primitive, metres.

    All chords of a primitive are equal (a helix is uniform), so charging chord x (1 + J) per
    sample is exactly `Cost.path_cost` on the dense path. A chord is shorter than its arc by
    (w dt / n)^2 / 24 relative at most (2.3e-4 on the hard turn); the Dubins bound is scaled
    by the smallest chord-to-arc ratio so it stays below what is charged.
    """
    return np.linalg.norm(offsets[:, 0, :3], axis=1)


def _rotate(state: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Sample states of one primitive from `state`, the same arithmetic as the search.  (4,), (n, 4)"""
    c, s = math.cos(state[3]), math.sin(state[3])
    out = np.empty_like(offsets)
    out[:, 0] = state[0] + (c * offsets[:, 0] - s * offsets[:, 1])
    out[:, 1] = state[1] + (s * offsets[:, 0] + c * offsets[:, 1])
    out[:, 2] = state[2] + offsets[:, 2]
    out[:, 3] = wrap_angle(state[3] + offsets[:, 3])
    return out


# --------------------------------------------------------------------------- compiled search


@numba.njit(cache=True, inline="always")
def _wrap(phi):
    return (phi + math.pi) % (2.0 * math.pi) - math.pi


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


@numba.njit(cache=True)
def _heap_push(heap, size, f, g, r):
    """Push record r with key f. Rows of `heap` are (f, g, record): a comparison reads one
    cache line instead of chasing the record index into the big record arrays."""
    pos = size
    while pos > 0:
        parent = (pos - 1) >> 1
        if not _before(f, g, heap[parent, 0], heap[parent, 1]):
            break
        _move(heap, pos, parent)
        pos = parent
    heap[pos, 0] = f
    heap[pos, 1] = g
    heap[pos, 2] = r
    return size + 1


@numba.njit(cache=True)
def _sift_down(heap, size, pos):
    f, g, r = heap[pos, 0], heap[pos, 1], heap[pos, 2]
    while True:
        child = 2 * pos + 1
        if child >= size:
            break
        if child + 1 < size and _before(heap[child + 1, 0], heap[child + 1, 1], heap[child, 0], heap[child, 1]):
            child += 1
        if not _before(heap[child, 0], heap[child, 1], f, g):
            break
        _move(heap, pos, child)
        pos = child
    heap[pos, 0] = f
    heap[pos, 1] = g
    heap[pos, 2] = r


@numba.njit(cache=True)
def _heap_pop(heap, size):
    """Remove the top; returns the new size (read the top before calling)."""
    size -= 1
    if size > 0:
        _move(heap, 0, size)
        _sift_down(heap, size, 0)
    return size


@numba.njit(cache=True, inline="always")
def _gaps(x, y, z, phi, hp):
    """Straight-line metres to the goal box, and the height (m) and bearing (rad) still outside
    its bands: the shared start of `_cheap_heuristic` and `_length_bound`."""
    ex = max(abs(x - hp[0]) - hp[4], 0.0)
    ey = max(abs(y - hp[1]) - hp[5], 0.0)
    ez = max(abs(z - hp[2]) - hp[6], 0.0)
    ephi = max(abs(_wrap(phi - hp[3])) - hp[7], 0.0)
    return math.sqrt(ex * ex + ey * ey + ez * ez), ez, ephi


@numba.njit(cache=True, inline="always")
def _cheap_heuristic(x, y, z, phi, hp, hgrid):
    """Straight line to the goal box, the climb and turn bounds, and the cost-to-go grid when on.

    Climb and turn: the aircraft flies `speed` horizontally while its height changes at most
    `max_climb_rate` and its bearing at most `max_turn_rate`, so reaching the region's height
    band takes at least ez / climb seconds and its bearing band dphi / turn seconds: that many
    seconds of flight, v t horizontal metres, each charged at least (1 + cheapest J). Near the
    goal these are 16.7x (height) and R x (bearing) stronger than the straight line."""
    line, ez, ephi = _gaps(x, y, z, phi, hp)
    h = line * hp[24]
    if ez > 0.0:
        h = max(h, ez * hp[25] * hp[27])
    if ephi > 0.0:
        h = max(h, ephi * hp[26] * hp[27])
    if hp[16] != 0.0:
        i = int(math.floor(x / hp[17])) - int(hp[20])
        j = int(math.floor(y / hp[18])) - int(hp[21])
        k = int(math.floor(z / hp[19])) - int(hp[22])
        if 0 <= i < hgrid.shape[0] and 0 <= j < hgrid.shape[1] and 0 <= k < hgrid.shape[2]:
            v = hgrid[i, j, k]
            if v > h:
                h = v
    return h


@numba.njit(cache=True, inline="always")
def _dubins_heuristic(x, y, z, phi, hp):
    """The Dubins airplane bound to the region (see planners.heuristics.region_target)."""
    d = dubins_airplane_lower_bound_nb(x, y, z, phi, hp[8], hp[9], hp[10], hp[11], hp[13], hp[14], hp[15]) - hp[12]
    return d * hp[23]


@numba.njit(cache=True)
def _heuristic(x, y, z, phi, hp, hgrid):
    """The full heuristic: max of the cheap bounds and the Dubins bound."""
    return max(_cheap_heuristic(x, y, z, phi, hp, hgrid), _dubins_heuristic(x, y, z, phi, hp))


@numba.njit(cache=True, inline="always")
def _length_bound(x, y, z, phi, hp):
    """Metres still to fly (straight line, climb and turn bounds; no cost): the greedy pass's guide."""
    d, ez, ephi = _gaps(x, y, z, phi, hp)
    if ez > 0.0:
        d = max(d, ez * hp[25])
    if ephi > 0.0:
        d = max(d, ephi * hp[26])
    return d


@numba.njit(cache=True, inline="always")
def _key(g, h, length, eps, weight):
    """OPEN key: g + eps max(h, weight x metres to go). weight 0: plain ARA*; weight > 0 (the
    greedy first pass) prices every remaining metre at `weight`, not a lower bound."""
    return g + eps * max(h, weight * length)


@numba.njit(cache=True)
def _table_slot(table, rkey, rdepth, key, depth, timed, mask):
    """Slot of (key, depth) in the cell table: its record there, or the empty slot to use.

    Rows of `table` are (cell key, record); the key sits beside the record so a probe reads
    one cache line, and only a time-dependent search looks up the record's depth."""
    mixed = key ^ (np.int64(depth) * DEPTH_MIX) if timed else key
    slot = hash_key(mixed, mask)
    while True:
        r = table[slot, 1]
        if r < 0:
            return slot
        if table[slot, 0] == key and (not timed or rdepth[r] == depth):
            return slot
        slot = (slot + 1) & mask


@numba.njit(cache=True)
def _rebuild_table(table, rkey, rdepth, rflag, n, timed):
    table[:, :] = -1
    mask = np.int64(table.shape[0] - 1)
    for r in range(n):
        if rflag[r] & SUPERSEDED:
            continue
        slot = _table_slot(table, rkey, rdepth, rkey[r], rdepth[r], timed, mask)
        table[slot, 0] = rkey[r]
        table[slot, 1] = r


@numba.njit(cache=True)
def _improve(
    rs, rg, rh, rlen, rparent, raction, rdepth, rkey, rflag, rclosed, table, heap, incons,
    ctr, fctr, chunk,
    offsets, seg, lat, hp, hgrid, t0, dt, timed, cost_on,
    route_params, table_keys, table_rows, weights, sep_params, clock, positions,
):
    """Expand until the pass ends, `chunk` expansions are done, or the record arrays fill up."""
    n_actions = offsets.shape[0]
    n_samples = offsets.shape[1]
    mask = np.int64(table.shape[0] - 1)
    cap = rs.shape[0]
    eps = fctr[1]
    weight = fctr[2]
    pass_id = ctr[PASS_ID]
    reopen = ctr[REOPEN] != 0
    gx, gy, gz, tx, ty, tz = hp[0], hp[1], hp[2], hp[4], hp[5], hp[6]
    reach_xy = 0.0  # farthest a sample point gets from the node, per axis
    reach_z = 0.0
    for a in range(n_actions):
        for k in range(n_samples):
            reach_xy = max(reach_xy, abs(offsets[a, k, 0]), abs(offsets[a, k, 1]))
            reach_z = max(reach_z, abs(offsets[a, k, 2]))
    reach_xy += 1.0
    reach_z += 1.0
    done = 0
    while True:
        size = ctr[HEAP_N]
        if size == 0:
            return EXHAUSTED
        top = np.int64(heap[0, 2])
        if rflag[top] & SUPERSEDED:
            ctr[HEAP_N] = _heap_pop(heap, size)
            continue
        if fctr[0] <= heap[0, 0]:
            return PASS_DONE
        if not (rflag[top] & H_FULL):
            # Lazy heuristic: a record enters OPEN with the cheap bounds; the Dubins bound
            # (most of an expansion's work) is added only when it reaches the top.
            rflag[top] |= H_FULL
            dub = _dubins_heuristic(rs[top, 0], rs[top, 1], rs[top, 2], rs[top, 3], hp)
            rh[top] = max(rh[top], dub)
            rlen[top] = max(rlen[top], dub / hp[23])  # hp[23] > 0: the Dubins bound's scale
            f = _key(rg[top], rh[top], rlen[top], eps, weight)
            if f > heap[0, 0]:
                size = _heap_pop(heap, size)
                ctr[HEAP_N] = _heap_push(heap, size, f, rg[top], top)
                continue
        if done >= chunk:
            return CHUNK_DONE
        if ctr[N_REC] + n_actions + 1 > cap:
            return FULL
        ctr[HEAP_N] = _heap_pop(heap, size)
        rclosed[top] = pass_id
        done += 1
        ctr[EXPANSIONS] += 1

        x, y, z, phi = rs[top, 0], rs[top, 1], rs[top, 2], rs[top, 3]
        g = rg[top]
        depth = rdepth[top]
        t_node = t0 + depth * dt
        c = math.cos(phi)
        s = math.sin(phi)
        # Far from the region and with J = 0, only the end point of a primitive matters.
        near = abs(x - gx) <= tx + reach_xy and abs(y - gy) <= ty + reach_xy and abs(z - gz) <= tz + reach_z
        first = 0 if (near or cost_on) else n_samples - 1
        for a in range(n_actions):
            edge = first * seg[a]
            hit = -1
            sx = sy = sz = 0.0
            step = seg[a]
            for k in range(first, n_samples):
                bx = offsets[a, k, 0]
                by = offsets[a, k, 1]
                sx = x + (c * bx - s * by)
                sy = y + (s * bx + c * by)
                sz = z + offsets[a, k, 2]
                if cost_on:
                    j = cost_rate_nb(
                        sx, sy, sz, _wrap(phi + offsets[a, k, 3]), t_node + dt * (k + 1) / n_samples,
                        route_params, table_keys, table_rows, weights, sep_params, clock, positions,
                    )
                    edge += step * (1.0 + j)
                else:
                    edge += step
                # bearing last: the position test rejects almost every sample cheaply
                if abs(sx - gx) <= tx and abs(sy - gy) <= ty and abs(sz - gz) <= tz:
                    if abs(_wrap(phi + offsets[a, k, 3] - hp[3])) <= hp[7]:
                        hit = k
                        break
            if hit >= 0:
                # Stopping at the region is never dearer than flying on, so no successor.
                if g + edge < fctr[0]:
                    fctr[0] = g + edge
                    ctr[GOAL_PARENT] = top
                    ctr[GOAL_ACTION] = a
                    ctr[GOAL_K] = hit + 1
                continue
            if sx < lat[4] or sx > lat[5] or sy < lat[6] or sy > lat[7] or sz < lat[8] or sz > lat[9]:
                continue
            sphi = _wrap(phi + offsets[a, n_samples - 1, 3])
            new_g = g + edge
            key = pack_cell(
                int(math.floor(sx / lat[0])), int(math.floor(sy / lat[1])),
                int(math.floor(sz / lat[2])), int(math.floor(sphi / lat[3])),
            )
            slot = _table_slot(table, rkey, rdepth, key, depth + 1, timed, mask)
            cur = table[slot, 1]
            if cur >= 0 and new_g >= rg[cur]:
                continue
            h = _cheap_heuristic(sx, sy, sz, sphi, hp, hgrid)
            if new_g + h >= fctr[0]:
                continue  # cannot beat the incumbent solution (h is a lower bound): saves memory
            if cur >= 0:
                rflag[cur] |= SUPERSEDED
            r = ctr[N_REC]
            ctr[N_REC] = r + 1
            rs[r, 0] = sx
            rs[r, 1] = sy
            rs[r, 2] = sz
            rs[r, 3] = sphi
            rg[r] = new_g
            rparent[r] = top
            raction[r] = a
            rdepth[r] = depth + 1
            rkey[r] = key
            rflag[r] = 0
            rh[r] = h
            rlen[r] = _length_bound(sx, sy, sz, sphi, hp) if weight > 0.0 else 0.0
            table[slot, 0] = key
            table[slot, 1] = r
            if cur >= 0 and rclosed[cur] == pass_id and not reopen:
                rclosed[r] = pass_id
                rflag[r] |= IN_INCONS
                incons[ctr[INCONS_N]] = r
                ctr[INCONS_N] += 1
            else:
                rclosed[r] = -1
                ctr[HEAP_N] = _heap_push(heap, ctr[HEAP_N], _key(new_g, h, rlen[r], eps, weight), new_g, r)


@numba.njit(cache=True)
def _next_pass(rg, rh, rlen, rflag, rclosed, heap, incons, ctr, fctr, eps, weight, reopen):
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
        heap[i, 0] = _key(rg[r], rh[r], rlen[r], eps, weight)
    for pos in range(size // 2 - 1, -1, -1):
        _sift_down(heap, size, pos)
    ctr[HEAP_N] = size
    ctr[PASS_ID] += 1
    ctr[REOPEN] = 1 if reopen else 0
    fctr[1] = eps
    fctr[2] = weight


@numba.njit(cache=True)
def _open_lower_bound(rg, rh, rflag, heap, incons, ctr):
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


# --------------------------------------------------------------------------- Python driver


class _Search:
    """Flat record arrays of one search; grows by doubling between compiled chunks."""

    def __init__(self, capacity: int, timed: bool) -> None:
        self.timed = timed
        self.rs = np.empty((capacity, 4))  # x, y, z, phi
        self.rg = np.empty(capacity)  # g
        self.rh = np.empty(capacity)  # h, a lower bound of the cost to go
        self.rlen = np.zeros(capacity)  # metres still to fly, a lower bound (greedy pass only)
        self.rparent = np.empty(capacity, dtype=np.int32)
        self.raction = np.empty(capacity, dtype=np.int8)
        self.rdepth = np.empty(capacity, dtype=np.int32)
        self.rkey = np.empty(capacity, dtype=np.int64)
        self.rflag = np.zeros(capacity, dtype=np.int8)
        self.rclosed = np.empty(capacity, dtype=np.int32)
        self.heap = np.empty((capacity, 3))  # OPEN: binary heap rows (f, g, record), lazy deletion
        self.incons = np.empty(capacity, dtype=np.int64)
        self.table = np.full((2 * capacity, 2), -1, dtype=np.int64)
        self.ctr = np.zeros(16, dtype=np.int64)
        self.fctr = np.array([np.inf, 1.0, 0.0])  # incumbent cost, eps, greedy weight

    @property
    def capacity(self) -> int:
        return self.rs.shape[0]

    def grow(self, capacity: int) -> None:
        n = int(self.ctr[N_REC])
        for name in ("rs", "rg", "rh", "rlen", "rparent", "raction", "rdepth", "rkey", "rflag", "rclosed", "heap", "incons"):
            old = getattr(self, name)
            new = np.empty((capacity,) + old.shape[1:], dtype=old.dtype)
            keep = n if name not in ("heap", "incons") else old.shape[0]
            new[:keep] = old[:keep]
            setattr(self, name, new)
        self.table = np.full((2 * capacity, 2), -1, dtype=np.int64)
        _rebuild_table(self.table, self.rkey, self.rdepth, self.rflag, n, self.timed)

    def path(self, rs_of_goal_parent: int) -> tuple[list[int], list[int]]:
        records, actions = [], []
        r = rs_of_goal_parent
        while r >= 0:
            records.append(r)
            actions.append(int(self.raction[r]))
            r = int(self.rparent[r])
        records.reverse()
        actions.reverse()
        return records, actions[1:]  # the root has no action


def _check_state(name: str, value, lattice: Lattice) -> np.ndarray:
    s = np.asarray(value, dtype=np.float64)
    if s.shape != (4,):
        raise ValueError(f"{name} must be a state (x, y, z, phi), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{name} contains NaN or infinite values: {s}")
    if not lattice.contains(s):
        raise ValueError(f"{name} {s[:3]} lies outside the lattice bounds {lattice.bounds}")
    s = s.copy()
    s[3] = float(wrap_angle(s[3]))
    return s


_WARM = False


def _warm_up() -> None:
    """Compile (or load from cache) every kernel once, outside any plan's clock."""
    global _WARM
    _WARM = True
    from atc_env.costs import RoutingGrid, SeparationCylinders
    from atc_env.grid import Grid

    start = np.array([0.0, 0.0, 1000.0, 0.0])
    goal = np.array([6000.0, 0.0, 1000.0, 0.0])
    routing = RoutingGrid.from_weights(Grid((250.0, 250.0, 125.0, 0.125)).key(start[None]), np.array([1.0]))
    sep = SeparationCylinders(np.array([0.0, 100.0]), np.zeros((1, 2, 3)))
    for cost in (Cost(), Cost(routing=routing, separation=sep)):
        plan(start, goal, cost, time_limit=None, max_expansions=50, eps_initial=1.4)
        search = _Search(16, cost.time_dependent)
        search.grow(32)  # compiles the table rebuild


def plan(
    start: np.ndarray,
    goal: np.ndarray,
    cost: Cost | None = None,
    *,
    time_limit: float | None = 5.0,
    max_expansions: int | None = None,
    t0: float = 0.0,
    model: DubinsAirplane = DubinsAirplane(),
    lattice: Lattice = Lattice(),
    goal_tolerance: tuple[float, float, float, float] = DEFAULT_TOLERANCE,
    eps_initial: float | str = "auto",
    eps_decrement: float = 0.2,
    eps_final: float = 1.0,
    cost_aware_heuristic: bool = True,
    eps_factor: float = 1.0,
    seed_path_length: bool = False,
    chunk: int = 4096,
    max_records: int = 1 << 22,
    heuristic_config: CostToGoConfig = CostToGoConfig(),
    greedy_weight: float | str = "auto",
    greedy_eps: float = 5.0,
    max_passes: int | None = None,
) -> PlanResult:
    """Plan from `start` to the region around `goal` (states (x, y, z, phi), m and rad).

    Returns the best solution found within `time_limit` seconds and `max_expansions`
    expansions (either may be None, not both), or a result with `timed_out` and no states.

    Inflation: pass k + 1 uses max(eps_final, min(eps - eps_decrement, eps * eps_factor)).
    eps_initial="auto" is 5 for path length only and 1.5 (1 + default weight) under a routing
    cost, with eps_factor 0.7 (unless given): off the cheap cells every metre costs ~100x, and a
    first pass at eps 5 floods. `seed_path_length` first plans with path length only (a single
    eps-5 pass) and uses that path, priced under `cost`, as the incumbent solution.
    `t0` is the UNIX time of the start (for a separation cost). `max_records` caps memory
    (~110 bytes a record, 4.2M records ~ 460 MB by default); hitting it ends the search
    like a budget (status "memory"). Records that cannot beat the incumbent are never stored.

    Greedy first pass (`greedy_weight` > 0; "auto": 1 + the routing default under a routing
    cost, off otherwise): before the ARA* schedule, one pass keyed g + greedy_eps x max(h,
    greedy_weight x L), L the metres still to fly (straight line, climb and turn bounds, Dubins
    bound). Under a learned cost every admissible h sees the cheap corridors (~1 per metre)
    while a lattice path, which cannot stay in 4-D corridor cells, pays ~(1 + default) per
    metre; priced at greedy_weight per metre the search runs like the path-length planner and
    finishes. Its bound is not greedy_eps but the proven cost / min over OPEN of (g + h), h the
    lower bound; the ARA* passes from eps_initial follow, reusing the search.
    `max_passes` ends the plan after that many finished passes (1: the first solution only;
    status "passes").
    """
    if not isinstance(lattice, Lattice):
        raise ValueError(f"lattice must be an atc_env.dynamics.Lattice, got {type(lattice).__name__}")
    start = _check_state("start", start, lattice)
    goal = _check_state("goal", goal, lattice)
    tol = np.asarray(goal_tolerance, dtype=np.float64)
    if tol.shape != (4,) or not np.all(np.isfinite(tol)) or np.any(tol <= 0):
        raise ValueError(f"goal_tolerance must be four positive numbers, got {goal_tolerance}")
    if time_limit is None and max_expansions is None:
        raise ValueError("give a time_limit or max_expansions: an unreachable goal would never end")
    if time_limit is not None and not (time_limit > 0):
        raise ValueError(f"time_limit must be positive, got {time_limit}")
    if max_expansions is not None and int(max_expansions) < 1:
        raise ValueError(f"max_expansions must be >= 1, got {max_expansions}")
    cost = Cost() if cost is None else cost
    if not isinstance(cost, Cost):
        raise ValueError(f"cost must be an atc_env.costs.Cost or None, got {type(cost).__name__}")
    if isinstance(eps_initial, str):
        if eps_initial != "auto":
            raise ValueError(f"eps_initial must be a number or 'auto', got {eps_initial!r}")
        if cost.routing is None:
            eps_initial = max(5.0, eps_final)
        else:
            eps_initial = max(1.5 * (1.0 + cost.routing.default), eps_final)
            eps_factor = 0.7 if eps_factor == 1.0 else eps_factor
    if not (0.0 < eps_factor <= 1.0):
        raise ValueError(f"eps_factor must be in (0, 1], got {eps_factor}")
    if not (eps_final >= 1.0 and eps_initial >= eps_final and eps_decrement > 0):
        raise ValueError(
            f"need eps_initial >= eps_final >= 1 and eps_decrement > 0, got {eps_initial}, {eps_final}, {eps_decrement}"
        )
    if not math.isfinite(t0):
        raise ValueError("t0 must be finite")
    if isinstance(greedy_weight, str):
        if greedy_weight != "auto":
            raise ValueError(f"greedy_weight must be a number or 'auto', got {greedy_weight!r}")
        greedy_weight = 1.0 + cost.routing.default if cost.routing is not None else 0.0
    if not (math.isfinite(greedy_weight) and greedy_weight >= 0.0):
        raise ValueError(f"greedy_weight must be finite and >= 0, got {greedy_weight}")
    if not (math.isfinite(greedy_eps) and greedy_eps >= 1.0):
        raise ValueError(f"greedy_eps must be finite and >= 1, got {greedy_eps}")
    if max_passes is not None and int(max_passes) < 1:
        raise ValueError(f"max_passes must be >= 1, got {max_passes}")
    if not _WARM:
        _warm_up()

    clock0 = time.perf_counter()
    empty = PlanResult(np.empty((0, 4)), np.empty(0, dtype=np.int64), np.empty(0), math.inf, math.inf,
                       0, 0.0, True, model=model)
    if _inside(start, goal, tol):
        return PlanResult(start[None].copy(), np.empty(0, dtype=np.int64), np.array([t0]), 0.0, 1.0, 0,
                          time.perf_counter() - clock0, False, [], 0.0, model.samples, "optimal", model)

    offsets = _primitive_table(model, model.samples)
    seg = _sample_chords(offsets)
    hp, hgrid = _heuristic_params(start, goal, tol, cost, model, lattice, cost_aware_heuristic, heuristic_config)
    arrays = cost.arrays()
    lat = np.array([*lattice.resolution, *np.ravel(lattice.bounds)], dtype=np.float64)
    timed = cost.time_dependent
    cost_on = cost.routing is not None or cost.time_dependent

    search = _Search(min(1 << 18, max_records), timed)
    search.rs[0] = start
    search.rg[0], search.rparent[0], search.raction[0], search.rdepth[0] = 0.0, -1, -1, 0
    search.rkey[0] = lattice.key(start[None])[0]
    search.rh[0] = _heuristic(*start, hp, hgrid)
    search.rlen[0] = max(_length_bound(*start, hp), _dubins_heuristic(*start, hp) / hp[23])
    if not math.isfinite(search.rh[0]):  # e.g. a height band the model cannot climb to
        empty.seconds, empty.status, empty.times = time.perf_counter() - clock0, "exhausted", np.empty(0)
        return empty
    search.rflag[0] = H_FULL
    search.rclosed[0] = -1
    mask = np.int64(search.table.shape[0] - 1)
    search.table[_table_slot(search.table, search.rkey, search.rdepth, search.rkey[0], 0, timed, mask)] = (search.rkey[0], 0)
    search.ctr[N_REC] = 1
    search.ctr[HEAP_N] = 1
    greedy = greedy_weight > 0.0
    eps = float(greedy_eps) if greedy else float(eps_initial)
    weight = float(greedy_weight) if greedy else 0.0
    search.fctr[1] = eps
    search.fctr[2] = weight
    search.heap[0] = (_key(0.0, search.rh[0], search.rlen[0], eps, weight), 0.0, 0.0)
    search.ctr[REOPEN] = 1 if (eps <= eps_final and not greedy) else 0

    passes: list[PassRecord] = []
    search.ctr[GOAL_PARENT] = -1
    seed = None
    if seed_path_length and cost_on:
        left = None if time_limit is None else max(time_limit - (time.perf_counter() - clock0), 1e-3)
        seed = plan(start, goal, None, time_limit=left, max_expansions=max_expansions, t0=t0, model=model,
                    lattice=lattice, goal_tolerance=goal_tolerance, eps_initial=5.0, eps_final=5.0,
                    chunk=chunk, max_records=max_records)
        if not seed.timed_out:
            seed.cost = cost.path_cost(*seed.dense())
            search.fctr[0] = seed.cost
            search.ctr[EXPANSIONS] = seed.expansions
            passes.append(PassRecord(math.inf, seed.cost, time.perf_counter() - clock0, seed.expansions,
                                     seed.actions, seed.final_samples))
        else:
            seed = None
    finished_eps = math.inf
    status = ""
    budget = max_expansions if max_expansions is not None else np.iinfo(np.int64).max
    while True:
        step = int(min(chunk, budget - search.ctr[EXPANSIONS]))
        code = _improve(
            search.rs, search.rg, search.rh, search.rlen, search.rparent, search.raction, search.rdepth,
            search.rkey, search.rflag, search.rclosed, search.table, search.heap, search.incons,
            search.ctr, search.fctr, step,
            offsets, seg, lat, hp, hgrid, float(t0), model.dt, timed, cost_on, *arrays,
        )
        elapsed = time.perf_counter() - clock0
        if greedy and (code == PASS_DONE or (code == EXHAUSTED and math.isfinite(search.fctr[0]))):
            # The greedy pass proves only cost / min(g + h) over OPEN; then ARA* proper.
            greedy = False
            lower = _open_lower_bound(search.rg, search.rh, search.rflag, search.heap, search.incons, search.ctr)
            proven = max(search.fctr[0] / lower, 1.0) if lower > 0 else math.inf
            passes.append(_pass_record(search, proven if code == PASS_DONE else 1.0, elapsed, seed))
            if code == EXHAUSTED:
                finished_eps, status = 1.0, "exhausted"
                break
            if max_passes is not None and len(passes) >= max_passes:
                status = "passes"
                break
            eps = float(eps_initial)
            _next_pass(search.rg, search.rh, search.rlen, search.rflag, search.rclosed, search.heap,
                       search.incons, search.ctr, search.fctr, eps, 0.0, eps <= eps_final)
            continue
        if code == PASS_DONE or (code == EXHAUSTED and math.isfinite(search.fctr[0])):
            passes.append(_pass_record(search, eps, elapsed, seed))
            finished_eps = eps
            if eps <= eps_final or code == EXHAUSTED:
                status = "optimal" if code == PASS_DONE else "exhausted"
                if code == EXHAUSTED:
                    finished_eps = 1.0  # every state was expanded: nothing cheaper remains
                break
            if max_passes is not None and len(passes) >= max_passes:
                status = "passes"
                break
            eps = max(eps_final, min(eps - eps_decrement, eps * eps_factor))
            _next_pass(search.rg, search.rh, search.rlen, search.rflag, search.rclosed, search.heap,
                       search.incons, search.ctr, search.fctr, eps, 0.0, eps <= eps_final)
            continue
        if code == EXHAUSTED:
            status = "exhausted"
            break
        if code == FULL:
            if search.capacity >= max_records:
                status = "memory"
                break
            search.grow(min(2 * search.capacity, max_records))
        if time_limit is not None and elapsed >= time_limit:
            status = "time"
            break
        if search.ctr[EXPANSIONS] >= budget:
            status = "expansions"
            break

    seconds = time.perf_counter() - clock0
    expansions = int(search.ctr[EXPANSIONS])
    if not math.isfinite(search.fctr[0]):
        empty.expansions, empty.seconds, empty.status = expansions, seconds, status
        empty.times = np.empty(0)
        return empty
    own = search.ctr[GOAL_PARENT] >= 0  # False: nothing beat the seed
    lower = _open_lower_bound(search.rg, search.rh, search.rflag, search.heap, search.incons, search.ctr)
    bound = finished_eps
    if status != "optimal" and status != "exhausted":
        bound = min(finished_eps, search.fctr[0] / lower) if lower > 0 else finished_eps
    bound = max(bound, 1.0)
    if own:
        # an interrupted greedy pass proves only the bound from OPEN, not its eps
        best = _pass_record(search, bound if greedy else eps, seconds, seed)
        if not passes or best.cost < passes[-1].cost:
            passes.append(best)  # an interrupted pass improved the solution
    if not own:
        return PlanResult(seed.states, seed.actions, seed.times, float(search.fctr[0]), float(bound), expansions,
                          seconds, False, passes, passes[0].seconds, seed.final_samples, status, model)
    states, times = _rollout(search, model, t0, offsets)
    records, actions = search.path(int(search.ctr[GOAL_PARENT]))
    actions = np.array(actions + [int(search.ctr[GOAL_ACTION])], dtype=np.int64)
    return PlanResult(states, actions, times, float(search.fctr[0]), float(bound), expansions, seconds, False,
                      passes, passes[0].seconds, int(search.ctr[GOAL_K]), status, model)


def _heuristic_params(start, goal, tol, cost, model, lattice, cost_aware, config):
    """The flat parameters `_heuristic` reads, and the cost-to-go grid ((1, 1, 1) when off)."""
    target, region_c = region_target(goal, tol, model)
    offsets = _primitive_table(model, model.samples)
    seg = _sample_chords(offsets)
    hp = np.zeros(28)
    hp[0:4], hp[4:8], hp[8:12], hp[12] = goal, tol, target, region_c
    hp[13:16] = model.speed, model.max_turn_rate, model.max_climb_rate
    # horizontal metres per metre of height and per radian of bearing (inf: cannot change it)
    hp[25] = model.speed / model.max_climb_rate if model.max_climb_rate > 0 else math.inf
    hp[26] = model.speed / model.max_turn_rate if model.max_turn_rate > 0 else math.inf
    # Every charged metre costs at least (1 + the cheapest J_a anywhere): scale the length
    # bounds by it (101x for an untrained cost where every cell weighs the default 100).
    floor = 1.0
    if cost.routing is not None:
        floor += min(cost.routing.default, float(np.maximum(cost.routing.weights, 0.0).min(initial=np.inf)))
    hp[23] = floor * float(np.min(seg * model.samples / model.primitive_lengths()))
    hp[24] = floor  # the straight line is never longer than the chords
    # v t horizontal metres are flown as horizontal chords, shorter than the arcs by this ratio
    hchord = np.linalg.norm(offsets[:, 0, :2], axis=1)
    hp[27] = floor * float(np.min(hchord * model.samples / (model.speed * model.dt)))
    hgrid = np.zeros((1, 1, 1))
    if cost_aware and cost.routing is not None:
        ctg = cost_to_go(cost.routing, goal, tol, start, model, lattice, config)
        hgrid = ctg.values
        hp[16] = 1.0
        hp[17:20] = ctg.cell
        hp[20:23] = ctg.origin
    return hp, hgrid


def heuristic(
    states: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    cost: Cost | None = None,
    *,
    model: DubinsAirplane = DubinsAirplane(),
    lattice: Lattice = Lattice(),
    goal_tolerance: tuple[float, float, float, float] = DEFAULT_TOLERANCE,
    cost_aware_heuristic: bool = True,
    heuristic_config: CostToGoConfig = CostToGoConfig(),
) -> np.ndarray:
    """The planner's heuristic (a lower bound of the cost to the region) at states.  (N, 4) -> (N,)"""
    cost = Cost() if cost is None else cost
    tol = np.asarray(goal_tolerance, dtype=np.float64)
    hp, hgrid = _heuristic_params(np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64), tol,
                                  cost, model, lattice, cost_aware_heuristic, heuristic_config)
    s = np.atleast_2d(np.asarray(states, dtype=np.float64))
    return np.array([_heuristic(row[0], row[1], row[2], float(wrap_angle(row[3])), hp, hgrid) for row in s])


def _inside(state: np.ndarray, goal: np.ndarray, tol: np.ndarray) -> bool:
    d = np.abs(state - goal)
    d[3] = abs(float(wrap_angle(state[3] - goal[3])))
    return bool(np.all(d <= tol))


def _pass_record(search: _Search, eps: float, elapsed: float, seed: PlanResult | None) -> PassRecord:
    if search.ctr[GOAL_PARENT] < 0:  # the seed is still the best solution
        return PassRecord(float(eps), float(search.fctr[0]), elapsed, int(search.ctr[EXPANSIONS]), seed.actions,
                          seed.final_samples)
    _, actions = search.path(int(search.ctr[GOAL_PARENT]))
    actions = np.array(actions + [int(search.ctr[GOAL_ACTION])], dtype=np.int64)
    return PassRecord(float(eps), float(search.fctr[0]), elapsed, int(search.ctr[EXPANSIONS]), actions,
                      int(search.ctr[GOAL_K]))


def _rollout(search: _Search, model: DubinsAirplane, t0: float, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States of the best path (records, then the truncated last primitive) and their times."""
    records, _ = search.path(int(search.ctr[GOAL_PARENT]))
    states = [search.rs[r].copy() for r in records]
    k = int(search.ctr[GOAL_K])
    states.append(_rotate(states[-1], offsets[int(search.ctr[GOAL_ACTION])])[k - 1])
    n = len(states) - 1
    times = t0 + model.dt * np.arange(n + 1, dtype=np.float64)
    times[-1] = t0 + model.dt * (n - 1 + k / model.samples)
    return np.stack(states), times
