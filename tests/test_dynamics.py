"""The Dubins airplane primitives against a numerical integration of the ODE, and the lattice."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from atc_env.airspace import Airspace
from atc_env.dynamics import DubinsAirplane, Lattice, arc_step, arc_step_nb
from atc_env.grid import wrap_angle

MODEL = DubinsAirplane()


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) states spread over the 60 NM crop."""
    return np.column_stack([
        rng.uniform(-110_000, 110_000, (n, 2)), rng.uniform(-100, 12_000, n), rng.uniform(-math.pi, math.pi, n)
    ])


def integrate(state: np.ndarray, controls: list[tuple[float, float, float]], speed: float, t_eval=None):
    """Fine numerical integration of x' = v cos phi, y' = v sin phi, z' = u_z, phi' = u_phi.

    controls: (turn_rate, climb_rate, duration) pieces flown in turn; t_eval: times in seconds
    from the start, inside the first piece. Returns (end state with phi wrapped, (len(t_eval), 4)).
    """
    def rhs(_t, s, w, c):
        return [speed * math.cos(s[3]), speed * math.sin(s[3]), c, w]

    s = np.asarray(state, dtype=np.float64)
    points = None
    for w, c, duration in controls:
        sol = solve_ivp(rhs, (0.0, duration), s, args=(w, c), method="DOP853", rtol=1e-12, atol=1e-9,
                        dense_output=t_eval is not None and points is None)
        if sol.sol is not None:
            points = sol.sol(np.asarray(t_eval)).T
        s = sol.y[:, -1]
    end = s.copy()
    end[3] = wrap_angle(end[3])
    return end, points


def angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(wrap_angle(np.asarray(a) - np.asarray(b)))


def test_primitives_match_numerical_integration_to_centimetres():
    rng = np.random.default_rng(0)
    starts = random_states(rng, 8)
    for a in range(MODEL.n_actions):
        w, c = MODEL.controls[a]
        ends = MODEL.propagate(starts, np.full(len(starts), a))
        for s, e in zip(starts, ends):
            ref, _ = integrate(s, [(w, c, MODEL.dt)], MODEL.speed)
            assert np.max(np.abs(e[:3] - ref[:3])) < 0.01  # m
            assert angle_error(e[3], ref[3]) < 1e-9


