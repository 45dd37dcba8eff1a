"""The anytime search (ARA*, in the manner of Hybrid A*) over the Dubins airplane primitives.

From the top down: `arastar` (plan, planner_config, heuristic: build OPEN, improve the path
pass by pass, reconstruct), `budgets` (the budget-share rules), `config` (`PlannerConfig`),
`result` (`PlanResult`, `PassRecord`), `refine` (spline refinement of a plan), `memory` (the
record arrays, kept per thread), `kernels` (the compiled expansion loop), `heap` (OPEN),
`cells` (the cell table), `primitives` (sample offsets), `memory_hints` (prefetch, borrowed
views). Nothing is imported here: `from planners import plan` is the short way.
"""
