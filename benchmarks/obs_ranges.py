"""Observation ranges of `atc_env/Arrivals-v0`: per entry, how often it sits at the clip and its
1/50/99 percentiles, over whole episodes under two policies.

Runs standalone: `python benchmarks/obs_ranges.py [EPISODES]` (100 by default, seeds 0..N-1).
Policies: uniform random actions (the action space seeded with the episode's seed) and the
constant straight-and-level primitive (action 7). An entry counts as clipped when
|value| >= OBS_BOUND - 1e-6. Every observation of an episode is counted, the reset's included.
The env card (atc_env/envs/arrivals.py) tables what each entry is.
"""

from __future__ import annotations

import sys
import time

import gymnasium
import numpy as np

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)
from atc_env.envs.observation import OBS_BOUND

STRAIGHT_LEVEL = 7
CLIP_LIMIT = 0.05  # the fraction of steps at the clip an entry may reach


def observations(policy: str, episodes: int) -> np.ndarray:
    """(N, D) every observation of `episodes` episodes (seeds 0..episodes-1) under `policy`."""
    env = gymnasium.make("atc_env/Arrivals-v0")
    rows = []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        rows.append(obs)
        done = False
        while not done:
            action = env.action_space.sample() if policy == "random" else STRAIGHT_LEVEL
            obs, _, terminated, truncated, _ = env.step(action)
            rows.append(obs)
            done = terminated or truncated
    env.close()
    return np.array(rows)


def table(obs: np.ndarray) -> list[str]:
    clipped = (np.abs(obs) >= OBS_BOUND - 1e-6).mean(axis=0)
    p1, p50, p99 = np.percentile(obs, [1, 50, 99], axis=0)
    lines = [f"{'entry':>5} {'clip':>6} {'p1':>7} {'p50':>7} {'p99':>7}"]
    for j in range(obs.shape[1]):
        flag = "  <-- over the limit" if clipped[j] > CLIP_LIMIT else ""
        lines.append(
            f"{j:>5} {clipped[j]:>6.3f} {p1[j]:>+7.3f} {p50[j]:>+7.3f} {p99[j]:>+7.3f}{flag}"
        )
    return lines


def main() -> int:
    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    worst = 0.0
    for policy in ("random", "straight-and-level"):
        start = time.perf_counter()
        obs = observations(policy, episodes)
        seconds = time.perf_counter() - start
        print(f"\n{policy}: {episodes} episodes, {len(obs)} observations ({seconds:.1f} s)")
        print("\n".join(table(obs)))
        worst = max(worst, float((np.abs(obs) >= OBS_BOUND - 1e-6).mean(axis=0).max()))
    print(f"\nlargest clip fraction of any entry: {worst:.3f} (limit {CLIP_LIMIT})")
    return 0 if worst <= CLIP_LIMIT else 1


if __name__ == "__main__":
    sys.exit(main())
