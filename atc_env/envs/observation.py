"""What an arrivals agent observes, as pure functions of the world's arrays.

All float32, positions divided by the airspace radius (x, y) and ceiling (z), relative vectors in
the aircraft's body frame (forward, left, up): own `x, y, z, cos phi, sin phi`; goal `forward,
left, up, cos dphi, sin dphi`; the goal's `forward, left, up` again on the scale of the final
approach (divided by `GOAL_SCALE`); then for each of the k nearest other airborne aircraft
`forward, left, up, cos dphi, sin dphi, present`; last the fraction of cycles left (the env card
in atc_env/envs/arrivals.py says why).
"""

from __future__ import annotations

import numpy as np

from atc_env.airspace import Airspace

OBS_BOUND = 2.5  # observation Box is [-OBS_BOUND, OBS_BOUND]; values are clipped into it
# m: the goal's offsets again at the final approach's scale
GOAL_SCALE = (10_000.0, 10_000.0, 1_000.0)
N_OWN = 13  # own state (5), goal (5), goal at the approach scale (3)


def observation_size(k_nearest: int) -> int:
    """Length of an observation with k neighbours: own and goal parts, 6 per neighbour, time
    left."""
    return N_OWN + 6 * k_nearest + 1


def observations(
    own: np.ndarray,
    goals: np.ndarray,
    agents: np.ndarray,
    pool: np.ndarray,
    pool_owner: np.ndarray,
    airspace: Airspace,
    k_nearest: int,
    cycles: int,
    max_cycles: int,
) -> np.ndarray:
    """float32 (M, observation_size(k_nearest)): the observations of M agents.

    own (M, 4) their states, goals (M, 4) theirs, agents (M,) their indices; pool (P, 4) everything
    airborne and pool_owner (P,) the agent index of each (-1 replayed), so no agent is its own
    neighbour; `cycles` of `max_cycles` flown.
    """
    m = own.shape[0]
    scale = np.array([airspace.radius, airspace.radius, airspace.ceiling])
    k = min(k_nearest, pool.shape[0])
    # Relative states of the goal (slot 0) and the k nearest others (slots 1..k), body frame.
    rel = np.empty((m, 1 + k, 4))
    rel[:, 0] = goals - own
    present = np.ones((m, 1 + k), dtype=bool)
    if k:
        others = pool[None, :, :] - own[:, None, :]  # (M, P, 4)
        dxy = np.hypot(others[..., 0], others[..., 1])
        dxy[pool_owner[None, :] == agents[:, None]] = np.inf  # not oneself
        order = np.argsort(dxy, axis=1, kind="stable")[:, :k]  # (M, k)
        rel[:, 1:] = np.take_along_axis(others, order[..., None], axis=1)
        present[:, 1:] = np.isfinite(np.take_along_axis(dxy, order, axis=1))
    cos, sin = np.cos(own[:, 3])[:, None], np.sin(own[:, 3])[:, None]
    body = np.empty((m, 1 + k, 6))  # forward, left, up, cos dphi, sin dphi, present
    body[..., 0] = (cos * rel[..., 0] + sin * rel[..., 1]) / scale[0]
    body[..., 1] = (cos * rel[..., 1] - sin * rel[..., 0]) / scale[1]
    body[..., 2] = rel[..., 2] / scale[2]
    body[..., 3], body[..., 4] = np.cos(rel[..., 3]), np.sin(rel[..., 3])
    body[..., 5] = present
    body[~present] = 0.0

    obs = np.zeros((m, observation_size(k_nearest)))
    obs[:, 0:3] = own[:, :3] / scale
    obs[:, 3], obs[:, 4] = cos[:, 0], sin[:, 0]
    obs[:, 5:10] = body[:, 0, :5]
    obs[:, 10:13] = body[:, 0, :3] * scale / np.asarray(GOAL_SCALE)
    obs[:, N_OWN : N_OWN + 6 * k] = body[:, 1:].reshape(m, -1)
    obs[:, -1] = (max_cycles - cycles) / max_cycles
    return np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)
