"""What an arrivals agent observes, as pure functions of the world's arrays.

All float32, positions divided by the airspace radius (x, y) and ceiling (z), relative vectors in
the aircraft's body frame (forward, left, up): own `x, y, z, cos phi, sin phi`; goal `forward,
left, up, cos dphi, sin dphi`; the goal's `forward, left, up` again on the scale of the final
approach, squashed (`squash(offset, GOAL_SCALE)`): linear near the goal as before (1 per 10 km
forward and left, 1 per km up) and logarithmic beyond, so it stays inside the bounds anywhere in
the default airspace (the plain offset / GOAL_SCALE sat at the clip on 57-100% of steps); then
for each of the k nearest other airborne aircraft `forward, left, up, cos dphi, sin dphi,
present`; last the fraction of cycles left. The env card (atc_env/envs/arrivals.py) tables
every entry.
"""

from __future__ import annotations

import numpy as np

from atc_env.airspace import Airspace

OBS_BOUND = 2.5  # observation Box is [-OBS_BOUND, OBS_BOUND]; values are clipped into it
# m: the goal's offsets are squashed again on this scale (`squash`: slope 1 / GOAL_SCALE at 0)
GOAL_SCALE = (10_000.0, 10_000.0, 1_000.0)
# Of `squash`: growth beyond the knee (SQUASH_GAIN * scale). 0.5 keeps any offset inside the
# default airspace below 2 (260 km -> 1.98, 15.2 km up -> 1.72); offsets clip beyond ~740 km
# horizontally or ~74 km vertically.
SQUASH_GAIN = 0.5
N_OWN = 13  # own state (5), goal (5), goal at the approach scale (3)


def squash(x, scale) -> np.ndarray:
    """Signed log squash: `SQUASH_GAIN` sign(x) log1p(|x| / (SQUASH_GAIN scale)). Odd, strictly
    increasing, slope 1 / scale at 0 (the linear x / scale near 0), logarithmic far off;
    `unsquash` inverts it."""
    x = np.asarray(x, dtype=np.float64)
    knee = SQUASH_GAIN * np.asarray(scale, dtype=np.float64)
    return SQUASH_GAIN * np.sign(x) * np.log1p(np.abs(x) / knee)


def unsquash(y, scale) -> np.ndarray:
    """The inverse of `squash`: e.g. the goal's offsets in metres back from observation entries
    10-12 (with `GOAL_SCALE`)."""
    y = np.asarray(y, dtype=np.float64)
    knee = SQUASH_GAIN * np.asarray(scale, dtype=np.float64)
    return np.sign(y) * knee * np.expm1(np.abs(y) / SQUASH_GAIN)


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
    obs[:, 10:13] = squash(body[:, 0, :3] * scale, GOAL_SCALE)  # metres, squashed
    obs[:, N_OWN : N_OWN + 6 * k] = body[:, 1:].reshape(m, -1)
    obs[:, -1] = (max_cycles - cycles) / max_cycles
    return np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)
