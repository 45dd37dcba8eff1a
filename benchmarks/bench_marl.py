"""Shared-parameter PPO on the multi-agent arrivals env through SuperSuit, against the recordings.

The PettingZoo parallel env (`arrivals_v0.parallel_env(agents=8)`: eight arrivals flown by agents
among the replayed traffic, all there at reset, the env's defaults otherwise) becomes a vector
env of its eight agents (SuperSuit: `black_death_v3`, `pettingzoo_env_to_vec_env_v1`,
`concat_vec_envs_v1` for SB3), and `PPO("MlpPolicy", vec, seed=s)` with SB3's defaults learns one
policy that all eight fly (parameter sharing). Every `--eval-every` steps the deterministic
policy flies the window once (the env is deterministic: no start noise by default), and the
benchmark writes, over the eight agents:

- the goal rate and the mean return per agent (v0's reward: minus the path cost in km, the
  cost still to go charged at an early end);
- the pairs of agents that lose separation (3 NM and 1,000 ft at the env's 30 s ticks,
  `irl.metrics.separation_losses` over the tracks as flown) against the pairs the same eight
  aircraft lost in their recordings (the same function and clock on the recorded tracks): the
  controllers' figure.

The planner agents (one `PlannerAgent` per aircraft, replanning around the traffic under hard
separation minima, as `atc-irl fly`'s do) fly the same window once.

    python benchmarks/bench_marl.py --out runs/bench_marl                             # path length
    python benchmarks/bench_marl.py --model runs/lfpg --out runs/bench_marl_learned    # learned
    python benchmarks/bench_marl.py --seeds 1 --steps 20000 --out /tmp/marl            # quick look

Writes OUT/runs/ppo-SEED.json (one per training seed; a rerun skips the finished ones),
OUT/summary.json, OUT/table.md and the learning curves OUT/marl_curves.png.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write_json, atomic_write_text
from atc_env.plots import pyplot
from bench_rl import (  # benchmarks/bench_rl.py: one of each for both learning benchmarks
    add_model_argument,
    cached_json,
    cost_label,
    iqm,
    iqm_interval,
    learning_curve,
    load,
    run_jobs,
    save_figure,
)

AGENTS = 8
TICK = 30.0  # s, the env's step (ArrivalsConfig.dt's default): where separation is counted
METRICS = ("goal_rate", "mean_return", "pairs_losing_separation")


def make_parallel(cost, agents: int = AGENTS):
    from atc_env.envs import arrivals_v0

    return arrivals_v0.parallel_env(agents=agents, cost=cost)


def vector_env(cost, agents: int = AGENTS):
    """The parallel env as SB3's vector env of its agents (SuperSuit)."""
    import supersuit as ss

    par = ss.black_death_v3(make_parallel(cost, agents))  # finished agents act as no-ops
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    return ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")


def recorded_tracks(env) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each agent's recorded track from the window start: [(states (N, 4), times (N,)), ...]."""
    world = env.world
    out = []
    for f in world.agent_flights:
        flight = world.flights[f]
        keep = flight.t >= world.start
        out.append((flight.states[keep], flight.t[keep]))
    return out


def fly(env, policy) -> dict:
    """One episode of `policy(env, observations, infos) -> {agent: action}` (every live agent)
    in the parallel env: per-agent return and outcome, and the tracks as flown."""
    obs, infos = env.reset(seed=0)
    world = env.world
    tracks = {a: ([world.states[world.index[a]].copy()], [world.time]) for a in env.agents}
    returns = dict.fromkeys(env.possible_agents, 0.0)
    outcomes = dict.fromkeys(env.possible_agents)
    while env.agents:
        actions = policy(env, obs, infos)
        obs, rewards, terms, truncs, infos = env.step(actions)
        for a in actions:
            returns[a] += float(rewards[a])
            states, times = tracks[a]
            states.append(world.states[world.index[a]].copy())
            times.append(world.time)
            if terms[a] or truncs[a]:
                outcomes[a] = infos[a]["outcome"]
    flown = [(np.array(s), np.array(t)) for s, t in tracks.values()]
    return {"returns": returns, "outcomes": outcomes, "tracks": flown}


def pairs_in_loss(tracks: list[tuple[np.ndarray, np.ndarray]]) -> int:
    """Pairs of tracks closer than the separation minima at some 30 s tick (the env's clock)."""
    from irl.metrics import separation_losses

    return separation_losses(tracks, dt=TICK)["pairs_losing_separation"]


def scores(run: dict, recorded_pairs: int) -> dict:
    outcomes = list(run["outcomes"].values())
    return {
        "goal_rate": float(np.mean([o == "goal" for o in outcomes])),
        "mean_return": float(np.mean(list(run["returns"].values()))),
        "outcomes": outcomes,
        "pairs_losing_separation": pairs_in_loss(run["tracks"]),
        "recorded_pairs_losing_separation": recorded_pairs,
    }


class Window:
    """The evaluation window: the parallel env under `cost`, and the pairs its agents' recordings
    lost (computed once; every evaluation flies the same window)."""

    def __init__(self, cost) -> None:
        self.env = make_parallel(cost)
        self.recorded_pairs = pairs_in_loss(recorded_tracks(self.env))

    def evaluate(self, policy) -> dict:
        """`policy` on the window (reset), scored against the recordings of its agents."""
        return scores(fly(self.env, policy), self.recorded_pairs)


