"""RL from scratch on `atc_env/Arrivals-v1` with SB3's defaults, beside the reference policies.

Each algorithm (PPO and DQN of Stable-Baselines3, MaskablePPO of sb3-contrib; `pip install -e
".[rl]"`) is built as `Algo("MlpPolicy", gymnasium.make("atc_env/Arrivals-v1", config=...),
seed=s)`, nothing else set, and trained with `--seeds` training seeds. Every `--eval-every` steps
the deterministic policy flies evaluation seeds 0-9 (each picks an ego) in the unshaped env
(`shaping=False`: v1's scaled reward, -1 about the planner's arrival under path length;
MaskablePPO with its action masks); the goal rate and the mean return per evaluation are
written. The planner agent
(examples/policies.py, 100,000 expansions), random actions and each of the 15 constant actions
(6: dive, 7: hold) fly the same seeds once.

Aggregates follow rliable (Agarwal et al., "Deep RL at the edge of the statistical precipice",
NeurIPS 2021): the interquartile mean over training seeds of each seed's score, with a 95%
percentile bootstrap interval over seeds (`irl.crossval.bootstrap_interval`: 10,000
resamples, seeded).

    python benchmarks/bench_rl.py --out runs/bench_rl                           # path length
    python benchmarks/bench_rl.py --model runs/lfpg --out runs/bench_rl_learned  # learned cost
    python benchmarks/bench_rl.py --algos ppo --seeds 2 --steps 20000 --out /tmp/rl  # quick look

Writes OUT/runs/ALGO-SEED.json (one per training run; a rerun skips the finished ones, so an
interrupted benchmark resumes), OUT/references.json, OUT/summary.json, OUT/table.md and the
learning curves OUT/rl_curves.png.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write_json, atomic_write_text
from atc_env.plots import pyplot, save_png

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))  # policies.py

ALGOS = ("ppo", "dqn", "maskable_ppo")
EVAL_SEEDS = tuple(range(10))
ENV_ID = "atc_env/Arrivals-v1"


def load(model_dir: str | None):
    """The cost of `model_dir` (irl.load_cost), or None (path length)."""
    if not model_dir:
        return None
    import irl

    return irl.load_cost(model_dir)


def add_model_argument(ap) -> None:
    """`--model DIR`: the learned cost of a model folder (`load`); without it, path length."""
    ap.add_argument("--model", default=None, help="model folder (irl.load_cost); none: length")


def cost_label(model_dir: str | None) -> str:
    """How a figure's title names the cost `load(model_dir)` gives."""
    return f"learned cost ({model_dir})" if model_dir else "path length"


def make_env(cost, **kwargs):
    import gymnasium

    import atc_env  # noqa: F401  (registers the ids)

    return gymnasium.make(ENV_ID, config={"cost": cost}, **kwargs)


def algorithm(name: str):
    if name == "maskable_ppo":
        from sb3_contrib import MaskablePPO

        return MaskablePPO
    from stable_baselines3 import DQN, PPO

    return {"ppo": PPO, "dqn": DQN}[name]


def evaluate(env, policy) -> dict:
    """`policy(env, obs, info, rng) -> action` on the evaluation seeds (examples/policies.py's
    `episode`): goal rate, mean return and each episode."""
    from policies import episode

    episodes = [{"seed": seed, **episode(env, policy, seed)} for seed in EVAL_SEEDS]
    return {
        "goal_rate": float(np.mean([e["outcome"] == "goal" for e in episodes])),
        "mean_return": float(np.mean([e["return"] for e in episodes])),
        "episodes": episodes,
    }


