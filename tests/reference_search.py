"""Plain-Python searches over the Dubins airplane primitives: the planner's oracle and baseline.

- `dijkstra`: an exact Dijkstra over primitive sequences, written independently of
  planners.search.arastar (numpy `DubinsAirplane.sample` for the motion, `Cost.rate` for J, Python
  dicts keyed by the exact state, heapq). It knows no lattice: two paths merge only when they
  reach the same state. On small problems it gives the optimal cost the planner must match.
- `python_astar`: the compiled search's algorithm (one weighted-A* pass, lattice-cell
  duplicate detection with state replacement, lazy Dubins bound) in plain Python, the
  baseline of benchmarks/bench_planner.py.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np

from atc_env.airspace import Airspace
from atc_env.costs import Cost
from atc_env.dynamics import DubinsAirplane, Lattice
from atc_env.grid import wrap_angle


def _in_region(states: np.ndarray, goal: np.ndarray, tol: np.ndarray) -> np.ndarray:
    d = np.abs(states[..., :3] - goal[:3])
    dphi = np.abs(wrap_angle(states[..., 3] - goal[3]))
    return np.all(d <= tol[:3], axis=-1) & (dphi <= tol[3])


def dijkstra(
    start: np.ndarray,
    goal: np.ndarray,
    cost: Cost,
    model: DubinsAirplane,
    tolerance: np.ndarray,
    airspace: Airspace = Airspace(radius=1e9, floor=-1e9, ceiling=1e9),
    t0: float = 0.0,
    max_pops: int = 200_000,
) -> float:
    """Optimal cost from start to the goal region, charging chord x (1 + J) per sample."""
    goal = np.asarray(goal, dtype=float)
    tol = np.asarray(tolerance, dtype=float)
    s0 = np.asarray(start, dtype=float).copy()
    s0[3] = wrap_angle(s0[3])
    if _in_region(s0, goal, tol):
        return 0.0
    n, n_act = model.samples, model.n_actions
    actions = np.arange(n_act)

    def key(s, depth):
        exact = (round(s[0], 6), round(s[1], 6), round(s[2], 6), round(float(s[3]), 9))
        return exact + ((depth,) if cost.time_dependent else ())

    best = {key(s0, 0): 0.0}
    tie = itertools.count()
    heap = [(0.0, next(tie), s0, 0)]
    g_goal = math.inf
    pops = 0
    while heap:
        g, _, s, depth = heapq.heappop(heap)
        if g >= g_goal:
            break
        if g > best[key(s, depth)]:
            continue
        pops += 1
        if pops > max_pops:
            raise RuntimeError(
                "reference Dijkstra exceeded its pop budget: make the problem smaller"
            )
        pts = model.sample(np.repeat(s[None], n_act, axis=0), actions)  # (A, n, 4)
        times = t0 + depth * model.dt + model.dt * np.arange(1, n + 1) / n
        rate = cost.rate(pts.reshape(-1, 4), np.tile(times, n_act)).reshape(n_act, n)
        prev = np.concatenate(
            [np.repeat(s[None, None, :3], n_act, axis=0), pts[:, :-1, :3]], axis=1
        )
        charge = np.linalg.norm(pts[:, :, :3] - prev, axis=2) * (1.0 + rate)
        running = g + np.cumsum(charge, axis=1)  # (A, n)
        inside = _in_region(pts, goal, tol)
        for a in range(n_act):
            hits = np.flatnonzero(inside[a])
            if hits.size:
                g_goal = min(g_goal, running[a, hits[0]])
                continue
            end = pts[a, -1]
            if not airspace.contains(end):
                continue
            k = key(end, depth + 1)
            if running[a, -1] < best.get(k, math.inf):
                best[k] = running[a, -1]
                heapq.heappush(heap, (running[a, -1], next(tie), end, depth + 1))
    return g_goal


def python_astar(
    start: np.ndarray,
    goal: np.ndarray,
    eps: float,
    max_expansions: int,
    model: DubinsAirplane = DubinsAirplane(),
    lattice: Lattice = Lattice(),
    tolerance=(500.0, 500.0, 25.0, 0.125),
    airspace: Airspace = Airspace(),
) -> tuple[float, int]:
    """One weighted-A* pass of the compiled search (path length only) in plain Python.

    Returns (cost of the solution or inf, expansions done)."""
    from planners.heuristics.dubins import dubins_airplane_lower_bound_nb
    from planners.heuristics.region import region_target
    from planners.primitives import primitive_offsets, sample_chords

    goal = np.asarray(goal, dtype=float)
    tol = [float(v) for v in tolerance]
    offsets = primitive_offsets(model, model.samples).tolist()
    chords = sample_chords(np.asarray(offsets)).tolist()
    ratio = float(np.min(np.asarray(chords) * model.samples / model.primitive_lengths()))
    target, region_c = region_target(goal, np.asarray(tol), model)
    tx, ty, tz, tphi = (float(v) for v in target)
    gx, gy, gz, gphi = (float(v) for v in goal)
    rx, ry, rz, rphi = lattice.resolution
    radius2, floor, ceiling = airspace.radius**2, airspace.floor, airspace.ceiling
    speed, turn, climb = model.speed, model.max_turn_rate, model.max_climb_rate
    two_pi = 2.0 * math.pi
    table_arr = np.asarray(offsets)
    reach_xy = float(np.abs(table_arr[:, :, :2]).max()) + 1.0
    reach_z = float(np.abs(table_arr[:, :, 2]).max()) + 1.0

    def cheap(x, y, z):
        ex = max(abs(x - gx) - tol[0], 0.0)
        ey = max(abs(y - gy) - tol[1], 0.0)
        ez = max(abs(z - gz) - tol[2], 0.0)
        return math.sqrt(ex * ex + ey * ey + ez * ez)

    def dubins(x, y, z, phi):
        return ratio * (
            dubins_airplane_lower_bound_nb(x, y, z, phi, tx, ty, tz, tphi, speed, turn, climb)
            - region_c
        )

    x0, y0, z0, p0 = (float(v) for v in start)
    p0 = (p0 + math.pi) % two_pi - math.pi
    # record: [x, y, z, phi, g, h, full, superseded]
    root = [x0, y0, z0, p0, 0.0, max(cheap(x0, y0, z0), dubins(x0, y0, z0, p0)), True, False]
    cells = {
        (math.floor(x0 / rx), math.floor(y0 / ry), math.floor(z0 / rz), math.floor(p0 / rphi)): root
    }
    tie = itertools.count()
    heap = [(eps * root[5], 0.0, next(tie), root)]
    g_goal = math.inf
    expansions = 0
    while heap and expansions < max_expansions:
        f, neg_g, _, rec = heap[0]
        if rec[7]:
            heapq.heappop(heap)
            continue
        if g_goal <= f:
            break
        if not rec[6]:
            rec[6] = True
            h = max(rec[5], dubins(rec[0], rec[1], rec[2], rec[3]))
            if h > rec[5]:
                rec[5] = h
                if rec[4] + eps * h > f:
                    heapq.heapreplace(heap, (rec[4] + eps * h, -rec[4], next(tie), rec))
                    continue
        heapq.heappop(heap)
        expansions += 1
        x, y, z, phi, g = rec[0], rec[1], rec[2], rec[3], rec[4]
        c, s = math.cos(phi), math.sin(phi)
        near = (
            abs(x - gx) <= tol[0] + reach_xy
            and abs(y - gy) <= tol[1] + reach_xy
            and abs(z - gz) <= tol[2] + reach_z
        )
        first = 0 if near else model.samples - 1
        for a, table in enumerate(offsets):
            edge = first * chords[a]
            hit = False
            sx = sy = sz = 0.0
            for bx, by, bz, bphi in table[first:]:
                sx = x + (c * bx - s * by)
                sy = y + (s * bx + c * by)
                sz = z + bz
                edge += chords[a]
                if abs(sx - gx) <= tol[0] and abs(sy - gy) <= tol[1] and abs(sz - gz) <= tol[2]:
                    if abs((phi + bphi - gphi + math.pi) % two_pi - math.pi) <= tol[3]:
                        hit = True
                        break
            if hit:
                g_goal = min(g_goal, g + edge)
                continue
            if sx * sx + sy * sy > radius2 or sz < floor or sz > ceiling:
                continue
            sphi = (phi + table[-1][3] + math.pi) % two_pi - math.pi
            cell = (
                math.floor(sx / rx),
                math.floor(sy / ry),
                math.floor(sz / rz),
                math.floor(sphi / rphi),
            )
            new_g = g + edge
            cur = cells.get(cell)
            if cur is not None:
                if new_g >= cur[4]:
                    continue
                cur[7] = True
            h = cheap(sx, sy, sz)
            new = [sx, sy, sz, sphi, new_g, h, False, False]
            cells[cell] = new
            heapq.heappush(heap, (new_g + eps * h, -new_g, next(tie), new))
    return g_goal, expansions
