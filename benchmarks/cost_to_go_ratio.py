"""How tight the arrivals env's terminal bounds are: the Dubins bound (atc_env/envs/rewards.py)
and `planners.agents.cost_to_go.PlannedCostToGo`, each over a reference cost to go.

States come from real episodes of `atc_env/Arrivals-v0` (seeds 0, 1, ...; every `--every`-th
step, inside the airspace), flown by random actions and straight and level alternately. The
reference is the cost of `planners.plan` from the state at a large expansion budget; states
where it finds no plan are left out (and counted). Printed: percentiles of bound / reference,
and the fraction of states where the planned bound is below the reference (ARA* is anytime, so
a smaller budget can beat a larger one only by search noise).

    python benchmarks/cost_to_go_ratio.py [--cost length|learned] [--states 200] [--ref 300000]
        [--model runs/lfpg]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import gymnasium
import numpy as np

from atc_env import load_arrivals  # importing atc_env registers atc_env/Arrivals-v0
from atc_env.envs.rewards import cost_to_go_bound
from planners import PlannedCostToGo, plan
from planners.corridor import corridor_cost

MODEL_DIR = "runs/lfpg"  # what `make demo` trains; --model for another


def episode_states(n: int, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 4) states and their (n, 4) goals along episodes, random and straight-and-level."""
    env = gymnasium.make("atc_env/Arrivals-v0")
    states, goals, seed = [], [], 0
    while len(states) < n:
        env.reset(seed=seed)
        core, rng = env.unwrapped.core, np.random.default_rng(seed)
        airspace, step, done = core.config.airspace, 0, False
        while not done and len(states) < n:
            agent = env.unwrapped.agent
            s, g = core.agent_state(agent), core.goal(agent)
            if step % every == 0 and airspace.contains(s):
                states.append(s)
                goals.append(g)
            action = int(rng.integers(15)) if seed % 2 == 0 else 7
            _, _, term, trunc, _ = env.step(action)
            done, step = term or trunc, step + 1
        seed += 1
    env.close()
    return np.array(states), np.array(goals)


def learned_cost(model_dir: str = MODEL_DIR):
    if os.path.isdir(model_dir):
        import irl

        return irl.load_cost(model_dir), f"trained model {model_dir}"
    return corridor_cost(load_arrivals("LFPG")), "planners.corridor.corridor_cost (LFPG)"


def pct(x: np.ndarray) -> str:
    if x.size == 0:
        return "(none)"
    q = np.percentile(x, [0, 10, 50, 90, 100])
    return "  ".join(f"{v:8.3f}" for v in q)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cost", choices=("length", "learned"), default="length")
    ap.add_argument("--states", type=int, default=200)
    ap.add_argument("--model", default=MODEL_DIR, help="model folder for --cost learned")
    ap.add_argument("--every", type=int, default=12, help="sample every k-th step")
    ap.add_argument("--budget", type=int, default=20_000, help="PlannedCostToGo expansions")
    ap.add_argument("--ref", type=int, default=300_000, help="reference plan expansions")
    args = ap.parse_args()
    t_all = time.perf_counter()
    states, goals = episode_states(args.states, args.every)
    cost, name = (None, "path length") if args.cost == "length" else learned_cost(args.model)
    model = gymnasium.make("atc_env/Arrivals-v0").unwrapped.core.model
    dubins = cost_to_go_bound(states, goals, model, cost)
    ctg = PlannedCostToGo(cost, model=model, max_expansions=args.budget)
    t0 = time.perf_counter()
    planned = ctg(states, goals)
    t_planned = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = np.array(
        [
            plan(s, g, ctg.cost, time_limit=None, max_expansions=args.ref).cost
            for s, g in zip(states, goals)
        ]
    )
    t_ref = time.perf_counter() - t0
    ok = np.isfinite(ref)
    found = ok & np.isfinite(planned)
    print(f"cost: {name}; {len(states)} states from episodes; planned budget {args.budget:,}, ")
    print(f"reference budget {args.ref:,}; reference found for {ok.sum()} / {len(states)} states")
    print(f"planned bound found (finite) for {found.sum()} / {ok.sum()} of those")
    print(f"{'ratio':34s}{'min':>8s}  {'p10':>8s}  {'p50':>8s}  {'p90':>8s}  {'max':>8s}")
    print(f"{'Dubins bound / reference':34s}{pct(dubins[ok] / ref[ok])}")
    print(f"{'planned / reference (finite)':34s}{pct(planned[found] / ref[found])}")
    env_bound = np.minimum(dubins, planned)
    print(f"{'min(planned, Dubins) / reference':34s}{pct(env_bound[ok] / ref[ok])}")
    below = planned[found] < ref[found] * (1 - 1e-9)
    gap = (ref[found] - planned[found])[below] / ref[found][below]
    print(
        f"planned < reference: {below.mean() if below.size else math.nan:.3f} of states "
        f"({below.sum()}), by at most {gap.max() if gap.size else 0.0:.2%}"
    )
    dub_below = dubins[ok] < ref[ok] * (1 - 1e-9)
    print(f"Dubins < reference: {dub_below.sum()} states")
    print(
        f"seconds: planned {t_planned:.0f} ({ctg.plans} plans), reference {t_ref:.0f}, "
        f"all {time.perf_counter() - t_all:.0f}"
    )


if __name__ == "__main__":
    main()
