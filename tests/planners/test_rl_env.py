"""planners/agents/rl_env.py: `atc_env/Arrivals-v1` is v0's task with shaped, scaled rewards, a
planned terminal charge and look-ahead observations, each part checked against its own
computation on real episodes."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import atc_env  # noqa: F401  (registers the ids)
from atc_env.envs.rewards import cost_to_go_bound
from planners.agents.cost_to_go import PlannedCostToGo
from planners.agents.rl_env import TERMINAL_EXPANSIONS, ArrivalsV1, PlannerPotential
from planners.corridor import corridor_cost

OFF = {
    "lookahead": False,
    "shaping": False,
    "scale_rewards": False,
    "planned_terminal": False,
    "exit_charge": 0.0,
}


def _episode(env, seed: int, actions: np.random.Generator, limit: int = 400):
    """(observations, rewards, infos, terminated flags, truncated flags, states) of one episode of
    random actions; states[k] is the ego's state before step k, the last one after the end."""
    obs, info = env.reset(seed=seed)
    core, agent = env.unwrapped.core, env.unwrapped.agent
    out = {"obs": [obs], "rewards": [], "infos": [info], "term": [], "trunc": []}
    out["states"] = [core.agent_state(agent)]
    out["goal"] = core.goal(agent)
    for _ in range(limit):
        obs, reward, term, trunc, info = env.step(int(actions.integers(env.action_space.n)))
        for key, value in zip(
            ("obs", "rewards", "infos", "term", "trunc"), (obs, reward, info, term, trunc)
        ):
            out[key].append(value)
        out["states"].append(core.agent_state(agent))
        if term or trunc:
            break
    return out


