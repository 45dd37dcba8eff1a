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
| Observation shape  | (14 + 6 k,) with k = `k_nearest` (default 4: (38,))    |
| Observation values | float32 in [-2.5, 2.5]                                 |

Real arrivals at an airport (default: the OpenSky sample's Paris-CDG arrivals) replayed on their
recorded clock, some of them flown instead by agents with the paper's Dubins airplane. Every
step is one motion primitive (30 s by default); the whole world moves together, so the core is a
`ParallelEnv`, and `env()` gives the AEC version through `parallel_to_aec`.

Every agent must reach its recorded final state: it **terminates** when any of the primitive's
sample points lies in the goal region (+-500 m, +-500 m, +-25 m, +-0.125 rad by default) and
stops at the first such point (where `planners.search.arastar.plan` ends a plan). It is **truncated**
when it leaves the `Airspace` (atc_env/airspace.py: radius, floor, ceiling) or the episode runs
out of cycles. Replayed aircraft follow their recording and vanish when it ends.

Two agent sets (`fixed_agents`):
- `True` (default, what MARL tooling such as SuperSuit's vector envs needs): every agent is
  there from `reset`, at its recorded state at the window start. The agents are chosen among
  the arrivals airborne then (with at least one step of recording left); with `start=None` the
  window starts at the first moment that many are airborne at once.
- `False`: agents appear when their recorded flight begins (the window's n earliest arrivals);
  when no agent is airborne but some are still to come, the clock skips ahead to the next one.

### Arguments

``` python
arrivals.parallel_env(airport="LFPG", path=None, start=None, duration=3600.0, agents=3,
                      fixed_agents=True, replay_others=True, dt=30.0, max_cycles=240,
                      k_nearest=4, cost=None, reward_scale=1e-3, shaping_gamma=None,
                      airspace=Airspace(), render_mode=None, ...)
```

Every field of `ArrivalsConfig` is a keyword; or pass `config=` an `ArrivalsConfig` or a dict
of its fields (keywords then override it). `airport`, `path` (OpenSky-style state vectors; None:
the embedded sample), `start` (UNIX s or ISO 8601 UTC) and `duration` (s) choose the time window:
every flight airborne in it takes part. `agents`: an int n, one callsign, or a tuple of
callsigns, icao24 codes or flight indices; asking for more than the window holds is an error
that says how many it holds. `replay_others`: replay the other flights of the window. `cost`:
an `atc_env.costs.Cost` (load a trained one with `irl.load_cost(DIR)`) or None for path length
only. `airspace`: an `atc_env.airspace.Airspace` or a dict of its fields.

Reset options: `start` (a window start for this episode); unknown keys are ignored with a
warning, as PettingZoo's API test passes `{"options": 1}`.

### Observation space

All float32, positions divided by the airspace radius (x, y) and ceiling (z), relative vectors in
the aircraft's body frame (forward, left, up):
own `x, y, z, cos phi, sin phi`; goal `forward, left, up, cos dphi, sin dphi`; the goal's
`forward, left, up` again on the scale of the final approach (divided by `GOAL_SCALE`, 10 km,
10 km, 1 km, so the +-500 m, +-25 m goal region is resolved; clipped); then for each of the k
nearest other airborne aircraft (agents and replayed, by horizontal distance)
`forward, left, up, cos dphi, sin dphi, present`; last the fraction of cycles left.

### Action space

Primitive `a` of `atc_env.dynamics.DubinsAirplane`: turn rate index `a // 3` over
(-0.025, -0.0025, 0, 0.0025, 0.025) rad/s and climb index `a % 3` over (-6, 0, 6) m/s (so 6 is
straight descent, 7 straight and level). Actions must be integers (Python or numpy); an action
for an agent not in `env.agents` is an error (the AEC env takes None for a finished agent's
last turn, PettingZoo's protocol). The action mask (int8, in the infos) forbids climbs that
would end above the ceiling and descents that would end below the floor.

### Rewards and infos

Reward: minus `reward_scale` times the IRL path cost (atc_env/rewards.py): each primitive's
chord lengths between sample points times (1 + J), and on truncation a bound on the cost still
to go (the cost of a flyable path to the goal), so an episode's return is minus (cost flown +
cost left) and reaching the goal is optimal. `shaping_gamma` adds potential-based shaping
with that bound (off by default). A learned separation cost is charged against the aircraft
actually in the env. Infos: `callsign`, `icao24`, `distance_to_goal` (m, 3-D), `goal_reached`,
`outcome` (None while flying, then "goal", "airspace" or "cycles"), `rewards` (the reward's
parts: length, routing, separation, terminal, shaping), `separation_losses` (names of aircraft
within 3 NM and 1,000 ft), `predicted_conflicts` (one dict per aircraft with which a loss of
separation is predicted within `conflict_lookahead` seconds, soonest first: `with` its name,
`time_to_loss` s, `time_to_cpa` s, `distance_at_cpa` m horizontal, `dz_at_cpa` m; closest point
of approach of straight-line extrapolations, atc_env/conflicts.py; velocities are each aircraft's
displacement over the last step), `action_mask`, `time` (the simulation clock, UNIX s).

### Version history
* v0: first version.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import asdict, dataclass, fields, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseWrapper, parallel_to_aec, wrappers

from atc_env.airspace import Airspace, in_goal_region
from atc_env.conflicts import LOOKAHEAD, cpa_pairs
from atc_env.costs import Cost, SeparationCylinders
from atc_env.dynamics import DubinsAirplane, arc_step
from atc_env.rewards import PARTS, cost_to_go_bound, primitive_costs
from atc_env.units import SEPARATION_XY, SEPARATION_Z, separation_lost, wrap_angle

OBS_BOUND = 2.5  # observation Box is [-OBS_BOUND, OBS_BOUND]; values are clipped into it
GOAL_SCALE = (10_000.0, 10_000.0, 1_000.0)  # m: the goal's offsets again at the final approach's scale
N_OWN = 13  # own state (5), goal (5), goal at the approach scale (3)


def observation_size(k_nearest: int) -> int:
    """Length of an observation with k neighbours: own and goal parts, 6 per neighbour, time left."""
    return N_OWN + 6 * k_nearest + 1


@dataclass(frozen=True)
class ArrivalsConfig:
    """What an arrivals episode replays and how agents fly in it."""

    airport: str = "LFPG"  # ICAO code
    path: str | None = None  # OpenSky-style state vectors (csv, csv.gz, parquet); None: embedded sample
    start: float | str | None = None  # window start, UNIX s or ISO 8601 UTC; None: see the module docstring
    duration: float = 3600.0  # s, window length: flights airborne in [start, start + duration] take part
    agents: int | str | tuple[int | str, ...] = 3  # n arrivals of the window, or callsigns/icao24/indices
    fixed_agents: bool = True  # every agent airborne from reset (False: agents appear as their flights begin)
    replay_others: bool = True  # replay the window's other flights from the recording
    dt: float = 30.0  # s per step (one motion primitive)
    # m/s, speeds an agent may also fly below the model's 100 m/s (15 more actions each, after the
    # first 15); () keeps the 15 constant-speed actions (atc_env/dynamics.py)
    slow_speeds: tuple[float, ...] = ()
    max_cycles: int = 240  # steps per episode
    k_nearest: int = 4  # other aircraft in each observation
    cost: Cost | None = None  # None: path length only
    reward_scale: float = 1e-3  # reward per metre of cost-weighted path (1e-3: per km)
    shaping_gamma: float | None = None  # potential-based shaping with this discount; None: off
    goal_tolerance: tuple[float, float, float, float] = (500.0, 500.0, 25.0, 0.125)  # m, m, m, rad
    airspace: Airspace = Airspace()  # leaving it truncates; also the observation scale
    start_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # std of agents' start states
    separation_xy: float = SEPARATION_XY  # m, horizontal separation minimum (3 NM)
    separation_z: float = SEPARATION_Z  # m, vertical separation minimum (1,000 ft)
    conflict_lookahead: float = LOOKAHEAD  # s, horizon of the predicted conflicts in the infos
    render_size: int = 600  # px, square frame
    render_radius: float = 110_000.0  # m from the airport to the frame's edge (the data crop is 60 NM)
    trail_length: int = 20  # past positions drawn per aircraft

    def __post_init__(self) -> None:
        if isinstance(self.airspace, dict):
            object.__setattr__(self, "airspace", Airspace(**self.airspace))
        if not isinstance(self.airspace, Airspace):
            raise TypeError(f"airspace must be an atc_env.airspace.Airspace or a dict of its fields, got {self.airspace!r}")
        if isinstance(self.agents, str):
            object.__setattr__(self, "agents", (self.agents,))  # one callsign, not its letters
        elif isinstance(self.agents, list):
            object.__setattr__(self, "agents", tuple(self.agents))
        if isinstance(self.agents, bool) or not isinstance(self.agents, (int, np.integer, tuple)):
            raise TypeError(f"agents must be an int, a callsign or a tuple of callsigns/icao24/indices, got {self.agents!r}")
        if isinstance(self.agents, tuple) and not all(isinstance(a, (str, int, np.integer)) and not isinstance(a, bool) for a in self.agents):
            raise TypeError(f"agents tuple entries must be callsigns, icao24 codes or flight indices, got {self.agents!r}")
        if not isinstance(self.agents, tuple) and self.agents < 0:
            raise ValueError(f"agents must be >= 0, got {self.agents}")
        if self.cost is not None and not isinstance(self.cost, Cost):
            hint = f"irl.load_cost({str(self.cost)!r})" if isinstance(self.cost, (str, Path)) else "irl.load_cost(DIR)"
            raise TypeError(
                f"cost must be an atc_env.costs.Cost or None (path length only), got {type(self.cost).__name__} "
                f"{self.cost!r}; load a trained model with {hint}"
            )
        if not (self.dt > 0 and self.duration > 0):
            raise ValueError(f"dt ({self.dt}) and duration ({self.duration}) must be positive")
        object.__setattr__(self, "slow_speeds", tuple(self.slow_speeds))
        DubinsAirplane(dt=self.dt, slow_speeds=self.slow_speeds)  # its errors name a bad speed
        if int(self.max_cycles) != self.max_cycles or self.max_cycles < 1:
            raise ValueError(f"max_cycles must be an integer >= 1, got {self.max_cycles}")
        if int(self.k_nearest) != self.k_nearest or self.k_nearest < 0:
            raise ValueError(f"k_nearest must be an integer >= 0, got {self.k_nearest}")
        if len(self.goal_tolerance) != 4 or min(self.goal_tolerance) <= 0:
            raise ValueError(f"goal_tolerance must be 4 positive numbers, got {self.goal_tolerance}")
        if not (math.isfinite(self.reward_scale) and self.reward_scale > 0):
            raise ValueError(f"reward_scale must be positive and finite, got {self.reward_scale}")
        if not (math.isfinite(self.conflict_lookahead) and self.conflict_lookahead >= 0):
            raise ValueError(f"conflict_lookahead must be finite seconds >= 0, got {self.conflict_lookahead}")
        if self.shaping_gamma is not None and not 0 < self.shaping_gamma <= 1:
            raise ValueError(f"shaping_gamma must lie in (0, 1] (the learner's discount) or be None, got {self.shaping_gamma}")

    @classmethod
    def build(cls, config: "ArrivalsConfig | dict | None" = None, **overrides: Any) -> "ArrivalsConfig":
        """A config from an ArrivalsConfig, a dict of fields (highway-env's `config=`) or None,
        with keyword overrides; unknown names are an error listing the known ones."""
        if config is None:
            config = {}
        if isinstance(config, ArrivalsConfig):
            config = {f.name: getattr(config, f.name) for f in fields(cls)}
        if not isinstance(config, dict):
            raise TypeError(f"config must be an ArrivalsConfig or a dict of its fields, got {type(config).__name__}")
        merged = {**config, **overrides}
        known = {f.name for f in fields(cls)}
        unknown = set(merged) - known
        if unknown:
            raise ValueError(f"unknown arrivals option(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**merged)

    def to_dict(self) -> dict:
        """The fields as a plain dict (the airspace as its own dict; the cost object as is)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["airspace"] = asdict(self.airspace)
        return out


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


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


@functools.lru_cache(maxsize=8)
def cached_arrivals(airport: str, path: str | None) -> tuple:
    """Arrivals loaded once per process (load_arrivals caches on disk across processes)."""
    from atc_env.datasets import load_arrivals

    return tuple(load_arrivals(airport, path))


def resolve_flights(flights, pool: np.ndarray, names) -> np.ndarray:
    """Flight indices of callsigns, icao24 codes or indices, looked up among `pool`, by start time."""
    chosen = []
    for name in names:
        if isinstance(name, (int, np.integer)):
            if not 0 <= int(name) < len(flights):
                raise ValueError(f"agent flight index {name} outside 0..{len(flights) - 1}")
            if int(name) not in pool:
                raise ValueError(f"flight {name} ({flights[int(name)].callsign}) is not in the time window")
            chosen.append(int(name))
            continue
        hits = [int(i) for i in pool if name in (flights[i].callsign, flights[i].icao24)]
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

    def __init__(self, config: ArrivalsConfig | dict | None = None, render_mode: str | None = None, **overrides: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        self.config = ArrivalsConfig.build(config, **overrides)
        self.render_mode = render_mode
        self.model = DubinsAirplane(dt=self.config.dt, slow_speeds=self.config.slow_speeds)
        self._controls = self.model.controls  # (n_actions, 3) turn, climb, speed
        self._sample_times = self.model.dt * np.arange(1, self.model.samples + 1) / self.model.samples
        self.flights = cached_arrivals(self.config.airport, self.config.path)
        if not self.flights:
            raise ValueError(f"no arrivals at {self.config.airport} in {self.config.path or 'the embedded sample'}")
        self._t0 = np.array([f.t0 for f in self.flights])
        self._t1 = np.array([f.t1 for f in self.flights])
        self._space_cache: dict[str, tuple[spaces.Box, spaces.Discrete]] = {}
        self._renderer = None
        self.np_random = np.random.default_rng()
        self._configured_start = start_seconds(self.config.start)
        self._window_from_option = False
        self._configure(self._configured_start, self.config.agents)

    # -- set-up -------------------------------------------------------------------------

    def _configure(self, start: float | None, agents) -> None:
        """Choose the window's flights, the agents among them, and tabulate the replay."""
        cfg = self.config
        if start is None:
            start = self._default_start(agents)
        members = np.flatnonzero((self._t1 >= start) & (self._t0 <= start + cfg.duration))
        members = members[np.argsort(self._t0[members], kind="stable")]
        if members.size == 0:
            raise ValueError(f"no arrival is airborne between {_iso(start)} and {_iso(start + cfg.duration)}")
        self.start = float(start)
        self.members = members  # flight indices of the window, by start time
        self.agent_flights = self._choose_agents(members, agents)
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
        # Velocities of the replayed aircraft at each tick: the displacement since the previous
        # tick (what a radar track knows), the next one at a recording's first tick.
        pos = self.replay_states[:, :, :3]
        back = np.full_like(pos, np.nan)
        back[:, 1:] = np.diff(pos, axis=1) / cfg.dt
        if n_clock > 1:
            first = np.isnan(back[..., 0])
            back[:, :-1][first[:, :-1]] = back[:, 1:][first[:, :-1]]
        self._replay_vel = back

        # Each agent appears at the first clock tick inside its recording (tick 0 if it began earlier).
        self._appear = np.array(
            [max(0, int(math.ceil((self._t0[i] - start) / cfg.dt - 1e-9))) for i in self.agent_flights], dtype=np.int64
        )
        self._first_state = np.zeros((len(self.agent_flights), 4))
        for a, i in enumerate(self.agent_flights):
            t = min(start + self._appear[a] * cfg.dt, self._t1[i])
            self._first_state[a] = self.flights[i].state_at(np.array([t]))[0]
        self.goals = np.array([self.flights[i].states[-1] for i in self.agent_flights]).reshape(-1, 4)

        # Spaces are built once per agent name and kept (PettingZoo's tests compare them by identity).
        n_obs = observation_size(cfg.k_nearest)
        for name in self.possible_agents:
            if name not in self._space_cache:
                box = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n_obs,), dtype=np.float32)
                self._space_cache[name] = (box, spaces.Discrete(self.model.n_actions))
        self.agents = []
        self._state = self._first_state.copy()
        self._vel = self._heading_velocity(self._first_state)
        self._alive = np.zeros(len(self.possible_agents), dtype=bool)
        self._done = np.zeros(len(self.possible_agents), dtype=bool)
        self._outcome: list[str | None] = [None] * len(self.possible_agents)
        self._k = 0
        self.cycles = 0
        self._trails: dict[str, list[np.ndarray]] = {}

    def _airborne_at(self, t: float) -> np.ndarray:
        """(F,) bool: flights airborne at t with at least one step of recording left."""
        return (self._t0 <= t) & (self._t1 >= t + self.config.dt)

    def _default_start(self, agents) -> float:
        """The window start when none is given: the first arrival's start, or (fixed agents) the
        first moment the requested agents are airborne together."""
        first = float(self._t0.min())
        cfg = self.config
        if not cfg.fixed_agents:
            return first
        if isinstance(agents, tuple):
            every = np.arange(len(self.flights))
            named = resolve_flights(self.flights, every, agents)
            start = float(self._t0[named].max())
            late = [self.flights[i].callsign for i in named if not self._airborne_at(start)[i]]
            if late:
                raise ValueError(
                    f"flights {late} land before {_iso(start)}, when the last named agent appears: they are never "
                    "airborne together; pass fixed_agents=False to let agents appear over the window"
                )
            return start
        if agents == 0:
            return first
        counts = np.array([self._airborne_at(t).sum() for t in np.sort(self._t0)])
        enough = np.flatnonzero(counts >= agents)
        if enough.size == 0:
            raise ValueError(
                f"agents={agents}, but at most {counts.max()} arrivals at {cfg.airport} are airborne at once; ask for "
                f"at most {counts.max()}, or pass fixed_agents=False to let agents appear over the window"
            )
        return float(np.sort(self._t0)[enough[0]])

    def _choose_agents(self, members: np.ndarray, agents) -> np.ndarray:
        """Flight indices flown by agents, by start time."""
        cfg = self.config
        pool = members[self._airborne_at(self.start)[members]] if cfg.fixed_agents else members
        where = f"airborne at the window start {_iso(self.start)}" if cfg.fixed_agents else "in the time window"
        if isinstance(agents, tuple):
            chosen = resolve_flights(self.flights, members, agents)
            missing = [self.flights[i].callsign for i in chosen if i not in pool]
            if missing:
                raise ValueError(
                    f"agent flights {missing} are not {where}; choose another start, or pass fixed_agents=False "
                    "to let agents appear when their flights begin"
                )
            return chosen
        if agents > pool.size:
            more = (
                f"; or pass fixed_agents=False to let agents appear over the window ({members.size} arrivals)"
                if cfg.fixed_agents else ""
            )
            raise ValueError(f"agents={agents}, but only {pool.size} arrivals are {where}: ask for at most {pool.size}{more}")
        return pool[: int(agents)]

    # -- PettingZoo API -------------------------------------------------------------------

    def observation_space(self, agent: str) -> spaces.Box:
        return self._space_cache[agent][0]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._space_cache[agent][1]

    def reset(self, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        start = start_seconds(options.pop("start", None))
        if options:
            warnings.warn(f"reset option(s) {sorted(options)} unknown to the arrivals env, ignored; it takes: start", stacklevel=2)
        if start is not None:  # this episode's window; the next reset without it returns to the configured one
            self._configure(start, self.config.agents)
            self._window_from_option = True
        elif self._window_from_option:
            self._configure(self._configured_start, self.config.agents)
            self._window_from_option = False
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
            for a, name in enumerate(self.possible_agents):
                self.action_space(name).seed(seed + a)
                self.observation_space(name).seed(seed + a)
        noise = np.asarray(self.config.start_noise, dtype=np.float64)
        self._state = self._first_state + self.np_random.normal(size=self._first_state.shape) * noise
        self._state[:, 3] = wrap_angle(self._state[:, 3])
        self._vel = self._heading_velocity(self._state)
        self._alive[:] = False
        self._done[:] = False
        self._outcome = [None] * len(self.possible_agents)
        self._k = 0
        self.cycles = 0
        self._trails = {}
        self._bring_in()
        self.agents = [self.possible_agents[a] for a in np.flatnonzero(self._alive)]
        pool = self._pool()
        observations = self._observations(self.agents, pool)
        infos = self._infos(self.agents, {}, pool)
        self._record_trails()
        return observations, infos

    def step(self, actions: dict[str, Any]):
        acting, act = self._check_actions(actions)
        names = [self.possible_agents[a] for a in acting]
        before = self._state[acting].copy()
        samples, reached = self._simulate(acting, act)
        terminated = self._terminations(acting, reached)
        truncated = self._truncations(acting, terminated)
        parts = self._rewards(acting, before, samples, terminated, truncated)
        finished = acting[terminated | truncated]
        self._done[finished] = True
        self._alive[finished] = False
        new = self._advance()

        keys = names + [self.possible_agents[a] for a in np.flatnonzero(new)]
        pool = self._pool()
        observations = self._observations(keys, pool)
        table = np.stack([parts[p] for p in PARTS], axis=1)  # (A, parts)
        infos = self._infos(keys, {name: dict(zip(PARTS, row)) for name, row in zip(names, table.tolist())}, pool)
        rewards = dict(zip(names, table.sum(axis=1).tolist()))
        term_d = dict(zip(names, terminated.tolist()))
        trunc_d = dict(zip(names, truncated.tolist()))
        for a in np.flatnonzero(new):
            name = self.possible_agents[a]
            rewards[name], term_d[name], trunc_d[name] = 0.0, False, False
        self.agents = [self.possible_agents[a] for a in np.flatnonzero(self._alive)]
        self._record_trails()
        if self.render_mode == "human":
            self.render()
        return observations, rewards, term_d, trunc_d, infos

    def render(self):
        if self.render_mode is None:
            return None
        from atc_env.render import Renderer  # pygame is loaded on first render only

        if self._renderer is None:
            self._renderer = Renderer(**self.static_scene())
        return self._renderer.render(self.scene(), self.render_mode)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def state(self) -> np.ndarray:
        """Global state: every agent's (x, y, z, phi) in possible_agents order, NaN if absent.  (A, 4)"""
        out = np.full((len(self.possible_agents), 4), np.nan)
        out[self._alive] = self._state[self._alive]
        return out

    # -- what a planner and a renderer need ---------------------------------------------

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

    def action_masks(self, states: np.ndarray) -> np.ndarray:
        """int8 (M, n_actions): climbs ending above the ceiling and descents below the floor are off."""
        space = self.config.airspace
        climb = self._controls[None, :, 1]
        end_z = states[:, None, 2] + climb * self.config.dt
        ok = (end_z <= space.ceiling) | (climb <= 0)
        ok &= (end_z >= space.floor) | (climb >= 0)
        return ok.astype(np.int8)

    def cost_to_go(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """The terminal charge (m): a flyable path's cost to the goal (atc_env/rewards.py).  (N, 4), (N, 4) -> (N,)"""
        return cost_to_go_bound(states, goals, self.model, self.config.cost)

    def static_scene(self) -> dict:
        """What does not change over an episode, as `atc_env.render.Renderer` keywords."""
        from atc_env.airports import get_airport

        cfg = self.config
        airport = get_airport(cfg.airport)
        runways = [
            ((r.x, r.y), (r.x + r.length_m * np.cos(r.phi), r.y + r.length_m * np.sin(r.phi))) for r in airport.runways
        ]
        separation = getattr(cfg.cost, "separation", None)
        return {
            "runways": runways, "size": cfg.render_size, "radius": cfg.render_radius,
            "routing": getattr(cfg.cost, "routing", None),
            "separation_radius": separation.v_xy if separation is not None else cfg.separation_xy,
            "airspace_radius": cfg.airspace.radius, "title": airport.icao,
        }

    def scene(self):
        """What a frame shows now, as an `atc_env.render.Scene`."""
        from atc_env.render import Scene

        names, states, is_agent = self.airborne()
        lost = separation_lost(states[:, None, :3], states[None, :, :3], self.config.separation_xy, self.config.separation_z)
        np.fill_diagonal(lost, False)
        live = np.flatnonzero(self._alive)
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
        )

    # -- one step, in the shape of highway-env's AbstractEnv.step -------------------------

    def _check_actions(self, actions: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """Live agents' indices and integer actions; anything else named clearly.  -> (A,), (A,)"""
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict agent -> primitive index, got {type(actions).__name__}")
        alive = self._alive.tolist()
        for name, a in actions.items():
            idx = self._index.get(name)
            if idx is None:
                raise ValueError(f"action for unknown agent {name!r}; agents now: {self.agents}")
            if not alive[idx] and a is not None:
                why = f"has finished ({self._outcome[idx]})" if self._done[idx] else "has not appeared yet"
                raise ValueError(f"action for {name}, which {why}: step only the agents in env.agents")
        acting = np.flatnonzero(self._alive)
        names = [self.possible_agents[a] for a in acting.tolist()]
        chosen = [actions.get(name) for name in names]
        if any(a is None for a in chosen):
            raise ValueError(f"no action for live agent(s) {[n for n, a in zip(names, chosen) if a is None]}")
        act = np.array([a if type(a) is int else _integer_action(n, a) for n, a in zip(names, chosen)], dtype=np.int64)
        if np.any((act < 0) | (act >= self.model.n_actions)):
            raise ValueError(f"actions must lie in 0..{self.model.n_actions - 1}, got {act.tolist()}")
        return acting, act

    def _simulate(self, acting: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fly each live agent's primitive; an agent reaching its goal stops at the first sample
        inside it (where a plan ends).  -> samples (A, n, 4), reached (A,) bool"""
        samples = self._propagate(self._state[acting], act)
        hit = self._goal_hits(acting, samples)  # (A, n)
        reached = hit.any(axis=1)
        first = np.where(reached, np.argmax(hit, axis=1), samples.shape[1] - 1)
        self._vel[acting] = (samples[:, -1, :3] - self._state[acting, :3]) / self.config.dt
        self._state[acting] = samples[np.arange(acting.size), first]
        self._k += 1
        self.cycles += 1
        return samples, reached

    def _terminations(self, acting: np.ndarray, reached: np.ndarray) -> np.ndarray:
        """(A,) bool: reached the goal."""
        for a in acting[reached]:
            self._outcome[a] = "goal"
        return reached

    def _truncations(self, acting: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """(A,) bool: out of the airspace or out of cycles, without reaching the goal."""
        outside = ~self.config.airspace.contains(self._state[acting])
        out_of_time = self.cycles >= self.config.max_cycles
        truncated = ~terminated & (outside | out_of_time)
        for a, out in zip(acting[truncated], outside[truncated]):
            self._outcome[a] = "airspace" if out else "cycles"
        return truncated

    def _rewards(self, acting, before, samples, terminated, truncated) -> dict[str, np.ndarray]:
        """The reward's parts for each acting agent (atc_env/rewards.py).  -> {part: (A,)}"""
        cfg = self.config
        cost = cfg.cost
        sep = None if cost is None or cost.separation is None or acting.size == 0 else self._separation_rate(acting, samples, cost.separation)
        metres = primitive_costs(before, samples, getattr(cost, "routing", None), sep)
        parts = {name: -cfg.reward_scale * value for name, value in metres.items()}
        after, goals = self._state[acting], self.goals[acting]
        parts["terminal"] = np.zeros(acting.size)
        if truncated.any():
            parts["terminal"][truncated] = -cfg.reward_scale * self.cost_to_go(after[truncated], goals[truncated])
        parts["shaping"] = np.zeros(acting.size)
        if cfg.shaping_gamma is not None:
            # Phi = -scale * bound, and 0 once the arrival is over (Ng et al. 1999).
            phi_before = -cfg.reward_scale * self.cost_to_go(before, goals)
            phi_after = np.where(terminated | truncated, 0.0, -cfg.reward_scale * self.cost_to_go(after, goals))
            parts["shaping"] = cfg.shaping_gamma * phi_after - phi_before
        return parts

    def _advance(self) -> np.ndarray:
        """After a step: end the episode on its last cycle, else bring in agents due now.  -> (A,) new"""
        if self.cycles >= self.config.max_cycles:
            self._alive[:] = False
            return np.zeros(len(self.possible_agents), dtype=bool)
        return self._bring_in()

    def _observations(self, keys: list[str], pool: tuple) -> dict[str, np.ndarray]:
        """float32 observations of the named agents (see the module docstring); `pool` is `_pool()`."""
        if not keys:
            return {}
        cfg = self.config
        idx = np.array([self._index[name] for name in keys])
        own = self._state[idx]  # (M, 4)
        pool, pool_owner = pool[0], pool[1]
        scale = np.array([cfg.airspace.radius, cfg.airspace.radius, cfg.airspace.ceiling])
        k = min(cfg.k_nearest, pool.shape[0])
        # Relative states of the goal (slot 0) and the k nearest others (slots 1..k), body frame.
        rel = np.empty((len(keys), 1 + k, 4))
        rel[:, 0] = self.goals[idx] - own
        present = np.ones((len(keys), 1 + k), dtype=bool)
        if k:
            others = pool[None, :, :] - own[:, None, :]  # (M, P, 4)
            dxy = np.hypot(others[..., 0], others[..., 1])
            dxy[pool_owner[None, :] == idx[:, None]] = np.inf  # not oneself
            order = np.argsort(dxy, axis=1, kind="stable")[:, :k]  # (M, k)
            rel[:, 1:] = np.take_along_axis(others, order[..., None], axis=1)
            present[:, 1:] = np.isfinite(np.take_along_axis(dxy, order, axis=1))
        cos, sin = np.cos(own[:, 3])[:, None], np.sin(own[:, 3])[:, None]
        body = np.empty((len(keys), 1 + k, 6))  # forward, left, up, cos dphi, sin dphi, present
        body[..., 0] = (cos * rel[..., 0] + sin * rel[..., 1]) / scale[0]
        body[..., 1] = (cos * rel[..., 1] - sin * rel[..., 0]) / scale[1]
        body[..., 2] = rel[..., 2] / scale[2]
        body[..., 3], body[..., 4] = np.cos(rel[..., 3]), np.sin(rel[..., 3])
        body[..., 5] = present
        body[~present] = 0.0

        obs = np.zeros((len(keys), observation_size(cfg.k_nearest)))
        obs[:, 0:3] = own[:, :3] / scale
        obs[:, 3], obs[:, 4] = cos[:, 0], sin[:, 0]
        obs[:, 5:10] = body[:, 0, :5]
        obs[:, 10:13] = body[:, 0, :3] * scale / np.asarray(GOAL_SCALE)
        obs[:, N_OWN : N_OWN + 6 * k] = body[:, 1:].reshape(len(keys), -1)
        obs[:, -1] = (cfg.max_cycles - self.cycles) / cfg.max_cycles
        obs = np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)
        return {name: obs[m] for m, name in enumerate(keys)}

    def _infos(self, keys: list[str], rewards: dict[str, dict[str, float]], pool: tuple) -> dict[str, dict]:
        """Infos of the named agents; `rewards` holds the parts of those that acted."""
        if not keys:
            return {}
        idx = np.array([self._index[name] for name in keys])
        own = self._state[idx]
        pool, pool_owner, pool_names, pool_vel = pool
        cfg = self.config
        lost = separation_lost(own[:, None, :3], pool[None, :, :3], cfg.separation_xy, cfg.separation_z)
        itself = pool_owner[None, :] == idx[:, None]
        lost &= ~itself
        losses: list[list[str]] = [[] for _ in keys]
        for m, j in zip(*np.nonzero(lost)):  # few pairs: cheaper than a search per agent
            losses[m].append(pool_names[j])
        pred = cpa_pairs(own[:, :3], self._vel[idx], pool[:, :3], pool_vel, cfg.conflict_lookahead,
                         cfg.separation_xy, cfg.separation_z)
        conflicts: list[list[dict]] = [[] for _ in keys]
        for m, j in zip(*np.nonzero(pred.conflict & ~itself)):
            conflicts[m].append({
                "with": pool_names[j], "time_to_loss": float(pred.t_in[m, j]), "time_to_cpa": float(pred.t_cpa[m, j]),
                "distance_at_cpa": float(pred.d_cpa[m, j]), "dz_at_cpa": float(pred.dz_cpa[m, j]),
            })
        masks = self.action_masks(own)
        dist = np.linalg.norm(self.goals[idx, :3] - own[:, :3], axis=1).tolist()
        now = self.time
        infos = {}
        for m, (name, a) in enumerate(zip(keys, idx.tolist())):
            flight = self.flights[self.agent_flights[a]]
            infos[name] = {
                "callsign": flight.callsign,
                "icao24": flight.icao24,
                "distance_to_goal": dist[m],
                "goal_reached": self._outcome[a] == "goal",
                "outcome": self._outcome[a],
                "rewards": rewards.get(name) or dict.fromkeys(PARTS, 0.0),
                "separation_losses": tuple(losses[m]),
                "predicted_conflicts": tuple(sorted(conflicts[m], key=lambda c: c["time_to_loss"])),
                "action_mask": masks[m],
                "time": now,
            }
        return infos

    # -- internals -----------------------------------------------------------------------

    def _pool(self) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray]:
        """Everything airborne now: (P, 4) states, (P,) owning agent index (-1 replayed), names,
        (P, 3) velocities (m/s)."""
        live = np.flatnonzero(self._alive)
        rs = self._replay_at(self._k)
        on = np.flatnonzero(~np.isnan(rs[:, 0]))
        pool = np.concatenate([self._state[live], rs[on]])
        owner = np.r_[live, np.full(on.size, -1)]
        names = [self.possible_agents[a] for a in live] + [self.replay_names[r] for r in on]
        k = min(self._k, self._replay_vel.shape[1] - 1)
        vel = np.concatenate([self._vel[live], self._replay_vel[on, k]])
        return pool, owner, names, vel

    def _heading_velocity(self, states: np.ndarray) -> np.ndarray:
        """(N, 3) level flight along the bearing at the model's speed: an agent's velocity before its first step."""
        v = np.zeros((states.shape[0], 3))
        v[:, 0] = self.model.speed * np.cos(states[:, 3])
        v[:, 1] = self.model.speed * np.sin(states[:, 3])
        return v

    def _bring_in(self) -> np.ndarray:
        """Agents whose appearance tick is now come alive; when none is airborne but some are
        still to come, the clock skips ahead to the next one.  -> (A,) bool of the new ones"""
        pending = ~self._alive & ~self._done & (self._appear >= self._k)
        if not self._alive.any() and pending.any() and not (pending & (self._appear == self._k)).any():
            self._k = int(self._appear[pending].min())
        new = pending & (self._appear == self._k)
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
        return arc_step(rep, ctrl[:, 0], ctrl[:, 1], ctrl[:, 2], t).reshape(states.shape[0], n, 4)

    def _separation_rate(self, acting: np.ndarray, samples: np.ndarray, sep: SeparationCylinders) -> np.ndarray:
        """J_o at each sample against every other aircraft in the env this step.  -> (A, n)

        Other agents move along their own primitive (their samples are the truth), replayed
        aircraft linearly between ticks; the cylinder itself is `SeparationCylinders.values`.
        """
        frac = self._sample_times / self.config.dt  # (n,)
        rs0, rs1 = self._replay_at(self._k - 1)[:, :3], self._replay_at(self._k)[:, :3]
        replay_paths = rs0[:, None, :] + (rs1 - rs0)[:, None, :] * frac[None, :, None]  # (R, n, 3)
        times = self.time - self.config.dt + self._sample_times  # (n,) UNIX s of the samples
        out = np.zeros(samples.shape[:2])
        for m in range(acting.size):
            others = np.concatenate([np.delete(samples[:, :, :3], m, axis=0), replay_paths])  # (K, n, 3)
            cyl = replace(sep, clock=times, positions=np.ascontiguousarray(others))
            out[m] = cyl.values(samples[m], times)
        return out

    def _goal_hits(self, acting: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """Which sample points of each primitive lie in the agent's goal region.  -> (A, n) bool"""
        return in_goal_region(samples, self.goals[acting][:, None, :], self.config.goal_tolerance)

    def _record_trails(self) -> None:
        if self.render_mode is None:
            return
        names, states, _ = self.airborne()
        for name, s in zip(names, states):
            trail = self._trails.setdefault(name, [])
            trail.append(s[:3].copy())
            del trail[: -self.config.trail_length]


def _integer_action(name: str, action: Any) -> int:
    """A primitive index from a Python or numpy integer (a 0-d or one-element integer array too)."""
    if isinstance(action, np.ndarray) and action.size == 1 and np.issubdtype(action.dtype, np.integer):
        return int(action.reshape(-1)[0])
    if isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)):
        return int(action)
    raise ValueError(f"action for {name} must be an integer primitive index, got {action!r} ({type(action).__name__})")


class _FinishedAgentsTakeNone(BaseWrapper):
    """AEC: a finished agent's last turn takes None (PettingZoo's protocol); anything else is named."""

    def step(self, action) -> None:
        agent = self.agent_selection
        if (self.terminations[agent] or self.truncations[agent]) and action is not None:
            raise ValueError(f"{agent} has finished: step it with None (PettingZoo's AEC protocol), got {action!r}")
        super().step(action)


def parallel_env(config: ArrivalsConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any) -> ArrivalsParallelEnv:
    """The arrivals ParallelEnv; keywords are ArrivalsConfig fields."""
    return ArrivalsParallelEnv(config, render_mode=render_mode, **kwargs)


def raw_env(config: ArrivalsConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any):
    """The AEC version, converted from the ParallelEnv."""
    return parallel_to_aec(parallel_env(config, render_mode=render_mode, **kwargs))


def env(config: ArrivalsConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any):
    """The AEC version with PettingZoo's standard wrappers (order enforcing, bounds checks)."""
    aec = _FinishedAgentsTakeNone(raw_env(config, render_mode=render_mode, **kwargs))
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)
