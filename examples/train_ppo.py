r"""PPO on `atc_env/Arrivals-v0` with the learned cost as the reward, against reference policies.

Stable-Baselines3's PPO (sb3-contrib's MaskablePPO with the env's `action_masks()` when
sb3-contrib is installed; both come with `pip install -e ".[rl]"`) learns to fly one recorded
arrival at a time among the replayed traffic. Every `--eval-every` steps the policy flies the
evaluation seeds (each seed picks an ego, so the same arrivals every time) and the goal-reach
rate and mean return are logged; the random policy, the exit policies and the planner agent
(examples/policies.py) fly the same seeds once. Writes OUT/ppo_curve.csv, OUT/ppo_summary.json
and the figure OUT/ppo_arrivals.png.

    python examples/train_ppo.py --model runs/lfpg --steps 200000 --gamma 0.999 --demos 40 \
        --dagger-rounds 4 --out runs/ppo
    python examples/train_ppo.py --corridor --steps 3000 --out /tmp/ppo   # no trained model needed

The policy sees the env's observation plus planners/agents/lookahead.py's look-ahead features (what
each primitive leads to under the cost, `--lookahead 0` to leave them out). It starts from
behaviour cloning of the planner agent (`--demos` episodes), then DAgger rounds (`dagger`:
the planner labels the states the clone flies to), then PPO with the cloned actor frozen for
the first `--critic-warmup` steps.

The reward is atc_env/envs/rewards.py's: minus the path cost, and on truncation the bound on the
cost still to go. That charge stands for the rest of the arrival, so the learner must not
bootstrap a value after it: `ChargedEnd` reports such truncations to SB3 as terminations.
The reward is divided by (1 + the cost's largest rate) so returns stay near the path-length
scale (km); the figure shows them in the env's units (reward_scale 1e-3: km-equivalents).
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # examples/policies.py beside this file

from policies import dive, episode, hold, planner, trained, uniform  # noqa: E402

import atc_env  # noqa: E402,F401  (registers atc_env/Arrivals-v0)
from atc_env.envs.rewards import max_rate  # noqa: E402
from atc_env.plots import pyplot, save_png  # noqa: E402
from planners.agents.lookahead import CostToGoObservation  # noqa: E402

try:  # MaskablePPO where sb3-contrib is present
    from sb3_contrib import MaskablePPO as Algorithm

    MASKED = True
except ImportError:  # pragma: no cover - the rl extra installs both
    from stable_baselines3 import PPO as Algorithm

    MASKED = False


class ChargedEnd(gymnasium.Wrapper):
    """What the learner sees: truncations carry the cost-to-go charge already, so they are
    reported as terminal; rewards are scaled by `factor`; with `gamma`, potential-based shaping
    gamma Phi(s') - Phi(s) (Ng et al. 1999, Phi = 0 at the end) with Phi = minus the paper's
    Dubins-airplane distance to the goal (planners/heuristics/dubins.py, Algorithm 1), which also
    counts the heading and height still to change. Shaping of this form leaves the optimal
    policies as they are; evaluation uses the plain env. With `midway` > 0, that fraction of
    episodes starts the ego at its recorded state at a random time of its recording (the env's
    `start` reset option), so the final approach is met early in training (a start-state
    curriculum)."""

    def __init__(
        self,
        env,
        factor: float = 1.0,
        gamma: float | None = None,
        midway: float = 0.0,
        seed: int = 0,
    ) -> None:
        super().__init__(env)
        self.factor, self.gamma, self.midway = factor, gamma, midway
        self.rng = np.random.default_rng(seed)
        self._phi = 0.0

    def _potential(self) -> float:
        from planners.heuristics.dubins import dubins_airplane_heuristics

        core, agent = self.env.unwrapped.core, self.env.unwrapped.agent
        start, goal = core.agent_state(agent)[None], core.goal(agent)[None]
        return -1e-3 * float(dubins_airplane_heuristics(start, goal, core.model)[0])  # km

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.midway and self.rng.random() < self.midway:
            agent = self.env.unwrapped.agent  # aircraft_<flight index>
            flight = self.env.unwrapped.core.flight(agent)
            start = flight.t0 + self.rng.random() * max(flight.t1 - flight.t0 - 120.0, 0.0)
            obs, info = self.env.reset(
                options={"ego": int(agent.rsplit("_", 1)[1]), "start": start}
            )
        self._phi = self._potential() if self.gamma is not None else 0.0
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        reward *= self.factor
        if self.gamma is not None:
            phi = 0.0 if terminated or truncated else self._potential()
            reward += self.gamma * phi - self._phi
            self._phi = phi
        return obs, reward, terminated or truncated, False, info

    def action_masks(self) -> np.ndarray:
        return self.env.unwrapped.action_masks()


def observed_env(cost, max_cycles: int, lookahead: int = 0):
    """`Arrivals-v0`, with planners/agents/lookahead.py's features appended when `lookahead` > 0."""
    env = gymnasium.make("atc_env/Arrivals-v0", config={"cost": cost, "max_cycles": max_cycles})
    return CostToGoObservation(env, depth=lookahead) if lookahead else env


def make_env(
    cost,
    max_cycles: int,
    factor: float = 1.0,
    shaping_gamma: float | None = None,
    midway: float = 0.0,
    seed: int = 0,
    lookahead: int = 0,
):
    return ChargedEnd(
        observed_env(cost, max_cycles, lookahead), factor, shaping_gamma, midway, seed
    )


def nth_ego(env, n: int) -> dict:
    """Reset options for the n-th of the env's candidate egos, cycling through all of them.

    Why: a seed draws its ego at random among the window's arrivals (20 at the default
    window), so 40 random demonstrations leave a few of them unseen, and a clone that never saw
    an arrival flies it worst (EZY32GF under path length: 4x the planner's return)."""
    candidates = env.unwrapped.candidates
    return {"ego": int(candidates[n % candidates.size])}


def demonstrations(
    cost,
    episodes: int,
    max_cycles: int,
    seed: int,
    midway: float,
    expansions: int,
    lookahead: int = 0,
):
    """(obs (N, D), actions (N,)) of the planner agent flying `episodes` episodes (seeds from
    `seed` on, the egos in turn: `nth_ego`; `midway` of them started midway), for behaviour
    cloning."""
    env = make_env(cost, max_cycles, midway=midway, seed=seed, lookahead=lookahead)
    pilot, rng = planner(cost, expansions), np.random.default_rng(seed)
    observations, actions = [], []
    for e in range(episodes):
        obs, info = env.reset(seed=seed + e, options=nth_ego(env, e))
        done = False
        while not done:
            action = pilot(env, obs, info, rng)
            observations.append(obs)
            actions.append(action)
            obs, _, done, _, info = env.step(action)
    env.close()
    return np.array(observations), np.array(actions)


def clone(
    model,
    observations: np.ndarray,
    actions: np.ndarray,
    epochs: int = 150,
    batch: int = 256,
    lr: float = 1e-3,
) -> float:
    """Behaviour cloning: fit the policy's action distribution to the demonstrations (maximum
    likelihood) before PPO, so that exploration starts from flights that reach the goal.
    Returns the last epoch's mean negative log-likelihood."""
    import torch

    policy = model.policy
    obs_t = torch.as_tensor(observations, dtype=torch.float32)
    act_t = torch.as_tensor(actions, dtype=torch.int64)
    optimiser = torch.optim.Adam(policy.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(0)
    for _ in range(epochs):
        losses = []
        for chunk in torch.randperm(len(obs_t), generator=generator).split(batch):
            _, log_prob, _ = policy.evaluate_actions(obs_t[chunk], act_t[chunk])
            loss = -log_prob.mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(loss.item())
    return float(np.mean(losses))


def dagger(
    model,
    cost,
    observations: np.ndarray,
    actions: np.ndarray,
    rounds: int,
    episodes: int,
    horizon: int,
    expansions: int,
    beta: float,
    seed: int,
    max_cycles: int,
    lookahead: int,
) -> list[dict]:
    """DAgger (Ross, Gordon and Bagnell 2011): fly the cloned policy, label every state it
    visits with the planner agent's action from there, clone again on everything so far.

    Why: a clone of the planner drifts off the planned path and has never seen how to recover
    (on the learned cost it misses the goal region and circles in the 100-weight cells beyond
    it). The expert plans from the learner's state and keeps its plan while the learner follows
    it, replanning only after a step where the learner chose differently. With probability
    `beta` the expert's action is flown instead (the usual mixture, fewer replans). Episodes
    from seed 2000 + seed on (neither the demonstrations' nor the evaluation's), the egos in
    turn (`nth_ego`), at most `horizon` steps. Returns one dict per round: labels, plans (the
    expert's plans from scratch: at an episode's start and after each deviation), nll."""
    from planners import PlannerAgent

    env = observed_env(cost, max_cycles, lookahead)
    rng = np.random.default_rng(seed)
    clone_policy = trained(model, MASKED)
    avoid = cost is not None and cost.separation is not None
    log = []
    for r in range(rounds):
        new_obs, new_act, plans = [], [], 0
        for e in range(episodes):
            obs, info = env.reset(
                seed=2000 + seed + r * episodes + e, options=nth_ego(env, r * episodes + e)
            )
            core = env.unwrapped.core
            expert = PlannerAgent(
                env.unwrapped.agent,
                cost,
                time_limit=None,
                max_expansions=expansions,
                avoid_traffic=avoid,
            )
            for _ in range(horizon):
                plans += expert.plan is None
                label = expert.act(core)
                action = label if rng.random() < beta else clone_policy(env, obs, info, rng)
                new_obs.append(obs)
                new_act.append(label)
                if action != label:
                    expert.plan = None  # off its plan: the next label is planned from there
                obs, _, term, trunc, info = env.step(action)
                if term or trunc:
                    break
        observations = np.concatenate([observations, np.array(new_obs)])
        actions = np.concatenate([actions, np.array(new_act)])
        nll = clone(model, observations, actions)
        log.append({"round": r, "labels": len(new_act), "plans": plans, "nll": nll})
        print(f"DAgger round {r}: {len(new_act)} labels, {plans} plans, nll {nll:.3f}", flush=True)
    env.close()
    return log


def annealed(rate: float):
    """A learning rate falling linearly from `rate` to 0 over the run (SB3 calls it with the
    fraction of the run left): the last updates move the policy least, so the policy the run
    ends with is not one large step away from the one evaluated before it."""
    return lambda remaining: rate * remaining


def evaluate(env, policy, seeds) -> dict:
    runs = [episode(env, policy, s) for s in seeds]
    return {
        "goal_rate": float(np.mean([r["outcome"] == "goal" for r in runs])),
        "mean_return": float(np.mean([r["return"] for r in runs])),
        "returns": [r["return"] for r in runs],
    }


def train(
    cost=None,
    steps: int = 100_000,
    seed: int = 0,
    eval_every: int = 10_000,
    seeds=range(10),
    max_cycles: int = 240,
    references: bool = True,
    planner_expansions: int = 100_000,
    verbose: int = 0,
    shaping: bool = True,
    gamma: float = 0.995,
    n_envs: int = 4,
    midway: float = 0.5,
    demos: int = 0,
    learning_rate: float = 3e-4,
    lookahead: int = 0,
    dagger_rounds: int = 0,
    dagger_episodes: int = 10,
    dagger_horizon: int = 120,
    dagger_expansions: int = 30_000,
    dagger_beta: float = 0.3,
    critic_warmup: int = 0,
    anneal: bool = False,
    keep: str = "best",
    validation_seeds=range(100, 110),
) -> dict:
    """Train, evaluating every `eval_every` steps; returns the curve and the reference figures.

    With `shaping` the training env adds potential-based shaping at the learner's discount
    (`ChargedEnd`); evaluation never shapes. Every evaluation also flies `validation_seeds`
    (neither the reported seeds nor the demonstrations'); `keep="best"` ends with the policy of
    the evaluation whose validation return was highest (the first of equals), `"last"` with the
    last one. `result["kept"]` is that policy's row of the curve."""
    if keep not in ("best", "last"):
        raise ValueError(f"keep must be 'best' or 'last', got {keep!r}")
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)  # a small MLP: more threads only contend for the cores
    factor = 1.0 / (1.0 + max_rate(cost))
    shaping_gamma = gamma if shaping else None
    train_env = DummyVecEnv(
        [
            lambda i=i: make_env(
                cost, max_cycles, factor, shaping_gamma, midway, seed + i, lookahead
            )
            for i in range(n_envs)
        ]
    )
    eval_env = observed_env(cost, max_cycles, lookahead)
    model = Algorithm(
        "MlpPolicy",
        train_env,
        seed=seed,
        n_steps=512,
        batch_size=256,
        gamma=gamma,
        gae_lambda=0.95,
        ent_coef=0.01,
        learning_rate=annealed(learning_rate) if anneal else learning_rate,
        verbose=verbose,
        device="cpu",
    )
    cloned = None
    if demos:
        # Demonstrations from seeds 1000 on: other episodes than the evaluation seeds.
        obs, acts = demonstrations(
            cost, demos, max_cycles, 1000 + seed, midway, planner_expansions, lookahead
        )
        cloned = {"episodes": demos, "pairs": int(len(acts)), "nll": clone(model, obs, acts)}
        print(
            f"behaviour cloning on {len(acts)} planner steps ({demos} episodes): "
            f"nll {cloned['nll']:.3f}",
            flush=True,
        )
        if dagger_rounds:
            cloned["dagger"] = dagger(
                model,
                cost,
                obs,
                acts,
                dagger_rounds,
                dagger_episodes,
                dagger_horizon,
                dagger_expansions,
                dagger_beta,
                seed,
                max_cycles,
                lookahead,
            )
    curve = []
    kept: dict = {}  # the row and policy parameters `keep` ends with

    def log(step: int) -> None:
        validation = evaluate(eval_env, trained(model, MASKED), validation_seeds)
        row = {
            "steps": step,
            **evaluate(eval_env, trained(model, MASKED), seeds),
            "validation_goal_rate": validation["goal_rate"],
            "validation_return": validation["mean_return"],
        }
        curve.append(row)
        if (
            keep == "last"
            or not kept
            or row["validation_return"] > kept["row"]["validation_return"]
        ):
            kept.update(row=row, parameters=copy.deepcopy(model.policy.state_dict()))
        print(
            f"{step:>8} steps: goal rate {row['goal_rate']:.2f}, "
            f"mean return {row['mean_return']:.1f} "
            f"(validation {row['validation_goal_rate']:.2f}, {row['validation_return']:.1f})",
            flush=True,
        )

    # Critic warm-up: PPO's advantages come from the value net, untrained after cloning; updating
    # the cloned actor with them first undoes the cloning. So the actor is frozen for the first
    # `critic_warmup` steps while the critic learns the cloned policy's returns.
    actor = [
        *model.policy.mlp_extractor.policy_net.parameters(),
        *model.policy.action_net.parameters(),
    ]
    for p in actor:
        p.requires_grad_(critic_warmup <= 0)

    class Evaluate(BaseCallback):
        def _on_rollout_end(self) -> None:
            if self.num_timesteps >= critic_warmup:
                for p in actor:
                    p.requires_grad_(True)

        def _on_step(self) -> bool:
            if self.num_timesteps // eval_every > curve[-1]["steps"] // eval_every:
                log(self.num_timesteps)
            return True

    started = time.perf_counter()
    log(0)
    model.learn(total_timesteps=steps, callback=Evaluate())
    if curve[-1]["steps"] != model.num_timesteps:
        log(model.num_timesteps)
    model.policy.load_state_dict(kept["parameters"])
    print(
        f"kept the policy of step {kept['row']['steps']} ({keep} on validation): goal rate "
        f"{kept['row']['goal_rate']:.2f}, mean return {kept['row']['mean_return']:.1f}",
        flush=True,
    )
    result = {
        "algorithm": Algorithm.__name__,
        "steps": model.num_timesteps,
        "seed": seed,
        "seeds": list(seeds),
        "shaping": shaping,
        "midway": midway,
        "gamma": gamma,
        "cloned": cloned,
        "anneal": anneal,
        "learning_rate": learning_rate,
        "critic_warmup": critic_warmup,
        "lookahead": lookahead,
        "train_seconds": time.perf_counter() - started,
        "curve": curve,
        "references": {},
        "keep": keep,
        "validation_seeds": list(validation_seeds),
        "kept": kept["row"],
    }
    if references:
        for name, p in (
            ("random", uniform),
            ("dive", dive),
            ("hold", hold),
            ("planner", planner(cost, planner_expansions)),
        ):
            result["references"][name] = evaluate(eval_env, p, seeds)
            print(
                f"{name:>8}: goal rate {result['references'][name]['goal_rate']:.2f}, "
                f"mean return {result['references'][name]['mean_return']:.1f}",
                flush=True,
            )
    train_env.close()
    eval_env.close()
    result["model"] = model
    return result


def plot(result: dict, png: Path, title: str) -> None:
    plt = pyplot()

    steps = [r["steps"] for r in result["curve"]]
    fig, (rate, ret) = plt.subplots(1, 2, figsize=(11, 4))
    rate.plot(steps, [r["goal_rate"] for r in result["curve"]], "o-", label=result["algorithm"])
    ret.plot(steps, [r["mean_return"] for r in result["curve"]], "o-", label=result["algorithm"])
    kept = result["kept"]
    rate.plot(
        [kept["steps"]],
        [kept["goal_rate"]],
        "k*",
        ms=12,
        label=f"kept ({result['keep']} on validation)",
    )
    ret.plot(
        [kept["steps"]],
        [kept["mean_return"]],
        "k*",
        ms=12,
        label=f"kept ({result['keep']} on validation)",
    )
    styles = {
        "planner": ("tab:green", "-"),
        "random": ("0.4", "--"),
        "dive": ("tab:red", ":"),
        "hold": ("tab:purple", ":"),
    }
    for name, ref in result["references"].items():
        colour, ls = styles[name]
        label = "planner agent" if name == "planner" else name
        rate.axhline(ref["goal_rate"], color=colour, ls=ls, label=label)
        ret.axhline(ref["mean_return"], color=colour, ls=ls, label=label)
    rate.set(
        xlabel="training steps",
        ylabel=f"goal-reach rate ({len(result['seeds'])} seeds)",
        ylim=(-0.05, 1.05),
    )
    shown = np.abs(
        [r["mean_return"] for r in result["curve"]]
        + [r["mean_return"] for r in result["references"].values()]
    )
    wide = shown.max() > 20 * max(shown.min(), 1e-9)  # symlog only where the returns span decades
    ret.set(
        xlabel="training steps",
        ylabel="mean return (km-equivalent)",
        yscale="symlog" if wide else "linear",
    )
    for ax in (rate, ret):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_png(fig, png)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--model", help="trained model directory (irl.load_cost); the reward's cost"
    )
    parser.add_argument(
        "--corridor", action="store_true", help="use planners.corridor.corridor_cost instead"
    )
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-shaping", action="store_true", help="train on the unshaped reward")
    parser.add_argument(
        "--midway", type=float, default=0.5, help="fraction of training episodes started midway"
    )
    parser.add_argument("--gamma", type=float, default=0.995)
    parser.add_argument(
        "--demos", type=int, default=40, help="planner episodes to clone before PPO (0: none)"
    )
    parser.add_argument("--learning-rate", type=float, default=1e-4)
    parser.add_argument("--no-anneal", action="store_true", help="keep the learning rate constant")
    parser.add_argument(
        "--critic-warmup",
        type=int,
        default=20_000,
        help="steps of PPO with the cloned actor frozen",
    )
    parser.add_argument(
        "--dagger-rounds", type=int, default=4, help="DAgger rounds after cloning (0: none)"
    )
    parser.add_argument(
        "--dagger-episodes", type=int, default=10, help="episodes the expert labels per round"
    )
    parser.add_argument(
        "--lookahead",
        type=int,
        default=2,
        help=(
            "primitives of planners/agents/lookahead.py's look-ahead in the observation "
            "(0: the env's alone)"
        ),
    )
    parser.add_argument(
        "--keep",
        choices=("best", "last"),
        default="best",
        help=(
            "end with the policy of the best evaluation on the validation seeds 100-109, "
            "or the last"
        ),
    )
    parser.add_argument("--out", default="runs/ppo")
    args = parser.parse_args()
    cost, kind = None, "path length only"
    if args.model:
        import irl

        cost, kind = irl.load_cost(args.model), f"learned cost {Path(args.model).name}"
    elif args.corridor:
        from atc_env.data.load import load_arrivals
        from planners.corridor import corridor_cost

        cost, kind = corridor_cost(load_arrivals("LFPG")), "corridor cost"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = train(
        cost,
        args.steps,
        args.seed,
        args.eval_every,
        shaping=not args.no_shaping,
        gamma=args.gamma,
        midway=args.midway,
        demos=args.demos,
        learning_rate=args.learning_rate,
        lookahead=args.lookahead,
        dagger_rounds=args.dagger_rounds if args.demos else 0,
        dagger_episodes=args.dagger_episodes,
        critic_warmup=args.critic_warmup if args.demos else 0,
        anneal=not args.no_anneal,
        keep=args.keep,
    )
    result["model"].save(out / "ppo_model.zip")
    with open(out / "ppo_curve.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(
            ["steps", "goal_rate", "mean_return", "validation_goal_rate", "validation_return"]
        )
        writer.writerows(
            [
                r["steps"],
                r["goal_rate"],
                r["mean_return"],
                r["validation_goal_rate"],
                r["validation_return"],
            ]
            for r in result["curve"]
        )
    summary = {k: v for k, v in result.items() if k != "model"}
    summary["cost"] = kind
    (out / "ppo_summary.json").write_text(json.dumps(summary, indent=2))
    plot(
        result,
        out / "ppo_arrivals.png",
        f"{result['algorithm']} on atc_env/Arrivals-v0, {kind}, seeds 0-9",
    )
    print(
        f"wrote {out / 'ppo_arrivals.png'}, {out / 'ppo_curve.csv'}, "
        f"{out / 'ppo_summary.json'}, {out / 'ppo_model.zip'}"
    )


if __name__ == "__main__":
    main()
