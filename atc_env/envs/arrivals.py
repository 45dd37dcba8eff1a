"""
# Arrivals

| Import             | `from atc_env.envs import arrivals_v0`                 |
|--------------------|--------------------------------------------------------|
| Actions            | Discrete(15)                                           |
| Parallel API       | Yes                                                    |
| Manual control     | No                                                     |
| Agents             | `agents = ['aircraft_<n>', ...]` (n = flight index)    |
| Agents count       | `ArrivalsConfig.agents` (default 3)                    |
| Action shape       | (1,)                                                   |
| Action values      | Discrete(15), mask in `infos[agent]["action_mask"]`    |
| Observation shape  | (14 + 6 k,) with k = `k_nearest` (default 4: (38,))    |
| Observation values | float32 in [-2.5, 2.5]                                 |

Real arrivals at an airport (default: the OpenSky sample's Paris-CDG arrivals) replayed on their
recorded clock, some of them flown instead by agents with the paper's Dubins airplane. Every
step is one motion primitive (30 s by default); the whole world moves together, so the core is a
`ParallelEnv`, and `env()` gives the AEC version through `parallel_to_aec`.

Every agent must reach its recorded final state: it **terminates** when any of the primitive's
sample points lies in the goal region (+-500 m, +-500 m, +-25 m, +-0.125 rad by default) and
stops at the first such point (where `planners.search.arastar.plan` ends a plan). It is
**truncated** when it leaves the `Airspace` (atc_env/airspace.py: radius, floor, ceiling) or the
episode runs out of cycles. Replayed aircraft follow their recording and vanish when it ends.

Two agent sets (`fixed_agents`):
- `True` (default, what MARL tooling such as SuperSuit's vector envs needs): every agent is
  there from `reset`, at its recorded state at the window start. The agents are chosen among
  the arrivals airborne then (with at least one step of recording left); with `start=None` the
  window starts at the first moment that many are airborne at once.
- `False`: agents appear when their recorded flight begins (the window's n earliest arrivals);
  when no agent is airborne but some are still to come, the clock skips ahead to the next one.

### Arguments

``` python
arrivals_v0.parallel_env(airport="LFPG", path=None, start=None, duration=3600.0, agents=3,
                         fixed_agents=True, replay_others=True, dt=30.0, max_cycles=240,
                         k_nearest=4, cost=None, reward_scale=1e-3, shaping_gamma=None,
                         airspace=Airspace(), render_mode=None, ...)
```

Every field of `ArrivalsConfig` (atc_env/envs/config.py) is a keyword; or pass `config=` an
`ArrivalsConfig` or a dict of its fields (keywords then override it). `airport`, `path`
(OpenSky-style state vectors; None: the embedded sample), `start` (UNIX s or ISO 8601 UTC) and
`duration` (s) choose the time window: every flight airborne in it takes part. `agents`: an
int n, one callsign, or a tuple of callsigns, icao24 codes or flight indices; asking for more
than the window holds is an error that says how many it holds. `replay_others`: replay the other
flights of the window. `cost`: an `atc_env.costs.Cost` (load a trained one with
`irl.load_cost(DIR)`; one learned at another airport only with `allow_other_airport=True`) or
None for path length only. `airspace`: an `atc_env.airspace.Airspace` or a dict of its fields.

Reset options: a dict or None; `start` (a window start for this episode); unknown keys are
ignored with a warning, as PettingZoo's API test passes `{"options": 1}`. `set_window(start,
agents)` chooses the window the next reset flies (the single-aircraft env flies each episode's
ego so). Each setting's type and range (`dt` in [1, 600] s, `max_cycles` in [1, 100,000], ...):
atc_env/envs/limits.py; a value outside is a TypeError or ValueError naming it.

### Observation space

float32 (atc_env/envs/observation.py) clipped into [-2.5, 2.5] (`OBS_BOUND`): positions over the
airspace radius R (x, y; 130 km by default) and ceiling C (z; 15 km), relative vectors in the
aircraft's body frame, angles as cos, sin; neighbours are the k nearest other airborne aircraft
(agents and replayed) by horizontal distance, slot j = 0..k-1 (all 0 if empty). 1-99 %: over
100 episodes under random actions (benchmarks/obs_ranges.py; no entry is ever at the clip there).

| Entry     | What                      | Unit, transform         | 1-99 %      |
|-----------|---------------------------|-------------------------|-------------|
| 0, 1      | own x, y                  | m / R                   | -0.9..0.9   |
| 2         | own z                     | m / C                   | 0.14..0.5   |
| 3, 4      | own cos phi, sin phi      | phi: rad from east, ccw | -1..1       |
| 5, 6      | goal forward, left        | m / R                   | -0.95..0.9  |
| 7         | goal up                   | m / C                   | -0.5..-0.14 |
| 8, 9      | goal cos dphi, sin dphi   | its heading minus own   | -1..1       |
| 10, 11    | goal forward, left again  | squash(m, 10 km)        | -1.6..1.6   |
| 12        | goal up again             | squash(m, 1 km)         | -1.4..-0.8  |
| 13+6j, +1 | neighbour j forward, left | m / R                   | -1.3..1.2   |
| 15+6j     | neighbour j up            | m / C                   | -0.43..0.12 |
| 16+6j, +1 | neighbour j cos, sin dphi | its heading minus own   | -1..1       |
| 18+6j     | neighbour j present       | 1 or 0                  | 0, 1        |
| 13+6k     | fraction of cycles left   | 1 - cycles / max_cycles | 0.03..1     |

squash(x, s) = 0.5 sign(x) log1p(|x| / (0.5 s)), s = `GOAL_SCALE` (`observation.squash`, inverse
`unsquash`): x / s near the goal (the +-500 m, +-25 m region is resolved), logarithmic far off,
below 2 for any offset inside the default airspace.

### Action space

Primitive `a` of `atc_env.dynamics.DubinsAirplane`: turn rate index `a // 3` over
(-0.025, -0.0025, 0, 0.0025, 0.025) rad/s and climb index `a % 3` over (-6, 0, 6) m/s (so 6 is
straight descent, 7 straight and level). Actions are integers (a Python int, a numpy integer,
a one-element integer array) in 0..n_actions-1, else a ValueError naming the agent and the
range; so is an action for an agent not in `env.agents` (the AEC env takes None for a finished
agent's last turn, PettingZoo's protocol, and needs one agent at least). The action mask (int8,
in the infos) forbids climbs that would end above the ceiling and descents below the floor.

### Rewards and infos

Reward: minus `reward_scale` times the IRL path cost (atc_env/envs/rewards.py): each primitive's
chord lengths between sample points times (1 + J), and on truncation a bound on the cost still to
go (a flyable path's cost), so a return is minus (cost flown + cost left) and reaching the goal is
optimal; with `cost_to_go` (a callable (states, goals) -> upper bounds, as `PlannedCostToGo`)
the minimum of both. `shaping_gamma`: potential-based shaping by that bound, or by `potential`
(a callable (states, goals) -> estimates). Separation is charged against the env's aircraft.
Infos: `callsign`, `icao24`, `distance_to_goal` (m, 3-D), `goal_reached`, `outcome` (None while
flying, then "goal", "airspace" or "cycles"), `rewards` (its parts: length, routing, separation,
terminal, shaping), `separation_losses` (aircraft within 3 NM and 1,000 ft),
`predicted_conflicts` (a dict per aircraft with which a loss of separation is predicted within
`conflict_lookahead` seconds, soonest first: `with` its name, `time_to_loss` s, `time_to_cpa` s,
`distance_at_cpa` m horizontal, `dz_at_cpa` m; closest point of approach of straight-line
extrapolations, atc_env/separation.py; velocities are each aircraft's displacement over the last
step), `action_mask`, `time` (the clock, UNIX s).

### Version history
* v0: first version.
* v0, 2026-12-22: entries 10-12 squashed (`squash`), not divided by `GOAL_SCALE` and clipped
  (at the clip on 57-100 % of steps); same id, shape and bounds. Frames draw planned paths
  (`set_planned_path`); `cost_to_go` and `potential` hooks.
* `atc_env/Arrivals-v1` (gymnasium), 2026-12-22: v0 set up for RL (planners/agents/rl_env.py).
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseWrapper, parallel_to_aec, wrappers

from atc_env.data.airports import get_airport
from atc_env.envs.config import ArrivalsConfig, start_seconds
from atc_env.envs.infos import agent_infos
from atc_env.envs.limits import check_action, check_reset_options, check_seed
from atc_env.envs.observation import OBS_BOUND, observation_size
from atc_env.envs.paths import Path, check_path, path_from
from atc_env.envs.rewards import cost_to_go
from atc_env.envs.step import (
    advance,
    agent_observations,
    check_actions,
    results,
    reward_parts,
    terminations,
    truncations,
)
from atc_env.envs.world import World
from atc_env.separation import separation_lost


def _from_world(name: str, doc: str) -> property:
    """A read-only attribute of the env that is the world's `name`."""
    return property(lambda self: getattr(self.world, name), doc=doc)


