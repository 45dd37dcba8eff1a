"""Dubins car lengths against OMPL and hand-derived paths; the airplane heuristic's properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atc_env.dynamics import DubinsAirplane
from planners.heuristics.dubins import (
    dubins_airplane_heuristic,
    dubins_airplane_heuristic_nb,
    dubins_airplane_heuristics,
    dubins_airplane_lower_bound,
    dubins_car_length,
    dubins_car_length_nb,
    dubins_car_lengths,
)

MODEL = DubinsAirplane()
R = MODEL.min_turn_radius  # 4,000 m
PERIOD = 2 * math.pi / MODEL.max_turn_rate  # s, one helical loop

# Subnormal coordinates (1e-313 m) are not airspace: their last bits are below any rounding the
# geometry can promise, and once drew a false failure.
coord = st.floats(-60_000, 60_000, allow_nan=False, allow_subnormal=False)
height = st.floats(-500, 12_000, allow_nan=False, allow_subnormal=False)
bearing = st.floats(-math.pi, math.pi, allow_nan=False, exclude_max=True)
state4 = st.tuples(coord, coord, height, bearing)


def random_poses(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    """(n, 3) poses [x, y, phi] in a square of half-side `scale` metres."""
    return np.column_stack([rng.uniform(-scale, scale, (n, 2)), rng.uniform(-math.pi, math.pi, n)])


def ompl_lengths(starts: np.ndarray, goals: np.ndarray, radius: float) -> np.ndarray:
    ob = pytest.importorskip("ompl.base")
    space = ob.DubinsStateSpace(radius)
    a, b = space.allocState(), space.allocState()
    out = np.empty(len(starts))
    for i, (s, g) in enumerate(zip(starts.tolist(), goals.tolist())):
        a.setX(s[0])
        a.setY(s[1])
        a.setYaw(s[2])
        b.setX(g[0])
        b.setY(g[1])
        b.setYaw(g[2])
        out[i] = space.distance(a, b)
    return out


def test_ompl_distance_is_in_metres_not_in_radii():
    # OMPL's DubinsStateSpace returns rho * normalised length: a straight 1 km leg is 1,000
    assert ompl_lengths(np.array([[0.0, 0.0, 0.0]]), np.array([[1000.0, 0.0, 0.0]]), R)[
        0
    ] == pytest.approx(1000.0)


def test_car_length_agrees_with_ompl_on_100k_random_cases():
    rng = np.random.default_rng(7)
    n = 100_000
    # half the cases within a few turning radii (where RLR and LRL win), half far apart
    scales = np.where(np.arange(n) < n // 2, 2.5 * R, 25 * R)[:, None]
    starts = random_poses(rng, n, 1.0)
    goals = random_poses(rng, n, 1.0)
    starts[:, :2] *= scales
    goals[:, :2] *= scales
    ours = dubins_car_lengths(starts, goals, R)
    ref = ompl_lengths(starts, goals, R)
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9)
    # scalar API and numba kernel agree with the batch
    for i in range(0, n, 9973):
        assert dubins_car_length(starts[i], goals[i], R) == ours[i]
        assert dubins_car_length_nb(*starts[i], *goals[i], R) == ours[i]


def test_car_length_at_other_radii_matches_ompl():
    rng = np.random.default_rng(1)
    for radius in (1.0, 250.0, 40_000.0):
        starts, goals = random_poses(rng, 2000, 3 * radius), random_poses(rng, 2000, 3 * radius)
        np.testing.assert_allclose(
            dubins_car_lengths(starts, goals, radius),
            ompl_lengths(starts, goals, radius),
            rtol=1e-9,
        )


@pytest.mark.parametrize("phi", [0.0, 1.0, -2.5, 3.0])
@pytest.mark.parametrize("length", [1.0, 3000.0, 100_000.0])
def test_straight_ahead_is_the_distance(phi, length):
    start = np.array([120.0, -40.0, phi])
    goal = start + [length * math.cos(phi), length * math.sin(phi), 0.0]
    assert dubins_car_length(start, goal, R) == pytest.approx(length, rel=1e-12)


@pytest.mark.parametrize("phi", [0.0, 0.7, -2.0])
def test_u_turn_is_half_a_circle(phi):
    # a left U-turn ends 2 r to the left, a right one 2 r to the right; both are pi r long
    start = np.array([0.0, 0.0, phi])
    left = np.array([-2 * R * math.sin(phi), 2 * R * math.cos(phi), phi + math.pi])
    right = np.array([2 * R * math.sin(phi), -2 * R * math.cos(phi), phi + math.pi])
    assert dubins_car_length(start, left, R) == pytest.approx(math.pi * R, rel=1e-12)
    assert dubins_car_length(start, right, R) == pytest.approx(math.pi * R, rel=1e-12)


@pytest.mark.parametrize("turn", np.linspace(0.05, math.pi, 9))
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_pure_circle_arc(turn, side):
    # a pose on the turning circle, reached by turning `turn` radians: the arc r * turn
    goal = np.array([R * math.sin(turn), side * R * (1 - math.cos(turn)), side * turn])
    assert dubins_car_length(np.zeros(3), goal, R) == pytest.approx(R * turn, rel=1e-12)


def test_same_pose_is_zero_and_a_full_loop_is_not_needed():
    assert dubins_car_length([5.0, 6.0, 1.0], [5.0, 6.0, 1.0], R) == 0.0
    assert dubins_car_length([5.0, 6.0, 1.0], [5.0, 6.0, 1.0 + 2 * math.pi], R) == pytest.approx(
        0.0, abs=1e-9
    )


def test_bad_input_raises():
    with pytest.raises(ValueError, match="radius"):
        dubins_car_length([0, 0, 0], [1, 0, 0], 0.0)
    with pytest.raises(ValueError, match="components"):
        dubins_car_lengths(np.zeros((3, 4)), np.zeros((3, 4)), R)
    with pytest.raises(ValueError, match="NaN"):
        dubins_car_length([0, np.nan, 0], [1, 0, 0], R)
    with pytest.raises(ValueError, match="broadcast"):
        dubins_car_lengths(np.zeros((3, 3)), np.zeros((2, 3)), R)
    with pytest.raises(ValueError, match="turn rate"):
        dubins_airplane_heuristic(np.zeros(4), np.ones(4), DubinsAirplane(turn_rates=(0.0,)))


# ---- the airplane heuristic (paper Algorithm 1) ----


@settings(max_examples=300, deadline=None)
@given(state4, state4)
def test_heuristic_never_below_straight_line_distance(start, goal):
    s, g = np.array(start), np.array(goal)
    straight = math.dist(g[:3], s[:3])  # np.linalg.norm underflows on tiny distances
    assert dubins_airplane_heuristic(s, g, MODEL) >= straight * (1 - 1e-12)
    assert dubins_airplane_lower_bound(s, g, MODEL) >= straight * (1 - 1e-12)


@settings(max_examples=300, deadline=None)
@given(state4, bearing, st.floats(1.0, 100_000.0), st.floats(-1.0, 1.0))
def test_heuristic_is_the_straight_line_when_aligned(start, phi, length, climb_fraction):
    # goal straight ahead on the same heading, climb within what the leg allows
    dz = climb_fraction * MODEL.max_climb_rate * length / MODEL.speed
    s = np.array([start[0], start[1], start[2], phi])
    g = s + [length * math.cos(phi), length * math.sin(phi), dz, 0.0]
    expected = math.hypot(length, dz)
    assert dubins_airplane_heuristic(s, g, MODEL) == pytest.approx(expected, rel=1e-9)
    assert dubins_airplane_lower_bound(s, g, MODEL) == pytest.approx(expected, rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(state4, state4, st.one_of(st.just(0.0), st.floats(0.01, 30_000.0)))
def test_heuristic_grows_in_whole_helix_periods(start, goal, dz):
    s, g = np.array(start), np.array(goal)
    g[2] = s[2] + dz
    t_xy = dubins_car_length(s[[0, 1, 3]], g[[0, 1, 3]], R) / MODEL.speed
    t_z = dz / MODEL.max_climb_rate
    h = dubins_airplane_heuristic(s, g, MODEL)
    t = math.sqrt(max(h * h - dz * dz, 0.0)) / MODEL.speed  # horizontal time the heuristic assumed
    loops = (t - t_xy) / PERIOD
    k = round(loops)
    assert abs(loops - k) < 1e-6 * max(1, k)  # whole loops only
    assert t >= t_z * (1 - 1e-9)  # the climb fits
    if k > 0:
        assert t - PERIOD < t_z  # and one loop fewer would not have been enough
    else:
        assert t_z <= t_xy * (1 + 1e-9)


def test_heuristic_steps_by_one_loop_as_the_climb_grows():
    s = np.array([0.0, 0.0, 0.0, 0.0])
    g = np.array([20_000.0, 5_000.0, 0.0, 1.0])
    t_xy = dubins_car_length(s[[0, 1, 3]], g[[0, 1, 3]], R) / MODEL.speed
    climbs = np.linspace(0, 20_000, 2001)
    goals = np.tile(g, (len(climbs), 1))
    goals[:, 2] = climbs
    h = dubins_airplane_heuristics(s, goals, MODEL)
    t = np.sqrt(h**2 - climbs**2) / MODEL.speed
    loops = np.round((t - t_xy) / PERIOD)
    assert np.all(np.diff(loops) >= 0) and np.all(np.diff(loops) <= 1)
    expected = np.maximum(np.ceil((climbs / MODEL.max_climb_rate - t_xy) / PERIOD), 0)
    np.testing.assert_array_equal(loops, expected)
    # descending costs the same as climbing
    goals[:, 2] = -climbs
    np.testing.assert_allclose(dubins_airplane_heuristics(s, goals, MODEL), h, rtol=1e-12)


def test_batched_and_kernel_agree_with_scalar():
    rng = np.random.default_rng(3)
    n = 500
    starts = np.column_stack(
        [rng.uniform(-5e4, 5e4, (n, 2)), rng.uniform(0, 8000, n), rng.uniform(-math.pi, math.pi, n)]
    )
    goals = np.column_stack(
        [rng.uniform(-5e4, 5e4, (n, 2)), rng.uniform(0, 8000, n), rng.uniform(-math.pi, math.pi, n)]
    )
    batch = dubins_airplane_heuristics(starts, goals, MODEL)
    for i in range(0, n, 37):
        assert dubins_airplane_heuristic(starts[i], goals[i], MODEL) == batch[i]
        assert (
            dubins_airplane_heuristic_nb(
                *starts[i], *goals[i], MODEL.speed, MODEL.max_turn_rate, MODEL.max_climb_rate
            )
            == batch[i]
        )
    # one goal broadcast against many starts
    np.testing.assert_array_equal(
        dubins_airplane_heuristics(starts, goals[0], MODEL),
        dubins_airplane_heuristics(starts, np.tile(goals[0], (n, 1)), MODEL),
    )


# ---- heuristic versus what the primitives really fly ----


def random_flights(rng: np.random.Generator, n: int, k_max: int):
    """Random starts and primitive sequences: (start (4,), actions (K,)) pairs."""
    for _ in range(n):
        start = np.array(
            [
                rng.uniform(-5e4, 5e4),
                rng.uniform(-5e4, 5e4),
                rng.uniform(0, 8000),
                rng.uniform(-math.pi, math.pi),
            ]
        )
        yield start, rng.integers(0, MODEL.n_actions, rng.integers(1, k_max + 1))


def test_lower_bound_never_exceeds_the_flown_length():
    rng = np.random.default_rng(11)
    lengths = MODEL.primitive_lengths()
    worst = 0.0
    for start, actions in random_flights(rng, 3000, 6):
        end = MODEL.rollout(start, actions)[-1]
        flown = lengths[actions].sum()
        bound = dubins_airplane_lower_bound(start, end, MODEL)
        worst = max(worst, bound / flown)
        assert bound <= flown * (1 + 1e-9)
    assert worst > 0.999  # and it is tight for some sequences (a straight or hard-turn leg)


def test_algorithm_1_exceeds_the_flown_length_only_by_whole_loops_when_the_climb_is_tight():
    """What the tests found: Algorithm 1 overestimates a gentle-turn climb by a whole loop.

    For any single primitive other than a gentle turn (0.0025 rad/s) that climbs or descends,
    Algorithm 1 is at most the length flown. For a gentle-turn climb the 4 km-radius Dubins path
    is a little shorter than the 40 km-radius arc, the 180 m climb no longer fits and a 251 s
    loop (25 km) is added. Over sequences, it overestimates only when the climb time exceeds
    the planar Dubins time, and then by at most whole loops.
    """
    lengths = MODEL.primitive_lengths()
    turns, climbs = MODEL.controls[:, 0], MODEL.controls[:, 1]
    gentle_climb = (np.abs(turns) > 0) & (np.abs(turns) < MODEL.max_turn_rate) & (climbs != 0)
    rng = np.random.default_rng(5)
    starts = np.column_stack(
        [
            rng.uniform(-5e4, 5e4, (200, 2)),
            rng.uniform(0, 8000, 200),
            rng.uniform(-math.pi, math.pi, 200),
        ]
    )
    for a in range(MODEL.n_actions):
        ends = MODEL.propagate(starts, np.full(len(starts), a))
        h = dubins_airplane_heuristics(starts, ends, MODEL)
        if gentle_climb[a]:
            assert np.all(h > lengths[a] + 0.99 * MODEL.speed * PERIOD)
        else:
            assert np.all(h <= lengths[a] * (1 + 1e-9))

    for start, actions in random_flights(rng, 3000, 6):
        end = MODEL.rollout(start, actions)[-1]
        flown = lengths[actions].sum()
        h = dubins_airplane_heuristic(start, end, MODEL)
        dz = abs(end[2] - start[2])
        t_xy = dubins_car_length(start[[0, 1, 3]], end[[0, 1, 3]], R) / MODEL.speed
        if dz / MODEL.max_climb_rate <= t_xy:
            # no loop: Algorithm 1 is the admissible bound
            assert h == pytest.approx(dubins_airplane_lower_bound(start, end, MODEL), rel=1e-12)
            assert h <= flown * (1 + 1e-9)
        else:
            assert h <= math.hypot(flown + MODEL.speed * PERIOD * (1 + 1e-9), dz)
