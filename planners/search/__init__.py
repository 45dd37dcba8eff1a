"""The anytime search (ARA*, in the manner of Hybrid A*) over the Dubins airplane primitives.

From the top down: `arastar` (plan, planner_config, heuristic: the input checked),
`anytime` (`AnytimeSearch`: build OPEN, improve the path pass by pass, reconstruct),
`reconstruct` (the plan read back from the records, its bound), `budgets` (the budget-share
rules), `config` (`PlannerConfig`), `result` (`PlanResult`, `PassRecord`), `refine` (spline
refinement of a plan), `memory` (the record arrays, kept per thread), `kernels` (the compiled
expansion loop), `sweeps` (its prefetching sweeps), `open_list` (OPEN and INCONS between
passes), `heap` (OPEN), `cells` (the cell table), `slots` (the layout of the shared arrays),
`memory_hints` (prefetch, borrowed views); the sample offsets are `planners.primitives`.
Nothing is imported here: `from planners import plan` is the short way.
"""
