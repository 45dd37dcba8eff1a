"""What a plan returns: the path, its cost and proven bound, and every anytime pass."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from atc_env.dynamics import DubinsAirplane
from planners.primitives import primitive_offsets, rotate_offsets
from planners.search.refine import refine


@dataclass
class PassRecord:
    """One finished (or interrupted) ARA* pass with a solution."""

    epsilon: (
        float  # proven bound of the pass (its inflation, or cost / min(g + h) for the greedy pass)
    )
    cost: float  # cost of its solution
    seconds: float  # wall time since the start of the plan
    expansions: int  # expansions since the start of the plan
    actions: np.ndarray  # (K,) primitive indices of its solution
    final_samples: int  # sample intervals flown of the last primitive


@dataclass
class PlanResult:
    """A plan: `states[k]` at `times[k]`; the last primitive may stop early (`final_samples`)."""

    states: np.ndarray  # (K+1, 4) x, y, z m, phi rad; the last row is where the goal is reached
    actions: np.ndarray  # (K,) int64 primitive indices
    times: (
        np.ndarray
    )  # (K+1,) UNIX s: t0 + k dt, the last one t0 + (K - 1 + final_samples / samples) dt
    cost: float  # sum of length x (1 + J) charged; inf when timed out
    epsilon: float  # proven suboptimality bound (inf when timed out)
    expansions: int
    seconds: float  # wall time of the plan
    timed_out: bool  # the budget ended before any solution
    passes: list[PassRecord] = field(default_factory=list)
    time_to_first: float = math.inf  # s until the first solution
    # sample intervals of the last primitive flown (== model.samples if whole)
    final_samples: int = 0
    # "optimal", "time", "expansions", "memory", "exhausted", "passes" (max_passes)
    status: str = ""
    model: DubinsAirplane = field(default_factory=DubinsAirplane)
    heuristic_seconds: float = 0.0  # s of `seconds` spent building the heuristic's tables

    @classmethod
    def failure(
        cls,
        model: DubinsAirplane,
        status: str,
        expansions: int = 0,
        seconds: float = 0.0,
        heuristic_seconds: float = 0.0,
    ) -> "PlanResult":
        """No solution within the budget (`timed_out`)."""
        return cls(
            np.empty((0, 4)),
            np.empty(0, dtype=np.int64),
            np.empty(0),
            math.inf,
            math.inf,
            expansions,
            seconds,
            True,
            [],
            math.inf,
            0,
            status,
            model,
            heuristic_seconds,
        )

    def dense(self, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """States and times at the primitives' sample points, start included.  -> (M, 4), (M,)

        With n = model.samples (the default) these are exactly the points the planner charged.
        """
        m = self.model
        n = m.samples if n is None else int(n)
        if n < 1:
            raise ValueError("n must be >= 1")
        if self.states.shape[0] == 0:
            return np.empty((0, 4)), np.empty(0)
        table = primitive_offsets(m, n)
        out = [self.states[:1]]
        times = [self.times[:1]]
        last = len(self.actions) - 1
        for k, a in enumerate(self.actions):
            s = self.states[k]
            pts = rotate_offsets(s, table[a])  # (n, 4)
            ts = self.times[k] + m.dt * np.arange(1, n + 1) / n
            if k == last and self.final_samples < m.samples:
                flown = m.dt * self.final_samples / m.samples
                keep = ts < self.times[k] + flown - 1e-9
                pts = np.vstack([pts[keep], self.states[k + 1][None]])
                ts = np.append(ts[keep], self.times[k + 1])
            out.append(pts)
            times.append(ts)
        return np.vstack(out), np.concatenate(times)

    def refined(self, dt: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """The plan as a smooth dense trajectory: cubic Hermite splines through its states
        (`planners.search.refine.refine`), sampled every `dt` s with every planned time
        included.  -> (M, 4), (M,)"""
        if self.states.shape[0] < 2:
            raise ValueError(
                f"a plan needs two states or more to refine, this one has {self.states.shape[0]} "
                f"({'timed out' if self.timed_out else 'the start is inside the goal region'})"
            )
        return refine(self.states, self.times, dt)
