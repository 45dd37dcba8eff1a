"""planners.heuristics: the heuristics stay below what any flown path is charged."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from atc_env.airspace import Airspace
from atc_env.costs import Cost
from atc_env.dynamics import DubinsAirplane
from atc_env.grid import unpack_keys, wrap_angle
from planners import DEFAULT_TOLERANCE, heuristic
from planners.heuristics import cost3d, heading
from planners.heuristics.cost3d import _backward_dijkstra, airspace_cheapest, cost_to_go
from planners.heuristics.heading import heading_cost_to_go
from planners.heuristics.region import goal_box
from planners.heuristics.tables import clear_table_caches, routing_digest
from planners.corridor import corridor_cost

MODEL = DubinsAirplane()
SLOW = DubinsAirplane(slow_speeds=(70.0,))  # tighter turns and steeper climbs than MODEL's
TOL = np.array(DEFAULT_TOLERANCE)


def _charged_until_region(start, actions, goal, cost, model=MODEL):
    """What the planner charges for flying `actions` from start until a sample enters the
    goal region (chord x (1 + J) per sample), or None if no sample does."""
    pts = model.sample(model.rollout(start, actions)[:-1], actions).reshape(-1, 4)
    pts = np.vstack([start[None], pts])
    inside = np.all(np.abs(pts[:, :3] - goal[:3]) <= TOL[:3], axis=1) & (
        np.abs(wrap_angle(pts[:, 3] - goal[3])) <= TOL[3]
    )
    hits = np.flatnonzero(inside[1:])
    if hits.size == 0:
        return None
    upto = pts[: hits[0] + 2]
    return cost.path_cost(upto)


@pytest.mark.parametrize("model", [MODEL, SLOW], ids=["one speed", "two speeds"])
@pytest.mark.parametrize("with_routing", [False, True])
def test_heuristic_never_exceeds_a_flown_path(lfpg_arrivals, with_routing, model):
    """Random primitive sequences from recorded states; the goal is put around one of the
    path's sample points, so the path reaches the region: h(start) must not exceed its charge
    (with slow primitives too, which turn tighter and climb steeper)."""
    rng = np.random.default_rng(7 if with_routing else 8)
    cost = corridor_cost(lfpg_arrivals, seed=0) if with_routing else Cost()
    checked = 0
    for _ in range(60):
        f = lfpg_arrivals[rng.integers(len(lfpg_arrivals))]
        start = f.states[rng.integers(len(f.t) // 2)]
        actions = rng.integers(0, model.n_actions, rng.integers(1, 9))
        pts = model.sample(model.rollout(start, actions)[:-1], actions).reshape(-1, 4)
        target = pts[rng.integers(pts.shape[0])]
        goal = target + rng.uniform(-0.95, 0.95, 4) * TOL
        charged = _charged_until_region(start, actions, goal, cost, model)
        assert charged is not None
        h = heuristic(start[None], start, goal, cost, model=model)[0]
        assert h <= charged * (1 + 1e-9), (h, charged)
        checked += 1
    assert checked == 60


def test_cost_to_go_dijkstra_matches_scipy():
    rng = np.random.default_rng(3)
    unit = rng.uniform(1.0, 5.0, (7, 6, 5))
    kz, piece = 1, 1700.0
    goal_lo, goal_hi = np.array([3, 2, 2]), np.array([3, 2, 2])
    got = _backward_dijkstra(unit, goal_lo, goal_hi, kz, piece)
    nx, ny, nz = unit.shape
    idx = np.arange(unit.size).reshape(unit.shape)
    # block minimum: what a piece starting in a cell is charged at least
    block = np.empty_like(unit)
    for i, j, k in np.ndindex(unit.shape):
        block[i, j, k] = unit[
            max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2, max(k - kz, 0) : k + kz + 1
        ].min()
    rows, cols, weights = [], [], []
    for i, j, k in np.ndindex(unit.shape):
        for di, dj, dk in np.ndindex(3, 3, 3):
            a, b, c = i + di - 1, j + dj - 1, k + dk - 1
            if (di, dj, dk) != (1, 1, 1) and 0 <= a < nx and 0 <= b < ny and 0 <= c < nz:
                rows.append(idx[a, b, c])  # reversed edge: from the cell nearer the goal
                cols.append(idx[i, j, k])
                weights.append(piece * block[i, j, k])
    graph = coo_matrix((weights, (rows, cols)), shape=(unit.size, unit.size)).tocsr()
    sources = idx[2:5, 1:4, 1:4].ravel()  # the goal cell dilated by one block
    expected = csgraph_dijkstra(graph, indices=sources, min_only=True).reshape(unit.shape)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_cost_to_go_is_cached_per_goal_and_weights(lfpg_arrivals):
    cost = corridor_cost(lfpg_arrivals[:6], seed=2)
    f = lfpg_arrivals[0]
    a = cost_to_go(cost.routing, f.states[-1], TOL, f.states[0])
    assert cost_to_go(cost.routing, f.states[-1], TOL, f.states[0]) is a
    cost.routing.weights[:] = 50.0  # updated in place, as a learner does
    b = cost_to_go(cost.routing, f.states[-1], TOL, f.states[0])
    assert b is not a and b.values.max() > a.values.max()
    assert b.lookup(f.states[-1:])[0] == 0.0  # the goal costs nothing more


@pytest.mark.parametrize("kind", ["climb", "descend", "turn"])
def test_climb_and_turn_bounds_are_tight_and_below_the_charge(kind):
    """Circling climbs, descents and turns from random states: the goal region is put around
    the end, so only the height (16.7 horizontal m per m at 6 m/s) or the bearing (R per rad)
    tells the heuristic how far it is. h must stay below the charge and, on these paths, within
    1% of it (the straight line alone would say a fraction: a loop ends near its start)."""
    rng = np.random.default_rng({"climb": 11, "descend": 12, "turn": 13}[kind])
    turn_hard = [
        a for a in range(MODEL.n_actions) if abs(MODEL.controls[a, 0]) == MODEL.max_turn_rate
    ]
    for _ in range(20):
        start = np.array(
            [*rng.uniform(-20_000, 20_000, 2), rng.uniform(3000, 6000), rng.uniform(-np.pi, np.pi)]
        )
        n = int(rng.integers(2, 9)) if kind != "turn" else int(rng.integers(1, 5))
        climb = {"climb": 6.0, "descend": -6.0, "turn": 0.0}[kind]
        choices = [a for a in turn_hard if MODEL.controls[a, 1] == climb]
        actions = np.full(n, rng.choice(choices))
        end = MODEL.rollout(start, actions)[-1]
        # the region just reached at the path's last sample: its far edge in height / bearing
        goal = end.copy()
        if kind == "turn":
            goal[3] = wrap_angle(end[3] + np.sign(MODEL.controls[actions[0], 0]) * TOL[3] * 0.999)
        else:
            goal[2] = end[2] + np.sign(climb) * TOL[2] * 0.999
        goal[:2] += rng.uniform(-0.5, 0.5, 2) * TOL[:2]
        charged = _charged_until_region(start, actions, goal, Cost())
        assert charged is not None
        h = heuristic(start[None], start, goal, Cost())[0]
        assert h <= charged * (1 + 1e-9), (kind, h, charged)
        # n x 180 m of height is n x 3000 horizontal m; n x 0.75 rad (< pi) is n x R x 0.75
        assert h >= 0.99 * charged, (kind, h, charged)


def test_airspace_table_matches_a_numpy_scan_of_the_routing_cells(lfpg_arrivals):
    """The coarse table every plan's region is sliced from, against np.minimum.at over the cells."""
    routing = corridor_cost(
        lfpg_arrivals[:8], seed=4, low=(-0.5, 3.0)
    ).routing  # negative weights count as 0
    cell = np.array([2000.0, 2000.0, 250.0])
    whole, origin = airspace_cheapest(routing, cell, Airspace(), routing_digest(routing))
    assert not whole.flags.writeable
    assert airspace_cheapest(routing, cell, Airspace(), routing_digest(routing))[0] is whole

    used = routing.table_rows >= 0
    cells = unpack_keys(routing.table_keys[used])
    weights = np.maximum(routing.weights[routing.table_rows[used]], 0.0)
    ratio = (cell / routing.grid.rho[:3]).round().astype(np.int64)
    index = cells[:, :3] // ratio - origin
    expected = np.full(whole.shape, np.inf)
    count = np.zeros(whole.shape, dtype=np.int64)
    np.minimum.at(expected, tuple(index.T), weights)
    np.add.at(count, tuple(index.T), 1)
    n_phi = np.unique(
        np.floor(np.linspace(-np.pi, np.pi, 100_001, endpoint=False) / routing.grid.rho[3])
    ).size
    expected = np.where(
        count < ratio.prod() * n_phi, np.minimum(expected, routing.default), expected
    )
    np.testing.assert_array_equal(whole, expected)
    assert (whole < routing.default).sum() > 100  # the flights' corridors are in it