def learning_curve(model, steps: int, every: int, scores) -> list[dict]:
    """`model.learn(steps)` with the policy scored at step 0, then every `every` steps and at
    the end: [{"step": n, **scores()}, ...].

    One `learn` call, so what SB3 schedules over a whole call (DQN's exploration rate) runs as in
    `learn(steps)`; a chunk of `learn` calls squeezed it into each chunk. The scores are taken at
    the start of a rollout (an SB3 callback's `_on_rollout_start`), after the update before it,
    so the policy at step n has taken every update of its n steps: PPO is scored at the end of
    its rollouts (10,240, 20,480, ... with 2,048-step rollouts), DQN every `every` steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    curve = [{"step": 0, **scores()}]

    class Scored(BaseCallback):
        def _on_rollout_start(self) -> None:
            if self.num_timesteps >= curve[-1]["step"] + every:
                curve.append({"step": int(self.num_timesteps), **scores()})

        def _on_step(self) -> bool:
            return True

    model.learn(steps, callback=Scored())
    if curve[-1]["step"] != model.num_timesteps:
        curve.append({"step": int(model.num_timesteps), **scores()})
    return curve


def train_run(job: tuple) -> dict:
    """One training run: the learning curve at every evaluation, saved to `path`."""
    name, seed, steps, every, model_dir, path = job
    import torch
    from policies import trained

    torch.set_num_threads(1)  # one run per core (--workers)
    cost = load(model_dir)
    env, test = make_env(cost), make_env(cost, shaping=False)
    model = algorithm(name)("MlpPolicy", env, seed=seed)
    act = trained(model, masked=name == "maskable_ppo")
    start = time.perf_counter()
    curve = learning_curve(model, steps, every, lambda: evaluate(test, act))
    out = {
        "algo": name,
        "seed": seed,
        "steps": steps,
        "seconds": time.perf_counter() - start,
        "curve": curve,
    }
    atomic_write_json(path, out)  # a run file is whole or absent
    return out


def run_jobs(train_run, jobs: list[tuple], workers: int) -> list[dict]:
    """`train_run(job)` for every job whose run file (the job's last entry) is not written yet,
    `workers` at once in spawned processes, and the runs already written read back: the runs,
    finished ones first. An interrupted benchmark so resumes run by run."""
    from tqdm import tqdm

    done = [json.loads(job[-1].read_text()) for job in jobs if job[-1].exists()]
    todo = [job for job in jobs if not job[-1].exists()]
    with tqdm(total=len(jobs), initial=len(done), desc="training runs") as bar:
        if todo:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(max(1, workers)) as pool:
                for run in pool.imap_unordered(train_run, todo):
                    done.append(run)
                    bar.update()
    return done


def cached_json(path: Path, compute) -> dict:
    """The JSON at `path`, or `compute()` written there (atomically) when there is none."""
    if path.exists():
        return json.loads(path.read_text())
    value = compute()
    atomic_write_json(path, value)
    return value


def save_figure(fig, path: Path, title: str) -> None:
    """A learning benchmark's figure: titled, laid out, written as PNG and closed."""
    fig.suptitle(title)
    fig.tight_layout()
    save_png(fig, path)


def references(model_dir: str | None) -> dict:
    """The reference policies on the evaluation seeds, and each of the 15 constant actions."""
    from policies import planner, uniform

    cost = load(model_dir)
    env = make_env(cost, shaping=False)
    out = {"planner agent": evaluate(env, planner(cost)), "random": evaluate(env, uniform)}
    for a in range(env.action_space.n):
        out[f"constant {a}"] = evaluate(env, lambda env, obs, info, rng, a=a: a)
    return out


def planner_beats_the_rest(refs: dict) -> dict:
    """Seeds where the planner agent returns more than random and than every constant action."""
    planned = [e["return"] for e in refs["planner agent"]["episodes"]]
    others = [k for k in refs if k != "planner agent"]
    best_other = [
        max(refs[k]["episodes"][i]["return"] for k in others) for i in range(len(planned))
    ]
    wins = [p > b for p, b in zip(planned, best_other)]
    return {"seeds_won": int(sum(wins)), "of": len(wins), "best_other_per_seed": best_other}


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle half (rliable's IQM; scipy's trim_mean 0.25)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(x, dtype=float), 0.25))


def iqm_interval(x) -> tuple[float, float]:
    """95% percentile bootstrap interval of the IQM, resampling training seeds (seeded)."""
    from irl.crossval import bootstrap_interval

    return bootstrap_interval(np.asarray(x, dtype=float), iqm, np.random.default_rng(0))


