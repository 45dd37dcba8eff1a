"""planners/agents/lookahead.py: the look-ahead against brute-force rollouts, and the observation
wrapper."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)
from atc_env.airspace import Airspace
from atc_env.dynamics import DubinsAirplane
from atc_env.units import wrap_angle
from planners.agents.lookahead import GAP_CAP, CostToGoObservation, LookAhead
from planners.corridor import corridor_cost

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))


def _inside(states: np.ndarray, goal: np.ndarray, tol: np.ndarray) -> np.ndarray:
    gap = np.abs(states - goal)
    gap[:, 3] = np.abs(wrap_angle(states[:, 3] - goal[3]))
    return np.all(gap <= tol, axis=1)


def brute_force(look: LookAhead, cost, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every sequence rolled out on its own with Cost.path_cost (atc_env/costs.py), the env's rule
    for a primitive that reaches the goal (charged whole, nothing after), V at the end."""
    model, n = look.model, look.model.n_actions
    best, best_finishes = np.full(n, np.inf), np.zeros(n, dtype=bool)
    for seq in itertools.product(range(n), repeat=look.depth):
        total, state_now, finished = 0.0, state, False
        for a in seq:
            dense = model.rollout_samples(state_now, np.array([a]))  # (k + 1, 4)
            total += cost.path_cost(dense)
            state_now = dense[-1]
            if _inside(dense[1:], look.goal, look.tolerance).any():
                finished = True
                break
            if not look.airspace.contains(state_now):
                total = np.inf
                break
        q = total if finished else total + look.value(state_now)[0]
        if q < best[seq[0]]:
            best[seq[0]], best_finishes[seq[0]] = q, finished
    return best, best_finishes


