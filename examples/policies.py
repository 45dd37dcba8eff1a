"""Reference policies on `atc_env/Arrivals-v0`, and their returns on seeds 0-9.

The planner agent (planners/agents/agent.py: ARA* to the goal under the env's cost), the two exit
policies of issue 10 (dive: straight descent, action 6, every step; hold: straight and level,
action 7), uniform random actions, and greedy on planners/agents/lookahead.py's two-primitive
look-ahead (what the look-ahead features alone give, without learning). Under the reward of
atc_env/envs/rewards.py the planner agent should return more than every other one on every seed.

    python examples/policies.py                      # path length only
    python examples/policies.py --model runs/lfpg    # under a learned cost
    python examples/policies.py --corridor           # under planners.corridor.corridor_cost
"""

from __future__ import annotations

import argparse

import gymnasium
import numpy as np

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)
from atc_env.dynamics import DubinsAirplane

DIVE = DubinsAirplane().action_index(0.0, -6.0)  # 6
HOLD = DubinsAirplane().action_index(0.0, 0.0)  # 7


def episode(env, policy, seed: int, discount: float | None = None) -> dict:
    """One episode of `policy(env, obs, info, rng) -> action`: return, steps, outcome; with
    `discount`, also the return discounted by it per step (what a learner of that discount
    maximises)."""
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    total, discounted, steps, done = 0.0, 0.0, 0, False
    while not done:
        obs, reward, term, trunc, info = env.step(policy(env, obs, info, rng))
        total += reward
        if discount is not None:
            discounted += discount**steps * reward
        steps += 1
        done = term or trunc
    out = {
        "return": total,
        "steps": steps,
        "outcome": info["outcome"],
        "callsign": info["callsign"],
    }
    if discount is not None:
        out["discounted_return"] = discounted
    return out


def trained(model, masked: bool = False):
    """A trained SB3 model as a policy for `episode`: its deterministic action; with `masked`
    (sb3-contrib's MaskablePPO), given the env's action mask."""

    def act(env, obs, info, rng) -> int:
        masks = {"action_masks": info["action_mask"].astype(bool)} if masked else {}
        return int(model.predict(obs, deterministic=True, **masks)[0])

    return act


def dive(env, obs, info, rng) -> int:
    return DIVE


def hold(env, obs, info, rng) -> int:
    return HOLD


def uniform(env, obs, info, rng) -> int:
    return int(rng.integers(env.action_space.n))


def greedy(depth: int = 2):
    """Greedy on planners/agents/lookahead.py's look-ahead under the env's cost: the allowed first
    primitive of the cheapest `depth`-primitive sequence (cost flown plus the planner's
    cost-to-go estimate at its end). No learning: what the look-ahead features give a policy
    that reads them directly."""
    from planners.agents.lookahead import LookAhead

    state = {"look": None}

    def act(env, obs, info, rng) -> int:
        state["look"] = LookAhead.for_episode(env, depth, state["look"])
        q, _ = state["look"].actions(env.unwrapped.core.agent_state(env.unwrapped.agent))
        q[~info["action_mask"].astype(bool)] = np.inf
        return int(np.argmin(q))

    return act


def planner(cost=None, max_expansions: int = 100_000):
    """The planner agent as a policy: it plans once per episode (and again if its plan runs out)."""
    from planners import PlannerAgent

    state = {}

    def act(env, obs, info, rng) -> int:
        core = env.unwrapped.core
        key = (id(core), core.start, env.unwrapped.agent)
        if state.get("key") != key:  # a new episode
            state["key"] = key
            # Around the replayed traffic only when the reward charges separation (a learned J_o).
            avoid = cost is not None and cost.separation is not None
            state["pilot"] = PlannerAgent(
                env.unwrapped.agent,
                cost,
                time_limit=None,
                max_expansions=max_expansions,
                avoid_traffic=avoid,
            )
        return state["pilot"].act(core)

    return act


def compare(
    cost=None, seeds=range(10), max_cycles: int = 240, max_expansions: int = 100_000
) -> dict[str, list[dict]]:
    """Every reference policy on every seed: {policy name: [episode dicts]}."""
    env = gymnasium.make("atc_env/Arrivals-v0", config={"cost": cost, "max_cycles": max_cycles})
    policies = {
        "planner": planner(cost, max_expansions),
        "dive": dive,
        "hold": hold,
        "random": uniform,
        "greedy": greedy(),
    }
    out = {name: [episode(env, p, s) for s in seeds] for name, p in policies.items()}
    env.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", help="a trained model directory (irl.load_cost)")
    parser.add_argument(
        "--corridor",
        action="store_true",
        help="planners.corridor.corridor_cost of the recorded arrivals",
    )
    parser.add_argument("--max-expansions", type=int, default=100_000)
    args = parser.parse_args()
    cost = None
    if args.model:
        import irl

        cost = irl.load_cost(args.model)
    elif args.corridor:
        from atc_env.data.load import load_arrivals
        from planners.corridor import corridor_cost

        cost = corridor_cost(load_arrivals("LFPG"))
    results = compare(cost, max_expansions=args.max_expansions)
    print(f"{'seed':>4} {'callsign':<9}" + "".join(f"{name:>22}" for name in results))
    for s in range(len(results["planner"])):
        row = "".join(f"{r[s]['return']:>12.1f} {r[s]['outcome'][:8]:>9}" for r in results.values())
        print(f"{s:>4} {results['planner'][s]['callsign']:<9}{row}")
    best = all(
        results["planner"][s]["return"]
        > max(results[p][s]["return"] for p in ("dive", "hold", "random", "greedy"))
        for s in range(len(results["planner"]))
    )
    print("planner return above dive, hold, random and greedy on every seed:", best)


if __name__ == "__main__":
    main()
