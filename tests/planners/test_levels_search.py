"""The planner under a routing cost with coarse levels: exact optimum, admissible tables, honest
cost."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.airspace import Airspace
from atc_env.costs import Cost
from atc_env.dynamics import DubinsAirplane, Lattice
from atc_env.grid import Grid, unpack_level_keys
from atc_env.routing import CoarseLevel, RoutingGrid
from planners import DEFAULT_TOLERANCE, heuristic, plan
from planners.heuristics.cost3d import airspace_cheapest
from planners.heuristics.heading import HeadingTableConfig, heading_cost_to_go
from planners.heuristics.tables import routing_digest
from reference_search import dijkstra

MODEL = DubinsAirplane()
TOL = np.array(DEFAULT_TOLERANCE)
FINE = Lattice(resolution=(1.0, 1.0, 1.0, 1e-4))  # only identical states share a cell: exact search
SMALL = Airspace(radius=30_000.0, floor=-2_000.0, ceiling=10_000.0)
BASE = Grid((250.0, 250.0, 125.0, 0.125))
LEVELS = (CoarseLevel((2, 2, 2, 2), 0.5), CoarseLevel((8, 8, 4, 4), 0.3))


def _levelled_routing(rng, span=14_000.0, n=20_000, base_default=1.0):
    """Random weights on most cells around the origin at every level (the coarse ones too)."""
    near = np.column_stack(
        [
            rng.uniform(-span, span, n),
            rng.uniform(-span, span, n),
            rng.uniform(300, 1700, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )
    probe = RoutingGrid.from_weights(
        np.zeros(0, dtype=np.int64), np.zeros(0), grid=BASE, coarse=LEVELS
    )
    keys = np.unique(probe.level_keys(near).ravel())
    keep = rng.uniform(size=keys.size) < 0.8  # some cells of each level unseen
    weights = rng.uniform(0.0, 1.0, keys.size)
    return RoutingGrid.from_weights(
        keys[keep], weights[keep], grid=BASE, default=base_default, coarse=LEVELS
    )


def _problem(seed):
    rng = np.random.default_rng(seed)
    start = np.array([0.0, 0.0, 1000.0, rng.uniform(-np.pi, np.pi)])
    ends = MODEL.rollout(start, rng.integers(0, MODEL.n_actions, 3))
    goal = ends[-1] + np.array(
        [*rng.uniform(-200, 200, 2), rng.uniform(-10, 10), rng.uniform(-0.05, 0.05)]
    )
    return start, goal, Cost(routing=_levelled_routing(rng))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_levelled_optimum_matches_plain_dijkstra(seed):
    """ARA* to eps 1 under a levelled cost finds the oracle's optimum (Cost.rate charged in
    plain Python), so neither the kernel's sum over levels nor the tables overestimate."""
    start, goal, cost = _problem(seed)
    optimum = dijkstra(start, goal, cost, MODEL, TOL, SMALL)
    assert math.isfinite(optimum)
    result = plan(
        start, goal, cost, time_limit=None, max_expansions=300_000, lattice=FINE, airspace=SMALL
    )
    assert result.status == "optimal" and result.epsilon == 1.0
    assert result.cost == pytest.approx(optimum, rel=1e-9)
    dense, times = result.dense()
    assert cost.path_cost(dense, times) == pytest.approx(
        result.cost, rel=1e-12
    )  # charged as Cost.path_cost


@pytest.mark.parametrize("seed", [3, 4])
def test_levelled_tables_stay_below_the_exact_optimum(seed):
    rng = np.random.default_rng(seed)
    cost = Cost(routing=_levelled_routing(rng, span=16_000.0, n=40_000, base_default=3.0))
    config = HeadingTableConfig(cell_xy=500.0, bins=24)  # small cells: the table is not 0 here
    for _ in range(2):
        start = np.array([0.0, 0.0, 1000.0, rng.uniform(-np.pi, np.pi)])
        ends = MODEL.rollout(start, rng.integers(0, MODEL.n_actions, int(rng.integers(3, 5))))
        goal = ends[-1] + np.array(
            [*rng.uniform(-200, 200, 2), rng.uniform(-10, 10), rng.uniform(-0.05, 0.05)]
        )
        optimum = dijkstra(start, goal, cost, MODEL, TOL, SMALL)
        h_table = heading_cost_to_go(cost.routing, goal, TOL, MODEL, SMALL, config).lookup(
            start[None]
        )[0]
        h_full = heuristic(start[None], start, goal, cost, airspace=SMALL, heading_table=config)[0]
        assert 0.0 < h_table <= optimum * (1 + 1e-9), (h_table, optimum)
        assert h_table <= h_full <= optimum * (1 + 1e-9), (h_full, optimum)


def test_levelled_airspace_table_bounds_every_state_of_its_cells():
    """The 3-D table's value of a coarse cell is at most J_a of any state inside it (a sum of
    per-level minima), and it is attained where every level's cells are seen."""
    rng = np.random.default_rng(5)
    routing = _levelled_routing(rng)
    cell = np.array([2000.0, 2000.0, 250.0])
    whole, origin = airspace_cheapest(routing, cell, SMALL, routing_digest(routing))
    states = np.column_stack(
        [
            rng.uniform(-14_000, 14_000, 50_000),
            rng.uniform(-14_000, 14_000, 50_000),
            rng.uniform(300, 1700, 50_000),
            rng.uniform(-np.pi, np.pi, 50_000),
        ]
    )
    index = np.floor(states[:, :3] / cell).astype(np.int64) - origin
    bound = whole[tuple(index.T)]
    assert np.all(bound <= routing.values(states) + 1e-12)
    assert (bound < routing.unseen).mean() > 0.5  # the learned cells count
    levels, _ = unpack_level_keys(routing.table_keys[routing.table_rows >= 0])
    assert set(levels.tolist()) == {0, 1, 2}


def test_levels_must_nest_in_the_tables():
    bad = RoutingGrid.from_weights(
        np.zeros(0, dtype=np.int64),
        np.zeros(0),
        grid=BASE,
        coarse=(CoarseLevel((3, 3, 1, 1), 1.0),),
    )
    with pytest.raises(ValueError, match="does not nest"):
        airspace_cheapest(bad, np.array([2000.0, 2000.0, 250.0]), SMALL, routing_digest(bad))
