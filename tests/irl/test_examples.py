"""examples/: the reference policies on Arrivals-v0 and a few thousand steps of the PPO example."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
sys.path.insert(0, str(EXAMPLES))

import policies  # noqa: E402


@pytest.fixture(scope="module")
def corridor(lfpg_arrivals):
    from planners.corridor import corridor_cost

    return corridor_cost(lfpg_arrivals)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["path length", "corridor"])
def test_the_planner_agent_returns_more_than_exits_and_random_on_seeds_0_to_9(kind, corridor):
    """Issue 10's criterion: under the reward of atc_env/envs/rewards.py completing the arrival
    pays."""
    results = policies.compare(None if kind == "path length" else corridor, seeds=range(10))
    for s in range(10):
        plan = results["planner"][s]
        assert plan["outcome"] == "goal"
        for other in ("dive", "hold", "random"):
            assert results[other][s]["outcome"] != "goal"
            assert plan["return"] > results[other][s]["return"], (kind, s, other)
    assert (
        policies.DIVE == 6 and policies.HOLD == 7
    )  # the action table: turn index * 3 + climb index


def test_charged_end_reports_truncations_as_terminal_and_shapes_by_a_potential():
    import train_ppo

    plain = train_ppo.make_env(None, 40)
    shaped = train_ppo.make_env(None, 40, factor=0.5, shaping_gamma=1.0)
    for env in (plain, shaped):
        env.reset(seed=3)
    phi0 = shaped._potential()
    totals = {"plain": 0.0, "shaped": 0.0}
    done = False
    while not done:
        _, r_plain, term_p, trunc_p, info = plain.step(7)
        _, r_shaped, term_s, trunc_s, _ = shaped.step(7)
        totals["plain"] += r_plain
        totals["shaped"] += r_shaped
        assert not trunc_p and not trunc_s and term_p == term_s
        done = term_p
    assert info["outcome"] in (
        "airspace",
        "cycles",
    )  # a truncation in the env, terminal for the learner
    # Undiscounted shaping telescopes to -Phi(start): the returns differ by that and the scale only.
    assert totals["shaped"] == pytest.approx(0.5 * totals["plain"] - phi0, rel=1e-9)
    np.testing.assert_array_equal(shaped.action_masks(), info["action_mask"])


def test_ppo_example_runs_a_few_thousand_steps(tmp_path):
    import train_ppo
    from sb3_contrib.common.maskable.utils import get_action_masks

    result = train_ppo.train(
        None,
        steps=3000,
        eval_every=1500,
        seeds=range(2),
        references=False,
        max_cycles=60,
        demos=2,
        validation_seeds=range(100, 102),
    )
    model = result["model"]
    # The policy it ends with is the first evaluation with the highest validation return, and the
    # model holds that policy's parameters (flying the validation seeds again gives its return).
    curve = result["curve"]
    best = max(range(len(curve)), key=lambda i: (curve[i]["validation_return"], -i))
    assert result["kept"] is curve[best]
    again = train_ppo.evaluate(
        train_ppo.observed_env(None, 60),
        train_ppo.trained(model, train_ppo.MASKED),
        range(100, 102),
    )
    assert again["mean_return"] == result["kept"]["validation_return"]
    with pytest.raises(ValueError, match="keep must be"):
        train_ppo.train(None, steps=10, keep="worst")
    # Behaviour cloning fitted the planner's actions better than the untrained, near-uniform policy.
    assert result["cloned"]["pairs"] > 10 and result["cloned"]["nll"] < np.log(15) - 0.3
    assert result["algorithm"] == "MaskablePPO" and result["steps"] >= 3000
    assert [r["steps"] for r in result["curve"]][0] == 0 and len(result["curve"]) >= 3
    assert all(
        np.isfinite(r["mean_return"]) and 0.0 <= r["goal_rate"] <= 1.0 for r in result["curve"]
    )
    # The masks reach the learner through action_masks(), and masked actions are never chosen.
    env = model.get_env()
    obs = env.reset()
    for _ in range(50):
        masks = get_action_masks(env)
        assert masks.shape == (env.num_envs, 15)
        actions, _ = model.predict(obs, action_masks=masks)
        assert all(masks[i, a] for i, a in enumerate(actions))
        obs, _, _, _ = env.step(actions)
    result["references"] = {"random": {"goal_rate": 0.0, "mean_return": -300.0}}
    train_ppo.plot(result, tmp_path / "ppo.png", "test")
    assert (tmp_path / "ppo.png").stat().st_size > 10_000


def test_ppo_example_with_lookahead_features_and_dagger_labels_the_states_it_flies():
    import train_ppo

    from atc_env.envs.observation import observation_size

    result = train_ppo.train(
        None,
        steps=1024,
        eval_every=1024,
        seeds=range(1),
        references=False,
        max_cycles=60,
        demos=2,
        lookahead=2,
        dagger_rounds=1,
        dagger_episodes=2,
        dagger_horizon=10,
    )
    model = result["model"]
    assert model.observation_space.shape == (
        observation_size(4) + 31,
    )  # planners/agents/lookahead.py's 31
    (round0,) = result["cloned"]["dagger"]
    assert 2 <= round0["labels"] <= 20 and 2 <= round0["plans"] <= round0["labels"]
    # cloning on demonstrations plus labels still fits them better than a uniform policy
    assert round0["nll"] < np.log(15) - 0.3


@pytest.mark.parametrize("keep", ["last", "best"])
def test_critic_warmup_leaves_the_actor_as_it_was_and_trains_the_critic(keep):
    import torch
    import train_ppo

    result = train_ppo.train(
        None,
        steps=2048,
        eval_every=4096,
        seeds=range(1),
        references=False,
        max_cycles=60,
        critic_warmup=10_000,
        keep=keep,
        validation_seeds=range(100, 102),
    )
    trained = result["model"].policy
    # the same seed builds the same initial network (what train() started from)
    fresh = train_ppo.Algorithm("MlpPolicy", result["model"].get_env(), seed=0, device="cpu").policy
    actor = ("mlp_extractor.policy_net", "action_net")
    changed = {
        name: not torch.equal(p, dict(fresh.named_parameters())[name])
        for name, p in trained.named_parameters()
    }
    assert not any(v for name, v in changed.items() if name.startswith(actor))
    if keep == "last":  # the parameters after the steps
        assert any(
            v
            for name, v in changed.items()
            if name.startswith(("mlp_extractor.value_net", "value_net"))
        )
    else:
        # The frozen actor flies every evaluation alike, so the first of the equal validation
        # returns is kept: the model is back at step 0's parameters, the critic's included.
        assert result["kept"]["steps"] == 0 and result["kept"] is result["curve"][0]
        assert not any(changed.values())


def test_demonstrations_fly_every_candidate_ego_in_turn():
    import collections

    import train_ppo

    env = train_ppo.make_env(None, max_cycles=5, midway=0.5, seed=3)
    n = env.unwrapped.candidates.size
    assert n >= 2
    drawn = collections.Counter()
    for e in range(2 * n):
        env.reset(seed=e, options=train_ppo.nth_ego(env, e))
        drawn[env.unwrapped.agent] += 1  # midway starts keep the ego
    assert len(drawn) == n and set(drawn.values()) == {2}
    env.close()
