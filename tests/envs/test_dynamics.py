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
SLOW = DubinsAirplane(slow_speeds=(80.0, 65.0))  # 45 primitives: 15 at each speed


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) states spread over the 60 NM crop."""
    return np.column_stack(
        [
            rng.uniform(-110_000, 110_000, (n, 2)),
            rng.uniform(-100, 12_000, n),
            rng.uniform(-math.pi, math.pi, n),
        ]
    )


def integrate(state: np.ndarray, controls: list[tuple[float, float, float, float]], t_eval=None):
    """Fine numerical integration of x' = v cos phi, y' = v sin phi, z' = u_z, phi' = u_phi.

    controls: (turn_rate, climb_rate, speed, duration) pieces flown in turn; t_eval: times in
    seconds from the start, inside the first piece. Returns (end state with phi wrapped,
    (len(t_eval), 4)).
    """

    def rhs(_t, s, w, c, v):
        return [v * math.cos(s[3]), v * math.sin(s[3]), c, w]

    s = np.asarray(state, dtype=np.float64)
    points = None
    for w, c, v, duration in controls:
        sol = solve_ivp(
            rhs,
            (0.0, duration),
            s,
            args=(w, c, v),
            method="DOP853",
            rtol=1e-12,
            atol=1e-9,
            dense_output=t_eval is not None and points is None,
        )
        if sol.sol is not None:
            points = sol.sol(np.asarray(t_eval)).T
        s = sol.y[:, -1]
    end = s.copy()
    end[3] = wrap_angle(end[3])
    return end, points


def angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(wrap_angle(np.asarray(a) - np.asarray(b)))


@pytest.mark.parametrize("model", [MODEL, SLOW], ids=["one speed", "three speeds"])
def test_primitives_match_numerical_integration_to_centimetres(model):
    rng = np.random.default_rng(0)
    starts = random_states(rng, 8)
    for a in range(model.n_actions):
        w, c, v = model.controls[a]
        ends = model.propagate(starts, np.full(len(starts), a))
        for s, e in zip(starts, ends):
            ref, _ = integrate(s, [(w, c, v, model.dt)])
            assert np.max(np.abs(e[:3] - ref[:3])) < 0.01  # m
            assert angle_error(e[3], ref[3]) < 1e-9


def test_straight_primitive_moves_3000_m_and_a_climb_180_m():
    rng = np.random.default_rng(1)
    starts = random_states(rng, 100)
    straight = MODEL.action_index(0.0, 0.0)
    climb = MODEL.action_index(0.0, 6.0)
    descend_turning = MODEL.action_index(0.025, -6.0)
    moved = MODEL.propagate(starts, straight)
    np.testing.assert_allclose(
        np.linalg.norm(moved[:, :2] - starts[:, :2], axis=1), 3000.0, rtol=1e-12
    )
    np.testing.assert_array_equal(moved[:, 2], starts[:, 2])
    np.testing.assert_allclose(
        MODEL.propagate(starts, climb)[:, 2] - starts[:, 2], 180.0, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        MODEL.propagate(starts, descend_turning)[:, 2] - starts[:, 2], -180.0, rtol=0, atol=1e-9
    )
    # the hard turn turns 0.75 rad, the gentle one 0.075 rad
    np.testing.assert_allclose(
        angle_error(MODEL.propagate(starts, descend_turning)[:, 3], starts[:, 3] + 0.75),
        0,
        atol=1e-12,
    )


@pytest.mark.parametrize("model", [MODEL, SLOW], ids=["one speed", "three speeds"])
def test_primitive_lengths_are_the_flown_3d_lengths(model):
    # the sum of chords between very dense samples converges to the exact arc length
    start = np.array([1000.0, -2000.0, 3000.0, 0.4])
    dense = model.sample(np.tile(start, (model.n_actions, 1)), np.arange(model.n_actions), n=20_000)
    dense = np.concatenate([np.tile(start, (model.n_actions, 1, 1)), dense], axis=1)
    chords = np.linalg.norm(np.diff(dense[..., :3], axis=1), axis=2).sum(axis=1)
    np.testing.assert_allclose(model.primitive_lengths(), chords, rtol=1e-8)
    assert model.primitive_lengths()[model.action_index(0, 0)] == 3000.0
    assert model.primitive_lengths()[model.action_index(0, 6)] == pytest.approx(
        math.hypot(3000, 180), rel=1e-15
    )
    if model.slow_speeds:  # the same climb gradient, 80% of the way
        assert model.primitive_lengths()[model.action_index(0, 6, 80.0)] == pytest.approx(
            math.hypot(2400, 144), rel=1e-15
        )


@pytest.mark.parametrize("model", [MODEL, SLOW], ids=["one speed", "three speeds"])
def test_sample_is_consistent_with_propagate_and_the_ode(model):
    rng = np.random.default_rng(2)
    starts = random_states(rng, 30)
    actions = rng.integers(0, model.n_actions, 30)
    samples = model.sample(starts, actions)  # (30, 10, 4)
    assert samples.shape == (30, model.samples, 4)
    np.testing.assert_array_equal(samples[:, -1], model.propagate(starts, actions))
    times = model.dt * np.arange(1, model.samples + 1) / model.samples
    for k, t in enumerate(times):
        np.testing.assert_allclose(
            samples[:, k], model.propagate(starts, actions, t), rtol=0, atol=1e-9
        )
    # and against the integrator at the sample times, for a few
    for i in range(5):
        _, ref = integrate(starts[i], [(*model.controls[actions[i]], model.dt)], t_eval=list(times))
        assert np.max(np.abs(samples[i, :, :3] - ref[:, :3])) < 0.01
    assert model.sample(starts[0], actions[0], n=3).shape == (1, 3, 4)
    np.testing.assert_array_equal(
        model.sample(starts[0], actions[0], n=3)[0, -1], model.propagate(starts[0], actions[0])
    )


@pytest.mark.parametrize("model", [MODEL, SLOW], ids=["one speed", "three speeds"])
def test_rollout_is_consistent_with_propagate_and_the_ode(model):
    rng = np.random.default_rng(3)
    start = random_states(rng, 1)[0]
    actions = rng.integers(0, model.n_actions, 12)
    states = model.rollout(start, actions)
    assert states.shape == (13, 4)
    np.testing.assert_array_equal(states[0], start)
    for k, a in enumerate(actions):
        np.testing.assert_array_equal(states[k + 1], model.propagate(states[k], a))
    ref, _ = integrate(start, [(*model.controls[a], model.dt) for a in actions])
    assert np.max(np.abs(states[-1, :3] - ref[:3])) < 0.05  # 12 primitives, 36 km
    dense = model.rollout_samples(start, actions)
    assert dense.shape == (12 * model.samples + 1, 4)
    np.testing.assert_array_equal(dense[model.samples :: model.samples], states[1:])
    assert model.rollout(start, []).shape == (1, 4)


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


@pytest.mark.parametrize("model", [MODEL, SLOW], ids=["one speed", "three speeds"])
def test_action_index_round_trip_and_controls_layout(model):
    """Primitive (i T + j) C + k is turn j and climb k at speed i, its rates scaled by the speed
    (the same arc and gradient, flown slower); the first 15 are the constant-speed model's."""
    T, C = len(model.turn_rates), len(model.climb_rates)
    for i, v in enumerate(model.speeds):
        for j, w in enumerate(model.turn_rates):
            for k, c in enumerate(model.climb_rates):
                a = model.action_index(w, c, v)
                assert a == (i * T + j) * C + k
                np.testing.assert_allclose(
                    model.controls[a], [w * v / 100.0, c * v / 100.0, v], rtol=1e-15
                )
    np.testing.assert_array_equal(model.controls[:15], MODEL.controls)
    assert model.n_actions == 15 * len(model.speeds) and model.max_climb_rate == 6.0
    # every primitive turns on a radius of at least 4 km and climbs at most 6 m per 100 m
    radius = model.controls[:, 2] / np.maximum(np.abs(model.controls[:, 0]), 1e-300)
    gradient = np.abs(model.controls[:, 1]) / model.controls[:, 2]
    assert radius.min() == pytest.approx(model.min_turn_radius) and model.min_turn_radius == 4000.0
    assert 1.0 / gradient.max() == pytest.approx(
        model.steepest_climb
    ) and model.steepest_climb == pytest.approx(100.0 / 6.0)


