"""One step of the arrivals env, in the shape of highway-env's AbstractEnv.step.

`ArrivalsParallelEnv.step` (atc_env/envs/arrivals.py) checks the actions (`check_actions`), flies
the primitives (`World.fly`), marks the agents that reach their goal (`terminations`) or leave
the airspace or run out of cycles (`truncations`), prices the step (`reward_parts`), retires the
finished agents (`World.finish`), ends the episode or brings in the agents due now (`advance`)
and assembles its five dicts (`results`). Each helper is a function of the env's `World` and
`ArrivalsConfig`; `agent_observations` is also what `reset` observes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from atc_env.envs.config import ArrivalsConfig
from atc_env.envs.infos import agent_infos
from atc_env.envs.limits import check_action
from atc_env.envs.observation import observations
from atc_env.envs.rewards import PARTS, cost_to_go, potential, primitive_costs
from atc_env.envs.world import World


def check_actions(
    world: World, actions: dict[str, Any], agents: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Live agents' indices and integer actions; anything else named clearly (`agents`: the env's
    agents now, for the message).  -> (A,), (A,)"""
    if not isinstance(actions, dict):
        raise TypeError(
            f"actions must be a dict agent -> primitive index, got {type(actions).__name__}"
        )
    alive = world.alive.tolist()
    for name, a in actions.items():
        idx = world.index.get(name)
        if idx is None:
            raise ValueError(f"action for unknown agent {name!r}; agents now: {agents}")
        if not alive[idx] and a is not None:
            why = (
                f"has finished ({world.outcomes[idx]})"
                if world.done[idx]
                else "has not appeared yet"
            )
            raise ValueError(f"action for {name}, which {why}: step only the agents in env.agents")
    acting = np.flatnonzero(world.alive)
    names = [world.possible_agents[a] for a in acting.tolist()]
    chosen = [actions.get(name) for name in names]
    if any(a is None for a in chosen):
        raise ValueError(
            f"no action for live agent(s) {[n for n, a in zip(names, chosen) if a is None]}"
        )
    n = world.model.n_actions  # each checked as a Python int, before numpy casts it
    act = np.array(
        [
            a if type(a) is int and 0 <= a < n else check_action(name, a, n)
            for name, a in zip(names, chosen)
        ],
        dtype=np.int64,
    )
    return acting, act


def terminations(world: World, acting: np.ndarray, reached: np.ndarray) -> np.ndarray:
    """(A,) bool: reached the goal."""
    for a in acting[reached]:
        world.outcomes[a] = "goal"
    return reached


def truncations(
    world: World, config: ArrivalsConfig, acting: np.ndarray, terminated: np.ndarray
) -> np.ndarray:
    """(A,) bool: out of the airspace or out of cycles, without reaching the goal."""
    outside = ~config.airspace.contains(world.states[acting])
    out_of_time = world.cycles >= config.max_cycles
    truncated = ~terminated & (outside | out_of_time)
    for a, out in zip(acting[truncated], outside[truncated]):
        world.outcomes[a] = "airspace" if out else "cycles"
    return truncated


def reward_parts(
    world: World, config: ArrivalsConfig, acting, before, samples, terminated, truncated
) -> dict[str, np.ndarray]:
    """The reward's parts for each acting agent (atc_env/envs/rewards.py).  -> {part: (A,)}"""
    cost = config.cost
    sep = (
        None
        if cost is None or cost.separation is None or acting.size == 0
        else world.separation_rate(acting, samples, cost.separation)
    )
    metres = primitive_costs(before, samples, getattr(cost, "routing", None), sep)
    parts = {name: -config.reward_scale * value for name, value in metres.items()}
    after, goals, model = world.states[acting], world.goals[acting], world.model
    hook = config.cost_to_go
    parts["terminal"] = np.zeros(acting.size)
    if truncated.any():
        parts["terminal"][truncated] = -config.reward_scale * cost_to_go(
            after[truncated], goals[truncated], model, cost, hook
        )
    parts["shaping"] = np.zeros(acting.size)
    if config.shaping_gamma is not None:
        # Phi = -scale * the potential's cost to go, and 0 once the arrival is over (Ng et al.
        # 1999).
        def phi(states, goals_of):
            return -config.reward_scale * potential(
                states, goals_of, model, cost, hook, config.potential
            )

        phi_after = np.zeros(acting.size)
        flying = ~(terminated | truncated)
        if flying.any():
            phi_after[flying] = phi(after[flying], goals[flying])
        parts["shaping"] = config.shaping_gamma * phi_after - phi(before, goals)
    return parts


def advance(world: World, config: ArrivalsConfig) -> np.ndarray:
    """After a step: end the episode on its last cycle, else bring in agents due now.
    -> (A,) new"""
    if world.cycles >= config.max_cycles:
        world.alive[:] = False
        return np.zeros(len(world.possible_agents), dtype=bool)
    return world.bring_in()


def results(
    world: World, config: ArrivalsConfig, acting, new, parts, terminated, truncated
) -> tuple[dict, dict, dict, dict, dict]:
    """step()'s five dicts: the acting agents' results and the new agents' first ones."""
    names = [world.possible_agents[a] for a in acting]
    keys = names + [world.possible_agents[a] for a in np.flatnonzero(new)]
    pool = world.pool()
    obs = agent_observations(world, config, keys, pool)
    table = np.stack([parts[p] for p in PARTS], axis=1)  # (A, parts)
    infos = agent_infos(
        world,
        config,
        keys,
        {name: dict(zip(PARTS, row)) for name, row in zip(names, table.tolist())},
        pool,
    )
    rewards = dict(zip(names, table.sum(axis=1).tolist()))
    term_d = dict(zip(names, terminated.tolist()))
    trunc_d = dict(zip(names, truncated.tolist()))
    for a in np.flatnonzero(new):
        name = world.possible_agents[a]
        rewards[name], term_d[name], trunc_d[name] = 0.0, False, False
    return obs, rewards, term_d, trunc_d, infos


def agent_observations(
    world: World, config: ArrivalsConfig, keys: list[str], pool: tuple
) -> dict[str, np.ndarray]:
    """float32 observations of the named agents (atc_env/envs/observation.py); `pool` is
    `World.pool()`."""
    if not keys:
        return {}
    idx = np.array([world.index[name] for name in keys])
    obs = observations(
        world.states[idx],
        world.goals[idx],
        idx,
        pool[0],
        pool[1],
        config.airspace,
        config.k_nearest,
        world.cycles,
        config.max_cycles,
    )
    return {name: obs[m] for m, name in enumerate(keys)}
