"""ARA* (Likhachev, Gordon & Thrun 2004) over the Dubins airplane primitives, compiled with numba.

`plan(start, goal, cost, config)` is the whole public surface;
`planners.search.config.PlannerConfig` holds every setting. This module checks the input; the
search of one plan is `planners.search.anytime.AnytimeSearch`. The search, in the manner of
Hybrid A*:
- States are continuous and propagated exactly; the lattice cell (`atc_env.dynamics.Lattice`,
  125 m, 125 m, 50 m, 0.05 rad), plus the step depth when the cost depends on time, only
  detects duplicates (`planners.search.cells`).
- Edge cost: the sum over the primitive's `samples` sample intervals of the exact 3-D chord
  between consecutive sample points times (1 + J) at the interval's end, exactly the rule of
  `Cost.path_cost` on `PlanResult.dense()`.
- Goal region (default +-500 m, +-500 m, +-25 m, +-0.125 rad) tested at every sample point;
  the path ends at the first sample inside (the last action of a plan is flown for
  `final_samples` of its `samples` sample intervals). Successors outside the airspace
  (`atc_env.airspace`) are dropped, so every plan is one the environments let an agent fly.
- Heuristic: `planners.heuristics.kernels` (admissible lower bounds combined by max, with the
  heading-aware cost-to-go under a routing cost by default). Ties in f = g + eps h go to the
  larger g.
- Greedy first pass (under a routing cost, by default): keyed g + greedy_eps max(h, (1 +
  default) L), L the metres still to fly. Off the learned corridors every metre costs ~101, so
  pricing the metres to go at that rate finds a first solution like the path-length planner
  does. It proves only cost / min over OPEN and INCONS of (g + h) (recorded as that pass's
  epsilon).
- Guided passes (`guided_eps`, one pass per weight): keyed g + w max(h, guide), the guide the
  cost-to-go tables' estimate along the learned corridors; each starts with the best solution
  so far as its incumbent, so it can only improve on it.
- ARA* passes from eps_initial down to eps_final (with `eps_below_bound`, each starting no
  higher than one step below the bound proven so far); states improved after their expansion wait
  in INCONS and join OPEN at the next pass. The last pass (eps = 1) re-opens them instead, so
  it is plain A* with re-expansions, optimal with the cell-wise (not consistent) bounds.
- Budgets: the compiled loop runs chunks of expansions; Python checks the wall clock between
  chunks. An expansion budget makes a plan deterministic.

The proven bound `epsilon` is min(eps of the last finished pass, cost / min over OPEN and
INCONS of g + h) (as SBPL reports it). Like every Hybrid A*, the optimum it refers to is that
of the search with cell-wise replacement; on a lattice fine enough that only identical states
share a cell, it is the exact optimum over primitive sequences (tests check this against a
plain Dijkstra).
"""

from __future__ import annotations

import math

import numpy as np

from atc_env.airspace import Airspace
from atc_env.costs import Cost, SeparationCylinders
from atc_env.routing import PAPER_ROUTING_RESOLUTION, RoutingGrid
from atc_env.grid import Grid, wrap_angle
from planners.heuristics.kernels import full_heuristic, heuristic_params
from planners.search.anytime import AnytimeSearch
from planners.search.config import PlannerConfig
from planners.search.result import PlanResult

__all__ = ["check_cost", "heuristic", "plan", "planner_config"]


def plan(
    start: np.ndarray,
    goal: np.ndarray,
    cost: Cost | None = None,
    config: PlannerConfig | None = None,
    *,
    t0: float = 0.0,
    **settings,
) -> PlanResult:
    """Plan from `start` to the region around `goal` (states (x, y, z, phi), m and rad).

    `config` defaults to the search settings the cost carries (a trained model's, from
    `irl.load_cost`) or `PlannerConfig()`; keyword `settings` override single fields
    (`time_limit=5.0`, `max_expansions=150_000`, ...). `t0` is the UNIX time of the start (for
    a separation cost). Returns the best solution found within the budgets, or a result with
    `timed_out` and no states.
    """
    cost = check_cost(cost)
    config = planner_config(cost, config, **settings)
    start = _check_state("start", start, config.airspace)
    goal = _check_state("goal", goal, config.airspace)
    if not (isinstance(t0, (int, float, np.floating, np.integer)) and math.isfinite(t0)):
        raise ValueError(f"t0 must be a finite UNIX time in seconds, got {t0!r}")
    _warm_up()
    return AnytimeSearch(start, goal, cost, config, float(t0)).run()


def planner_config(
    cost: Cost | None, config: PlannerConfig | None = None, **settings
) -> PlannerConfig:
    """The configuration `plan` uses: `config`, else the cost's search settings, else the
    defaults; then `settings` applied.  One place builds planner settings."""
    if config is None:
        carried = getattr(cost, "planner_settings", None) if cost is not None else None
        config = PlannerConfig.from_json(dict(carried)) if carried else PlannerConfig()
    elif not isinstance(config, PlannerConfig):
        raise ValueError(
            f"config must be a planners.search.config.PlannerConfig, got {type(config).__name__}"
        )
    return config.replace(**settings) if settings else config


def heuristic(
    states: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    cost: Cost | None = None,
    config: PlannerConfig | None = None,
    **settings,
) -> np.ndarray:
    """The planner's heuristic (a lower bound of the cost to the region) at states.
    (N, 4) -> (N,)"""
    cost = check_cost(cost)
    config = planner_config(cost, config, **settings)
    hp, grid3d, heading, _, _ = heuristic_params(
        np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64), cost, config
    )
    s = np.atleast_2d(np.asarray(states, dtype=np.float64))
    return np.array(
        [full_heuristic(r[0], r[1], r[2], float(wrap_angle(r[3])), hp, grid3d, heading) for r in s]
    )


def check_cost(cost) -> Cost:
    """`cost` as a Cost (None: path length only); anything else is an error naming irl.load_cost."""
    if cost is None:
        return Cost()
    if not isinstance(cost, Cost):
        raise ValueError(
            f"cost must be an atc_env.costs.Cost or None, got {type(cost).__name__}"
            " (a trained model folder loads with irl.load_cost(DIR))"
        )
    return cost


def _check_state(name: str, value, airspace: Airspace) -> np.ndarray:
    s = np.asarray(value, dtype=np.float64)
    if s.shape != (4,):
        raise ValueError(f"{name} must be a state (x, y, z, phi), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{name} contains NaN or infinite values: {s}")
    airspace.require(name, s)
    s = s.copy()
    s[3] = float(wrap_angle(s[3]))
    return s


_WARM = False


def _warm_up() -> None:
    """Compile (or load from cache) every kernel once, outside any plan's clock."""
    global _WARM
    if _WARM:
        return
    _WARM = True
    start = np.array([0.0, 0.0, 1000.0, 0.0])
    goal = np.array([6000.0, 0.0, 1000.0, 0.0])
    routing = RoutingGrid.from_weights(
        Grid(PAPER_ROUTING_RESOLUTION).key(start[None]), np.array([1.0])
    )
    sep = SeparationCylinders(np.array([0.0, 100.0]), np.zeros((1, 2, 3)))
    for cost in (Cost(), Cost(routing=routing, separation=sep)):
        config = PlannerConfig(time_limit=None, max_expansions=50, eps_initial=1.4)
        AnytimeSearch(start, goal, cost, config, 0.0).run()