@pytest.mark.parametrize("depth", [1, 2])
def test_lookahead_equals_brute_force_rollouts_under_a_routing_cost(depth, lfpg_arrivals):
    cost = corridor_cost(lfpg_arrivals)
    rng = np.random.default_rng(depth)
    finishing = 0
    for flight in rng.choice(lfpg_arrivals, 3, replace=False):
        states = flight.states
        goal = states[-1]
        look = LookAhead(states[0], goal, cost, depth=depth)
        # recorded states far out and on final, where some sequences reach the goal region
        for state in (states[0], states[len(states) // 2], states[-4], states[-2]):
            q, finishes = look.actions(state)
            q_ref, fin_ref = brute_force(look, cost, state)
            np.testing.assert_allclose(q, q_ref, rtol=1e-9)
            np.testing.assert_array_equal(finishes, fin_ref)
            finishing += int(finishes.sum())
    assert finishing > 0  # the goal rule was exercised


def test_lookahead_leaves_the_airspace_at_infinite_cost():
    space = Airspace(radius=20_000.0)
    look = LookAhead(
        np.array([19_000.0, 0.0, 3000.0, 0.0]),
        np.array([0.0, 0.0, 0.0, np.pi]),
        None,
        depth=1,
        airspace=space,
    )
    q, _ = look.actions(np.array([19_000.0, 0.0, 3000.0, 0.0]))  # heading east, out of the cylinder
    assert np.isinf(q).all()  # every primitive ends beyond 20 km (3 km of flight, 4 km turn radius)


def test_lookahead_rejects_a_depth_it_cannot_afford():
    for bad in (0, 4, 1.5):
        with pytest.raises(ValueError, match="depth must be 1, 2 or 3"):
            LookAhead(np.zeros(4), np.ones(4), None, depth=bad)


def test_observation_wrapper_appends_the_features_and_passes_gymnasium_checks():
    from gymnasium.utils.env_checker import check_env

    env = CostToGoObservation(gymnasium.make("atc_env/Arrivals-v0", config={"max_cycles": 30}))
    check_env(env.unwrapped, skip_render_check=True)
    base = env.env.observation_space.shape[0]
    assert env.observation_space.shape == (base + 31,)
    obs, info = env.reset(seed=4)
    for _ in range(30):
        assert env.observation_space.contains(obs)
        core, agent = env.unwrapped.core, env.unwrapped.agent
        q, finishes = env.lookahead().actions(core.agent_state(agent))
        allowed = info["action_mask"].astype(bool)
        gaps = obs[base : base + 15]
        # the cheapest allowed action by the look-ahead has gap 0; the order of the rest is kept
        assert gaps[np.argmin(np.where(allowed, q, np.inf))] == 0.0
        order = np.argsort(q[allowed], kind="stable")
        assert np.all(np.diff(gaps[allowed][order]) >= -1e-6) or gaps.max() == GAP_CAP
        np.testing.assert_array_equal(
            obs[base + 15 : base + 30], (finishes & allowed).astype(np.float32)
        )
        obs, _, term, trunc, info = env.step(int(np.argmin(np.where(allowed, q, np.inf))))
        if term or trunc:
            break


def test_greedy_on_two_primitives_reaches_every_goal_that_one_primitive_may_circle():
    """The docstring's claims under path length: on two primitives the greedy policy reaches the
    goal on all ten evaluation seeds; on one it circles on some (seed 1) and not others (4)."""
    import policies

    env = gymnasium.make("atc_env/Arrivals-v0", config={"max_cycles": 240})
    one = [policies.episode(env, policies.greedy(depth=1), s)["outcome"] for s in (1, 4)]
    two = [policies.episode(env, policies.greedy(depth=2), s)["outcome"] for s in range(10)]
    assert one == ["cycles", "goal"] and two == ["goal"] * 10


def test_value_prices_the_turn_that_lines_up_with_the_goal():
    """V is at least the Dubins airplane's path to the goal pose (planners/heuristics/dubins.py,
    paper Algorithm 1), which the admissible bounds give up near the goal: just past the goal
    and heading away, the aircraft must turn round, and V says so."""
    from planners.heuristics.dubins import dubins_airplane_heuristic

    goal = np.array([0.0, 0.0, 300.0, np.pi])  # landing westward
    look = LookAhead(np.array([60_000.0, 5_000.0, 3_000.0, np.pi]), goal, None)
    rng = np.random.default_rng(0)
    states = np.column_stack(
        [
            rng.uniform(-30_000, 30_000, 300),
            rng.uniform(-30_000, 30_000, 300),
            rng.uniform(0, 4_000, 300),
            rng.uniform(-np.pi, np.pi, 300),
        ]
    )
    to_pose = np.array([dubins_airplane_heuristic(s, goal, look.model) for s in states])
    values = look.value(states)
    assert np.all(values >= to_pose - 1e-6)
    assert np.any(values <= to_pose + 1e-6)  # and it is that path where it is the largest
    behind = np.array([[-2_000.0, 0.0, 300.0, np.pi]])  # 2 km past the goal, flying on
    turn_round = dubins_airplane_heuristic(behind[0], goal, look.model)
    assert turn_round > 2 * np.pi * look.model.min_turn_radius / 2  # at least a half circle
    assert look.value(behind)[0] == pytest.approx(turn_round, rel=1e-12)


def test_features_use_the_env_model():
    model = DubinsAirplane(dt=20.0)
    start = np.array([0.0, 0.0, 3000.0, 0.0])
    look = LookAhead(start, np.array([50_000.0, 0.0, 0.0, 0.0]), None, model=model)
    assert look.model.dt == 20.0 and look.unit == pytest.approx(100.0 * 20.0)
    # the sequences are flown with that model (20 s primitives), as the brute force flies them
    q, finishes = look.actions(start)
    q_ref, fin_ref = brute_force(look, look.cost, start)
    np.testing.assert_allclose(q, q_ref, rtol=1e-9)
    np.testing.assert_array_equal(finishes, fin_ref)


def test_features_stay_finite_where_every_sequence_leaves_the_airspace():
    env = CostToGoObservation(gymnasium.make("atc_env/Arrivals-v0", config={"max_cycles": 30}))
    env.reset(seed=0)
    core, agent = env.unwrapped.core, env.unwrapped.agent
    core.world.states[core.world.index[agent]] = [
        129_500.0,
        0.0,
        3000.0,
        0.0,
    ]  # heading out at the edge (130 km)
    features = env.features()
    assert np.isfinite(features).all() and (features[:15] == GAP_CAP).all()