class ArrivalsParallelEnv(ParallelEnv):
    """The arrivals world as a PettingZoo ParallelEnv (see the module docstring)."""

    metadata = {
        "name": "atc_arrivals_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 10,
    }

    def __init__(
        self,
        config: ArrivalsConfig | dict | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        self.config = ArrivalsConfig.build(config, **overrides)
        self.render_mode = render_mode
        self.world = World(self.config)
        self._space_cache: dict[str, tuple[spaces.Box, spaces.Discrete]] = {}
        self._renderer = None
        self.np_random = np.random.default_rng()
        self._configured_start = start_seconds(self.config.start)
        self._window_from_option = False
        self.set_window(self._configured_start, self.config.agents)

    # The world's names, for planners, renderers and tests.
    model = _from_world("model", "The `DubinsAirplane` the agents fly.")
    flights = _from_world("flights", "Every recorded arrival (a tuple of `Flight`), by start time.")
    flight_t0 = _from_world("t0", "(F,) UNIX s: each flight's first recorded time.")
    flight_t1 = _from_world("t1", "(F,) UNIX s: each flight's last recorded time.")
    start = _from_world("start", "UNIX s: the window start.")
    members = _from_world("members", "Flight indices of the window, by start time.")
    agent_flights = _from_world(
        "agent_flights", "Flight index of each agent (possible_agents order)."
    )
    replay_flights = _from_world("replay_flights", "Flight index of each replayed aircraft.")
    possible_agents = _from_world("possible_agents", "Agent names, aircraft_<flight index>.")
    replay_names = _from_world("replay_names", "Names of the replayed aircraft.")
    goals = _from_world("goals", "(A, 4) each agent's goal, its recorded final state.")
    replay_states = _from_world(
        "replay_states", "(R, T, 4) replayed aircraft on `clock`, NaN where not airborne."
    )
    clock = _from_world(
        "clock",
        "(T,) UNIX s: the ticks on which replayed aircraft are tabulated (`replay_states`).",
    )
    cycles = _from_world("cycles", "Steps flown this episode.")
    time = _from_world("time", "The simulation clock now, UNIX s.")

    # -- set-up -------------------------------------------------------------------------

    def set_window(self, start: float | None, agents, duration: float | None = None) -> None:
        """The window the next `reset` flies: the flights airborne in [start, start + duration]
        (`duration` replaces the config's), `agents` flown (an int, or callsigns, icao24 codes or
        flight indices) and the rest replayed; start None: the default start (module docstring)."""
        if duration is not None and duration != self.config.duration:
            self.config = replace(self.config, duration=duration)
        self.world.configure(start, agents, self.config.duration)
        # Spaces are built once per agent name and kept (PettingZoo's tests compare them by
        # identity).
        n_obs = observation_size(self.config.k_nearest)
        for name in self.possible_agents:
            if name not in self._space_cache:
                box = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n_obs,), dtype=np.float32)
                self._space_cache[name] = (box, spaces.Discrete(self.model.n_actions))
        self.agents = []
        self._trails: dict[str, list[np.ndarray]] = {}
        self.plans: dict[str, Path] = {}  # agent -> planned path drawn in frames (set_planned_path)

    # -- PettingZoo API -------------------------------------------------------------------

    def observation_space(self, agent: str) -> spaces.Box:
        return self._space_cache[agent][0]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._space_cache[agent][1]

    def reset(self, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        options = check_reset_options(options, "the arrivals env's")
        start = start_seconds(options.pop("start", None), "reset option start")
        if options:
            warnings.warn(
                f"reset option(s) {sorted(options, key=str)} unknown to the arrivals env, "
                "ignored; it takes: start",
                stacklevel=2,
            )
        if (
            start is not None
        ):  # this episode's window; the next reset without it returns to the configured one
            self.set_window(start, self.config.agents)
            self._window_from_option = True
        elif self._window_from_option:
            self.set_window(self._configured_start, self.config.agents)
            self._window_from_option = False
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
            for a, name in enumerate(self.possible_agents):
                self.action_space(name).seed(seed + a)
                self.observation_space(name).seed(seed + a)
        self._trails, self.plans = {}, {}
        self.world.restart(self.np_random, np.asarray(self.config.start_noise, dtype=np.float64))
        self.agents = [self.possible_agents[a] for a in np.flatnonzero(self.world.alive)]
        pool = self.world.pool()
        observations = agent_observations(self.world, self.config, self.agents, pool)
        infos = agent_infos(self.world, self.config, self.agents, {}, pool)
        self._record_trails()
        return observations, infos

    def step(self, actions: dict[str, Any]):
        """highway-env's AbstractEnv.step template; the helpers: atc_env/envs/step.py."""
        world, cfg = self.world, self.config
        acting, act = check_actions(world, actions, self.agents)
        before = world.states[acting].copy()
        samples, reached = world.fly(acting, act)
        terminated = terminations(world, acting, reached)
        truncated = truncations(world, cfg, acting, terminated)
        parts = reward_parts(world, cfg, acting, before, samples, terminated, truncated)
        world.finish(acting[terminated | truncated])
        new = advance(world, cfg)
        out = results(world, cfg, acting, new, parts, terminated, truncated)
        self.agents = [self.possible_agents[a] for a in np.flatnonzero(world.alive)]
        self.plans = {a: p for a, p in self.plans.items() if a in self.agents}  # finished: gone
        self._record_trails()
        if self.render_mode == "human":
            self.render()
        return out

    def render(self):
        if self.render_mode is None:
            return None
        from atc_env.envs.render import Renderer  # pygame is loaded on first render only

        if self._renderer is None:
            self._renderer = Renderer(**self.static_scene())
        return self._renderer.render(self.scene(), self.render_mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def state(self) -> np.ndarray:
        """Global state: every agent's (x, y, z, phi) in possible_agents order, NaN if absent.
        (A, 4)"""
        out = np.full((len(self.possible_agents), 4), np.nan)
        out[self.world.alive] = self.world.states[self.world.alive]
        return out

    # -- what a planner and a renderer need ---------------------------------------------

    def agent_state(self, agent: str) -> np.ndarray:
        """(4,) current state of an agent."""
        return self.world.states[self.world.index[agent]].copy()

    def goal(self, agent: str) -> np.ndarray:
        """(4,) the agent's goal: its recorded final state."""
        return self.goals[self.world.index[agent]].copy()

    def flight(self, name: str):
        """The recorded Flight behind an agent or replayed aircraft name."""
        return self.flights[int(name.rsplit("_", 1)[1])]

    def appear_time(self, agent: str) -> float:
        """UNIX s at which the agent enters the episode."""
        return float(self.start + self.world.appear[self.world.index[agent]] * self.config.dt)

    def airborne(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Everything flying now: names, (M, 4) states, (M,) True for agents."""
        return self.world.airborne()

    def action_masks(self, states: np.ndarray) -> np.ndarray:
        """int8 (M, n_actions): climbs ending above the ceiling and descents below the floor are
        off."""
        return self.world.action_masks(states, self.config.airspace)

    def cost_to_go(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """The terminal charge (m): a flyable path's cost to the goal (atc_env/envs/rewards.py).
        (N, 4), (N, 4) -> (N,)"""
        return cost_to_go(states, goals, self.model, self.config.cost, self.config.cost_to_go)

    def set_planned_path(self, agent: str, states, times=None) -> None:
        """Frames draw a live agent's planned path: (N, >=2) states (x, y first, m) and, if given,
        their (N,) UNIX s times (then only the part from the clock on); None clears it. Paths go
        when their agent finishes; planners.agents.PlannerAgent sets its own at every step."""
        if agent not in self.agents:
            raise ValueError(f"set_planned_path: {agent!r} is not a live agent ({self.agents})")
        if (path := check_path(agent, states, times)) is None:
            self.plans.pop(agent, None)
        else:
            self.plans[agent] = path

    def static_scene(self) -> dict:
        """What does not change over an episode, as `atc_env.envs.render.Renderer` keywords."""
        cfg = self.config
        airport = get_airport(cfg.airport)
        runways = [
            ((r.x, r.y), (r.x + r.length_m * np.cos(r.phi), r.y + r.length_m * np.sin(r.phi)))
            for r in airport.runways
        ]
        separation = getattr(cfg.cost, "separation", None)
        return {
            "runways": runways,
            "size": cfg.render_size,
            "radius": cfg.render_radius,
            "routing": getattr(cfg.cost, "routing", None),
            "separation_radius": separation.v_xy if separation is not None else cfg.separation_xy,
            "airspace_radius": cfg.airspace.radius,
            "title": airport.icao,
        }

    def scene(self):
        """What a frame shows now, as an `atc_env.envs.render.Scene`."""
        from atc_env.envs.render import Scene  # pygame is loaded on first render only

        names, states, is_agent = self.airborne()
        lost = separation_lost(
            states[:, None, :3],
            states[None, :, :3],
            self.config.separation_xy,
            self.config.separation_z,
        )
        np.fill_diagonal(lost, False)
        live = np.flatnonzero(self.world.alive)
        return Scene(
            time=self.time,
            names=tuple(names),
            callsigns=tuple(self.flight(n).callsign for n in names),
            states=states,
            is_agent=is_agent,
            losses=lost.any(axis=1),
            trails=tuple(np.asarray(self._trails.get(n, np.zeros((0, 3)))) for n in names),
            goals=self.goals[live],
            goal_owners=tuple(self.possible_agents[a] for a in live),
            paths=tuple(path_from(p, self.time) for p in self.plans.values()),
        )

    def _record_trails(self) -> None:
        if self.render_mode is None:
            return
        names, states, _ = self.airborne()
        for name, s in zip(names, states):
            trail = self._trails.setdefault(name, [])
            trail.append(s[:3].copy())
            del trail[: -self.config.trail_length]


class _CheckedActions(BaseWrapper):
    """AEC: a finished agent's last turn takes None (PettingZoo's protocol); any other action is
    checked (`check_action`) and passed on as a Python int, so the bounds check gets no cast to
    fail."""

    def step(self, action) -> None:
        agent = self.agent_selection
        done = self.terminations[agent] or self.truncations[agent]
        if done != (action is None):
            raise ValueError(
                f"{agent} has finished: step it with None (PettingZoo's AEC protocol), "
                f"got {action!r}"
                if done
                else f"no action for live agent {agent}: None is a finished agent's last turn"
            )
        super().step(action if done else check_action(agent, action, self.action_space(agent).n))


def parallel_env(
    config: ArrivalsConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any
) -> ArrivalsParallelEnv:
    """The arrivals ParallelEnv; keywords are ArrivalsConfig fields."""
    return ArrivalsParallelEnv(config, render_mode=render_mode, **kwargs)


def raw_env(
    config: ArrivalsConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any
):
    """The AEC version, converted from the ParallelEnv (PettingZoo's agent selector needs an
    agent)."""
    if not (par := parallel_env(config, render_mode=render_mode, **kwargs)).possible_agents:
        raise ValueError(
            "agents=0: the AEC env needs one agent at least to select; "
            "replay with parallel_env(agents=0)"
        )
    return parallel_to_aec(par)


def env(config: ArrivalsConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any):
    """The AEC version with PettingZoo's standard wrappers (order enforcing, bounds checks)."""
    aec = wrappers.AssertOutOfBoundsWrapper(raw_env(config, render_mode=render_mode, **kwargs))
    return wrappers.OrderEnforcingWrapper(_CheckedActions(aec))
