"""atc_env.costs: routing lookups, separation cylinders and path costs against plain formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.costs import Cost, SeparationCylinders, cost_rates_nb
from atc_env.routing import RoutingGrid
from atc_env.grid import Grid

ROUTING = Grid((250.0, 250.0, 125.0, 0.125))


def _random_states(rng, n, span=20_000.0):
    return np.column_stack(
        [
            rng.uniform(-span, span, n),
            rng.uniform(-span, span, n),
            rng.uniform(-500, 8000, n),
            rng.uniform(-4.0, 4.0, n),  # beyond [-pi, pi): the lookup must wrap
        ]
    )


def _grid_from(rng, states, n_cells, default=100.0):
    keys = np.unique(ROUTING.key(states[:n_cells]))
    weights = rng.uniform(-2.0, 5.0, keys.shape[0])  # negatives read as 0
    return RoutingGrid.from_weights(keys, weights, grid=ROUTING, default=default), dict(
        zip(keys.tolist(), weights)
    )


def _plain_cell_key(s):
    """Cell key written out by hand: floor per axis after wrapping, 16 bits each."""
    phi = (s[3] + math.pi) % (2 * math.pi) - math.pi
    cells = [
        math.floor(s[0] / 250.0),
        math.floor(s[1] / 250.0),
        math.floor(s[2] / 125.0),
        math.floor(phi / 0.125),
    ]
    key = 0
    for c in cells:
        key = (key << 16) | (c + (1 << 15))
    return key - (1 << 64) if key >= 1 << 63 else key


def test_routing_lookup_matches_a_python_dict():
    rng = np.random.default_rng(0)
    states = _random_states(rng, 20_000)
    routing, table = _grid_from(rng, states, 5_000)
    values = routing.values(states)
    expected = [
        max(table[_plain_cell_key(s)], 0.0) if _plain_cell_key(s) in table else 100.0
        for s in states
    ]
    np.testing.assert_array_equal(values, expected)
    assert 0 < np.mean(values == 100.0) < 1  # both seen and unseen cells were exercised


def test_routing_from_real_arrivals_is_low_along_them(lfpg_arrivals):
    flights = lfpg_arrivals[:5]
    keys = np.unique(np.concatenate([ROUTING.key(f.states) for f in flights]))
    routing = RoutingGrid.from_weights(keys, np.full(keys.shape, 0.5), grid=ROUTING)
    for f in flights:
        np.testing.assert_array_equal(routing.values(f.states), 0.5)
    shifted = lfpg_arrivals[0].states + np.array([0.0, 0.0, 0.0, np.pi])  # flown the wrong way
    assert np.mean(routing.values(shifted) == 100.0) > 0.9


def test_routing_reads_weights_in_place():
    rng = np.random.default_rng(1)
    states = _random_states(rng, 100)
    routing, _ = _grid_from(rng, states, 100)
    routing.weights[:] = 7.0  # a learner updating its parameter view
    np.testing.assert_array_equal(routing.values(states[:100]), 7.0)


def _plain_separation(s, t, clock, positions, v_xy, v_z, u, unit_xy=125.0, unit_z=50.0):
    total = 0.0
    for k in range(positions.shape[0]):
        if t < clock[0] or t > clock[-1]:
            continue
        i = min(np.searchsorted(clock, t, side="right") - 1, len(clock) - 2)
        w = (t - clock[i]) / (clock[i + 1] - clock[i])
        o = (1 - w) * positions[k, i] + w * positions[k, i + 1]
        if np.any(np.isnan(o)):
            continue
        total += (
            u
            * max(v_z - abs(s[2] - o[2]), 0)
            / unit_z
            * max(v_xy - math.hypot(s[0] - o[0], s[1] - o[1]), 0)
            / unit_xy
        )
    return total


def test_separation_matches_the_cylinder_formula():
    rng = np.random.default_rng(2)
    clock = 1.6e9 + np.arange(0.0, 600.0, 30.0)
    positions = rng.uniform([-8000, -8000, 0], [8000, 8000, 4000], size=(4, clock.size, 3))
    positions[1, 5:9] = np.nan  # not airborne for a while
    sep = SeparationCylinders(clock, positions, v_xy=6000.0, v_z=2000.0, u=0.7)
    states = _random_states(rng, 2_000, span=9000.0)
    times = rng.uniform(clock[0] - 60, clock[-1] + 60, states.shape[0])
    expected = [
        _plain_separation(s, t, clock, positions, 6000.0, 2000.0, 0.7)
        for s, t in zip(states, times)
    ]
    np.testing.assert_allclose(sep.values(states, times), expected, rtol=1e-12, atol=1e-12)
    assert np.mean(np.asarray(expected) > 0) > 0.1  # the cylinders were hit


def test_cost_rate_kernel_equals_values():
    rng = np.random.default_rng(3)
    states = _random_states(rng, 3_000)
    routing, _ = _grid_from(rng, states, 1_000, default=42.0)
    clock = np.array([0.0, 100.0, 200.0])
    sep = SeparationCylinders(clock, rng.uniform(-5000, 5000, size=(2, 3, 3)))
    times = rng.uniform(0, 200, states.shape[0])
    for cost in (Cost(), Cost(routing), Cost(None, sep), Cost(routing, sep)):
        expected = cost.rate(states, times)
        got = cost_rates_nb(states, times, *cost.arrays())
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    assert np.all(Cost().rate(states) == 0.0)


def test_path_cost_is_the_hand_integration(lfpg_arrivals):
    f = lfpg_arrivals[3]
    rng = np.random.default_rng(4)
    routing, _ = _grid_from(rng, f.states[::7], 10_000)
    sep = SeparationCylinders(
        f.t[::30].copy(), lfpg_arrivals[4].state_at(f.t[::30])[None, :, :3].copy()
    )
    cost = Cost(routing, sep)
    total = 0.0
    for i in range(len(f.t) - 1):
        a, b = f.states[i], f.states[i + 1]
        step = math.dist(a[:3], b[:3])
        j = routing.values(b[None])[0] + sep.values(b[None], np.array([f.t[i + 1]]))[0]
        total += step * (1.0 + j)
    assert cost.path_cost(f.states, f.t) == pytest.approx(total, rel=1e-12)
    length = np.sum(np.linalg.norm(np.diff(f.states[:, :3], axis=0), axis=1))
    assert Cost().path_cost(f.states) == pytest.approx(length, rel=1e-12)


def test_frozen_grid_carries_the_planner_table_and_digest_of_its_arrays():
    """A frozen grid (a learner's snapshot) reads as the same grid built from the same arrays:
    the cell table it carries and its digest equal those computed afresh; its arrays are
    read-only, so they cannot drift from them, and `replace` (new arrays) drops both."""
    import dataclasses

    rng = np.random.default_rng(7)
    states = _random_states(rng, 5_000)
    plain, _ = _grid_from(rng, states, 3_000)
    frozen = RoutingGrid.frozen(
        plain.table_keys.copy(), plain.table_rows.copy(), plain.weights.copy(), ROUTING
    )
    assert frozen.content_digest() == plain.content_digest() and plain.digest is None
    a, b = Cost(frozen).arrays(), Cost(plain).arrays()
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert np.shares_memory(a.cell_values, frozen.cell_table) and np.any(
        a.cell_values == 0.0
    )  # negatives read as 0
    np.testing.assert_array_equal(frozen.values(states), plain.values(states))
    with pytest.raises(ValueError, match="read-only"):
        frozen.weights[:] = 7.0
    moved = dataclasses.replace(frozen, weights=np.full(frozen.weights.shape, 7.0))
    assert moved.cell_table is None and moved.digest is None
    np.testing.assert_array_equal(Cost(moved).arrays().cell_values[frozen.table_rows >= 0], 7.0)
    with pytest.raises(ValueError, match="NaN"):
        RoutingGrid.frozen(
            plain.table_keys.copy(), plain.table_rows.copy(), np.full(plain.weights.shape, np.nan)
        )


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="weights"):
        RoutingGrid.from_weights(np.arange(3), np.ones(2))
    with pytest.raises(ValueError, match="NaN"):
        RoutingGrid.from_weights(np.arange(2), np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="unique"):
        RoutingGrid.from_weights(np.array([5, 5]), np.ones(2))
    with pytest.raises(ValueError, match="positions"):
        SeparationCylinders(np.array([0.0, 1.0]), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="increasing"):
        SeparationCylinders(np.array([1.0, 0.0]), np.zeros((1, 2, 3)))
    sep = SeparationCylinders(np.array([0.0, 1.0]), np.zeros((1, 2, 3)))
    with pytest.raises(ValueError, match="time"):
        Cost(separation=sep).rate(np.zeros((1, 4)))
    assert Cost(separation=sep).time_dependent and not Cost().time_dependent


def test_hard_minima_cost_infinity_inside_only_from_their_time():
    from atc_env.costs import SeparationCylinders
    from atc_env.separation import SEPARATION_XY, SEPARATION_Z

    clock = np.array([0.0, 100.0])
    other = np.array([[[0.0, 0.0, 1000.0], [10_000.0, 0.0, 1000.0]]])  # flies east at 100 m/s
    cyl = SeparationCylinders(
        clock,
        other,
        v_xy=7500.0,
        v_z=3000.0,
        hard_xy=SEPARATION_XY,
        hard_z=SEPARATION_Z,
        hard_from=np.array([50.0]),
    )
    pts = np.array(
        [
            [5_000.0 + 5_000.0, 0.0, 1000.0],
            [5_000.0, 5_500.0, 1000.0],
            [5_000.0, 0.0, 1000.0 + 310.0],
            [5_000.0, 0.0, 1000.0],
        ]
    )
    at_60 = cyl.values(pts, np.full(4, 60.0))  # the other is at x = 6,000 m then
    assert np.isinf(at_60[3]) and np.isinf(at_60[0])  # 4 km and 1 km away at the same height
    assert np.isfinite(at_60[1]) and np.isfinite(
        at_60[2]
    )  # 5.5 km beside (> 3 NM); 310 m above (> 1,000 ft)
    before = cyl.values(
        pts[3:], np.array([40.0])
    )  # inside, but before hard_from: the soft cylinder only
    soft = SeparationCylinders(clock, other, v_xy=7500.0, v_z=3000.0).values(
        pts[3:], np.array([40.0])
    )
    assert np.isfinite(before[0]) and before[0] == pytest.approx(soft[0])
    with pytest.raises(ValueError, match="hard_from"):
        SeparationCylinders(clock, other, hard_xy=1.0, hard_z=1.0, hard_from=np.zeros(2))
    with pytest.raises(ValueError, match="both"):
        SeparationCylinders(clock, other, hard_xy=1.0)
