"""The airspace: where an aircraft may be, for the planner and the environments alike.

One definition, so that a plan the planner returns is a trajectory the environment lets an
agent fly to its goal: the planner never keeps a successor outside it, and the environments
truncate an agent that leaves it. Heights are above the airport elevation (metres); the
floor lies below 0 because barometric finals read -20 to -120 m in the embedded sample
(docs/design.md, "The data pipeline's rules"), so 0 would reject recorded goals.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from atc_env.units import wrap_angle


@dataclass(frozen=True)
class Airspace:
    """A cylinder around the airport: horizontal `radius` (m), `floor` and `ceiling` (m above
    it)."""

    # m; the data crop is 60 NM (111 km), so every recorded start is inside
    radius: float = 130_000.0
    floor: float = -200.0  # m above the airport elevation
    ceiling: float = 15_000.0  # m above the airport elevation

    def __post_init__(self) -> None:
        for name in ("radius", "floor", "ceiling"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise TypeError(f"airspace {name} must be a number of metres, got {value!r}")
            try:
                finite = math.isfinite(value)
            except OverflowError:  # an int no float holds
                finite = False
            if not finite:
                raise ValueError(f"airspace {name} must be finite, got {value!r:.40}")
        if self.radius <= 0:
            raise ValueError(f"airspace radius must be positive, got {self.radius}")
        if self.floor >= self.ceiling:
            raise ValueError(
                f"airspace floor ({self.floor}) must lie below its ceiling ({self.ceiling})"
            )

    @property
    def box(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """(min, max) of x, y, z of the box around the cylinder, metres."""
        r = self.radius
        return (-r, r), (-r, r), (self.floor, self.ceiling)

    def contains(self, states: np.ndarray) -> np.ndarray:
        """Whether positions lie inside (boundary included; NaN is outside).
        (..., >=3) -> (...) bool"""
        s = np.asarray(states, dtype=np.float64)
        return (
            (np.hypot(s[..., 0], s[..., 1]) <= self.radius)
            & (s[..., 2] >= self.floor)
            & (s[..., 2] <= self.ceiling)
        )

    def below_floor(self, states: np.ndarray) -> np.ndarray:
        """(..., >=3) -> (...) bool"""
        return np.asarray(states, dtype=np.float64)[..., 2] < self.floor

    def require(self, name: str, state: np.ndarray) -> None:
        """Raise a ValueError naming `name` when the state lies outside."""
        s = np.asarray(state, dtype=np.float64)
        if not bool(self.contains(s)):
            raise ValueError(
                f"{name} at x={s[0]:.0f} m, y={s[1]:.0f} m, z={s[2]:.0f} m "
                "lies outside the airspace "
                f"(radius {self.radius:.0f} m, floor {self.floor:.0f} m, "
                f"ceiling {self.ceiling:.0f} m); "
                "pass a larger atc_env.airspace.Airspace"
            )

    def to_json(self) -> dict:
        return {"radius": self.radius, "floor": self.floor, "ceiling": self.ceiling}

    @classmethod
    def from_json(cls, data: dict) -> "Airspace":
        return cls(float(data["radius"]), float(data["floor"]), float(data["ceiling"]))


def in_goal_region(states: np.ndarray, goal: np.ndarray, tolerance: np.ndarray) -> np.ndarray:
    """Whether states lie in the goal region: every coordinate within its tolerance of the goal,
    the bearing wrapped (where the envs end an arrival and the planner ends a plan).
    (..., 4), (..., 4) broadcasting, (4,) -> (...) bool"""
    diff = np.asarray(states, dtype=np.float64) - np.asarray(goal, dtype=np.float64)
    diff[..., 3] = wrap_angle(diff[..., 3])
    return np.all(np.abs(diff) <= np.asarray(tolerance, dtype=np.float64), axis=-1)
