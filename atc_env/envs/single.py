"""One aircraft flown among replayed traffic, as a `gymnasium.Env` (`atc_env/Arrivals-v0`).

Each episode flies one recorded arrival (the ego) from its first recorded state to its last,
while every other flight airborne meanwhile is replayed from the recording. The ego is drawn
from the arrivals of the configured time window with the reset seed (same seed, same ego and
episode), or fixed with `ego=` (a callsign, icao24 or flight index). Observations, actions,
reward and infos are those of `atc_env.envs.arrivals` for that aircraft (atc_env/envs/rewards.py
for the reward); `action_masks()` gives the int8 mask of allowed primitives (sb3-contrib's
MaskablePPO calls it), also in `info["action_mask"]`.

Reset options: `ego` (this episode's ego) and `start` (UNIX s or ISO 8601: the episode starts
then, the ego at its recorded state then, drawn among the arrivals airborne then unless `ego`
names it). Other keys are an error, and so are options that are not a dict (or None).

    import gymnasium, atc_env
    env = gymnasium.make("atc_env/Arrivals-v0", config={"max_cycles": 120})
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from atc_env.envs.arrivals import ArrivalsParallelEnv
from atc_env.envs.config import ArrivalsConfig, start_seconds
from atc_env.envs.limits import MAX_DURATION, check_reset_options, check_seed
from atc_env.envs.observation import OBS_BOUND, observation_size
from atc_env.envs.world import resolve_flights

RESET_OPTIONS = ("ego", "start")


class SingleArrivalEnv(gymnasium.Env):
    """A single-agent view of the arrivals env: one ego aircraft, everything else replayed."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: ArrivalsConfig | dict | None = None,
        render_mode: str | None = None,
        ego: int | str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        given = dict(config) if isinstance(config, dict) else {}
        fleet = sorted({"agents", "fixed_agents"} & {*given, *overrides})
        if fleet:
            raise ValueError(
                f"unknown arrivals option(s) {fleet} for the single-aircraft env: "
                "it flies one ego; pass ego="
            )
        base = ArrivalsConfig.build(config, **overrides)
        # The window's arrivals are the candidate egos; each episode re-tabulates the core for its
        # ego.
        self.core = ArrivalsParallelEnv(
            replace(base, agents=0, fixed_agents=True), render_mode=render_mode
        )
        self.base = base
        self.window = (
            self.core.members.copy()
        )  # the configured window's arrivals (an episode narrows the core's)
        self.candidates = self._egos(ego)
        self.episode_duration = min(
            base.max_cycles * base.dt, MAX_DURATION
        )  # s, an episode's window
        self.render_mode = render_mode
        self.observation_space = spaces.Box(
            -OBS_BOUND, OBS_BOUND, shape=(observation_size(base.k_nearest),), dtype=np.float32
        )
        self.action_space = spaces.Discrete(self.core.model.n_actions)
        self.agent: str | None = None

    def _egos(self, ego) -> np.ndarray:
        """Flight indices an episode may fly: the window's arrivals, or the one named."""
        if isinstance(ego, (bool, np.bool_)) or not isinstance(
            ego, (str, int, np.integer, type(None))
        ):
            raise TypeError(
                "ego must be a callsign, an icao24 code, a flight index or None, "
                f"got {ego!r} ({type(ego).__name__})"
            )
        return (
            self.window if ego is None else resolve_flights(self.core.flights, self.window, (ego,))
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=check_seed(seed))
        options = check_reset_options(options, "Arrivals-v0")
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown, key=str)}; "
                f"Arrivals-v0 takes {list(RESET_OPTIONS)}"
            )
        core = self.core
        start = start_seconds(options.get("start"), "reset option start")
        pool = self.candidates if options.get("ego") is None else self._egos(options["ego"])
        if start is not None:
            airborne = pool[
                (core.flight_t0[pool] <= start) & (core.flight_t1[pool] >= start + self.base.dt)
            ]
            if airborne.size == 0:
                names = [core.flights[i].callsign for i in pool[:5]]
                raise ValueError(
                    f"start {options['start']!r}: "
                    f"none of the candidate egos {names}... is airborne then"
                )
            pool = airborne
        ego = int(pool[self.np_random.integers(pool.size)])
        begin = core.flights[ego].t0 if start is None else start
        # The ego's recording from `begin` is the episode; every flight airborne meanwhile is
        # replayed.
        core.set_window(begin, (ego,), duration=self.episode_duration)
        self.agent = core.possible_agents[0]
        obs, infos = core.reset(seed=int(self.np_random.integers(2**31)))
        return obs[self.agent], infos[self.agent]

    def step(self, action):
        if self.agent is None or self.agent not in self.core.agents:
            raise ValueError("step() called before reset() or after the episode ended")
        obs, rew, term, trunc, infos = self.core.step({self.agent: action})
        return (
            obs[self.agent],
            rew[self.agent],
            term[self.agent],
            trunc[self.agent],
            infos[self.agent],
        )

    def action_masks(self) -> np.ndarray:
        """(15,) int8: the primitives allowed now (sb3-contrib's MaskablePPO reads this)."""
        if self.agent is None:
            raise ValueError("action_masks() called before reset()")
        return self.core.action_masks(self.core.agent_state(self.agent)[None])[0]

    def render(self):
        return self.core.render()

    def close(self) -> None:
        self.core.close()
