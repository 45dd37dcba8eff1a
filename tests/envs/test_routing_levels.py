"""atc_env.routing's coarse levels: lookups, kernels and bounds against plain formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.costs import Cost, cost_rates_nb
from atc_env.grid import Grid, key_levels, pack_level_cells, unpack_level_keys
from atc_env.routing import CoarseLevel, RoutingGrid
from atc_env.routing_map import level_cells

BASE = Grid((500.0, 500.0, 250.0, 0.25))
LEVELS = (
    CoarseLevel((2, 2, 2, 2), 20.0),
    CoarseLevel((4, 4, 4, 4), 10.0),
    CoarseLevel((8, 8, 1, 25), 5.0),
)


def _states(rng, n, span=30_000.0):
    return np.column_stack(
        [
            rng.uniform(-span, span, n),
            rng.uniform(-span, span, n),
            rng.uniform(-500, 9000, n),
            rng.uniform(-4.0, 4.0, n),
        ]
    )  # beyond [-pi, pi): the lookup must wrap


def _plain_cells(s, factor):
    """A level's cell written out by hand: floor of each coordinate over the level's cell size
    (the base cell times the factor), after wrapping the bearing."""
    phi = (s[3] + math.pi) % (2 * math.pi) - math.pi
    base = [
        math.floor(s[0] / 500.0),
        math.floor(s[1] / 500.0),
        math.floor(s[2] / 250.0),
        math.floor(phi / 0.25),
    ]
    return tuple(math.floor(c / f) for c, f in zip(base, factor))


def _levelled_grid(rng, states):
    """Weights on the cells of the first states at every level (dict oracle beside it)."""
    oracle, keys, weights = {}, [], []
    for level, factor in enumerate([(1, 1, 1, 1), *(lv.factor for lv in LEVELS)]):
        cells = {_plain_cells(s, factor) for s in states[:400]}
        for c in sorted(cells):
            w = rng.uniform(-2.0, 8.0)
            oracle[(level, c)] = w
            keys.append(int(pack_level_cells(level, np.array(c))))
            weights.append(w)
    return RoutingGrid.from_weights(
        np.array(keys), np.array(weights), grid=BASE, default=50.0, coarse=LEVELS
    ), oracle


def test_level_keys_round_trip():
    rng = np.random.default_rng(0)
    cells = np.column_stack([rng.integers(-300, 300, (1000, 3)), rng.integers(-512, 512, 1000)])
    for level in (0, 1, 7, 15):
        keys = pack_level_cells(level, cells)
        assert np.all(key_levels(keys) == level)
        levels, back = unpack_level_keys(keys)
        np.testing.assert_array_equal(back, cells)
    assert (
        len(
            set(pack_level_cells(0, cells[:1]).tolist())
            | set(pack_level_cells(1, cells[:1]).tolist())
        )
        == 2
    )
    with pytest.raises(ValueError, match="bearing cell index"):
        pack_level_cells(1, np.array([0, 0, 0, 512]))


def test_levelled_values_sum_each_level_from_a_python_dict():
    """J_a = sum over levels of max(w, 0) or the level's default; numba and numpy agree."""
    rng = np.random.default_rng(1)
    states = _states(rng, 3000)
    routing, oracle = _levelled_grid(rng, states)
    defaults = [50.0, *(lv.default for lv in LEVELS)]
    factors = [(1, 1, 1, 1), *(lv.factor for lv in LEVELS)]
    expected = np.array(
        [
            sum(
                max(oracle[(lv, _plain_cells(s, f))], 0.0)
                if (lv, _plain_cells(s, f)) in oracle
                else d
                for lv, (f, d) in enumerate(zip(factors, defaults))
            )
            for s in states
        ]
    )
    got = routing.values(states)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert (got < routing.unseen).mean() > 0.1 and (
        got == routing.unseen
    ).mean() > 0.1  # both kinds of state drawn
    a = Cost(routing=routing).arrays()
    np.testing.assert_array_equal(
        cost_rates_nb(states, np.zeros(len(states)), *a), got
    )  # the planner's kernel
    assert routing.unseen == 85.0
    assert routing.cheapest_rate() <= got.min() and routing.largest_rate() >= got.max()


