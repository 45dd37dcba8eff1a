"""The compiled expansion loop of the ARA* search (numba): `improve` expands the top of OPEN
until a pass ends, a chunk of expansions is done or the record arrays fill up.
`planners.search.anytime` drives it; the steps between passes are `planners.search.open_list`,
the two prefetching sweeps of an expansion `planners.search.sweeps`, OPEN (a 4-ary heap)
`planners.search.heap`, the cell table `planners.search.cells`, and the slots of the arrays it
shares with them `planners.search.slots`.

Records are immutable arrivals in a cell (state, g, parent record, action); the cell table
maps a lattice cell (and the step depth when the cost depends on time) to the cell's current
record, so a cheaper arrival *replaces* a cell's state (Hybrid A*) and a path read back
through parents is always an exact rollout.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from atc_env.costs import separation_rate_nb
from atc_env.routing import routing_total_nb
from atc_env.grid import EMPTY_KEY, pack_cell
from atc_env.units import wrap
from planners.heuristics.kernels import (
    H_DUBINS_SCALE,
    H_GOAL,
    H_GUIDE_ON,
    H_TOL,
    cheap_heuristic,
    dubins_heuristic,
    greedy_guide,
)
from planners.search.cells import MEMO_SIZE, home_slot, memo_slot, probe_from
from planners.search.heap import heap_pop, heap_push, open_key, sift_down
from planners.search.memory_hints import borrowed, prefetch_row
from planners.search.slots import (
    AT_GOAL,
    CHUNK_DONE,
    EXHAUSTED,
    EXPANSIONS,
    F_EPS,
    F_INCUMBENT,
    F_WEIGHT,
    FULL,
    GOAL_ACTION,
    GOAL_K,
    GOAL_PARENT,
    H_FULL,
    HEAP_N,
    IN_INCONS,
    INCONS_N,
    L_CEILING,
    L_FLOOR,
    L_RADIUS,
    L_RES,
    N_REC,
    PASS_DONE,
    PASS_ID,
    PRUNED,
    REOPEN,
    SUCCESSOR,
    SUPERSEDED,
)
from planners.search.sweeps import prefetch_held_records, sample_cells


@numba.njit(cache=True, nogil=True)
def improve(
    rs,
    rg,
    rh,
    rlen,
    rparent,
    raction,
    rdepth,
    rflag,
    rclosed,
    table,
    heap,
    incons,
    ctr,
    fctr,
    chunk,
    offsets,
    seg,
    lat,
    hp,
    grid3d,
    heading,
    guide,
    guide3d,
    t0,
    dt,
    timed,
    cost_on,
    route_params,
    cell_keys,
    cell_values,
    sep_params,
    clock,
    positions,
):
    """Expand until the pass ends, `chunk` expansions are done, or the record arrays fill up.
    The expansion loop runs on borrowed views of the arrays, which this call keeps alive
    (planners/search/memory_hints.py: no atomic reference counting in the loop)."""
    return _improve(
        borrowed(rs),
        borrowed(rg),
        borrowed(rh),
        borrowed(rlen),
        borrowed(rparent),
        borrowed(raction),
        borrowed(rdepth),
        borrowed(rflag),
        borrowed(rclosed),
        borrowed(table),
        borrowed(heap),
        borrowed(incons),
        borrowed(ctr),
        borrowed(fctr),
        chunk,
        borrowed(offsets),
        borrowed(seg),
        borrowed(lat),
        borrowed(hp),
        borrowed(grid3d),
        borrowed(heading),
        borrowed(guide),
        borrowed(guide3d),
        t0,
        dt,
        timed,
        cost_on,
        borrowed(route_params),
        borrowed(cell_keys),
        borrowed(cell_values),
        borrowed(sep_params),
        borrowed(clock),
        borrowed(positions),
    )


@numba.njit(cache=True, nogil=True)
def _improve(
    rs,
    rg,
    rh,
    rlen,
    rparent,
    raction,
    rdepth,
    rflag,
    rclosed,
    table,
    heap,
    incons,
    ctr,
    fctr,
    chunk,
    offsets,
    seg,
    lat,
    hp,
    grid3d,
    heading,
    guide,
    guide3d,
    t0,
    dt,
    timed,
    cost_on,
    route_params,
    cell_keys,
    cell_values,
    sep_params,
    clock,
    positions,
):
    """`improve`'s loop."""
    n_actions = offsets.shape[0]
    n_samples = offsets.shape[1]
    mask = np.int64(table.shape[0] - 1)
    cap = rs.shape[0]
    eps = fctr[F_EPS]
    weight = fctr[F_WEIGHT]
    pass_id = ctr[PASS_ID]
    reopen = ctr[REOPEN] != 0
    gx, gy, gz = hp[H_GOAL], hp[H_GOAL + 1], hp[H_GOAL + 2]
    tx, ty, tz = hp[H_TOL], hp[H_TOL + 1], hp[H_TOL + 2]
    radius2 = lat[L_RADIUS] * lat[L_RADIUS]
    reach_xy = 0.0  # farthest a sample point gets from the node, per axis
    reach_z = 0.0
    for a in range(n_actions):
        for k in range(n_samples):
            reach_xy = max(reach_xy, abs(offsets[a, k, 0]), abs(offsets[a, k, 1]))
            reach_z = max(reach_z, abs(offsets[a, k, 2]))
    reach_xy += 1.0
    reach_z += 1.0
    route_on = route_params[0] != 0.0
    sep_on = sep_params[0] != 0.0
    # J_a of recently seen routing cells: the primitives of one expansion, and the expansions
    # that follow it, sample the same few cells again and again (a cache-resident memo of the
    # cell table; every entry is exact, the table does not change during a search)
    memo_keys = np.full(MEMO_SIZE, EMPTY_KEY, dtype=np.int64)
    memo_j = np.zeros(MEMO_SIZE)
    # the successors of one expansion: end state, edge cost, cell, where its probe starts
    succ_state = np.empty((n_actions, 4))  # x, y, z, phi
    succ_edge = np.empty(n_actions)
    succ_kind = np.empty(n_actions, dtype=np.int64)
    succ_hit = np.empty(n_actions, dtype=np.int64)  # sample index in the goal region
    succ_key = np.empty(n_actions, dtype=np.int64)
    succ_home = np.empty(n_actions, dtype=np.int64)
    succ_cells = np.empty((n_actions, n_samples), dtype=np.int64)  # routing cell of each sample
    done = 0
    while True:
        size = ctr[HEAP_N]
        if size == 0:
            return EXHAUSTED
        top = np.int64(heap[0, 2])
        if rflag[top] & SUPERSEDED:
            ctr[HEAP_N] = heap_pop(heap, size)
            continue
        if fctr[F_INCUMBENT] <= heap[0, 0]:
            return PASS_DONE
        if not (rflag[top] & H_FULL):
            # Lazy heuristic: a record enters OPEN with the cheap bounds; the Dubins bound
            # (most of an expansion's work) is added only when it reaches the top.
            rflag[top] |= H_FULL
            dub = dubins_heuristic(rs[top, 0], rs[top, 1], rs[top, 2], rs[top, 3], hp)
            rh[top] = max(rh[top], dub)
            # metres to go (a guide in cost units is compared with the bound in cost units)
            rlen[top] = max(rlen[top], dub if hp[H_GUIDE_ON] != 0.0 else dub / hp[H_DUBINS_SCALE])
            f = open_key(rg[top], rh[top], rlen[top], eps, weight)
            if f > heap[0, 0]:  # the key only grew: re-key the root in place and sift it down
                heap[0, 0] = f
                sift_down(heap, size, 0)
                continue
        if done >= chunk:
            return CHUNK_DONE
        if ctr[N_REC] + n_actions + 1 > cap:
            return FULL
        ctr[HEAP_N] = heap_pop(heap, size)
        if ctr[HEAP_N] > 0:  # most often the next top: its record, read after this expansion
            prefetch_row(rflag, np.int64(heap[0, 2]))
            prefetch_row(rs, np.int64(heap[0, 2]))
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
        near = (
            abs(x - gx) <= tx + reach_xy
            and abs(y - gy) <= ty + reach_xy
            and abs(z - gz) <= tz + reach_z
        )
        first = 0 if (near or cost_on) else n_samples - 1
        # The successors in sweeps, each in action order: 0 (under a routing cost) the routing
        # cell of every sample; 1 samples, edge and cell of each successor; 2 the record its
        # cell holds; 3 the goal test and the cell, as one sweep over the actions would do them.
        # Sweeps 0-2 prefetch what the next one reads: the weight table (tens of MB), the cell
        # table and the records (100s of MB) are read at random, and an expansion's misses
        # issued together overlap instead of following one another
        # (planners/search/memory_hints.py).
        if route_on:
            sample_cells(
                x, y, z, phi, c, s, first, offsets, route_params, memo_keys, cell_keys, succ_cells
            )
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
                    j = 0.0
                    if route_on:
                        # samples 300 m apart often share a routing cell: one lookup per cell
                        cell = succ_cells[a, k]
                        m = memo_slot(cell)
                        if memo_keys[m] != cell:
                            memo_keys[m] = cell
                            memo_j[m] = routing_total_nb(cell, route_params, cell_keys, cell_values)
                        j = memo_j[m]
                    if sep_on:
                        j += separation_rate_nb(
                            sx,
                            sy,
                            sz,
                            t_node + dt * (k + 1) / n_samples,
                            sep_params,
                            clock,
                            positions,
                        )
                    edge += step * (1.0 + j)
                    if j == math.inf:
                        break  # inside a hard separation minimum (atc_env/costs.py)
                else:
                    edge += step
                # bearing last: the position test rejects almost every sample cheaply
                if abs(sx - gx) <= tx and abs(sy - gy) <= ty and abs(sz - gz) <= tz:
                    if abs(wrap(phi + offsets[a, k, 3] - hp[H_GOAL + 3])) <= hp[H_TOL + 3]:
                        hit = k
                        break
            succ_edge[a] = edge
            succ_hit[a] = hit
            if edge == math.inf:
                succ_kind[a] = PRUNED  # by a hard minimum: never a successor, never a solution
            elif hit >= 0:
                succ_kind[a] = AT_GOAL
            elif sx * sx + sy * sy > radius2 or sz < lat[L_FLOOR] or sz > lat[L_CEILING]:
                # The airspace (atc_env.airspace): the environments truncate an aircraft outside it.
                succ_kind[a] = PRUNED
            else:
                succ_kind[a] = SUCCESSOR
                sphi = wrap(phi + offsets[a, n_samples - 1, 3])
                succ_state[a, 0] = sx
                succ_state[a, 1] = sy
                succ_state[a, 2] = sz
                succ_state[a, 3] = sphi
                key = pack_cell(
                    int(math.floor(sx / lat[L_RES])),
                    int(math.floor(sy / lat[L_RES + 1])),
                    int(math.floor(sz / lat[L_RES + 2])),
                    int(math.floor(sphi / lat[L_RES + 3])),
                )
                succ_key[a] = key
                succ_home[a] = home_slot(key, depth + 1, timed, mask)
                prefetch_row(table, succ_home[a])
        prefetch_held_records(succ_kind, succ_home, table, rs, rflag)
        for a in range(n_actions):
            if succ_kind[a] == PRUNED:
                continue
            new_g = g + succ_edge[a]
            if succ_kind[a] == AT_GOAL:
                # Stopping at the region is never dearer than flying on, so no successor.
                if new_g < fctr[F_INCUMBENT]:
                    fctr[F_INCUMBENT] = new_g
                    ctr[GOAL_PARENT] = top
                    ctr[GOAL_ACTION] = a
                    ctr[GOAL_K] = succ_hit[a] + 1
                continue
            sx, sy, sz, sphi = (
                succ_state[a, 0],
                succ_state[a, 1],
                succ_state[a, 2],
                succ_state[a, 3],
            )
            key = succ_key[a]
            slot = probe_from(table, rdepth, key, depth + 1, timed, mask, succ_home[a])
            cur = table[slot, 1] - 1
            if cur >= 0 and new_g >= rg[cur]:
                continue
            h = cheap_heuristic(sx, sy, sz, sphi, hp, grid3d, heading)
            if new_g + h >= fctr[F_INCUMBENT]:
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
            rflag[r] = 0
            rh[r] = h
            rlen[r] = greedy_guide(sx, sy, sz, sphi, hp, guide, guide3d) if weight > 0.0 else 0.0
            table[slot, 0] = key
            table[slot, 1] = r + 1
            if cur >= 0 and rclosed[cur] == pass_id and not reopen:
                rclosed[r] = pass_id
                rflag[r] |= IN_INCONS
                incons[ctr[INCONS_N]] = r
                ctr[INCONS_N] += 1
            else:
                rclosed[r] = -1
                ctr[HEAP_N] = heap_push(
                    heap, ctr[HEAP_N], open_key(new_g, h, rlen[r], eps, weight), new_g, r
                )