def test_slow_speeds_must_lie_below_the_speed():
    for bad in ((100.0,), (120.0,), (0.0,), (-5.0,), (float("nan"),), (80.0, 80.0)):
        with pytest.raises(ValueError, match="slow_speeds"):
            DubinsAirplane(slow_speeds=bad)
    assert DubinsAirplane(slow_speeds=[80]).slow_speeds == (80.0,)  # a list (JSON) reads as a tuple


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
    assert hash(DubinsAirplane(turn_rates=[-0.01, 0.0, 0.01])) == hash(
        DubinsAirplane(turn_rates=(-0.01, 0.0, 0.01))
    )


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
    assert end[3] - start[3] == pytest.approx(
        small_turn, abs=1e-12
    )  # the continuous state is exact
    assert end[2] - start[2] == pytest.approx(180.0, abs=1e-9)
    # 20 small turns: the continuous bearing has turned exactly 1.5 rad (30 cells)
    path = MODEL.rollout(start, np.full(20, MODEL.action_index(MODEL.turn_rates[3], 0.0)))
    assert path[-1, 3] - start[3] == pytest.approx(20 * small_turn, abs=1e-9)


def test_airspace_contains_and_lattice_cells():
    airspace = Airspace()
    inside = np.array(
        [[0.0, 0.0, 0.0, 0.0], [91_000.0, -91_000.0, 14_000.0, 3.0], [0.0, 130_000.0, -200.0, 0.0]]
    )
    outside = np.array(
        [
            [92_000.0, -92_000.0, 0.0, 0.0],
            [0.0, 0.0, -201.0, 0.0],
            [0.0, 0.0, 15_001.0, 0.0],
            [np.nan, 0.0, 0.0, 0.0],
        ]
    )
    assert airspace.contains(inside).all() and not airspace.contains(outside).any()
    assert airspace.contains(inside[0]) == np.True_
    with pytest.raises(ValueError, match="goal at x=92000.*outside the airspace"):
        airspace.require("goal", outside[0])
    with pytest.raises(ValueError, match="floor"):
        Airspace(floor=100.0, ceiling=50.0)
    assert Airspace.from_json(airspace.to_json()) == airspace
    lattice = Lattice()
    np.testing.assert_array_equal(lattice.cell(np.array([130.0, -1.0, 49.9, 0.051])), [1, -1, 0, 1])
