"""The Dubins airplane (paper eq. 1) and the planner's lattice.

State s = (x, y, z, phi): metres east, north, up (above the airport) and the bearing in radians
counter-clockwise from east. The controls are the turn rate u_phi and the climb rate u_z (and,
with `slow_speeds`, the horizontal speed v), held for one primitive of dt seconds:

    x' = v cos(phi),  y' = v sin(phi),  z' = u_z,  phi' = u_phi

v is `speed` unless the model also has slower speeds: an aircraft that must fall in behind
another then slows down instead of flying a detour, as controllers have arrivals do
(docs/design.md, "Keeping separation"). A primitive at a slow speed v flies the same manoeuvre
as the one at `speed`, slower: its turn and climb rates are scaled by v / speed, so it draws the
same arc and climbs at the same gradient and ends v / speed of the way along it. The geometric
limits the planner's lower bounds rest on (the tightest radius, the steepest gradient) are those
of the constant-speed model. A primitive is propagated in closed form (a constant-turn arc), so
states stay continuous and exact; the lattice cell only serves duplicate detection, as in
Hybrid A*. Primitive `a` is `(speed_index * len(turn_rates) + turn_index) * len(climb_rates) +
climb_index`, speed index 0 being `speed`: without slow speeds, `turn_index *
len(climb_rates) + climb_index`. `arc_step_nb` is the same step as a scalar numba kernel for
search loops.

What the lattice would round (tests/envs/test_dynamics.py): an end state lies up to half a cell
(62.5 m, 62.5 m, 25 m, 0.025 rad) from its cell centre; the gentle turn is 0.075 rad = 1.5
bearing cells and a climb 180 m = 3.6 altitude cells, so a pure lattice would fly 0.05 or
0.10 rad and 150 or 200 m instead. The continuous states keep them exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from atc_env.grid import Grid, wrap_angle


@dataclass(frozen=True)
class DubinsAirplane:
    """Dubins airplane parameters; the defaults are the paper's."""

    speed: float = 100.0  # m/s, horizontal (the fastest, when there are slow speeds)
    dt: float = 30.0  # s, duration of one motion primitive
    # rad/s, the primitives' turn rates
    turn_rates: tuple[float, ...] = (-0.025, -0.0025, 0.0, 0.0025, 0.025)
    climb_rates: tuple[float, ...] = (-6.0, 0.0, 6.0)  # m/s, the primitives' climb rates
    samples: int = 10  # points per primitive where costs are charged (300 m apart by default)
    # m/s, further horizontal speeds below `speed`, each a set of primitives
    slow_speeds: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        # NaN compares False with everything, so test for the good case
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"speed must be positive and finite, got {self.speed}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be positive and finite, got {self.dt}")
        if int(self.samples) != self.samples or self.samples < 1:
            raise ValueError(f"samples must be an integer >= 1, got {self.samples}")
        # lists would make the frozen dataclass unhashable; store tuples of floats
        object.__setattr__(self, "turn_rates", tuple(float(w) for w in self.turn_rates))
        object.__setattr__(self, "climb_rates", tuple(float(c) for c in self.climb_rates))
        object.__setattr__(self, "slow_speeds", tuple(float(v) for v in self.slow_speeds))
        if not all(math.isfinite(v) and 0 < v < self.speed for v in self.slow_speeds):
            raise ValueError(
                f"slow_speeds must lie strictly between 0 and speed ({self.speed} m/s), "
                f"got {self.slow_speeds}"
            )
        if len(set(self.slow_speeds)) != len(self.slow_speeds):
            raise ValueError(f"slow_speeds must differ from each other, got {self.slow_speeds}")
        if not self.turn_rates or not self.climb_rates:
            raise ValueError("need at least one turn rate and one climb rate")
        if not all(math.isfinite(w) for w in self.turn_rates + self.climb_rates):
            raise ValueError("turn and climb rates must be finite")

    @property
    def speeds(self) -> tuple[float, ...]:
        """Every horizontal speed of a primitive, m/s: `speed` first."""
        return (self.speed,) + self.slow_speeds

    @property
    def per_speed(self) -> int:
        """Primitives at each speed (indices i per_speed .. (i + 1) per_speed - 1 fly speed i)."""
        return len(self.turn_rates) * len(self.climb_rates)

    @property
    def n_actions(self) -> int:
        return len(self.speeds) * self.per_speed

    @property
    def controls(self) -> np.ndarray:
        """(n_actions, 3) array of (turn_rate, climb_rate, speed) per primitive; at a slow speed
        the turn and climb rates are scaled by speed / `speed` (the same arc, flown slower)."""
        speed, turn, climb = np.meshgrid(
            self.speeds, self.turn_rates, self.climb_rates, indexing="ij"
        )
        scale = speed / self.speed
        return np.stack([(turn * scale).ravel(), (climb * scale).ravel(), speed.ravel()], axis=1)

    @property
    def max_turn_rate(self) -> float:
        return max(abs(w) for w in self.turn_rates)

    @property
    def max_climb_rate(self) -> float:
        return max(abs(c) for c in self.climb_rates)

    @property
    def min_turn_radius(self) -> float:
        """Turning radius at the largest turn rate, metres (the heuristics' Dubins car radius; a
        slow primitive turns on the same radius)."""
        return self.speed / self.max_turn_rate

    @property
    def steepest_climb(self) -> float:
        """Horizontal metres flown per metre of height change at the largest climb rate (a slow
        primitive climbs at the same gradient)."""
        return self.speed / self.max_climb_rate if self.max_climb_rate > 0 else math.inf

    def action_index(self, turn_rate: float, climb_rate: float, speed: float | None = None) -> int:
        """Index of the primitive of the manoeuvre with these rates at `speed` (the rates as
        flown at the model's `speed`; by default at that speed)."""
        controls = self.controls
        v = self.speed if speed is None else speed
        scale = v / self.speed
        matches = np.flatnonzero(
            np.isclose(controls[:, 0], turn_rate * scale)
            & np.isclose(controls[:, 1], climb_rate * scale)
            & np.isclose(controls[:, 2], v)
        )
        if matches.size == 0:
            raise ValueError(
                f"no primitive with turn rate {turn_rate}, climb rate {climb_rate} and speed {v}"
            )
        return int(matches[0])

    def primitive_lengths(self) -> np.ndarray:
        """(n_actions,) exact 3-D path length of each primitive, metres."""
        controls = self.controls
        return np.hypot(controls[:, 2] * self.dt, controls[:, 1] * self.dt)

    def propagate(
        self,
        states: np.ndarray,
        actions: np.ndarray | int,
        duration: float | np.ndarray | None = None,
    ) -> np.ndarray:
        """Exact state after holding each primitive for `duration` seconds (default dt).

        states (N, 4) or (4,), actions (N,) or scalar, duration scalar or (N,); the three
        broadcast together -> (N, 4), or (4,) when all are single.
        """
        s = np.asarray(states, dtype=np.float64)
        if s.shape[-1:] != (4,) or s.ndim > 2:
            raise ValueError(f"states must be (4,) or (N, 4), got shape {s.shape}")
        a_in = np.asarray(actions)
        if not np.issubdtype(a_in.dtype, np.integer):
            if not np.all(a_in == np.round(a_in)):
                raise ValueError("actions must be integer primitive indices")
        a = a_in.astype(np.int64)
        if np.any((a < 0) | (a >= self.n_actions)):
            raise ValueError(f"action outside 0..{self.n_actions - 1}")
        t = np.asarray(self.dt if duration is None else duration, dtype=np.float64)
        single = s.ndim == 1 and a.ndim == 0 and t.ndim == 0
        try:
            n = np.broadcast_shapes(s.shape[:-1], a.shape, t.shape)
        except ValueError:
            raise ValueError(
                f"states {s.shape}, actions {a.shape} and durations {t.shape} do not broadcast"
            ) from None
        n = (1,) if n == () else n
        if len(n) != 1:
            raise ValueError("actions and durations must be scalars or 1-D")
        s = np.broadcast_to(s, n + (4,))
        a = np.broadcast_to(a, n)
        t = np.broadcast_to(t, n)
        controls = self.controls[a]  # one meshgrid per call, not one per column
        out = arc_step(s, controls[:, 0], controls[:, 1], controls[:, 2], t)
        return out[0] if single else out

    def sample(
        self, states: np.ndarray, actions: np.ndarray | int, n: int | None = None
    ) -> np.ndarray:
        """States at k * dt / n, k = 1..n, along each primitive.  (N, 4) -> (N, n, 4)"""
        n = self.samples if n is None else n
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        a = np.broadcast_to(np.asarray(actions, dtype=np.int64), (s.shape[0],))
        times = self.dt * np.arange(1, n + 1) / n  # (n,)
        rep_s = np.repeat(s, n, axis=0)
        rep_a = np.repeat(a, n)
        rep_t = np.tile(times, s.shape[0])
        return self.propagate(rep_s, rep_a, rep_t).reshape(s.shape[0], n, 4)

    def rollout(self, start: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """States visited by a primitive sequence, start included.  (4,), (K,) -> (K + 1, 4)"""
        states = [np.asarray(start, dtype=np.float64)]
        for a in np.asarray(actions, dtype=np.int64):
            states.append(self.propagate(states[-1], a))
        return np.stack(states)

    def rollout_samples(
        self, start: np.ndarray, actions: np.ndarray, n: int | None = None
    ) -> np.ndarray:
        """Dense states along a primitive sequence, start included.  (4,), (K,) -> (K n + 1, 4)"""
        states = self.rollout(start, actions)
        if len(states) == 1:
            return states
        dense = self.sample(states[:-1], np.asarray(actions, dtype=np.int64), n)  # (K, n, 4)
        return np.concatenate([states[:1], dense.reshape(-1, 4)])


def arc_step(
    states: np.ndarray,
    turn_rate: np.ndarray,
    climb_rate: np.ndarray,
    speed: float | np.ndarray,
    t: np.ndarray,
) -> np.ndarray:
    """Closed-form constant-turn motion.  (N, 4), (N,), (N,), scalar or (N,), (N,) -> (N, 4)

    Chord form: the displacement is v t sinc(w t / 2) along the mean bearing phi + w t / 2,
    which is exact for every w, including w = 0, without a division by w.
    """
    half = 0.5 * turn_rate * t
    chord = speed * t * np.sinc(half / np.pi)  # np.sinc(x) = sin(pi x) / (pi x)
    mean_phi = states[:, 3] + half
    out = np.empty_like(states)
    out[:, 0] = states[:, 0] + chord * np.cos(mean_phi)
    out[:, 1] = states[:, 1] + chord * np.sin(mean_phi)
    out[:, 2] = states[:, 2] + climb_rate * t
    out[:, 3] = wrap_angle(states[:, 3] + turn_rate * t)
    return out


@dataclass(frozen=True)
class Lattice(Grid):
    """The planner's lattice (paper resolution): it only detects duplicate states. Where the
    planner may search is the airspace (`atc_env.airspace.Airspace`)."""

    # m, m, m, rad: cells of duplicate detection
    resolution: tuple[float, float, float, float] = (125.0, 125.0, 50.0, 0.05)


@numba.njit(cache=True, inline="always")
def arc_step_nb(
    x: float,
    y: float,
    z: float,
    phi: float,
    turn_rate: float,
    climb_rate: float,
    speed: float,
    t: float,
) -> tuple[float, float, float, float]:
    """Scalar `arc_step` for numba search loops; same chord form, same wrap to [-pi, pi)."""
    half = 0.5 * turn_rate * t
    if abs(half) > 1e-6:
        chord = speed * t * math.sin(half) / half
    else:
        chord = speed * t * (1.0 - half * half / 6.0)  # sinc series: error ~half^4/120 < 1e-25
    mean_phi = phi + half
    new_phi = (phi + turn_rate * t + math.pi) % (2.0 * math.pi) - math.pi
    if new_phi >= math.pi:  # the float modulo can round up to 2 pi
        new_phi -= 2.0 * math.pi
    return (
        x + chord * math.cos(mean_phi),
        y + chord * math.sin(mean_phi),
        z + climb_rate * t,
        new_phi,
    )
