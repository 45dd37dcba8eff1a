"""A tight honest cost to go for the arrivals env's terminal charge: the cost of a planned path.

`PlannedCostToGo(cost)` is an `ArrivalsConfig.cost_to_go` hook (atc_env/envs/rewards.py): for
each (state, goal) it plans with `planners.search.arastar.plan` under a fixed expansion budget
(no wall clock, so the same states give the same bounds) and returns the plan's cost, the sum of
chord length x (1 + J) that `Cost.path_cost` charges on `PlanResult.dense()`. A plan is a
primitive sequence the env lets an agent fly (its successors stay in the airspace) that ends in
the goal region, so its cost is an upper bound on the optimal cost to go; where no plan is found
within the budget, or the state lies outside the airspace (an arrival truncated by leaving it),
the answer is +inf and the env's minimum falls back to its Dubins bound.

Only the routing part of the cost is planned under: like the Dubins bound, the bound leaves out
separation, which depends on traffic that will have moved on. Answers are memoised by the exact
(state, goal) pair, so the shaping potential of a state costs one plan, not two.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import replace

import numpy as np

from atc_env.airspace import Airspace
from atc_env.costs import Cost
from atc_env.dynamics import DubinsAirplane
from planners.search.arastar import check_cost, plan, planner_config
from planners.search.config import PlannerConfig

__all__ = ["PlannedCostToGo"]


class PlannedCostToGo:
    """(states (N, 4), goals (N, 4)) -> (N,) costs (m, (1 + J)-weighted) of planned paths to the
    goal regions, +inf where none was found; deterministic.

    `cost`: the env's cost (None: path length; its separation part is dropped). `model`,
    `airspace`, `goal_tolerance`: the env's (None: the planner's defaults, which are the env's
    defaults). `config`: planner settings (None: the cost's, as `plan` chooses them).
    `max_expansions`: the budget of each plan. `cache_size`: answers kept (0: none).
    """

    def __init__(
        self,
        cost: Cost | None = None,
        model: DubinsAirplane | None = None,
        max_expansions: int = 20_000,
        *,
        airspace: Airspace | None = None,
        goal_tolerance: tuple[float, float, float, float] | None = None,
        config: PlannerConfig | None = None,
        cache_size: int = 100_000,
    ) -> None:
        cost = check_cost(cost)
        self.cost = replace(cost, separation=None) if cost.separation is not None else cost
        overrides = {"time_limit": None, "max_expansions": int(max_expansions)}
        for name, value in (
            ("model", model),
            ("airspace", airspace),
            ("goal_tolerance", goal_tolerance),
        ):
            if value is not None:
                overrides[name] = tuple(value) if name == "goal_tolerance" else value
        self.config = planner_config(self.cost, config, **overrides)
        if not (isinstance(cache_size, int) and cache_size >= 0):
            raise ValueError(f"cache_size must be an int >= 0, got {cache_size!r}")
        self.cache_size = cache_size
        self._cache: OrderedDict[bytes, float] = OrderedDict()
        self.plans = 0  # plans searched (cache misses inside the airspace)

    def one(self, state: np.ndarray, goal: np.ndarray) -> float:
        """The cost of a plan from `state` to the region around `goal`, or +inf."""
        s = np.asarray(state, dtype=np.float64).reshape(4)
        g = np.asarray(goal, dtype=np.float64).reshape(4)
        both = np.stack([s, g])
        if not (np.isfinite(both).all() and self.config.airspace.contains(both).all()):
            return math.inf
        key = s.tobytes() + g.tobytes()
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        result = plan(s, g, self.cost, self.config)
        self.plans += 1
        value = math.inf if result.timed_out else float(result.cost)
        if self.cache_size:
            self._cache[key] = value
            if len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return value

    def __call__(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        g = np.atleast_2d(np.asarray(goals, dtype=np.float64))
        if s.shape != g.shape or s.shape[-1] != 4:
            raise ValueError(f"states and goals must both be (N, 4), got {s.shape} and {g.shape}")
        return np.array([self.one(a, b) for a, b in zip(s, g)], dtype=np.float64)

    def __repr__(self) -> str:
        return (
            f"PlannedCostToGo(max_expansions={self.config.max_expansions}, "
            f"routing={self.cost.routing is not None})"
        )
