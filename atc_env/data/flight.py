"""Recorded flights: a `Flight` (arrays in the airport's ENU frame, with its fitted splines),
`Traffic` (flights on one absolute clock, `synchronize`) and `ticks`.

Frame: x, y east/north of the airport reference point (`atc_env.data.geo.ENUFrame`); z is the
altitude minus the airport elevation, not the topocentric up (docs/architecture.md, "Design facts").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy import interpolate

from atc_env.units import wrap_angle


@dataclass(frozen=True, eq=False)
class FlightSplines:
    """Cubic B-splines (FITPACK tck) of x, y, z over tau = t - t_ref."""

    t_ref: float  # UNIX s
    tck: tuple[tuple[np.ndarray, np.ndarray, int], ...]  # x, y, z

    def positions(self, t: np.ndarray) -> np.ndarray:
        """(M,) UNIX s -> (M, 3) m."""
        tau = np.asarray(t, dtype=np.float64) - self.t_ref
        return np.stack([interpolate.splev(tau, tck) for tck in self.tck], axis=-1)

    def states(self, t: np.ndarray) -> np.ndarray:
        """(M,) UNIX s -> (M, 4) [x, y, z, phi]; phi from points 1 s apart around each t."""
        t = np.asarray(t, dtype=np.float64)
        p = self.positions(t)
        ahead = self.positions(t + 0.5)
        behind = self.positions(t - 0.5)
        phi = wrap_angle(np.arctan2(ahead[:, 1] - behind[:, 1], ahead[:, 0] - behind[:, 0]))
        return np.column_stack([p, phi])


@dataclass(eq=False)
class Flight:
    """One recorded arrival in the airport's ENU frame, arrays (N,) float64."""

    callsign: str
    icao24: str
    runway: str | None  # landing runway end ident, e.g. "26L"
    airport: str  # ICAO code
    t: np.ndarray  # UNIX s
    x: np.ndarray  # m east of the airport reference point
    y: np.ndarray  # m north
    z: np.ndarray  # m above the airport elevation (altitude - elevation)
    phi: np.ndarray  # rad CCW from east, [-pi, pi)
    splines: FlightSplines | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        arrays = {
            k: np.ascontiguousarray(getattr(self, k), dtype=np.float64)
            for k in ("t", "x", "y", "z", "phi")
        }
        n = arrays["t"].shape
        for name, a in arrays.items():
            if a.ndim != 1 or a.shape != n:
                raise ValueError(
                    f"Flight {self.callsign}: array {name} has shape {a.shape}, expected {n}"
                )
            setattr(self, name, a)
        if n[0] < 1:
            raise ValueError(f"Flight {self.callsign}: no states")
        if n[0] > 1 and not np.all(np.diff(arrays["t"]) > 0):
            raise ValueError(f"Flight {self.callsign}: times must be strictly increasing")

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def states(self) -> np.ndarray:
        """(N, 4) [x, y, z, phi]."""
        return np.column_stack([self.x, self.y, self.z, self.phi])

    @property
    def t0(self) -> float:
        return float(self.t[0])

    @property
    def t1(self) -> float:
        return float(self.t[-1])

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def state_at(self, t) -> np.ndarray:
        """States at times t (UNIX s): (M,) -> (M, 4); NaN outside [t0, t1]."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if self.splines is not None:
            out = self.splines.states(t)
        else:  # a Flight built from states alone (e.g. a plan): linear in position, bearing from it
            out = np.empty((t.shape[0], 4))
            for j, a in enumerate((self.x, self.y, self.z)):
                out[:, j] = np.interp(t, self.t, a)
            nxt = np.column_stack([np.interp(t + 0.5, self.t, a) for a in (self.x, self.y)])
            prv = np.column_stack([np.interp(t - 0.5, self.t, a) for a in (self.x, self.y)])
            d = nxt - prv
            moving = np.hypot(d[:, 0], d[:, 1]) > 0
            out[:, 3] = np.where(
                moving, np.arctan2(d[:, 1], d[:, 0]), np.interp(t, self.t, np.unwrap(self.phi))
            )
            out[:, 3] = wrap_angle(out[:, 3])
        outside = (t < self.t0 - 1e-9) | (t > self.t1 + 1e-9)
        out[outside] = np.nan
        return out

    def resample(self, dt: float) -> Flight:
        """The same flight every `dt` seconds from t0 (the last sample is at or before t1)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"resample: dt must be a positive number of seconds, got {dt!r}")
        t = ticks(self.t0, self.duration, dt)
        s = self.state_at(t)
        return dataclasses.replace(self, t=t, x=s[:, 0], y=s[:, 1], z=s[:, 2], phi=s[:, 3])


@dataclass(eq=False)
class Traffic:
    """Flights on one absolute clock."""

    clock: np.ndarray  # (T,) UNIX s, multiples of dt
    states: np.ndarray  # (F, T, 4) [x, y, z, phi], NaN where not airborne
    airborne: np.ndarray  # (F, T) bool
    flights: list[Flight]
    dt: float  # s

    @property
    def n_airborne(self) -> np.ndarray:
        """(T,) how many flights are airborne at each tick."""
        return self.airborne.sum(axis=0)


def ticks(t0: float, duration: float, dt: float) -> np.ndarray:
    """Times t0, t0 + dt, ... up to t0 + duration (the last at or before it)."""
    return t0 + dt * np.arange(int(np.floor(duration / dt + 1e-9)) + 1)


def synchronize(flights: list[Flight], dt: float = 30.0) -> Traffic:
    """Put flights on one clock of absolute UNIX seconds, multiples of `dt`."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"synchronize: dt must be a positive number of seconds, got {dt!r}")
    flights = list(flights)
    if not flights:
        raise ValueError("synchronize: no flights given")
    start = np.ceil(min(f.t0 for f in flights) / dt) * dt
    stop = np.floor(max(f.t1 for f in flights) / dt) * dt
    clock = start + dt * np.arange(max(int(round((stop - start) / dt)) + 1, 0))
    states = np.full((len(flights), clock.shape[0], 4), np.nan)
    airborne = np.zeros((len(flights), clock.shape[0]), dtype=bool)
    for i, f in enumerate(flights):
        inside = (clock >= f.t0) & (clock <= f.t1)
        airborne[i] = inside
        if inside.any():
            states[i, inside] = f.state_at(clock[inside])
    return Traffic(clock=clock, states=states, airborne=airborne, flights=flights, dt=float(dt))