def test_straight_primitive_moves_3000_m_and_a_climb_180_m():
    rng = np.random.default_rng(1)
    starts = random_states(rng, 100)
    straight = MODEL.action_index(0.0, 0.0)
    climb = MODEL.action_index(0.0, 6.0)
    descend_turning = MODEL.action_index(0.025, -6.0)
    moved = MODEL.propagate(starts, straight)
    np.testing.assert_allclose(np.linalg.norm(moved[:, :2] - starts[:, :2], axis=1), 3000.0, rtol=1e-12)
    np.testing.assert_array_equal(moved[:, 2], starts[:, 2])
    np.testing.assert_allclose(MODEL.propagate(starts, climb)[:, 2] - starts[:, 2], 180.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(MODEL.propagate(starts, descend_turning)[:, 2] - starts[:, 2], -180.0, rtol=0, atol=1e-9)
    # the hard turn turns 0.75 rad, the gentle one 0.075 rad
    np.testing.assert_allclose(angle_error(MODEL.propagate(starts, descend_turning)[:, 3], starts[:, 3] + 0.75), 0, atol=1e-12)


def test_primitive_lengths_are_the_flown_3d_lengths():
    # the sum of chords between very dense samples converges to the exact arc length
    start = np.array([1000.0, -2000.0, 3000.0, 0.4])
    dense = MODEL.sample(np.tile(start, (MODEL.n_actions, 1)), np.arange(MODEL.n_actions), n=20_000)
    dense = np.concatenate([np.tile(start, (MODEL.n_actions, 1, 1)), dense], axis=1)
    chords = np.linalg.norm(np.diff(dense[..., :3], axis=1), axis=2).sum(axis=1)
    np.testing.assert_allclose(MODEL.primitive_lengths(), chords, rtol=1e-8)
    assert MODEL.primitive_lengths()[MODEL.action_index(0, 0)] == 3000.0
    assert MODEL.primitive_lengths()[MODEL.action_index(0, 6)] == pytest.approx(math.hypot(3000, 180), rel=1e-15)


def test_sample_is_consistent_with_propagate_and_the_ode():
    rng = np.random.default_rng(2)
    starts = random_states(rng, 30)
    actions = rng.integers(0, MODEL.n_actions, 30)
    samples = MODEL.sample(starts, actions)  # (30, 10, 4)
    assert samples.shape == (30, MODEL.samples, 4)
    np.testing.assert_array_equal(samples[:, -1], MODEL.propagate(starts, actions))
    times = MODEL.dt * np.arange(1, MODEL.samples + 1) / MODEL.samples
    for k, t in enumerate(times):
        np.testing.assert_allclose(samples[:, k], MODEL.propagate(starts, actions, t), rtol=0, atol=1e-9)
    # and against the integrator at the sample times, for a few
    for i in range(5):
        w, c = MODEL.controls[actions[i]]
        _, ref = integrate(starts[i], [(w, c, MODEL.dt)], MODEL.speed, t_eval=list(times))
        assert np.max(np.abs(samples[i, :, :3] - ref[:, :3])) < 0.01
    assert MODEL.sample(starts[0], actions[0], n=3).shape == (1, 3, 4)
    np.testing.assert_array_equal(MODEL.sample(starts[0], actions[0], n=3)[0, -1], MODEL.propagate(starts[0], actions[0]))


def test_rollout_is_consistent_with_propagate_and_the_ode():
    rng = np.random.default_rng(3)
    start = random_states(rng, 1)[0]
    actions = rng.integers(0, MODEL.n_actions, 12)
    states = MODEL.rollout(start, actions)
    assert states.shape == (13, 4)
    np.testing.assert_array_equal(states[0], start)
    for k, a in enumerate(actions):
        np.testing.assert_array_equal(states[k + 1], MODEL.propagate(states[k], a))
    ref, _ = integrate(start, [(*MODEL.controls[a], MODEL.dt) for a in actions], MODEL.speed)
    assert np.max(np.abs(states[-1, :3] - ref[:3])) < 0.05  # 12 primitives, 36 km
    dense = MODEL.rollout_samples(start, actions)
    assert dense.shape == (12 * MODEL.samples + 1, 4)
    np.testing.assert_array_equal(dense[MODEL.samples :: MODEL.samples], states[1:])
    assert MODEL.rollout(start, []).shape == (1, 4)


def test_numba_step_matches_the_vectorised_step():
    rng = np.random.default_rng(4)
    states = random_states(rng, 2000)
    states[:, 3] = rng.uniform(-4 * math.pi, 4 * math.pi, 2000)  # unwrapped inputs too
    turn = rng.choice(np.array(MODEL.turn_rates + (1e-9, -1e-7)), 2000)
    climb = rng.choice(np.array(MODEL.climb_rates), 2000)
    t = rng.uniform(0, 60, 2000)
    vec = arc_step(states, turn, climb, MODEL.speed, t)
    for i in range(0, 2000, 7):
        nb = np.array(arc_step_nb(*states[i], turn[i], climb[i], MODEL.speed, t[i]))
        np.testing.assert_allclose(nb[:3], vec[i, :3], rtol=0, atol=1e-8)
        assert angle_error(nb[3], vec[i, 3]) < 1e-12 and -math.pi <= nb[3] < math.pi


def test_propagate_broadcasts_and_keeps_bearing_wrapped():
    rng = np.random.default_rng(5)
    one = random_states(rng, 1)[0]
    ends = MODEL.propagate(one, np.arange(MODEL.n_actions))
    assert ends.shape == (MODEL.n_actions, 4)
    np.testing.assert_array_equal(ends[3], MODEL.propagate(one, 3))
    many = MODEL.rollout(one, np.full(40, MODEL.action_index(0.025, 0.0)))
    assert np.all((many[:, 3] >= -math.pi) & (many[:, 3] < math.pi))
    # 40 hard turns of 0.75 rad: the continuous bearing keeps the exact total turn
    assert angle_error(many[-1, 3], one[3] + 40 * 0.75) < 1e-12


def test_action_index_round_trip_and_controls_layout():
    for a, (w, c) in enumerate(MODEL.controls):
        assert MODEL.action_index(w, c) == a
        assert a == MODEL.turn_rates.index(w) * len(MODEL.climb_rates) + MODEL.climb_rates.index(c)
    assert MODEL.n_actions == 15 and MODEL.min_turn_radius == 4000.0 and MODEL.max_climb_rate == 6.0


def test_bad_parameters_and_inputs_raise():
    with pytest.raises(ValueError, match="speed"):
        DubinsAirplane(speed=float("nan"))
    with pytest.raises(ValueError, match="dt"):
        DubinsAirplane(dt=0.0)
    with pytest.raises(ValueError, match="samples"):
        DubinsAirplane(samples=0)
    with pytest.raises(ValueError, match="finite"):
        DubinsAirplane(climb_rates=(0.0, float("inf")))
    with pytest.raises(ValueError, match="action outside"):
        MODEL.propagate(np.zeros(4), 15)
    with pytest.raises(ValueError, match="integer"):
        MODEL.propagate(np.zeros(4), 1.5)
    with pytest.raises(ValueError, match="states must be"):
        MODEL.propagate(np.zeros(3), 0)
    with pytest.raises(ValueError, match="no primitive"):
        MODEL.action_index(0.01, 0.0)
    assert hash(DubinsAirplane(turn_rates=[-0.01, 0.0, 0.01])) == hash(DubinsAirplane(turn_rates=(-0.01, 0.0, 0.01)))


# ---- what the lattice does to a primitive ----


def test_remaining_discretisation_error_of_a_primitive_against_its_lattice_cell():
    """End states stay continuous; their lattice cell centre is within half a cell per axis.

    That half cell (62.5 m, 62.5 m, 25 m, 0.025 rad) is the error a pure lattice would make at
    every step, and it would compound: the small turn is 1.5 bearing cells and a climb 3.6
    altitude cells, so rounding to centres would fly 0.05 or 0.10 rad instead of 0.075 and
    150 or 200 m instead of 180. The planner only uses the cell to detect duplicates.
    """
    lattice = Lattice()
    rho = lattice.rho
    rng = np.random.default_rng(6)
    starts = random_states(rng, 3000)
    actions = rng.integers(0, MODEL.n_actions, 3000)
    ends = MODEL.propagate(starts, actions)
    centres = lattice.center(lattice.cell(ends))
    err = np.abs(ends - centres)
    err[:, 3] = angle_error(ends[:, 3], centres[:, 3])
    assert np.all(err <= rho / 2 + 1e-9)
    assert np.all(err.max(axis=0) > 0.45 * rho)  # and the bound is reached: it is the real error

    small_turn = MODEL.turn_rates[3] * MODEL.dt
    assert small_turn / rho[3] == pytest.approx(1.5)
    assert 180.0 / rho[2] == pytest.approx(3.6)
    # from a cell centre, a pure lattice rounds the small turn to 1 or 2 cells: 0.025 rad wrong
    start_cell = np.array([0, 0, 10, 4])
    start = lattice.center(start_cell)
    end = MODEL.propagate(start, MODEL.action_index(MODEL.turn_rates[3], 6.0))
    rounded = lattice.center(lattice.cell(end))
    assert abs(abs(rounded[3] - start[3]) - small_turn) == pytest.approx(0.025, abs=1e-9)
    assert end[3] - start[3] == pytest.approx(small_turn, abs=1e-12)  # the continuous state is exact
    assert end[2] - start[2] == pytest.approx(180.0, abs=1e-9)
    # 20 small turns: the continuous bearing has turned exactly 1.5 rad (30 cells)
    path = MODEL.rollout(start, np.full(20, MODEL.action_index(MODEL.turn_rates[3], 0.0)))
    assert path[-1, 3] - start[3] == pytest.approx(20 * small_turn, abs=1e-9)


def test_airspace_contains_and_lattice_cells():
    airspace = Airspace()
    inside = np.array([[0.0, 0.0, 0.0, 0.0], [91_000.0, -91_000.0, 14_000.0, 3.0], [0.0, 130_000.0, -200.0, 0.0]])
    outside = np.array([[92_000.0, -92_000.0, 0.0, 0.0], [0.0, 0.0, -201.0, 0.0], [0.0, 0.0, 15_001.0, 0.0],
                        [np.nan, 0.0, 0.0, 0.0]])
    assert airspace.contains(inside).all() and not airspace.contains(outside).any()
    assert airspace.contains(inside[0]) == np.True_
    with pytest.raises(ValueError, match="goal at x=92000.*outside the airspace"):
        airspace.require("goal", outside[0])
    with pytest.raises(ValueError, match="floor"):
        Airspace(floor=100.0, ceiling=50.0)
    assert Airspace.from_json(airspace.to_json()) == airspace
    lattice = Lattice()
    np.testing.assert_array_equal(lattice.cell(np.array([130.0, -1.0, 49.9, 0.051])), [1, -1, 0, 1])