def summarise(runs: list[dict], refs: dict) -> dict:
    """Per algorithm, per evaluation step: IQM and interval of goal rate and mean return."""
    shown = {"planner agent": "planner agent", "random": "random"}
    shown.update({"constant 6": "dive (constant 6)", "constant 7": "hold (constant 7)"})
    out = {
        "algorithms": {},
        "references": {
            label: {m: refs[k][m] for m in ("goal_rate", "mean_return")}
            for k, label in shown.items()
        },
        "planner_beats_random_and_every_constant": planner_beats_the_rest(refs),
    }
    for name in sorted({r["algo"] for r in runs}):
        mine = [r for r in runs if r["algo"] == name]
        steps = [p["step"] for p in mine[0]["curve"]]
        rows = []
        for k, step in enumerate(steps):
            row = {"step": step}
            for metric in ("goal_rate", "mean_return"):
                values = [r["curve"][k][metric] for r in mine if len(r["curve"]) > k]
                row[metric] = iqm(values)
                row[metric + "_ci"] = iqm_interval(values)
            rows.append(row)
        out["algorithms"][name] = {"seeds": [r["seed"] for r in mine], "curve": rows}
    return out


def table(summary: dict) -> str:
    lines = [
        "| policy | goal rate (IQM, 95% CI) | mean return (IQM, 95% CI) |",
        "|---|---|---|",
    ]
    for name, entry in summary["algorithms"].items():
        last = entry["curve"][-1]
        g, r = last["goal_rate_ci"], last["mean_return_ci"]
        lines.append(
            f"| {name}, {last['step']:,} steps, {len(entry['seeds'])} seeds | "
            f"{last['goal_rate']:.2f} ({g[0]:.2f}-{g[1]:.2f}) | "
            f"{last['mean_return']:.3f} ({r[0]:.3f}-{r[1]:.3f}) |"
        )
    for name, ref in summary["references"].items():
        lines.append(f"| {name} | {ref['goal_rate']:.2f} | {ref['mean_return']:.3f} |")
    won = summary["planner_beats_random_and_every_constant"]
    lines.append(
        f"\nThe planner agent returns more than random and every constant action on "
        f"{won['seeds_won']} of {won['of']} seeds.\n"
    )
    return "\n".join(lines) + "\n"


def figure(summary: dict, path: Path, title: str) -> None:
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, metric, label in (
        (axes[0], "goal_rate", "goal rate, seeds 0-9"),
        (axes[1], "mean_return", "mean return (v1, unshaped)"),
    ):
        for name, entry in summary["algorithms"].items():
            steps = [row["step"] for row in entry["curve"]]
            mid = [row[metric] for row in entry["curve"]]
            lo = [row[metric + "_ci"][0] for row in entry["curve"]]
            hi = [row[metric + "_ci"][1] for row in entry["curve"]]
            (line,) = ax.plot(steps, mid, label=f"{name} (IQM)")
            ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2)
        for k, (name, ref) in enumerate(summary["references"].items()):
            ax.axhline(ref[metric], ls=":", color=f"C{k + 4}", label=name)
        ax.set_xlabel("training steps")
        ax.set_ylabel(label)
    axes[1].legend(fontsize=8)
    save_figure(fig, path, title)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output folder (resumed if it has runs)")
    add_model_argument(ap)
    ap.add_argument("--algos", nargs="+", choices=ALGOS, default=list(ALGOS))
    ap.add_argument("--seeds", type=int, default=5, help="training seeds 0..N-1 per algorithm")
    ap.add_argument("--steps", type=int, default=100_000, help="training steps per run")
    ap.add_argument("--eval-every", type=int, default=10_000, help="steps between evaluations")
    ap.add_argument("--workers", type=int, default=1, help="training runs at once (processes)")
    args = ap.parse_args()
    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    jobs = [
        (name, seed, args.steps, args.eval_every, args.model, out / "runs" / f"{name}-{seed}.json")
        for name in args.algos
        for seed in range(args.seeds)
    ]
    done = run_jobs(train_run, jobs, args.workers)
    refs = cached_json(out / "references.json", lambda: references(args.model))
    summary = summarise(done, refs)
    atomic_write_json(out / "summary.json", summary)
    text = table(summary)
    atomic_write_text(out / "table.md", text)
    figure(summary, out / "rl_curves.png", f"{ENV_ID}, SB3 defaults, {cost_label(args.model)}")
    print(text)
    print(f"wrote {out}/summary.json, table.md, rl_curves.png")


if __name__ == "__main__":
    main()
