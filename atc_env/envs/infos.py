"""What an arrivals agent is told besides its observation: its infos, built from the world.

For each named agent: `callsign`, `icao24`, `distance_to_goal`, `goal_reached`, `outcome`,
`rewards` (the parts), `separation_losses` (`atc_env.separation.separation_lost` against
everything airborne), `predicted_conflicts` (`atc_env.separation.cpa_pairs` on positions and
last-step velocities, soonest first), `action_mask` and `time` (the env card in
atc_env/envs/arrivals.py describes each).
"""

from __future__ import annotations

import numpy as np

from atc_env.envs.config import ArrivalsConfig
from atc_env.envs.rewards import PARTS
from atc_env.envs.world import World
from atc_env.separation import cpa_pairs, separation_lost


def agent_infos(
    world: World,
    config: ArrivalsConfig,
    keys: list[str],
    rewards: dict[str, dict[str, float]],
    pool: tuple,
) -> dict[str, dict]:
    """Infos of the named agents; `rewards` holds the parts of those that acted, `pool` is
    `World.pool()`."""
    if not keys:
        return {}
    idx = np.array([world.index[name] for name in keys])
    own = world.states[idx]
    pool, pool_owner, pool_names, pool_vel = pool
    lost = separation_lost(
        own[:, None, :3], pool[None, :, :3], config.separation_xy, config.separation_z
    )
    itself = pool_owner[None, :] == idx[:, None]
    lost &= ~itself
    losses: list[list[str]] = [[] for _ in keys]
    for m, j in zip(*np.nonzero(lost)):  # few pairs: cheaper than a search per agent
        losses[m].append(pool_names[j])
    pred = cpa_pairs(
        own[:, :3],
        world.velocities[idx],
        pool[:, :3],
        pool_vel,
        config.conflict_lookahead,
        config.separation_xy,
        config.separation_z,
    )
    conflicts: list[list[dict]] = [[] for _ in keys]
    for m, j in zip(*np.nonzero(pred.conflict & ~itself)):
        conflicts[m].append(
            {
                "with": pool_names[j],
                "time_to_loss": float(pred.t_in[m, j]),
                "time_to_cpa": float(pred.t_cpa[m, j]),
                "distance_at_cpa": float(pred.d_cpa[m, j]),
                "dz_at_cpa": float(pred.dz_cpa[m, j]),
            }
        )
    masks = world.action_masks(own, config.airspace)
    dist = np.linalg.norm(world.goals[idx, :3] - own[:, :3], axis=1).tolist()
    now = world.time
    infos = {}
    for m, (name, a) in enumerate(zip(keys, idx.tolist())):
        flight = world.flights[world.agent_flights[a]]
        infos[name] = {
            "callsign": flight.callsign,
            "icao24": flight.icao24,
            "distance_to_goal": dist[m],
            "goal_reached": world.outcomes[a] == "goal",
            "outcome": world.outcomes[a],
            "rewards": rewards.get(name) or dict.fromkeys(PARTS, 0.0),
            "separation_losses": tuple(losses[m]),
            "predicted_conflicts": tuple(sorted(conflicts[m], key=lambda c: c["time_to_loss"])),
            "action_mask": masks[m],
            "time": now,
        }
    return infos
