"""planners.heuristics.heading: the heading-aware cost-to-go is a lower bound, and it knows
bearing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.airspace import Airspace
from atc_env.costs import Cost
from atc_env.routing import RoutingGrid
from atc_env.dynamics import DubinsAirplane
from atc_env.grid import Grid, wrap_angle
from planners import DEFAULT_TOLERANCE, heuristic
from planners.heuristics.cost3d import cost_to_go
from planners.heuristics.heading import (
    PIECE_FRACTION,
    HeadingTableConfig,
    _piece_geometry,
    heading_cost_to_go,
)
from reference_search import dijkstra

MODEL = DubinsAirplane()
TOL = np.array(DEFAULT_TOLERANCE)
SMALL = Airspace(radius=30_000.0, floor=-2_000.0, ceiling=10_000.0)


@pytest.mark.parametrize("cell, bins", [(2000.0, 24), (500.0, 24), (1000.0, 36)])
def test_pieces_end_and_pass_only_where_the_geometry_says(cell, bins):
    """Random flights of one piece (random start in the cell, bearing in the bin, turn rate
    changing every 10-150 m within the model's limit) end in a listed cell and bearing bin and
    pass only through listed cells: the successor and footprint sets are conservative."""
    rng = np.random.default_rng(int(cell) + bins)
    radius = MODEL.min_turn_radius
    k, ends, swept = _piece_geometry(cell, radius, bins)
    beta = 2 * math.pi / bins
    for _ in range(400):
        m = int(rng.integers(bins))
        x, y = rng.uniform(0, cell, 2)
        phi = -math.pi + (m + rng.uniform(0, 1)) * beta
        flown, visited = 0.0, set()
        piece = PIECE_FRACTION * cell
        while flown < piece - 1e-9:
            step = min(rng.uniform(10.0, 150.0), piece - flown)
            omega = rng.uniform(-1, 1) / radius  # rad per metre, |omega| <= 1 / R
            for _sub in range(10):
                ds = step / 10
                x += (
                    ds
                    * math.cos(phi + omega * ds / 2)
                    * (math.sin(omega * ds / 2) / (omega * ds / 2) if omega else 1.0)
                )
                y += (
                    ds
                    * math.sin(phi + omega * ds / 2)
                    * (math.sin(omega * ds / 2) / (omega * ds / 2) if omega else 1.0)
                )
                phi += omega * ds
                visited.add((math.floor(x / cell), math.floor(y / cell)))
            flown += step
        end_cell = (math.floor(x / cell), math.floor(y / cell))
        assert end_cell in {tuple(r) for r in ends[m] if r[0] != 1 << 30}, (m, end_cell)
        listed = {tuple(r) for r in swept[m] if r[0] != 1 << 30}
        assert visited <= listed, visited - listed
        end_bin = int(((wrap_angle(phi) + math.pi) % (2 * math.pi)) // beta) % bins
        assert min((end_bin - m) % bins, (m - end_bin) % bins) <= k


def _random_routing(rng, default=3.0):
    """Weights in [0, default] on most cells around the origin, `default` elsewhere."""
    grid = Grid((250.0, 250.0, 125.0, 0.125))
    near = np.column_stack(
        [
            rng.uniform(-15_000, 15_000, 40_000),
            rng.uniform(-15_000, 15_000, 40_000),
            rng.uniform(300, 1700, 40_000),
            rng.uniform(-np.pi, np.pi, 40_000),
        ]
    )
    keys = np.unique(grid.key(near))
    return RoutingGrid.from_weights(
        keys, rng.uniform(0.0, default, keys.size), grid=grid, default=default
    )


@pytest.mark.parametrize(
    "seed, model",
    [(0, MODEL), (1, MODEL), (2, MODEL), (3, DubinsAirplane(slow_speeds=(70.0,)))],
    ids=["seed 0", "seed 1", "seed 2", "two speeds"],
)
def test_table_and_full_heuristic_stay_below_the_exact_optimum(seed, model):
    """The exact optimum (plain Dijkstra over primitive sequences, tests/reference_search.py)
    from starts 3-4 primitives from the goal bounds the table and the whole heuristic (with slow
    primitives too: tighter turns, steeper climbs, shorter chords)."""
    rng = np.random.default_rng(seed)
    cost = Cost(routing=_random_routing(rng))
    config = HeadingTableConfig(cell_xy=500.0, bins=24)  # small cells: the table is not 0 here
    for _ in range(2):
        start = np.array([0.0, 0.0, 1000.0, rng.uniform(-np.pi, np.pi)])
        ends = model.rollout(start, rng.integers(0, model.n_actions, int(rng.integers(3, 5))))
        goal = ends[-1] + np.array(
            [*rng.uniform(-200, 200, 2), rng.uniform(-10, 10), rng.uniform(-0.05, 0.05)]
        )
        optimum = dijkstra(start, goal, cost, model, TOL, SMALL)
        table = heading_cost_to_go(cost.routing, goal, TOL, model, SMALL, config)
        h_table = table.lookup(start[None])[0]
        h_full = heuristic(
            start[None], start, goal, cost, airspace=SMALL, heading_table=config, model=model
        )[0]
        assert 0.0 < h_table <= optimum * (1 + 1e-9), (h_table, optimum)
        assert h_table <= h_full <= optimum * (1 + 1e-9), (h_full, optimum)


def _eastbound_corridor(default=100.0):
    """A corridor of free cells along y = 0 for bearings near east only, ending at the origin."""
    grid = Grid((500.0, 500.0, 250.0, 0.25))
    xs = np.arange(-60_000.0, 500.0, 250.0)
    pts = [
        np.column_stack([xs, np.full_like(xs, y), np.full_like(xs, z), np.full_like(xs, phi)])
        for y in (-400.0, 0.0, 400.0)
        for z in (500.0, 1500.0, 2500.0)
        for phi in (-0.2, 0.0, 0.2)
    ]
    keys = np.unique(grid.key(np.vstack(pts)))
    return RoutingGrid.from_weights(keys, np.zeros(keys.size), grid=grid, default=default)


def test_heading_table_sees_the_wrong_way_along_a_corridor():
    """In an eastbound corridor the 3-D cost-to-go cannot tell east from west; the heading
    table charges the westbound aircraft for the turn it must fly through unseen cells."""
    routing = _eastbound_corridor()
    goal = np.array([0.0, 0.0, 1500.0, 0.0])
    east = np.array([-40_000.0, 0.0, 1500.0, 0.0])
    west = np.array([-40_000.0, 0.0, 1500.0, math.pi])
    table = heading_cost_to_go(routing, goal, TOL, MODEL, Airspace())
    h_east, h_west = table.lookup(np.vstack([east, west]))
    grid3d = cost_to_go(routing, goal, TOL, east, MODEL, Airspace())
    assert grid3d.lookup(east[None])[0] == grid3d.lookup(west[None])[0]
    # eastbound: the corridor is free, about 40 km at 1 per metre (pieces charge 6 of 6.7 samples)
    assert 0.8 * 40_000 <= h_east <= 40_000
    # westbound: the turn back takes at least pi R of flight, some of it at 101 per metre
    assert h_west > h_east + 10 * 40_000


def test_tables_built_on_two_threads_equal_the_serial_build(monkeypatch, lfpg_arrivals):
    """Each table's bound and guide run side by side (`tables.side_by_side`, one of them on a
    helper thread): the arrays equal those of the same Dijkstras one after the other, for the
    heading table and the 3-D one, under a routing cost on real tracks."""
    import planners.heuristics.cost3d as cost3d
    import planners.heuristics.heading as heading
    from planners.corridor import corridor_cost
    from planners.heuristics.tables import clear_table_caches

    routing = corridor_cost(lfpg_arrivals[:12]).routing
    goals = [f.states[-1] for f in lfpg_arrivals[:3]]
    starts = [f.states[0] for f in lfpg_arrivals[:3]]

    def build():
        clear_table_caches()
        out = []
        for start, goal in zip(starts, goals):
            h = heading_cost_to_go(routing, goal, TOL, MODEL)
            c = cost_to_go(routing, goal, TOL, start, MODEL)
            out.append((h.values, h.guide, c.values, c.guide))
        return out

    threaded = build()
    for module in (heading, cost3d):
        monkeypatch.setattr(module, "side_by_side", lambda first, second: (first(), second()))
    serial = build()
    for got, want in zip(threaded, serial):
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)
    assert np.isfinite(threaded[0][0]).any() and (threaded[0][1] > 0).any()  # real tables
