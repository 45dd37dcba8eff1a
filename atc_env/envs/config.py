"""What an arrivals episode replays and how agents fly in it: `ArrivalsConfig`, and window starts
as UNIX seconds (`start_seconds`) or text (`iso_utc`).

The fields are documented in atc_env/envs/arrivals.py's docstring (the env card) and beside them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from atc_env.airspace import Airspace
from atc_env.costs import Cost
from atc_env.dynamics import DubinsAirplane
from atc_env.envs.limits import check_settings, unix_start
from atc_env.separation import LOOKAHEAD, SEPARATION_XY, SEPARATION_Z


@dataclass(frozen=True)
class ArrivalsConfig:
    """What an arrivals episode replays and how agents fly in it."""

    airport: str = "LFPG"  # ICAO code
    # OpenSky-style state vectors (csv, csv.gz, parquet); None: embedded sample
    path: str | None = None
    # window start, UNIX s or ISO 8601 UTC; None: see atc_env/envs/arrivals.py
    start: float | str | None = None
    # s, window length: flights airborne in [start, start + duration] take part
    duration: float = 3600.0
    # n arrivals of the window, or callsigns/icao24/indices
    agents: int | str | tuple[int | str, ...] = 3
    # every agent airborne from reset (False: agents appear as their flights begin)
    fixed_agents: bool = True
    replay_others: bool = True  # replay the window's other flights from the recording
    dt: float = 30.0  # s per step (one motion primitive)
    # m/s, speeds an agent may also fly below the model's 100 m/s (15 more actions each, after the
    # first 15); () keeps the 15 constant-speed actions (atc_env/dynamics.py)
    slow_speeds: tuple[float, ...] = ()
    max_cycles: int = 240  # steps per episode
    k_nearest: int = 4  # other aircraft in each observation
    cost: Cost | None = None  # None: path length only
    # accept a cost learned at another airport than `airport` (Cost.airport)
    allow_other_airport: bool = False
    reward_scale: float = 1e-3  # reward per metre of cost-weighted path (1e-3: per km)
    shaping_gamma: float | None = None  # potential-based shaping with this discount; None: off
    # (states (N, 4), goals (N, 4)) -> (N,) upper bounds on the cost to go (m, (1 + J)-weighted);
    # the terminal charge and shaping potential take their minimum with the Dubins bound
    # (atc_env/envs/rewards.py); None: the Dubins bound alone
    cost_to_go: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    # (states (N, 4), goals (N, 4)) -> (N,) estimates of the cost to go (m) for the shaping
    # potential Phi = -reward_scale * potential; any function keeps the optimal policies
    # (atc_env/envs/rewards.py); None: the terminal charge (`cost_to_go`)
    potential: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    goal_tolerance: tuple[float, float, float, float] = (500.0, 500.0, 25.0, 0.125)  # m, m, m, rad
    airspace: Airspace = Airspace()  # leaving it truncates; also the observation scale
    # std of agents' start states
    start_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    separation_xy: float = SEPARATION_XY  # m, horizontal separation minimum (3 NM)
    separation_z: float = SEPARATION_Z  # m, vertical separation minimum (1,000 ft)
    conflict_lookahead: float = LOOKAHEAD  # s, horizon of the predicted conflicts in the infos
    render_size: int = 600  # px, square frame
    # m from the airport to the frame's edge (the data crop is 60 NM)
    render_radius: float = 110_000.0
    trail_length: int = 20  # past positions drawn per aircraft

    def __post_init__(self) -> None:
        check_settings(
            {f.name: getattr(self, f.name) for f in fields(self)}
        )  # types and ranges (atc_env/envs/limits.py)
        if isinstance(self.airspace, dict):
            object.__setattr__(self, "airspace", Airspace(**self.airspace))
        if not isinstance(self.airspace, Airspace):
            raise TypeError(
                "airspace must be an atc_env.airspace.Airspace or a dict of its fields, "
                f"got {self.airspace!r}"
            )
        if isinstance(self.agents, str):
            object.__setattr__(self, "agents", (self.agents,))  # one callsign, not its letters
        elif isinstance(self.agents, list):
            object.__setattr__(self, "agents", tuple(self.agents))
        if self.cost is not None and not isinstance(self.cost, Cost):
            hint = (
                f"irl.load_cost({str(self.cost)!r})"
                if isinstance(self.cost, (str, Path))
                else "irl.load_cost(DIR)"
            )
            raise TypeError(
                "cost must be an atc_env.costs.Cost or None (path length only), "
                f"got {type(self.cost).__name__} "
                f"{self.cost!r}; load a trained model with {hint}"
            )
        learned_at = getattr(self.cost, "airport", None)
        if (
            learned_at is not None
            and not self.allow_other_airport
            and learned_at.upper() != str(self.airport).strip().upper()
        ):
            raise ValueError(
                f"cost was learned at {learned_at}, this env flies {self.airport}: "
                f"its cells lie in {learned_at}'s frame; load a model of {self.airport}, "
                "or set allow_other_airport=True"
            )
        object.__setattr__(self, "slow_speeds", tuple(self.slow_speeds))
        DubinsAirplane(dt=self.dt, slow_speeds=self.slow_speeds)  # its errors name a bad speed

    @classmethod
    def build(
        cls, config: "ArrivalsConfig | dict | None" = None, **overrides: Any
    ) -> "ArrivalsConfig":
        """A config from an ArrivalsConfig, a dict of fields (highway-env's `config=`) or None,
        with keyword overrides; unknown names are an error listing the known ones."""
        if config is None:
            config = {}
        if isinstance(config, ArrivalsConfig):
            config = {f.name: getattr(config, f.name) for f in fields(cls)}
        if not isinstance(config, dict):
            raise TypeError(
                "config must be an ArrivalsConfig or a dict of its fields, "
                f"got {type(config).__name__}"
            )
        merged = {**config, **overrides}
        known = {f.name for f in fields(cls)}
        unknown = set(merged) - known
        if unknown:
            raise ValueError(
                f"unknown arrivals option(s) {sorted(unknown, key=str)}; known: {sorted(known)}"
            )
        return cls(**merged)

    def to_dict(self) -> dict:
        """The fields as a plain dict (the airspace as its own dict; the cost and the hooks as they
        are)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["airspace"] = asdict(self.airspace)
        return out


def start_seconds(start: float | str | None, name: str = "start") -> float | None:
    """A window start as UNIX seconds (ISO strings without a zone are UTC), between 1990 and 2100;
    anything else is an error naming `name` (atc_env/envs/limits.py)."""
    return unix_start(start, name)


def iso_utc(t: float) -> str:
    """UNIX s as ISO 8601 UTC text (error messages name window starts so)."""
    return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
