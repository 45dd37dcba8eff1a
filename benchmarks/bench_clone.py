"""Can SB3's default policy fly `atc_env/Arrivals-v1`? Greedy on the look-ahead, cloned into it.

PPO from scratch does not land in Arrivals-v1 (docs/results.md, "What was tried to make PPO
land"). This separates what the policy can represent from what PPO learns: the network PPO
builds by default (`PPO("MlpPolicy", env)`: two tanh layers of 64) is fitted by cross-entropy
to the look-ahead's greedy choice (the action whose two-primitive gap, observation entry
38 + a, is smallest; masked actions carry the largest gap, so it is an allowed one), then
flown deterministically on the evaluation seeds 0-9, as benchmarks/bench_rl.py scores its
learners; greedy itself flies them beside it. The demonstrations fly seeds 100 on
(other draws of the egos than the evaluation's), greedy with a share `--noise` of uniformly
random actions so that they show recoveries; every state is labelled with the greedy choice.

    python benchmarks/bench_clone.py --out runs/bench_clone                   # path length
    python benchmarks/bench_clone.py --model runs/lfpg --out runs/bench_clone_learned

With `--finetune STEPS` the clone is then PPO's starting point: `PPO("MlpPolicy", env)` with
SB3's defaults, its policy and value networks loaded from the clone (the value net as PPO built
it: the clone fits only the actor), learns STEPS more in the shaped env PPO from scratch trains
in (benchmarks/bench_rl.py), scored every `--eval-every` steps as bench_rl scores its learners.

    python benchmarks/bench_clone.py --finetune 100000 --out runs/bench_clone_ft

Writes OUT/clone.json: the fit (accuracy on the demonstrations), the clone's and greedy's
evaluations, per episode, and the fine-tuning's learning curve. Seeded: the same arguments give
the same numbers on one machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write_json

# benchmarks/bench_rl.py: the same env, cost option and scoring
from bench_rl import add_model_argument, evaluate, learning_curve, load, make_env


def gap_entries(env) -> slice:
    """Where the look-ahead gaps sit in an Arrivals-v1 observation: after v0's entries come one
    gap per action, one finish flag per action and V (planners/agents/lookahead.py)."""
    n = env.action_space.n
    base = env.observation_space.shape[0] - (2 * n + 1)
    return slice(base, base + n)


def greedy_choice(obs: np.ndarray, gaps: slice) -> int:
    """The action with the smallest look-ahead gap (the first of equal ones)."""
    return int(np.argmin(obs[gaps]))


def demonstrations(env, episodes: int, noise: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States of `episodes` greedy arrivals (seeds 100...) with a share `noise` of random
    actions, each labelled with the greedy choice.  -> (N, D) float32, (N,) int64"""
    rng = np.random.default_rng(seed)
    gaps = gap_entries(env)
    states, labels = [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=100 + episode)
        done = False
        while not done:
            label = greedy_choice(obs, gaps)
            states.append(obs)
            labels.append(label)
            action = label if rng.random() >= noise else int(rng.integers(env.action_space.n))
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    return np.asarray(states, dtype=np.float32), np.asarray(labels, dtype=np.int64)


def clone(env, states: np.ndarray, labels: np.ndarray, epochs: int, seed: int):
    """SB3's default PPO policy fitted to (states, labels) by cross-entropy (Adam, 1e-3,
    minibatches of 64): the PPO model and its accuracy on the demonstrations."""
    import torch
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", env, seed=seed)  # the network PPO from scratch starts from
    policy = model.policy
    x, y = torch.as_tensor(states), torch.as_tensor(labels)
    optimiser = torch.optim.Adam(policy.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=generator)
        for start in range(0, len(x), 64):
            batch = order[start : start + 64]
            logits = policy.get_distribution(x[batch]).distribution.logits
            loss = torch.nn.functional.cross_entropy(logits, y[batch])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    with torch.no_grad():
        chosen = policy.get_distribution(x).distribution.logits.argmax(dim=1)
    return model, float((chosen == y).float().mean())


def finetune(cloned, cost, test, steps: int, every: int, seed: int) -> list[dict]:
    """PPO with SB3's defaults from the clone's networks, `steps` steps in the shaped env,
    flown deterministically in `test` every `every` steps: bench_rl's learning curve."""
    from policies import trained
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", make_env(cost), seed=seed)
    model.policy.load_state_dict(cloned.policy.state_dict())

    def score() -> dict:
        row = evaluate(test, trained(model))
        print(  # a line a score: progress through minutes of training
            f"PPO from the clone, {model.num_timesteps:,} of {steps:,} steps: goal rate "
            f"{row['goal_rate']:.2f}, mean return {row['mean_return']:.3f}",
            flush=True,
        )
        return row

    return learning_curve(model, steps, every, score)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output folder")
    add_model_argument(ap)
    ap.add_argument("--episodes", type=int, default=60, help="demonstration arrivals")
    ap.add_argument("--noise", type=float, default=0.2, help="share of random actions in them")
    ap.add_argument("--epochs", type=int, default=300, help="passes over the demonstrations")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--finetune", type=int, default=0, help="PPO steps from the clone (0: none)")
    ap.add_argument("--eval-every", type=int, default=10_000, help="steps between its scores")
    args = ap.parse_args()
    if not 0.0 <= args.noise <= 1.0:
        ap.error(f"--noise is a share of actions, in [0, 1]; got {args.noise}")
    if args.episodes < 1 or args.epochs < 1:
        ap.error(f"--episodes and --epochs must be >= 1; got {args.episodes}, {args.epochs}")
    if args.finetune < 0 or args.eval_every < 1:
        ap.error(
            f"--finetune must be >= 0 and --eval-every >= 1; got {args.finetune}, {args.eval_every}"
        )
    import torch
    from policies import trained  # examples/policies.py (bench_rl puts it on the path)

    torch.manual_seed(args.seed)
    torch.set_num_threads(1)  # a 64-wide network: one thread is quickest, and leaves a core free
    # unshaped: the demonstrations need only observations, and the evaluation is bench_rl's
    cost = load(args.model)
    env = make_env(cost, shaping=False)
    start = time.perf_counter()
    states, labels = demonstrations(env, args.episodes, args.noise, args.seed)
    model, accuracy = clone(env, states, labels, args.epochs, args.seed)
    gaps = gap_entries(env)

    def greedy(env, obs, info, rng):
        return greedy_choice(obs, gaps)

    result = {
        "model": args.model,
        "episodes": args.episodes,
        "noise": args.noise,
        "epochs": args.epochs,
        "seed": args.seed,
        "demonstration_states": int(len(labels)),
        "accuracy_on_demonstrations": accuracy,
        "clone": evaluate(env, trained(model)),
        "greedy": evaluate(env, greedy),
    }
    if args.finetune:
        result["finetune"] = finetune(model, cost, env, args.finetune, args.eval_every, args.seed)
    result["seconds"] = time.perf_counter() - start
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "clone.json", result)
    for name in ("clone", "greedy"):
        r = result[name]
        print(f"{name}: goal rate {r['goal_rate']:.2f}, mean return {r['mean_return']:.3f}")
    print(f"accuracy on {len(labels)} demonstration states {accuracy:.3f}; wrote {out}/clone.json")


if __name__ == "__main__":
    main()
