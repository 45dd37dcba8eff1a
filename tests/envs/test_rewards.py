"""The reward's terminal bound and parts (atc_env/envs/rewards.py), and that landing is optimal
under it."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.costs import Cost
from atc_env.routing import RoutingGrid
from atc_env.dynamics import DubinsAirplane
from atc_env.envs import arrivals
from atc_env.envs.rewards import cost_to_go_bound, max_rate, path_length_bound
from atc_env.grid import Grid
from planners.heuristics.dubins import dubins_airplane_heuristics, dubins_car_lengths

MODEL = DubinsAirplane()


def random_pairs(rng, n: int, spread: float, climb: float):
    starts = np.column_stack(
        [rng.normal(0, spread, (n, 2)), rng.uniform(0, climb, n), rng.uniform(-np.pi, np.pi, n)]
    )
    goals = np.column_stack(
        [rng.normal(0, spread, (n, 2)), rng.uniform(0, climb, n), rng.uniform(-np.pi, np.pi, n)]
    )
    return starts, goals


@pytest.mark.parametrize(
    "spread, climb", [(300.0, 50.0), (4_000.0, 3_000.0), (30_000.0, 12_000.0), (150_000.0, 500.0)]
)
def test_length_bound_covers_a_flyable_path(spread, climb):
    """Above the paper's Algorithm 1 (Dubins car + helices: a path the airplane can fly) and the
    Dubins car itself, on random pairs near and far; and not loose by more than the Dubins slack."""
    rng = np.random.default_rng(int(spread))
    starts, goals = random_pairs(rng, 20_000, spread, climb)
    bound = path_length_bound(starts, goals, MODEL)
    flyable = dubins_airplane_heuristics(
        starts, goals, MODEL
    )  # Algorithm 1, not the admissible variant
    car = dubins_car_lengths(starts[:, [0, 1, 3]], goals[:, [0, 1, 3]], MODEL.min_turn_radius)
    assert np.all(bound >= flyable - 1e-6) and np.all(bound >= car)
    slack = 2.658 * np.pi * MODEL.min_turn_radius + 2 * np.pi * MODEL.min_turn_radius
    assert np.all(bound <= flyable + slack + 1e-6)


def test_cost_bound_scales_by_the_largest_rate(lfpg_arrivals):
    rng = np.random.default_rng(0)
    starts, goals = random_pairs(rng, 100, 50_000.0, 5_000.0)
    keys = np.unique(Grid((250.0, 250.0, 125.0, 0.125)).key(lfpg_arrivals[0].states))
    for top, default in ((3.0, 100.0), (250.0, 100.0)):
        weights = rng.uniform(-1.0, top, keys.size)
        weights[0] = top
        cost = Cost(routing=RoutingGrid.from_weights(keys, weights, default=default))
        assert max_rate(cost) == max(top, default)
        np.testing.assert_allclose(
            cost_to_go_bound(starts, goals, MODEL, cost),
            (1 + max(top, default)) * path_length_bound(starts, goals, MODEL),
        )
    assert max_rate(None) == max_rate(Cost()) == 0.0


def test_parts_sum_to_the_reward_and_the_return_is_minus_flown_plus_left():
    env = arrivals.parallel_env(agents=3, max_cycles=60)
    env.reset(seed=0)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    flown = dict.fromkeys(env.possible_agents, 0.0)
    rng = np.random.default_rng(5)
    last = {}
    while env.agents:
        before = {a: env.agent_state(a) for a in env.agents}
        actions = {a: int(rng.integers(15)) for a in env.agents}
        _, rew, term, trunc, infos = env.step(actions)
        for a, act in actions.items():
            parts = infos[a]["rewards"]
            assert rew[a] == pytest.approx(sum(parts.values()), abs=1e-12)
            # Independent: the model's own samples, chord by chord.
            path = np.vstack([before[a], env.model.sample(before[a], act)[0]])
            chords = np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1)
            if not term[a]:
                assert -parts["length"] == pytest.approx(1e-3 * chords.sum(), rel=1e-9)
            flown[a] += -parts["length"]
            returns[a] += rew[a]
            assert (parts["terminal"] != 0.0) == trunc[a]
            if term[a] or trunc[a]:
                last[a] = (env.agent_state(a), trunc[a])
    assert set(last) == set(env.possible_agents)
    for a, (state, truncated) in last.items():
        left = (
            1e-3 * path_length_bound(state[None], env.goal(a)[None], env.model)[0]
            if truncated
            else 0.0
        )
        assert returns[a] == pytest.approx(-(flown[a] + left), rel=1e-9)


def test_shaping_changes_each_return_by_the_start_potential_only():
    def run(gamma):
        env = arrivals.parallel_env(agents=3, max_cycles=40, shaping_gamma=gamma)
        env.reset(seed=0)
        starts = {a: (env.agent_state(a), env.goal(a)) for a in env.agents}
        rng = np.random.default_rng(9)
        total = dict.fromkeys(env.possible_agents, 0.0)
        shaping = []
        while env.agents:
            before = {a: env.agent_state(a) for a in env.agents}
            _, rew, term, trunc, infos = env.step({a: int(rng.integers(15)) for a in env.agents})
            for a in rew:
                total[a] += rew[a]
                shaping.append(
                    (
                        before[a],
                        env.agent_state(a),
                        env.goal(a),
                        term[a] or trunc[a],
                        infos[a]["rewards"]["shaping"],
                    )
                )
        return env, starts, total, shaping

    env, starts, plain, none = run(None)
    assert all(s[-1] == 0.0 for s in none)
    _, _, shaped, steps = run(1.0)
    for a, (s0, g) in starts.items():
        assert shaped[a] - plain[a] == pytest.approx(
            1e-3 * path_length_bound(s0[None], g[None], env.model)[0], rel=1e-9
        )
    _, _, _, steps = run(0.9)

    def phi(state, goal):
        return -1e-3 * path_length_bound(state[None], goal[None], env.model)[0]

    for before, after, goal, done, value in steps:
        assert value == pytest.approx(
            0.9 * (0.0 if done else phi(after, goal)) - phi(before, goal), rel=1e-9, abs=1e-12
        )


def spiky_hook(calls):
    """An upper-bound-shaped callable that is below the Dubins bound for some states and above
    it for others, recording what it is called with."""

    def hook(states, goals):
        calls.append((states.copy(), goals.copy()))
        d = np.linalg.norm(goals[:, :3] - states[:, :3], axis=1)
        return np.where(states[:, 0] > states[:, 1], 1.2 * d, 1e12)

    return hook


def independent_bound(state, goal, hook):
    dubins = path_length_bound(state[None], goal[None], MODEL)[0]  # Cost(): 1 + max J = 1
    return min(dubins, float(hook(state[None], goal[None])[0]))


def test_the_cost_to_go_hook_sets_the_terminal_charge_to_the_minimum():
    calls = []
    hook = spiky_hook(calls)
    seen = {"hook": 0, "dubins": 0}
    for config_hook in (None, hook):
        env = arrivals.parallel_env(agents=3, max_cycles=25, cost_to_go=config_hook)
        env.reset(seed=0)
        rng = np.random.default_rng(3)
        while env.agents:
            _, _, term, trunc, infos = env.step({a: int(rng.integers(15)) for a in env.agents})
            for a in infos:
                if not trunc[a]:
                    continue
                state, goal = env.agent_state(a), env.goal(a)
                dubins = 1e-3 * path_length_bound(state[None], goal[None], MODEL)[0]
                if config_hook is None:
                    assert infos[a]["rewards"]["terminal"] == pytest.approx(-dubins, rel=1e-12)
                    continue
                want = 1e-3 * independent_bound(state, goal, spiky_hook([]))
                assert infos[a]["rewards"]["terminal"] == pytest.approx(-want, rel=1e-12)
                seen["hook" if want < dubins else "dubins"] += 1
    assert calls and seen["hook"] and seen["dubins"]  # both sides of the minimum were taken


def half_spiky(states, goals):  # not a bound: any estimate may shape
    return 0.5 * spiky_hook([])(states, goals)


@pytest.mark.parametrize("potential", [None, half_spiky])
def test_shaping_uses_the_potential_and_the_terminal_charge_the_bound(potential):
    # Without a potential the shaping potential is the terminal charge (min of hook and Dubins).
    hook = spiky_hook([])
    env = arrivals.parallel_env(
        agents=3, max_cycles=25, shaping_gamma=0.9, cost_to_go=hook, potential=potential
    )

    def phi(state, goal):
        if potential is None:
            return -1e-3 * independent_bound(state, goal, hook)
        return -1e-3 * potential(state[None], goal[None])[0]

    env.reset(seed=0)
    rng = np.random.default_rng(4)
    steps = ends = 0
    while env.agents:
        before = {a: env.agent_state(a) for a in env.agents}
        _, _, term, trunc, infos = env.step({a: int(rng.integers(15)) for a in env.agents})
        for a in infos:
            goal, after, parts = env.goal(a), env.agent_state(a), infos[a]["rewards"]
            phi_after = 0.0 if term[a] or trunc[a] else phi(after, goal)
            assert parts["shaping"] == pytest.approx(
                0.9 * phi_after - phi(before[a], goal), rel=1e-9, abs=1e-9
            )
            if trunc[a]:
                ends += 1
                want = -1e-3 * independent_bound(after, goal, hook)
                assert parts["terminal"] == pytest.approx(want, rel=1e-12)
            steps += 1
    assert steps > 30 and ends


def test_a_bad_cost_to_go_is_named():
    with pytest.raises(TypeError, match="cost_to_go must be a callable"):
        arrivals.ArrivalsConfig(cost_to_go=42)
    env = arrivals.parallel_env(agents=1, max_cycles=1, cost_to_go=lambda s, g: np.zeros(3))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="cost_to_go must return one value per state"):
        env.step({a: 7 for a in env.agents})
    cfg = arrivals.ArrivalsConfig(cost_to_go=np.linalg.norm)
    assert arrivals.ArrivalsConfig.build(cfg.to_dict()) == cfg
