"""
# Arrivals

| Import             | `from atc_env import arrivals`                         |
|--------------------|--------------------------------------------------------|
| Actions            | Discrete(15)                                           |
| Parallel API       | Yes                                                    |
| Manual control     | No                                                     |
| Agents             | `agents = ['aircraft_<n>', ...]` (n = flight index)    |
| Agents count       | `ArrivalsConfig.agents` (default 3)                    |
| Action shape       | (1,)                                                   |
| Action values      | Discrete(15), mask in `infos[agent]["action_mask"]`    |
| Observation shape  | (11 + 6 k,) with k = `k_nearest` (default 4: (35,))    |
| Observation values | float32 in [-2.5, 2.5]                                 |

Real arrivals at an airport (default: the OpenSky sample's Paris-CDG arrivals) replayed on their
recorded clock, some of them flown instead by agents with the paper's Dubins airplane. Every
step is one motion primitive (30 s by default); the whole world moves together, so the core is a
`ParallelEnv`, and `env()` gives the AEC version through `parallel_to_aec`.

An agent appears when its recorded flight begins (or at the episode start, from its recorded
state then, if the flight began earlier) and must reach its recorded final state: it
**terminates** when any of the primitive's sample points lies in the goal region
(+-500 m, +-500 m, +-25 m, +-0.125 rad by default), and stops at the first such point (where
`planners.arastar.plan` ends a plan). It is **truncated** when it leaves the
airspace (a radius around the airport, or above the ceiling), descends below the floor, or the
episode runs out of cycles. Replayed aircraft follow their recording and vanish when it ends.
When no agent is airborne but some are still to come, the clock skips ahead to the next one.

### Arguments

``` python
arrivals.parallel_env(airport="LFPG", path=None, start=None, duration=3600.0, agents=3,
                      replay_others=True, dt=30.0, max_cycles=240, k_nearest=4, cost=None,
                      reward_scale=1e-3, render_mode=None, ...)
```

Every field of `ArrivalsConfig` is a keyword (or pass `config=ArrivalsConfig(...)`):
`airport`, `path` (OpenSky-style state vectors; None: the embedded sample), `start` (UNIX s or
ISO 8601 UTC; None: the first arrival's start) and `duration` (s) choose the time window: every
flight airborne in it takes part. `agents`: an int n (the n earliest arrivals of the window fly
as agents) or a tuple of callsigns, icao24 codes or flight indices. `replay_others`: replay the
other flights of the window. `cost`: an `atc_env.costs.Cost`; the reward is minus
`reward_scale` times the step's cost-weighted path length (default: path length only, so -3 per
step in km). A learned separation cost is charged against the aircraft actually in the env.

### Observation space

All float32, positions divided by `airspace_radius` (x, y) and `ceiling` (z), relative vectors in
the aircraft's body frame (forward, left, up):
own `x, y, z, cos phi, sin phi`; goal `forward, left, up, cos dphi, sin dphi`; then for each
of the k nearest other airborne aircraft (agents and replayed, by horizontal distance)
`forward, left, up, cos dphi, sin dphi, present`; last the fraction of cycles left.

### Action space

Primitive `a` of `atc_env.dynamics.DubinsAirplane`: turn rate index `a // 3` over
(-0.025, -0.0025, 0, 0.0025, 0.025) rad/s and climb index `a % 3` over (-6, 0, 6) m/s. The
action mask (int8, in the infos) forbids climbs that would end above the ceiling and descents
that would end below the floor; level flight is always allowed.

### Rewards and infos

Reward: `-reward_scale * sum |p_{i+1} - p_i| (1 + J(p_{i+1}, t_{i+1}))` over the primitive's
sample points. Infos: `callsign`, `icao24`, `distance_to_goal` (m, 3-D), `goal_reached`,
`separation_losses` (names of aircraft within 3 NM and 1,000 ft), `action_mask`, `time` (the
simulation clock, UNIX s).

### Version history
* v0: first version.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields, replace
from datetime import datetime, timezone
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec, wrappers

from atc_env.dynamics import DubinsAirplane, arc_step
from atc_env.grid import wrap_angle

NM = 1852.0  # m
FT = 0.3048  # m
OBS_BOUND = 2.5  # observation Box is [-OBS_BOUND, OBS_BOUND]; values are clipped into it


@dataclass(frozen=True)
class ArrivalsConfig:
    """What an arrivals episode replays and how agents fly in it."""

    airport: str = "LFPG"  # ICAO code
    path: str | None = None  # OpenSky-style state vectors (csv, csv.gz, parquet); None: embedded sample
    start: float | str | None = None  # window start, UNIX s or ISO 8601 UTC; None: first arrival's start
    duration: float = 3600.0  # s, window length: flights airborne in [start, start + duration] take part
    agents: int | tuple[int | str, ...] = 3  # n earliest arrivals of the window, or callsigns/icao24/indices
    replay_others: bool = True  # replay the window's other flights from the recording
    dt: float = 30.0  # s per step (one motion primitive)
    max_cycles: int = 240  # steps per episode
    k_nearest: int = 4  # other aircraft in each observation
    cost: Any = None  # atc_env.costs.Cost or None (path length only)
    reward_scale: float = 1e-3  # reward per metre of cost-weighted path (1e-3: per km)
    goal_tolerance: tuple[float, float, float, float] = (500.0, 500.0, 25.0, 0.125)  # m, m, m, rad
    airspace_radius: float = 130_000.0  # m, horizontal; beyond it an agent is truncated
    ceiling: float = 15_000.0  # m above the airport
    floor: float = -200.0  # m; barometric finals read -20 to -120 m here, so 0 would be too strict
    start_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # std of agents' start states
    separation_xy: float = 3 * NM  # m, horizontal separation minimum (loss of separation below it)
    separation_z: float = 1000 * FT  # m, vertical separation minimum
    render_size: int = 600  # px, square frame
    render_radius: float = 110_000.0  # m from the airport to the frame's edge (the data crop is 60 NM)
    trail_length: int = 20  # past positions drawn per aircraft

    def __post_init__(self) -> None:
        if self.dt <= 0 or self.duration <= 0:
            raise ValueError(f"dt ({self.dt}) and duration ({self.duration}) must be positive")
        if int(self.max_cycles) < 1:
            raise ValueError(f"max_cycles must be >= 1, got {self.max_cycles}")
        if int(self.k_nearest) < 0:
            raise ValueError(f"k_nearest must be >= 0, got {self.k_nearest}")
        if isinstance(self.agents, int) and self.agents < 0:
            raise ValueError(f"agents must be >= 0, got {self.agents}")
        if len(self.goal_tolerance) != 4 or min(self.goal_tolerance) <= 0:
            raise ValueError(f"goal_tolerance must be 4 positive numbers, got {self.goal_tolerance}")
        if self.floor >= self.ceiling:
            raise ValueError(f"floor ({self.floor}) must lie below ceiling ({self.ceiling})")


def start_seconds(start: float | str | None) -> float | None:
    """A window start as UNIX seconds (ISO strings without a zone are UTC)."""
    if start is None or isinstance(start, (int, float, np.floating, np.integer)):
        return None if start is None else float(start)
    try:
        moment = datetime.fromisoformat(str(start))
    except ValueError as err:
        raise ValueError(f"start {start!r} is neither UNIX seconds nor an ISO 8601 time") from err
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=timezone.utc)
    return moment.timestamp()


@functools.lru_cache(maxsize=8)
def cached_arrivals(airport: str, path: str | None) -> tuple:
    """Arrivals loaded once per process (load_arrivals caches on disk across processes)."""
    from atc_env.datasets import load_arrivals

    return tuple(load_arrivals(airport, path))


@functools.lru_cache(maxsize=8)
def cached_airport(icao: str):
    from atc_env.airports import get_airport

    return get_airport(icao)


def _select_agents(flights, members: np.ndarray, agents) -> np.ndarray:
    """Flight indices flown by agents: the first n members, or the named ones."""
    if isinstance(agents, (int, np.integer)):
        return members[: int(agents)]
    chosen = []
    for name in agents:
        if isinstance(name, (int, np.integer)):
            if not 0 <= int(name) < len(flights):
                raise ValueError(f"agent flight index {name} outside 0..{len(flights) - 1}")
            chosen.append(int(name))
            continue
        hits = [i for i in members if name in (flights[i].callsign, flights[i].icao24)]
        if not hits:
            raise ValueError(f"no flight with callsign or icao24 {name!r} in the time window")
        chosen.append(hits[0])
    return np.array(sorted(set(chosen), key=lambda i: flights[i].t0), dtype=np.int64)


class ArrivalsParallelEnv(ParallelEnv):
    """The arrivals world as a PettingZoo ParallelEnv (see the module docstring)."""

    metadata = {
        "name": "atc_arrivals_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 10,
    }

    def __init__(self, config: ArrivalsConfig | None = None, render_mode: str | None = None, **overrides: Any) -> None:
        known = {f.name for f in fields(ArrivalsConfig)}
        unknown = set(overrides) - known
        if unknown:
            raise ValueError(f"unknown arrivals option(s) {sorted(unknown)}; known: {sorted(known)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        self.config = replace(config or ArrivalsConfig(), **overrides)
        self.render_mode = render_mode
        self.model = DubinsAirplane(dt=self.config.dt)
        self._controls = self.model.controls  # (15, 2) turn, climb
        self._sample_times = self.model.dt * np.arange(1, self.model.samples + 1) / self.model.samples
        self.flights = cached_arrivals(self.config.airport, self.config.path)
        if not self.flights:
            raise ValueError(f"no arrivals at {self.config.airport} in {self.config.path or 'the embedded sample'}")
        self._t0 = np.array([f.t0 for f in self.flights])
        self._t1 = np.array([f.t1 for f in self.flights])
        self._renderer = None
        self.np_random = np.random.default_rng()
        start = start_seconds(self.config.start)
        self._configure(self._t0.min() if start is None else start, self.config.duration, self.config.agents)

    # -- set-up -------------------------------------------------------------------------

    def _configure(self, start: float, duration: float, agents) -> None:
        """Choose the window's flights, the agents among them, and tabulate the replay."""
        cfg = self.config
        members = np.flatnonzero((self._t1 >= start) & (self._t0 <= start + duration))
        members = members[np.argsort(self._t0[members], kind="stable")]
        if members.size == 0:
            raise ValueError(f"no arrival is airborne between {start} and {start + duration} (UNIX s)")
        self.start = float(start)
        self.members = members  # flight indices of the window, by start time
        self.agent_flights = _select_agents(self.flights, members, agents)
        others = np.setdiff1d(members, self.agent_flights) if cfg.replay_others else np.zeros(0, np.int64)
        self.replay_flights = others[np.argsort(self._t0[others], kind="stable")]
        self.possible_agents = [f"aircraft_{i}" for i in self.agent_flights]
        self.replay_names = [f"aircraft_{i}" for i in self.replay_flights]
        self._index = {name: a for a, name in enumerate(self.possible_agents)}

        # Replay table on the episode clock start + k dt, long enough for every recording.
        last = max([self._t1[i] for i in members] + [start])
        n_clock = int(math.ceil((last - start) / cfg.dt)) + 2
        self._clock = start + cfg.dt * np.arange(n_clock)
        self.replay_states = np.full((len(self.replay_flights), n_clock, 4), np.nan)
        for r, i in enumerate(self.replay_flights):
            flight = self.flights[i]
            on = (self._clock >= flight.t0) & (self._clock <= flight.t1)
            if on.any():
                self.replay_states[r, on] = flight.state_at(self._clock[on])

        # Each agent appears at the first clock tick inside its recording.
        self._appear = np.array(
            [max(0, int(math.ceil((self._t0[i] - start) / cfg.dt - 1e-9))) for i in self.agent_flights], dtype=np.int64
        )
        self._first_state = np.zeros((len(self.agent_flights), 4))
        for a, i in enumerate(self.agent_flights):
            t = min(start + self._appear[a] * cfg.dt, self._t1[i])
            self._first_state[a] = self.flights[i].state_at(np.array([t]))[0]
        self.goals = np.array([self.flights[i].states[-1] for i in self.agent_flights]).reshape(-1, 4)

        n_obs = 11 + 6 * cfg.k_nearest
        self._observation_spaces = {
            name: spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n_obs,), dtype=np.float32) for name in self.possible_agents
        }
        self._action_spaces = {name: spaces.Discrete(self.model.n_actions) for name in self.possible_agents}
        self.agents = []
        self._state = self._first_state.copy()
        self._k = 0
        self.cycles = 0

    # -- PettingZoo API -------------------------------------------------------------------

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
            for a, name in enumerate(self.possible_agents):
                self._action_spaces[name].seed(seed + a)
                self._observation_spaces[name].seed(seed + a)
        noise = np.asarray(self.config.start_noise, dtype=np.float64)
        self._state = self._first_state + self.np_random.normal(size=self._first_state.shape) * noise
        self._state[:, 3] = wrap_angle(self._state[:, 3])
        self._alive = np.zeros(len(self.possible_agents), dtype=bool)
        self._done = np.zeros(len(self.possible_agents), dtype=bool)
        self._reached = np.zeros(len(self.possible_agents), dtype=bool)
        self._k = 0
        self.cycles = 0
        self._trails: dict[str, list[np.ndarray]] = {}
        new = self._spawn()
        if not new.any() and self._pending().any():
            self._k = int(self._appear[self._pending()].min())
            new = self._spawn()
        self.agents = [self.possible_agents[a] for a in np.flatnonzero(self._alive)]
        keys = list(self.agents)
        observations, infos = self._observe(keys)
        self._record_trails()
        return observations, infos

    def step(self, actions: dict[str, int]):
        acting = np.flatnonzero(self._alive)
        names = [self.possible_agents[a] for a in acting]
        for name in actions:
            if name not in self._index:
                raise ValueError(f"action for unknown agent {name!r}")
        missing = [name for name in names if name not in actions or actions[name] is None]
        if missing:
            raise ValueError(f"no action for live agent(s) {missing}")
        act = np.array([int(actions[name]) for name in names], dtype=np.int64)
        if np.any((act < 0) | (act >= self.model.n_actions)):
            raise ValueError(f"actions must lie in 0..{self.model.n_actions - 1}, got {act.tolist()}")

        before = self._state[acting]
        samples = self._propagate(before, act)  # (A, n, 4)
        rewards = -self.config.reward_scale * self._step_cost(acting, before, samples)
        hit = self._goal_hits(acting, samples)  # (A, n)
        reached = hit.any(axis=1)

        # An agent that reaches its goal stops at the first sample inside it (where a plan ends).
        first = np.where(reached, np.argmax(hit, axis=1), samples.shape[1] - 1)
        self._state[acting] = samples[np.arange(acting.size), first]
        self._k += 1
        self.cycles += 1
        after = self._state[acting]
        radius = np.hypot(after[:, 0], after[:, 1])
        left = (radius > self.config.airspace_radius) | (after[:, 2] > self.config.ceiling)
        below = after[:, 2] < self.config.floor
        out_of_time = self.cycles >= self.config.max_cycles
        terminated = reached
        truncated = (~reached) & (left | below | out_of_time)
        self._reached[acting] = reached
        finished = acting[terminated | truncated]
        self._done[finished] = True
        self._alive[finished] = False

        new = np.zeros(len(self.possible_agents), dtype=bool)
        if not out_of_time:
            new = self._spawn()
            if not self._alive.any() and self._pending().any():
                self._k = int(self._appear[self._pending()].min())
                new = self._spawn()
        else:
            self._alive[:] = False

        keys = names + [self.possible_agents[a] for a in np.flatnonzero(new)]
        observations, infos = self._observe(keys)
        reward_d = {name: float(r) for name, r in zip(names, rewards)}
        term_d = {name: bool(x) for name, x in zip(names, terminated)}
        trunc_d = {name: bool(x) for name, x in zip(names, truncated)}
        for a in np.flatnonzero(new):
            name = self.possible_agents[a]
            reward_d[name], term_d[name], trunc_d[name] = 0.0, False, False
        self.agents = [self.possible_agents[a] for a in np.flatnonzero(self._alive)]
        self._record_trails()
        if self.render_mode == "human":
            self.render()
        return observations, reward_d, term_d, trunc_d, infos

    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from atc_env.render import Renderer

            self._renderer = Renderer.for_env(self)
        return self._renderer.render(self, self.render_mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def state(self) -> np.ndarray:
        """Global state: every agent's (x, y, z, phi) in possible_agents order, NaN if absent.  (A, 4)"""
        out = np.full((len(self.possible_agents), 4), np.nan)
        out[self._alive] = self._state[self._alive]
        return out

    # -- what a planner needs ----------------------------------------------------------

    @property
    def time(self) -> float:
        """The simulation clock now, UNIX s."""
        return float(self.start + self._k * self.config.dt)

    @property
    def clock(self) -> np.ndarray:
        """(T,) UNIX s: the ticks on which replayed aircraft are tabulated (`replay_states`)."""
        return self._clock

    def agent_state(self, agent: str) -> np.ndarray:
        """(4,) current state of an agent."""
        return self._state[self._index[agent]].copy()

    def goal(self, agent: str) -> np.ndarray:
        """(4,) the agent's goal: its recorded final state."""
        return self.goals[self._index[agent]].copy()

    def flight(self, name: str):
        """The recorded Flight behind an agent or replayed aircraft name."""
        return self.flights[int(name.rsplit("_", 1)[1])]

    def appear_time(self, agent: str) -> float:
        """UNIX s at which the agent enters the episode."""
        return float(self.start + self._appear[self._index[agent]] * self.config.dt)

    def airborne(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Everything flying now: names, (M, 4) states, (M,) True for agents."""
        live = np.flatnonzero(self._alive)
        rs = self._replay_at(self._k)
        on = np.flatnonzero(~np.isnan(rs[:, 0]))
        names = [self.possible_agents[a] for a in live] + [self.replay_names[r] for r in on]
        states = np.concatenate([self._state[live], rs[on]])
        is_agent = np.r_[np.ones(live.size, bool), np.zeros(on.size, bool)]
        return names, states, is_agent

    # -- internals -----------------------------------------------------------------------

    def _pending(self) -> np.ndarray:
        return ~self._alive & ~self._done & (self._appear >= self._k)

    def _spawn(self) -> np.ndarray:
        """Bring in agents whose appearance tick is now; (A,) bool of the new ones."""
        new = ~self._alive & ~self._done & (self._appear == self._k)
        self._alive |= new
        return new

    def _replay_at(self, k: int) -> np.ndarray:
        if k < self.replay_states.shape[1]:
            return self.replay_states[:, k]
        return np.full((self.replay_states.shape[0], 4), np.nan)

    def _propagate(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """States at the primitive's sample points.  (A, 4), (A,) -> (A, n, 4)

        `DubinsAirplane.sample` with the same numbers, minus its input checks and its per-call
        `controls` table (about 3x slower): this runs every step, on already checked actions.
        """
        n = self._sample_times.size
        rep = np.repeat(states, n, axis=0)
        ctrl = np.repeat(self._controls[actions], n, axis=0)
        t = np.tile(self._sample_times, states.shape[0])
        return arc_step(rep, ctrl[:, 0], ctrl[:, 1], self.model.speed, t).reshape(states.shape[0], n, 4)

    def _step_cost(self, acting: np.ndarray, before: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """Cost-weighted path length of each agent's primitive.  -> (A,)"""
        points = np.concatenate([before[:, None, :3], samples[:, :, :3]], axis=1)
        seg = np.linalg.norm(np.diff(points, axis=1), axis=2)  # (A, n)
        cost = self.config.cost
        if cost is None or acting.size == 0:
            return seg.sum(axis=1)
        rate = np.zeros(seg.shape)
        flat = samples.reshape(-1, 4)
        if getattr(cost, "routing", None) is not None:
            rate += cost.routing.values(flat).reshape(seg.shape)
        sep = getattr(cost, "separation", None)
        if sep is not None:
            rate += self._separation_rate(acting, samples, sep)
        return (seg * (1.0 + rate)).sum(axis=1)

    def _separation_rate(self, acting: np.ndarray, samples: np.ndarray, sep) -> np.ndarray:
        """J_o at each sample against every other aircraft in the env, linearly between ticks.  -> (A, n)"""
        frac = self._sample_times / self.config.dt  # (n,)
        rs0, rs1 = self._replay_at(self._k)[:, :3], self._replay_at(self._k + 1)[:, :3]
        live = np.flatnonzero(self._alive)
        # Other agents move along their own primitive this step: their samples are the truth.
        agent_paths = np.full((len(self.possible_agents), frac.size, 3), np.nan)
        agent_paths[acting] = samples[:, :, :3]
        replay_paths = rs0[:, None, :] + (rs1 - rs0)[:, None, :] * frac[None, :, None]  # (R, n, 3)
        others = np.concatenate([agent_paths[live], replay_paths])  # (M, n, 3)
        owner = np.r_[live, np.full(replay_paths.shape[0], -1)]
        own = samples[:, None, :, :3]  # (A, 1, n, 3)
        dxy = np.hypot(own[..., 0] - others[None, :, :, 0], own[..., 1] - others[None, :, :, 1])
        dz = np.abs(own[..., 2] - others[None, :, :, 2])
        term = (
            sep.u
            * np.maximum(sep.v_z - dz, 0.0) / sep.unit_z
            * np.maximum(sep.v_xy - dxy, 0.0) / sep.unit_xy
        )  # (A, M, n)
        term = np.where(np.isnan(term) | (owner[None, :, None] == acting[:, None, None]), 0.0, term)
        return term.sum(axis=1)

    def _goal_hits(self, acting: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """Which sample points of each primitive lie in the agent's goal region.  -> (A, n) bool"""
        tol = np.asarray(self.config.goal_tolerance)
        diff = samples - self.goals[acting][:, None, :]
        diff[..., 3] = wrap_angle(diff[..., 3])
        return np.all(np.abs(diff) <= tol, axis=2)

    def action_masks(self, states: np.ndarray) -> np.ndarray:
        """int8 (M, 15): climbs ending above the ceiling and descents below the floor are off."""
        end_z = states[:, None, 2] + self._controls[None, :, 1] * self.config.dt
        ok = (end_z <= self.config.ceiling) | (self._controls[None, :, 1] <= 0)
        ok &= (end_z >= self.config.floor) | (self._controls[None, :, 1] >= 0)
        return ok.astype(np.int8)

    def _observe(self, keys: list[str]) -> tuple[dict, dict]:
        """Observations and infos for the named agents (alive, new or just finished)."""
        if not keys:
            return {}, {}
        cfg = self.config
        idx = np.array([self._index[name] for name in keys])
        own = self._state[idx]  # (M, 4)
        rs = self._replay_at(self._k)
        on = ~np.isnan(rs[:, 0])
        live = np.flatnonzero(self._alive)
        pool = np.concatenate([self._state[live], rs[on]])  # (P, 4) everything airborne
        pool_names = [self.possible_agents[a] for a in live] + [n for n, o in zip(self.replay_names, on) if o]
        pool_owner = np.r_[live, np.full(int(on.sum()), -1)]

        cos, sin = np.cos(own[:, 3]), np.sin(own[:, 3])
        scale = np.array([cfg.airspace_radius, cfg.airspace_radius, cfg.ceiling])

        def body(rel: np.ndarray) -> np.ndarray:
            """World-frame (M, ..., 4) differences to body frame (forward, left, up, cos, sin)."""
            c, s = cos.reshape((-1,) + (1,) * (rel.ndim - 2)), sin.reshape((-1,) + (1,) * (rel.ndim - 2))
            fwd = c * rel[..., 0] + s * rel[..., 1]
            lft = -s * rel[..., 0] + c * rel[..., 1]
            return np.stack(
                [fwd / scale[0], lft / scale[1], rel[..., 2] / scale[2], np.cos(rel[..., 3]), np.sin(rel[..., 3])], axis=-1
            )

        obs = np.zeros((len(keys), self._observation_spaces[keys[0]].shape[0]))
        obs[:, 0:3] = own[:, :3] / scale
        obs[:, 3], obs[:, 4] = cos, sin
        goal_rel = self.goals[idx] - own
        obs[:, 5:10] = body(goal_rel)
        k = cfg.k_nearest
        rel = pool[None, :, :] - own[:, None, :]  # (M, P, 4)
        dxy = np.hypot(rel[..., 0], rel[..., 1])
        dz = np.abs(rel[..., 2])
        self_mask = pool_owner[None, :] == idx[:, None]
        dxy_masked = np.where(self_mask, np.inf, dxy)
        if k and pool.shape[0]:
            order = np.argsort(dxy_masked, axis=1, kind="stable")[:, :k]  # (M, <=k)
            near = np.take_along_axis(rel, order[..., None], axis=1)
            present = np.isfinite(np.take_along_axis(dxy_masked, order, axis=1))
            feats = body(near)  # (M, <=k, 5)
            feats = np.concatenate([feats, present[..., None].astype(np.float64)], axis=2)
            feats[~present] = 0.0
            obs[:, 10 : 10 + 6 * order.shape[1]] = feats.reshape(len(keys), -1)
        obs[:, -1] = (cfg.max_cycles - self.cycles) / cfg.max_cycles
        obs = np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)

        loss = (dxy_masked < cfg.separation_xy) & (dz < cfg.separation_z)
        masks = self.action_masks(own)
        dist = np.linalg.norm(goal_rel[:, :3], axis=1)
        observations, infos = {}, {}
        for m, name in enumerate(keys):
            flight = self.flights[self.agent_flights[idx[m]]]
            observations[name] = obs[m]
            infos[name] = {
                "callsign": flight.callsign,
                "icao24": flight.icao24,
                "distance_to_goal": float(dist[m]),
                "goal_reached": bool(self._reached[idx[m]]),
                "separation_losses": tuple(pool_names[j] for j in np.flatnonzero(loss[m])),
                "action_mask": masks[m],
                "time": self.time,
            }
        return observations, infos

    def _record_trails(self) -> None:
        if self.render_mode is None:
            return
        names, states, _ = self.airborne()
        for name, s in zip(names, states):
            trail = self._trails.setdefault(name, [])
            trail.append(s[:3].copy())
            del trail[: -self.config.trail_length]


def parallel_env(config: ArrivalsConfig | None = None, render_mode: str | None = None, **kwargs: Any) -> ArrivalsParallelEnv:
    """The arrivals ParallelEnv; keywords are ArrivalsConfig fields."""
    return ArrivalsParallelEnv(config, render_mode=render_mode, **kwargs)


def raw_env(config: ArrivalsConfig | None = None, render_mode: str | None = None, **kwargs: Any):
    """The AEC version, converted from the ParallelEnv."""
    return parallel_to_aec(parallel_env(config, render_mode=render_mode, **kwargs))


def env(config: ArrivalsConfig | None = None, render_mode: str | None = None, **kwargs: Any):
    """The AEC version with PettingZoo's standard wrappers (order enforcing, bounds checks)."""
    aec = raw_env(config, render_mode=render_mode, **kwargs)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)
