"""One aircraft flown among replayed traffic, as a `gymnasium.Env` (`atc_env/Arrivals-v0`).

Each episode flies one recorded arrival (the ego) from its first recorded state to its last,
while every other flight airborne meanwhile is replayed from the recording. The ego is drawn
from the arrivals of the configured time window with the reset seed (same seed, same ego and
episode), or fixed with `ego=` (a callsign, icao24 or flight index). Observations, actions,
reward and infos are those of `atc_env.arrivals` for that aircraft; `infos["action_mask"]` holds
the int8 mask of allowed primitives.

    import gymnasium, atc_env
    env = gymnasium.make("atc_env/Arrivals-v0", max_cycles=120)
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from atc_env.arrivals import OBS_BOUND, ArrivalsConfig, ArrivalsParallelEnv, _select_agents


class SingleArrivalEnv(gymnasium.Env):
    """A single-agent view of the arrivals env: one ego aircraft, everything else replayed."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: ArrivalsConfig | None = None,
        render_mode: str | None = None,
        ego: int | str | None = None,
        **overrides: Any,
    ) -> None:
        known = {f.name for f in fields(ArrivalsConfig)} - {"agents"}
        unknown = set(overrides) - known
        if unknown:
            raise ValueError(f"unknown arrivals option(s) {sorted(unknown)}; known: {sorted(known)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        base = replace(config or ArrivalsConfig(), **overrides)
        # The window's arrivals are the candidate egos.
        self.core = ArrivalsParallelEnv(replace(base, agents=0), render_mode=render_mode)
        window = self.core.members
        self.candidates = window if ego is None else _select_agents(self.core.flights, window, (ego,))
        self.base = base
        self.render_mode = render_mode
        n_obs = 11 + 6 * base.k_nearest
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n_obs,), dtype=np.float32)
        self.action_space = spaces.Discrete(self.core.model.n_actions)
        self.agent: str | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        ego = int(self.candidates[self.np_random.integers(self.candidates.size)])
        start = self.core.flights[ego].t0
        # The ego's whole recording is the episode; replay every flight airborne meanwhile.
        self.core._configure(start, self.base.max_cycles * self.base.dt, (ego,))
        self.agent = self.core.possible_agents[0]
        obs, infos = self.core.reset(seed=int(self.np_random.integers(2**31)))
        return obs[self.agent], infos[self.agent]

    def step(self, action):
        if self.agent is None or self.agent not in self.core.agents:
            raise ValueError("step() called before reset() or after the episode ended")
        obs, rew, term, trunc, infos = self.core.step({self.agent: int(action)})
        return obs[self.agent], rew[self.agent], term[self.agent], trunc[self.agent], infos[self.agent]

    def render(self):
        return self.core.render()

    def close(self) -> None:
        self.core.close()

