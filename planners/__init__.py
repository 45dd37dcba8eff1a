"""Search for the arrivals: ARA* over the Dubins airplane primitives, its heuristics, and agents
that fly the environments by planning.

    from planners import plan, PlannerConfig
    result = plan(start, goal, cost, PlannerConfig(time_limit=5.0))

- `planners.search`: the anytime search (`arastar.plan`), its settings (`config`), its result
  (`result`), the compiled expansion loop (`kernels`, `heap`, `cells`) and its memory.
- `planners.heuristics`: lower bounds of the cost to the goal region (Dubins airplane, the 3-D
  and heading-aware cost-to-go tables) and their compiled lookups (`kernels`).
- `planners.agents`: `PlannerAgent` (flies an aircraft of the environments), speed control
  (`delays`), the RL look-ahead features (`lookahead`) and the rollout of a window of
  arrivals by planner agents (`rollout`, behind `atc-irl fly`) and the env's planned
  terminal bound (`cost_to_go`, `PlannedCostToGo`).
- `planners.corridor`: `corridor_cost`, a learned-like routing cost for tests and benchmarks.

The names below load on first use (module `__getattr__`), so `import planners` stays light.
"""

from __future__ import annotations

from atc_env import lazy_exports

# public name -> the module that owns it
_OWNERS = {
    "plan": "planners.search.arastar",
    "planner_config": "planners.search.arastar",
    "heuristic": "planners.search.arastar",
    "PlannerConfig": "planners.search.config",
    "DEFAULT_TOLERANCE": "planners.search.config",
    "PlanResult": "planners.search.result",
    "PassRecord": "planners.search.result",
    "release_search_memory": "planners.search.memory",
    "PlannerAgent": "planners.agents.agent",
    "PlannedCostToGo": "planners.agents.cost_to_go",
}

__getattr__, __dir__ = lazy_exports(__name__, _OWNERS)
__all__ = sorted(_OWNERS)