def train_run(job: tuple) -> dict:
    """One training run of shared-parameter PPO: the learning curve, saved to `path`."""
    seed, steps, every, model_dir, path = job
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    torch.set_num_threads(1)
    cost = load(model_dir)
    # PPO(seed=s) would call the vector env's seed(), which SuperSuit's lacks; the env itself is
    # deterministic (no start noise), so seeding numpy, random and torch is the seed.
    set_random_seed(seed)
    model = PPO("MlpPolicy", vector_env(cost))

    def shared(env, obs, infos):  # one policy for every agent
        return {a: int(model.predict(obs[a], deterministic=True)[0]) for a in env.agents}

    start = time.perf_counter()
    window = Window(cost)
    curve = learning_curve(model, steps, every, lambda: window.evaluate(shared))
    out = {"seed": seed, "steps": steps, "seconds": time.perf_counter() - start, "curve": curve}
    atomic_write_json(path, out)  # a run file is whole or absent
    return out


def planner_reference(model_dir: str | None, max_expansions: int) -> dict:
    """The planner agents on the same window, each replanning around the others (atc-irl fly's
    agents: hard separation minima, speed control)."""
    from planners.agents.agent import PlannerAgent, act_all

    cost = load(model_dir)
    pilots: dict = {}

    def planned(env, obs, infos):
        if not pilots:  # one agent per aircraft, made at the first step of the episode
            pilots.update(
                {a: PlannerAgent(a, cost=cost, max_expansions=max_expansions) for a in env.agents}
            )
        return act_all(env, list(pilots.values()))

    return Window(cost).evaluate(planned)


def summarise(runs: list[dict], planner: dict) -> dict:
    """Per evaluation step: IQM and interval over seeds of each metric; the planner beside."""
    steps = [p["step"] for p in runs[0]["curve"]]
    curve = []
    for k, step in enumerate(steps):
        row = {"step": step}
        for m in METRICS:
            values = [r["curve"][k][m] for r in runs if len(r["curve"]) > k]
            row[m], row[m + "_ci"] = iqm(values), iqm_interval(values)
        curve.append(row)
    recorded = runs[0]["curve"][0]["recorded_pairs_losing_separation"]
    return {
        "seeds": [r["seed"] for r in runs],
        "curve": curve,
        "planner agents": {m: planner[m] for m in METRICS},
        "recorded_pairs_losing_separation": recorded,
    }


def table(summary: dict) -> str:
    last = summary["curve"][-1]
    cells = []
    for m in METRICS:
        lo, hi = last[m + "_ci"]
        cells.append(f"{last[m]:.2f} ({lo:.2f} to {hi:.2f})")
    ref = summary["planner agents"]
    lines = [
        f"| {AGENTS} agents | goal rate | mean return per agent | pairs losing separation |",
        "|---|---|---|---|",
        f"| shared PPO, {last['step']:,} steps, {len(summary['seeds'])} seeds (IQM, 95% CI) | "
        + " | ".join(cells)
        + " |",
        f"| planner agents | {ref['goal_rate']:.2f} | {ref['mean_return']:.2f} | "
        f"{ref['pairs_losing_separation']} |",
        f"| the recordings | | | {summary['recorded_pairs_losing_separation']} |",
    ]
    return "\n".join(lines) + "\n"


def figure(summary: dict, path: Path, title: str) -> None:
    plt = pyplot()

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    steps = [row["step"] for row in summary["curve"]]
    for ax, m in zip(axes, METRICS):
        mid = [row[m] for row in summary["curve"]]
        lo = [row[m + "_ci"][0] for row in summary["curve"]]
        hi = [row[m + "_ci"][1] for row in summary["curve"]]
        (line,) = ax.plot(steps, mid, label="shared PPO (IQM)")
        ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2)
        ax.axhline(summary["planner agents"][m], ls=":", color="C3", label="planner agents")
        if m == "pairs_losing_separation":
            ax.axhline(
                summary["recorded_pairs_losing_separation"], ls="--", color="C2", label="recordings"
            )
        ax.set_xlabel("training steps (agent steps)")
        ax.set_ylabel(m.replace("_", " "))
    axes[-1].legend(fontsize=8)
    save_figure(fig, path, title)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output folder (resumed if it has runs)")
    add_model_argument(ap)
    ap.add_argument("--seeds", type=int, default=5, help="training seeds 0..N-1")
    ap.add_argument("--steps", type=int, default=100_000, help="agent steps per training run")
    ap.add_argument(
        "--eval-every", type=int, default=10_000, help="agent steps between evaluations"
    )
    ap.add_argument("--workers", type=int, default=1, help="training runs at once (processes)")
    ap.add_argument(
        "--planner-expansions", type=int, default=100_000, help="the planner agents' budget a plan"
    )
    args = ap.parse_args()
    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    jobs = [
        (seed, args.steps, args.eval_every, args.model, out / "runs" / f"ppo-{seed}.json")
        for seed in range(args.seeds)
    ]
    done = run_jobs(train_run, jobs, args.workers)
    planner = cached_json(
        out / "planner.json", lambda: planner_reference(args.model, args.planner_expansions)
    )
    summary = summarise(sorted(done, key=lambda r: r["seed"]), planner)
    atomic_write_json(out / "summary.json", summary)
    text = table(summary)
    atomic_write_text(out / "table.md", text)
    figure(
        summary,
        out / "marl_curves.png",
        f"arrivals_v0.parallel_env({AGENTS} agents), SuperSuit + SB3 PPO defaults, "
        f"{cost_label(args.model)}",
    )
    print(text)
    print(f"wrote {out}/summary.json, table.md, marl_curves.png")


if __name__ == "__main__":
    main()