def test_the_registered_id_passes_the_gymnasium_checks_and_extends_v0():
    env = gymnasium.make("atc_env/Arrivals-v1")
    v0 = gymnasium.make("atc_env/Arrivals-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "different from the unwrapped version": v1 wraps v0
        check_env(env.unwrapped)
        check_env(ArrivalsV1())
    n = env.action_space.n
    assert env.action_space == v0.action_space
    assert env.observation_space.shape == (v0.observation_space.shape[0] + 2 * n + 1,)
    obs0, _ = v0.reset(seed=3)
    obs1, _ = env.reset(seed=3)
    assert np.array_equal(obs1[: obs0.size], obs0)  # v0's observation, then the look-ahead


@pytest.mark.parametrize("seed", [0, 5])
def test_rewards_are_the_scaled_sum_of_the_unscaled_parts(seed):
    env = ArrivalsV1(gamma=0.9)
    run = _episode(env, seed, np.random.default_rng(seed))
    scale = run["infos"][0]["return_scale"]
    potential = PlannerPotential()
    start_value = potential(run["states"][0], run["goal"])[0]
    assert scale == pytest.approx(1.0 / (1e-3 * start_value), rel=1e-12)
    for k, (reward, info) in enumerate(zip(run["rewards"], run["infos"][1:])):
        parts = info["rewards"]
        assert reward == pytest.approx(scale * sum(parts.values()), rel=1e-9, abs=1e-12)
        ended = k == len(run["rewards"]) - 1
        v_before = potential(run["states"][k], run["goal"])[0]
        v_after = 0.0 if ended else potential(run["states"][k + 1], run["goal"])[0]
        assert parts["shaping"] == pytest.approx(-1e-3 * (0.9 * v_after - v_before), abs=1e-9)


def test_undiscounted_shaping_adds_exactly_one_start_value():
    # gamma 1: the shaping telescopes to Phi(end) - Phi(start) = V(start); scaled, exactly 1
    for seed in (1, 2):
        run = _episode(ArrivalsV1(gamma=1.0), seed, np.random.default_rng(seed))
        scale = run["infos"][0]["return_scale"]
        total = sum(info["rewards"]["shaping"] for info in run["infos"][1:])
        assert scale * total == pytest.approx(1.0, rel=1e-9)


def test_an_early_end_is_a_termination_charged_a_planned_path(lfpg_arrivals):
    cost = corridor_cost(lfpg_arrivals)
    env = ArrivalsV1({"cost": cost, "max_cycles": 4})
    run = _episode(env, 0, np.random.default_rng(0))
    assert len(run["rewards"]) == 4 and run["term"][-1] and not any(run["trunc"])
    info = run["infos"][-1]
    assert info["outcome"] == "cycles"
    end, goal = run["states"][-1][None], run["goal"][None]
    planned = PlannedCostToGo(cost, max_expansions=TERMINAL_EXPANSIONS)(end, goal)
    charge = min(cost_to_go_bound(end, goal, env.unwrapped.core.model, cost)[0], planned[0])
    assert np.isfinite(planned[0])  # inside the airspace a plan is found: the tight bound
    assert info["rewards"]["terminal"] == pytest.approx(-1e-3 * charge, rel=1e-12)


@pytest.mark.parametrize("charge", [1.0, 2.5])
def test_leaving_the_airspace_costs_its_cost_to_go_plus_whole_start_values(charge):
    # A dive leaves through the floor; the exit part is charge x V(start), the rest as without it.
    runs = {}
    for c in (0.0, charge):
        env = ArrivalsV1(exit_charge=c, shaping=False)
        env.reset(seed=2)
        rewards, info, done = [], {}, False
        while not done:
            _, reward, done, _, info = env.step(6)
            rewards.append(reward)
        runs[c] = (rewards, info, env)
    (plain, plain_info, _), (charged, info, env) = runs[0.0], runs[charge]
    assert info["outcome"] == plain_info["outcome"] == "airspace"
    assert "exit" not in plain_info["rewards"]
    core, agent = env.unwrapped.core, env.unwrapped.agent
    env.reset(seed=2)
    start_value = PlannerPotential()(core.agent_state(agent), core.goal(agent))[0]
    assert info["rewards"]["exit"] == pytest.approx(-1e-3 * charge * start_value, rel=1e-12)
    assert charged[:-1] == plain[:-1]
    # scaled: the exit costs `charge` on top, in units of the start's cost to go
    assert charged[-1] - plain[-1] == pytest.approx(-charge, rel=1e-9)


def test_an_arrival_out_of_cycles_is_not_charged_for_an_exit():
    env = ArrivalsV1({"max_cycles": 3}, lookahead=False)
    env.reset(seed=0)
    for _ in range(3):
        _, _, done, _, info = env.step(7)
    assert done and info["outcome"] == "cycles" and info["rewards"]["exit"] == 0.0


@pytest.mark.parametrize(
    "bad, error",
    [
        (-1.0, ValueError),
        (float("nan"), ValueError),
        (float("inf"), ValueError),
        ("1", TypeError),
        (True, TypeError),
    ],
)
def test_a_bad_exit_charge_is_named(bad, error):
    # the env's rule for numbers (atc_env/envs/limits.py): a wrong type is a TypeError
    with pytest.raises(error, match="exit_charge must be a finite number >= 0"):
        ArrivalsV1(exit_charge=bad)


def test_with_every_change_off_the_rewards_are_v0s():
    v0 = gymnasium.make("atc_env/Arrivals-v0")
    for seed in (0, 4):
        a = _episode(ArrivalsV1(**OFF), seed, np.random.default_rng(seed))
        b = _episode(v0, seed, np.random.default_rng(seed))
        assert a["rewards"] == b["rewards"]
        assert all(np.array_equal(x, y) for x, y in zip(a["obs"], b["obs"]))
        assert a["term"][-1] == (b["term"][-1] or b["trunc"][-1])


def test_the_same_seed_gives_the_same_episode():
    a = _episode(ArrivalsV1(), 7, np.random.default_rng(1))
    b = _episode(ArrivalsV1(), 7, np.random.default_rng(1))
    assert a["rewards"] == b["rewards"]
    assert all(np.array_equal(x, y) for x, y in zip(a["obs"], b["obs"]))


def test_a_bad_potential_is_named():
    with pytest.raises(TypeError, match="potential must be a callable"):
        ArrivalsV1(potential=42)
    env = ArrivalsV1(potential=lambda s, g: -np.ones(len(s)), lookahead=False)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="potential must return values >= 0"):
        env.step(7)


def test_sb3_accepts_the_registered_id_and_its_masks():
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gymnasium.make("atc_env/Arrivals-v1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sb3_check_env(env)
    model = MaskablePPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0)
    model.learn(64)
    # Dive until descents are forbidden (near the floor), then ask the masked policy there.
    flown = ArrivalsV1()
    obs, info = flown.reset(seed=0)
    while info["action_mask"].all():
        obs, _, terminated, _, info = flown.step(6)
        assert not terminated, "the dive ended before any primitive was masked"
    masks = flown.action_masks().astype(bool)
    assert np.array_equal(masks, info["action_mask"].astype(bool)) and not masks.all()
    for _ in range(20):
        action, _ = model.predict(obs, deterministic=False, action_masks=masks)
        assert masks[int(action)]  # a masked policy never picks a forbidden primitive