def test_tables_scan_the_routing_cost_once_for_every_start_and_goal(lfpg_arrivals, monkeypatch):
    """Plans against one snapshot share the routing scans; changed weights are scanned again."""
    scans = {"cost3d": 0, "heading": 0}

    def counted(name, fn):
        def wrapper(*args):
            scans[name] += 1
            return fn(*args)

        return wrapper

    monkeypatch.setattr(cost3d, "_scatter_cheapest", counted("cost3d", cost3d._scatter_cheapest))
    monkeypatch.setattr(heading, "_scatter_min", counted("heading", heading._scatter_min))
    clear_table_caches()
    cost = corridor_cost(lfpg_arrivals[:6], seed=5)
    runways = {}
    for f in lfpg_arrivals:
        runways.setdefault(f.runway, f)
    assert len(runways) >= 2
    for f in runways.values():  # different starts and goal regions
        cost_to_go(cost.routing, f.states[-1], TOL, f.states[0])
        heading_cost_to_go(cost.routing, f.states[-1], TOL)
    assert scans == {"cost3d": 1, "heading": 1}
    cost.routing.weights[:] += 1.0  # updated in place, as a learner does: a new digest
    f = lfpg_arrivals[0]
    cost_to_go(cost.routing, f.states[-1], TOL, f.states[0])
    heading_cost_to_go(cost.routing, f.states[-1], TOL)
    assert scans == {"cost3d": 2, "heading": 2}


def test_both_tables_are_zero_on_the_goal_box(lfpg_arrivals):
    """The goal region's box (`goal_box`, shared by both tables' source cells) is where both
    cost-to-go tables are 0: the 3-D one at its corners, the heading one there at the goal's
    bearing."""
    f = lfpg_arrivals[3]
    cost = corridor_cost(lfpg_arrivals)
    goal = f.states[-1]
    lo, hi = goal_box(goal, TOL)
    np.testing.assert_array_equal(lo, goal[:3] - TOL[:3])
    np.testing.assert_array_equal(hi, goal[:3] + TOL[:3])
    corners = np.array(
        [[x, y, z, goal[3]] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    ctg = cost_to_go(cost.routing, goal, TOL, f.states[0])
    table = heading_cost_to_go(cost.routing, goal, TOL)
    for lookup in (ctg.lookup, table.lookup):
        assert np.all(lookup(corners) == 0.0)
        assert lookup(f.states[:1])[0] > 0.0  # the start, far from the region, is not a source
