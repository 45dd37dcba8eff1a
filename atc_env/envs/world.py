"""The arrivals world: the window's recorded flights, their replay, and the agents flying in it.

A `World` holds what an arrivals env simulates, apart from its spaces, rewards and infos: the
recorded arrivals (loaded once per process), the time window and the flights in it, the replayed
aircraft tabulated on the episode clock (states and radar-like velocities), the agents' flights,
first states and goals, and while an episode runs the agents' states and velocities, which are
alive, done or still to come, and the clock tick. Agents move along the Dubins airplane's motion
primitives (`fly`); the goal test is `atc_env.airspace.in_goal_region` at the primitive's sample
points.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np

from atc_env.airspace import Airspace, in_goal_region
from atc_env.costs import SeparationCylinders
from atc_env.data.load import load_arrivals
from atc_env.dynamics import DubinsAirplane, arc_step
from atc_env.envs.config import ArrivalsConfig, iso_utc
from atc_env.envs.limits import MAX_REPLAY_BYTES
from atc_env.units import wrap_angle


@functools.lru_cache(maxsize=8)
def cached_arrivals(airport: str, path: str | None) -> tuple:
    """Arrivals loaded once per process (load_arrivals caches on disk across processes)."""
    return tuple(load_arrivals(airport, path))


def resolve_flights(flights, pool: np.ndarray, names) -> np.ndarray:
    """Flight indices of callsigns, icao24 codes or indices, looked up among `pool`, by start
    time."""
    chosen = []
    for name in names:
        if isinstance(name, (int, np.integer)):
            if not 0 <= int(name) < len(flights):
                raise ValueError(f"agent flight index {name} outside 0..{len(flights) - 1}")
            if int(name) not in pool:
                raise ValueError(
                    f"flight {name} ({flights[int(name)].callsign}) is not in the time window"
                )
            chosen.append(int(name))
            continue
        hits = [int(i) for i in pool if name in (flights[i].callsign, flights[i].icao24)]
        if not hits:
            raise ValueError(f"no flight with callsign or icao24 {name!r} in the time window")
        chosen.append(hits[0])
    return np.array(sorted(set(chosen), key=lambda i: flights[i].t0), dtype=np.int64)


class World:
    """The recorded flights of `config`'s airport and data, a window of them, and its agents.

    `configure` chooses a window and its agents; `restart` starts an episode in it; `fly` moves
    the agents one primitive. Agents are indexed 0..A-1 in `possible_agents` order, replayed
    aircraft 0..R-1 in `replay_names` order; `k` counts clock ticks from `start`.
    """

    def __init__(self, config: ArrivalsConfig) -> None:
        self.dt = config.dt
        self.fixed_agents = config.fixed_agents
        self.replay_others = config.replay_others
        self.airport = config.airport
        self.goal_tolerance = config.goal_tolerance
        self.model = DubinsAirplane(dt=config.dt, slow_speeds=config.slow_speeds)
        self.controls = self.model.controls  # (n_actions, 3) turn, climb, speed
        self.sample_times = (
            self.model.dt * np.arange(1, self.model.samples + 1) / self.model.samples
        )
        self.flights = cached_arrivals(config.airport, config.path)
        if not self.flights:
            raise ValueError(
                f"no arrivals at {config.airport} in {config.path or 'the embedded sample'}"
            )
        self.t0 = np.array(
            [f.t0 for f in self.flights]
        )  # (F,) UNIX s, each flight's first recorded time
        self.t1 = np.array([f.t1 for f in self.flights])  # (F,) UNIX s, its last

    # -- the window -----------------------------------------------------------------------

    def configure(self, start: float | None, agents, duration: float) -> None:
        """Choose the window's flights, the agents among them, and tabulate the replay."""
        if start is None:
            start = self.default_start(agents)
        members = np.flatnonzero((self.t1 >= start) & (self.t0 <= start + duration))
        members = members[np.argsort(self.t0[members], kind="stable")]
        if members.size == 0:
            raise ValueError(
                f"no arrival is airborne between {iso_utc(start)} and {iso_utc(start + duration)}"
            )
        self.start = float(start)
        self.members = members  # flight indices of the window, by start time
        self.agent_flights = self.choose_agents(members, agents)
        others = (
            np.setdiff1d(members, self.agent_flights)
            if self.replay_others
            else np.zeros(0, np.int64)
        )
        self.replay_flights = others[np.argsort(self.t0[others], kind="stable")]
        self.possible_agents = [f"aircraft_{i}" for i in self.agent_flights]
        self.replay_names = [f"aircraft_{i}" for i in self.replay_flights]
        self.index = {name: a for a, name in enumerate(self.possible_agents)}

        # Replay table on the episode clock start + k dt, long enough for every recording.
        last = max([self.t1[i] for i in members] + [start])
        n_clock = int(math.ceil((last - start) / self.dt)) + 2
        need = len(self.replay_flights) * n_clock * 2 * 4 * 8  # states and velocities, float64
        if need > MAX_REPLAY_BYTES:
            raise ValueError(
                f"the window replays {len(self.replay_flights)} flights "
                f"over {n_clock:,} ticks of dt={self.dt:g} s, "
                f"{need / 2**30:.1f} GiB of tables "
                f"(at most {MAX_REPLAY_BYTES / 2**30:.0f} GiB): shorten duration "
                f"({duration:g} s) or lengthen dt"
            )
        self.clock = start + self.dt * np.arange(n_clock)
        self.replay_states = np.full((len(self.replay_flights), n_clock, 4), np.nan)
        for r, i in enumerate(self.replay_flights):
            flight = self.flights[i]
            on = (self.clock >= flight.t0) & (self.clock <= flight.t1)
            if on.any():
                self.replay_states[r, on] = flight.state_at(self.clock[on])
        # Velocities of the replayed aircraft at each tick: the displacement since the previous
        # tick (what a radar track knows), the next one at a recording's first tick.
        pos = self.replay_states[:, :, :3]
        back = np.full_like(pos, np.nan)
        back[:, 1:] = np.diff(pos, axis=1) / self.dt
        if n_clock > 1:
            first = np.isnan(back[..., 0])
            back[:, :-1][first[:, :-1]] = back[:, 1:][first[:, :-1]]
        self.replay_velocities = back

        # Each agent appears at the first clock tick inside its recording (tick 0 if it began
        # earlier).
        self.appear = np.array(
            [
                max(0, int(math.ceil((self.t0[i] - start) / self.dt - 1e-9)))
                for i in self.agent_flights
            ],
            dtype=np.int64,
        )
        self.first_state = np.zeros((len(self.agent_flights), 4))
        for a, i in enumerate(self.agent_flights):
            t = min(start + self.appear[a] * self.dt, self.t1[i])
            self.first_state[a] = self.flights[i].state_at(np.array([t]))[0]
        self.goals = np.array([self.flights[i].states[-1] for i in self.agent_flights]).reshape(
            -1, 4
        )

        self.states = self.first_state.copy()  # (A, 4) the agents' states now
        self.velocities = self.heading_velocity(self.first_state)  # (A, 3) m/s, over the last step
        self.alive = np.zeros(len(self.possible_agents), dtype=bool)
        self.done = np.zeros(len(self.possible_agents), dtype=bool)
        self.outcomes: list[str | None] = [None] * len(self.possible_agents)
        self.k = 0
        self.cycles = 0

    def airborne_at(self, t: float) -> np.ndarray:
        """(F,) bool: flights airborne at t with at least one step of recording left."""
        return (self.t0 <= t) & (self.t1 >= t + self.dt)

    def default_start(self, agents) -> float:
        """The window start when none is given: the first arrival's start, or (fixed agents) the
        first moment the requested agents are airborne together."""
        first = float(self.t0.min())
        if not self.fixed_agents:
            return first
        if isinstance(agents, tuple):
            every = np.arange(len(self.flights))
            named = resolve_flights(self.flights, every, agents)
            start = float(self.t0[named].max())
            late = [self.flights[i].callsign for i in named if not self.airborne_at(start)[i]]
            if late:
                raise ValueError(
                    f"flights {late} land before {iso_utc(start)}, "
                    "when the last named agent appears: they are never airborne together; "
                    "pass fixed_agents=False to let agents appear over the window"
                )
            return start
        if agents == 0:
            return first
        counts = np.array([self.airborne_at(t).sum() for t in np.sort(self.t0)])
        enough = np.flatnonzero(counts >= agents)
        if enough.size == 0:
            raise ValueError(
                f"agents={agents}, but at most {counts.max()} arrivals at {self.airport} "
                f"are airborne at once; ask for at most {counts.max()}, "
                "or pass fixed_agents=False to let agents appear over the window"
            )
        return float(np.sort(self.t0)[enough[0]])

    def choose_agents(self, members: np.ndarray, agents) -> np.ndarray:
        """Flight indices flown by agents, by start time."""
        pool = members[self.airborne_at(self.start)[members]] if self.fixed_agents else members
        where = (
            f"airborne at the window start {iso_utc(self.start)}"
            if self.fixed_agents
            else "in the time window"
        )
        if isinstance(agents, tuple):
            chosen = resolve_flights(self.flights, members, agents)
            missing = [self.flights[i].callsign for i in chosen if i not in pool]
            if missing:
                raise ValueError(
                    f"agent flights {missing} are not {where}; choose another start, "
                    "or pass fixed_agents=False to let agents appear when their flights begin"
                )
            return chosen
        if agents > pool.size:
            more = (
                "; or pass fixed_agents=False to let agents appear over the window "
                f"({members.size} arrivals)"
                if self.fixed_agents
                else ""
            )
            raise ValueError(
                f"agents={agents}, but only {pool.size} arrivals are {where}: "
                f"ask for at most {pool.size}{more}"
            )
        return pool[: int(agents)]

    # -- an episode -----------------------------------------------------------------------

    @property
    def time(self) -> float:
        """The simulation clock now, UNIX s."""
        return float(self.start + self.k * self.dt)

    def restart(self, rng: np.random.Generator, noise: np.ndarray) -> np.ndarray:
        """Back to the window start, each agent at its first state plus normal noise of std `noise`
        (4,); the agents airborne then come alive.  -> (A,) bool of those"""
        self.states = self.first_state + rng.normal(size=self.first_state.shape) * noise
        self.states[:, 3] = wrap_angle(self.states[:, 3])
        self.velocities = self.heading_velocity(self.states)
        self.alive[:] = False
        self.done[:] = False
        self.outcomes = [None] * len(self.possible_agents)
        self.k = 0
        self.cycles = 0
        return self.bring_in()

    def bring_in(self) -> np.ndarray:
        """Agents whose appearance tick is now come alive; when none is airborne but some are
        still to come, the clock skips ahead to the next one.  -> (A,) bool of the new ones"""
        pending = ~self.alive & ~self.done & (self.appear >= self.k)
        if not self.alive.any() and pending.any() and not (pending & (self.appear == self.k)).any():
            self.k = int(self.appear[pending].min())
        new = pending & (self.appear == self.k)
        self.alive |= new
        return new

    def finish(self, agents: np.ndarray) -> None:
        """The agents (indices) are done: they fly no more."""
        self.done[agents] = True
        self.alive[agents] = False

    def fly(self, acting: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fly each acting agent's primitive and tick the clock; an agent reaching its goal stops at
        the first sample inside it (where a plan ends).  -> samples (A, n, 4), reached (A,) bool"""
        samples = self.propagate(self.states[acting], actions)
        hit = self.goal_hits(acting, samples)  # (A, n)
        reached = hit.any(axis=1)
        first = np.where(reached, np.argmax(hit, axis=1), samples.shape[1] - 1)
        self.velocities[acting] = (samples[:, -1, :3] - self.states[acting, :3]) / self.dt
        self.states[acting] = samples[np.arange(acting.size), first]
        self.k += 1
        self.cycles += 1
        return samples, reached

    def propagate(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """States at the primitive's sample points.  (A, 4), (A,) -> (A, n, 4)

        `DubinsAirplane.sample` with the same numbers, minus its input checks and its per-call
        `controls` table (about 3x slower): this runs every step, on already checked actions.
        """
        n = self.sample_times.size
        rep = np.repeat(states, n, axis=0)
        ctrl = np.repeat(self.controls[actions], n, axis=0)
        t = np.tile(self.sample_times, states.shape[0])
        return arc_step(rep, ctrl[:, 0], ctrl[:, 1], ctrl[:, 2], t).reshape(states.shape[0], n, 4)

    def action_masks(self, states: np.ndarray, airspace: Airspace) -> np.ndarray:
        """int8 (M, n_actions): climbs ending above the ceiling and descents below the floor are
        off."""
        climb = self.controls[None, :, 1]
        end_z = states[:, None, 2] + climb * self.dt
        ok = (end_z <= airspace.ceiling) | (climb <= 0)
        ok &= (end_z >= airspace.floor) | (climb >= 0)
        return ok.astype(np.int8)

    def goal_hits(self, acting: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """Which sample points of each primitive lie in the agent's goal region.  -> (A, n) bool"""
        return in_goal_region(samples, self.goals[acting][:, None, :], self.goal_tolerance)

    def heading_velocity(self, states: np.ndarray) -> np.ndarray:
        """(N, 3) level flight along the bearing at the model's speed: an agent's velocity before
        its first step."""
        v = np.zeros((states.shape[0], 3))
        v[:, 0] = self.model.speed * np.cos(states[:, 3])
        v[:, 1] = self.model.speed * np.sin(states[:, 3])
        return v

    def replay_at(self, k: int) -> np.ndarray:
        """(R, 4) the replayed aircraft at tick k (NaN where not airborne)."""
        if k < self.replay_states.shape[1]:
            return self.replay_states[:, k]
        return np.full((self.replay_states.shape[0], 4), np.nan)

    def airborne(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Everything flying now: names, (M, 4) states, (M,) True for agents."""
        live = np.flatnonzero(self.alive)
        rs = self.replay_at(self.k)
        on = np.flatnonzero(~np.isnan(rs[:, 0]))
        names = [self.possible_agents[a] for a in live] + [self.replay_names[r] for r in on]
        states = np.concatenate([self.states[live], rs[on]])
        is_agent = np.r_[np.ones(live.size, bool), np.zeros(on.size, bool)]
        return names, states, is_agent

    def pool(self) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray]:
        """Everything airborne now: (P, 4) states, (P,) owning agent index (-1 replayed), names,
        (P, 3) velocities (m/s)."""
        live = np.flatnonzero(self.alive)
        rs = self.replay_at(self.k)
        on = np.flatnonzero(~np.isnan(rs[:, 0]))
        pool = np.concatenate([self.states[live], rs[on]])
        owner = np.r_[live, np.full(on.size, -1)]
        names = [self.possible_agents[a] for a in live] + [self.replay_names[r] for r in on]
        k = min(self.k, self.replay_velocities.shape[1] - 1)
        vel = np.concatenate([self.velocities[live], self.replay_velocities[on, k]])
        return pool, owner, names, vel

    def separation_rate(
        self, acting: np.ndarray, samples: np.ndarray, sep: SeparationCylinders
    ) -> np.ndarray:
        """J_o at each sample against every other aircraft in the world this step.  -> (A, n)

        Other agents move along their own primitive (their samples are the truth), replayed
        aircraft linearly between ticks; the cylinder itself is `SeparationCylinders.values`.
        """
        frac = self.sample_times / self.dt  # (n,)
        rs0, rs1 = self.replay_at(self.k - 1)[:, :3], self.replay_at(self.k)[:, :3]
        replay_paths = rs0[:, None, :] + (rs1 - rs0)[:, None, :] * frac[None, :, None]  # (R, n, 3)
        times = self.time - self.dt + self.sample_times  # (n,) UNIX s of the samples
        out = np.zeros(samples.shape[:2])
        for m in range(acting.size):
            others = np.concatenate(
                [np.delete(samples[:, :, :3], m, axis=0), replay_paths]
            )  # (K, n, 3)
            cyl = replace(sep, clock=times, positions=np.ascontiguousarray(others))
            out[m] = cyl.values(samples[m], times)
        return out