def test_one_level_grid_is_the_paper_grid():
    """Without coarse levels nothing changes: same values, digest and kernel parameters as
    before."""
    rng = np.random.default_rng(2)
    states = _states(rng, 500)
    keys = np.unique(BASE.key(states[:200]))
    w = rng.uniform(0, 5, keys.size)
    one = RoutingGrid.from_weights(keys, w, grid=BASE, default=7.0)
    assert one.n_levels == 1 and one.unseen == 7.0 and one.params().shape == (7,)
    rows = one.rows(states)
    expected = np.where(rows >= 0, np.maximum(w[rows], 0.0), 7.0)
    np.testing.assert_array_equal(one.values(states), expected)
    two = RoutingGrid.from_weights(
        keys, w, grid=BASE, default=7.0, coarse=(CoarseLevel((2, 2, 2, 2), 0.0),)
    )
    assert two.content_digest() != one.content_digest()  # the levels are part of what the cost is
    np.testing.assert_array_equal(two.values(states), expected)  # an empty coarse level adding 0


def test_level_cells_lists_every_weighted_cell_once():
    rng = np.random.default_rng(3)
    routing, oracle = _levelled_grid(rng, _states(rng, 1000))
    per_level = level_cells(routing)
    assert sum(len(t) for t in per_level) == len(oracle)
    for level, table in enumerate(per_level):
        for row in table[:50]:
            c = tuple(int(v) for v in row[:4])
            assert row[4] == max(oracle[(level, c)], 0.0)


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(factor=(2, 2, 0, 2)), "four whole numbers"),
        (dict(factor=(2.5, 2, 2, 2)), "four whole numbers"),
        (dict(default=-1.0), "default"),
        (dict(default=math.nan), "default"),
    ],
)
def test_bad_levels_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        CoarseLevel(**{"factor": (2, 2, 2, 2), "default": 1.0, **bad})


@pytest.mark.parametrize("seed", range(4))
def test_level_extremes_are_each_levels_smallest_and_largest_value(seed):
    """`level_extremes` (one compiled pass over the rows) against the dict oracle of the
    weights by level: max(w, 0) at each level's smallest and largest, negative weights read as
    0; the bounds are the sums over levels with the defaults. A frozen grid keeps its answer, a
    grid over a caller's array sees in-place changes."""
    rng = np.random.default_rng(seed)
    routing, oracle = _levelled_grid(rng, _states(rng, 2_000))
    smallest, largest = routing.level_extremes()
    for level in range(routing.n_levels):
        values = [max(w, 0.0) for (lv, _), w in oracle.items() if lv == level]
        assert smallest[level] == min(values) and largest[level] == max(values)
    assert routing.cheapest_rate() == pytest.approx(
        sum(min(d, s) for d, s in zip(routing.defaults, smallest)), abs=1e-12
    )
    assert routing.largest_rate() == pytest.approx(
        sum(max(d, v) for d, v in zip(routing.defaults, largest)), abs=1e-12
    )
    routing.weights[:] = 1000.0  # a caller's array, changed in place: the next answer follows
    assert routing.largest_rate() == pytest.approx(1000.0 * routing.n_levels)
    frozen = RoutingGrid.frozen(
        routing.table_keys.copy(),
        routing.table_rows.copy(),
        rng.uniform(-2.0, 8.0, routing.weights.shape[0]),
        BASE,
        50.0,
        LEVELS,
    )
    assert frozen.level_extremes() is frozen.level_extremes()  # computed once
    empty = RoutingGrid.from_weights(np.zeros(0, dtype=np.int64), np.zeros(0), grid=BASE)
    assert empty.cheapest_rate() == empty.largest_rate() == empty.default


def test_a_one_level_grid_with_fine_bearing_cells_reads_every_key_as_level_0():
    """A one-level grid may have bearing cells finer than the coarse levels' tag allows (2 pi /
    1024 rad): its extremes are every weight's and its drawing cells every cell, with their own
    bearing index, not those of a misread level."""
    grid = Grid((500.0, 500.0, 250.0, 0.002))  # 3,142 bearing cells
    rng = np.random.default_rng(5)
    states = _states(rng, 500)
    keys = np.unique(grid.key(states))
    weights = rng.uniform(-1.0, 9.0, keys.shape[0])
    routing = RoutingGrid.from_weights(keys, weights, grid=grid, default=50.0)
    assert (key_levels(keys) != 0).any()  # the tag would misread them
    smallest, largest = routing.level_extremes()
    assert smallest.shape == (1,)
    assert smallest[0] == np.maximum(weights, 0).min() and largest[0] == weights.max()
    assert routing.cheapest_rate() == np.maximum(weights, 0).min()
    (cells,) = level_cells(routing)  # the drawings read every cell too, at level 0
    assert cells.shape[0] == keys.shape[0]
    np.testing.assert_array_equal(
        np.sort(cells[:, 3]),
        np.sort(grid.cell(states)[:, 3][np.unique(grid.key(states), return_index=True)[1]]),
    )
