"""Spline refinement of planned state sequences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.dynamics import DubinsAirplane
from atc_env.grid import wrap_angle
from planners.search.refine import refine

MODEL = DubinsAirplane()


def random_plan(rng: np.random.Generator, k: int, t0: float = 1_633_608_000.0):
    """A plan as the planner returns it: a rollout of k random primitives on a 30 s clock."""
    start = np.array(
        [
            rng.uniform(-8e4, 8e4),
            rng.uniform(-8e4, 8e4),
            rng.uniform(1000, 9000),
            rng.uniform(-math.pi, math.pi),
        ]
    )
    actions = rng.integers(0, MODEL.n_actions, k)
    states = MODEL.rollout(start, actions)
    times = t0 + MODEL.dt * np.arange(k + 1)
    return states, times, actions


@pytest.mark.parametrize("seed", range(6))
def test_refined_path_passes_through_the_plan_on_its_headings(seed):
    states, times, _ = random_plan(np.random.default_rng(seed), 20)
    dense, dense_t = refine(states, times, dt=1.0)
    knots = np.searchsorted(dense_t, times)
    np.testing.assert_array_equal(dense_t[knots], times)  # every planned time is a row
    np.testing.assert_allclose(dense[knots, :3], states[:, :3], rtol=0, atol=1e-6)
    assert np.max(np.abs(wrap_angle(dense[knots, 3] - states[:, 3]))) < 1e-9
    assert np.all(np.diff(dense_t) > 0) and np.all(np.diff(dense_t) <= 1.0 + 1e-9)
    assert np.all((dense[:, 3] >= -math.pi) & (dense[:, 3] < math.pi))


def test_refined_path_stays_close_to_the_exact_primitives():
    rng = np.random.default_rng(42)
    worst_xy = worst_z = worst_phi = 0.0
    for _ in range(30):
        states, times, actions = random_plan(rng, 15)
        dense, dense_t = refine(states, times, dt=MODEL.dt / MODEL.samples)
        exact = MODEL.rollout_samples(states[0], actions)  # at the same 3 s spacing
        assert dense.shape == exact.shape
        worst_xy = max(worst_xy, np.max(np.linalg.norm(dense[:, :2] - exact[:, :2], axis=1)))
        worst_z = max(worst_z, np.max(np.abs(dense[:, 2] - exact[:, 2])))
        worst_phi = max(worst_phi, np.max(np.abs(wrap_angle(dense[:, 3] - exact[:, 3]))))
    # horizontal: a cubic follows a 0.75 rad arc of 4 km radius to about a metre; vertical:
    # the spline rounds off a switch of climb rate; a knot slope off by 6 m/s (a level leg next
    # to a reversal) bends a 30 s leg by at most 6 * 30 * 4 / 27 = 26.7 m
    assert worst_xy < 5.0
    assert worst_z <= 6 * 30 * 4 / 27 + 1e-6
    assert worst_phi < 0.05
    print(
        f"refine vs exact primitives: {worst_xy:.2f} m horizontal, {worst_z:.2f} m vertical, "
        f"{worst_phi:.4f} rad"
    )


def test_straight_level_plan_is_refined_exactly():
    start = np.array([0.0, 0.0, 3000.0, 0.3])
    states = MODEL.rollout(start, np.full(5, MODEL.action_index(0.0, 0.0)))
    times = MODEL.dt * np.arange(6)
    dense, dense_t = refine(states, times, dt=0.5)
    expected = MODEL.propagate(start, MODEL.action_index(0.0, 0.0), dense_t)
    np.testing.assert_allclose(dense, expected, rtol=0, atol=1e-6)


def test_uneven_times_and_coarse_dt():
    states, times, actions = random_plan(np.random.default_rng(7), 4)
    dense, dense_t = refine(states, times, dt=45.0)  # coarser than the plan: knots still there
    assert set(times).issubset(set(dense_t.tolist()))
    np.testing.assert_allclose(
        dense_t, np.unique(np.concatenate([times, times[0] + 45.0 * np.arange(3)]))
    )
    # a plan's last primitive stops early in the goal region: the last interval is 12 s, not 30 s
    states[-1] = MODEL.propagate(states[-2], actions[-1], 12.0)
    times = times.copy()
    times[-1] = times[-2] + 12.0
    dense, dense_t = refine(states, times, dt=5.0)
    assert set(times).issubset(set(dense_t.tolist()))
    knots = np.searchsorted(dense_t, times)
    np.testing.assert_allclose(dense[knots, :3], states[:, :3], atol=1e-6)


def test_bad_input_raises():
    states, times, _ = random_plan(np.random.default_rng(0), 3)
    with pytest.raises(ValueError, match="K >= 2"):
        refine(states[:1], times[:1])
    with pytest.raises(ValueError, match="match"):
        refine(states, times[:-1])
    with pytest.raises(ValueError, match="increasing"):
        refine(states, times[::-1])
    with pytest.raises(ValueError, match="finite"):
        refine(np.where(np.eye(4, 4, dtype=bool), np.nan, states), times)
    with pytest.raises(ValueError, match="dt"):
        refine(states, times, dt=0.0)


def test_refining_real_flights_recovers_the_recorded_path(lfpg_arrivals):
    # a recorded arrival thinned to one state per 30 s, as a plan would be, then refined: the
    # headings carry the curvature, so it beats straight lines between the states by far
    for flight in lfpg_arrivals[:6]:
        coarse = flight.resample(30.0)
        dense, dense_t = refine(coarse.states, coarse.t, dt=1.0)
        recorded = flight.state_at(dense_t)
        err = np.linalg.norm(dense[:, :2] - recorded[:, :2], axis=1)
        straight = np.column_stack(
            [np.interp(dense_t, coarse.t, coarse.states[:, i]) for i in range(2)]
        )
        err_straight = np.linalg.norm(straight - recorded[:, :2], axis=1)
        assert err.mean() < 0.5 * err_straight.mean()
        assert err.max() < 0.5 * err_straight.max()
        assert np.abs(dense[:, 2] - recorded[:, 2]).max() < 50.0  # one altitude cell


def test_a_plan_refines_itself(lfpg_arrivals):
    """`PlanResult.refined(dt)` is `refine` on the plan's states and times; a plan without two
    states (timed out) says so."""
    from planners import plan

    f = lfpg_arrivals[0]
    result = plan(f.states[0], f.states[-1], time_limit=None, max_expansions=10_000, t0=f.t0)
    assert not result.timed_out
    dense, dense_t = result.refined(dt=5.0)
    expected, expected_t = refine(result.states, result.times, dt=5.0)
    np.testing.assert_array_equal(dense, expected)
    np.testing.assert_array_equal(dense_t, expected_t)
    knots = np.searchsorted(dense_t, result.times)
    np.testing.assert_allclose(dense[knots, :3], result.states[:, :3], rtol=0, atol=1e-6)
    failed = plan(f.states[0], f.states[-1], time_limit=None, max_expansions=1, t0=f.t0)
    assert failed.timed_out
    with pytest.raises(ValueError, match="timed out"):
        failed.refined()
