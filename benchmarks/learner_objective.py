"""What a learner's own objective says of the reference policies on `atc_env/Arrivals-v1`.

PPO and DQN maximise the discounted return (SB3's default discount 0.99) of the env they train
in: Arrivals-v1 as `gymnasium.make` builds it, shaped, scaled and with the exit charge. This
flies the reference policies of examples/policies.py in that env on the evaluation seeds 0-9 and
prints the mean discounted and undiscounted return of each: whether landing is what that
objective prefers, and by how much, against the dive out through the floor (constant 6) and a
circle (constant 1: the hardest turn, level) that the learners settle on (docs/results.md,
"What was tried to make PPO land").

    python benchmarks/learner_objective.py
    python benchmarks/learner_objective.py --model runs/lfpg   # under a learned cost
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

# benchmarks/bench_rl.py: the same env, cost option and seeds
from bench_rl import EVAL_SEEDS, add_model_argument, load, make_env

GAMMA = 0.99  # SB3's default discount, which Arrivals-v1's shaping also uses


def main() -> None:
    # examples/policies.py (bench_rl puts it on the path)
    from policies import episode, greedy, planner

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_model_argument(ap)
    args = ap.parse_args()
    cost = load(args.model)
    env = make_env(cost)  # the training env: shaped at GAMMA, as a learner meets it
    policies = {
        "planner agent": planner(cost),
        "greedy on the look-ahead": greedy(2),
        "dive (constant 6)": lambda env, obs, info, rng: 6,
        "circle (constant 1)": lambda env, obs, info, rng: 1,
    }
    print(f"{'policy':<26} {'discounted':>11} {'return':>9}  outcomes")
    for name, policy in policies.items():
        runs = [episode(env, policy, seed, discount=GAMMA) for seed in EVAL_SEEDS]
        outcomes = dict(sorted(Counter(r["outcome"] for r in runs).items()))
        print(
            f"{name:<26} {np.mean([r['discounted_return'] for r in runs]):>11.3f} "
            f"{np.mean([r['return'] for r in runs]):>9.3f}  {outcomes}"
        )


if __name__ == "__main__":
    main()
