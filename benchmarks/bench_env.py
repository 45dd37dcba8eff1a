"""Arrivals env speed: agent-steps per second without rendering, and frames per second.

Runs standalone: `python benchmarks/bench_env.py`. The baseline is the same episodes stepped
through PettingZoo's AEC wrapper (`arrivals.env()`, one agent per call), in the same process.
The busy window lets 16 agents appear over an hour (`fixed_agents=False`); the defaults
(3 agents airborne from reset) and the single-aircraft `Arrivals-v0` are measured too, the
latter also with planners/agents/lookahead.py's observation features (the PPO example's).
"""

from __future__ import annotations

import time

import numpy as np

from atc_env.envs import arrivals

WINDOW = dict(
    start="2021-10-07T12:00:00", duration=3600.0, agents=16, max_cycles=120, fixed_agents=False
)


def _rate(env, episode, seconds: float) -> float:
    """Agent-steps per second of `episode(env, rng)` (returns its agent-steps), over fresh seeds."""
    rng = np.random.default_rng(0)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.reset(seed=int(rng.integers(1 << 30)))
        steps += episode(env, rng)
    return steps / (time.perf_counter() - t0)


def _parallel_episode(env, rng) -> int:
    steps = 0
    while env.agents:
        actions = {a: int(rng.integers(15)) for a in env.agents}
        env.step(actions)
        steps += len(actions)
    return steps


def _aec_episode(env, rng) -> int:
    steps = 0
    for agent in env.agent_iter():
        done = env.terminations[agent] or env.truncations[agent]
        env.step(None if done else int(rng.integers(15)))
        steps += not done
    return steps


def parallel_rate(seconds: float = 3.0, **window) -> float:
    return _rate(arrivals.parallel_env(**(window or WINDOW)), _parallel_episode, seconds)


def single_rate(seconds: float = 3.0, lookahead: int = 0) -> float:
    """Steps per second of the single-aircraft gymnasium env (one agent-step each); with
    `lookahead`, wrapped in planners/agents/lookahead.py's features of that depth."""
    import gymnasium

    import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)

    env = gymnasium.make("atc_env/Arrivals-v0")
    if lookahead:
        from planners.agents.lookahead import CostToGoObservation

        env = CostToGoObservation(env, depth=lookahead)
    rng = np.random.default_rng(0)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.reset(seed=int(rng.integers(1 << 30)))
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(int(rng.integers(15)))
            done, steps = term or trunc, steps + 1
    return steps / (time.perf_counter() - t0)


def aec_rate(seconds: float = 3.0) -> float:
    return _rate(arrivals.env(**WINDOW), _aec_episode, seconds)


def frame_rate(size: int = 600, frames: int = 200) -> float:
    env = arrivals.parallel_env(render_mode="rgb_array", render_size=size, **WINDOW)
    env.reset(seed=0)
    env.render()  # build the static layer once
    t0 = time.perf_counter()
    for _ in range(frames):
        if not env.agents:
            env.reset(seed=0)
        env.step({a: 7 for a in env.agents})
        env.render()
    return frames / (time.perf_counter() - t0)


def main() -> None:
    env = arrivals.parallel_env(**WINDOW)
    env.reset(seed=0)
    print(
        f"window: {len(env.possible_agents)} agents, {len(env.replay_names)} replayed, "
        f"max_cycles {WINDOW['max_cycles']}"
    )
    par, aec = parallel_rate(), aec_rate()
    print(f"parallel env : {par:10,.0f} agent-steps/s  (target >= 10,000)")
    print(f"AEC wrapper  : {aec:10,.0f} agent-steps/s  (baseline)")
    print(f"ratio        : {par / aec:10.1f}x")
    defaults = parallel_rate(max_cycles=WINDOW["max_cycles"])
    print(f"defaults (3 fixed agents): {defaults:10,.0f} agent-steps/s")
    single = single_rate()
    print(f"Arrivals-v0 (1 agent)    : {single:10,.0f} steps/s")
    for depth in (1, 2):
        rate = single_rate(lookahead=depth)
        print(
            f"  + look-ahead features, depth {depth}: {rate:8,.0f} steps/s "
            f"({single / rate:.1f}x slower)"
        )
    fps = frame_rate()
    print(f"render 600x600 rgb_array, step + frame: {fps:6.1f} frames/s  (target >= 25)")


if __name__ == "__main__":
    main()
