"""planners/agents/cost_to_go.py: the planned terminal bound is the cost of a flyable plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.airspace import in_goal_region
from atc_env.costs import Cost, SeparationCylinders
from atc_env.envs import arrivals
from atc_env.envs.rewards import cost_to_go_bound
from planners import PlannedCostToGo, plan
from planners.corridor import corridor_cost
from planners.search.config import DEFAULT_TOLERANCE

BUDGET = 20_000


def test_the_bound_is_a_flyable_plans_cost(lfpg_arrivals):
    cost = corridor_cost(lfpg_arrivals)
    for c in (None, cost):
        ctg = PlannedCostToGo(c, max_expansions=BUDGET)
        found = 0
        pairs = [(f.states[k], f.states[-1]) for f in lfpg_arrivals[:2] for k in (0, 400)]
        for start, goal in pairs:
            got = ctg(start[None], goal[None])
            direct = plan(start, goal, c, time_limit=None, max_expansions=BUDGET)
            assert got.shape == (1,)
            if direct.timed_out:  # no plan within the budget: no bound
                assert got[0] == math.inf
                continue
            found += 1
            assert got[0] == direct.cost
            states, times = direct.dense()
            assert in_goal_region(states[-1], goal, np.asarray(DEFAULT_TOLERANCE))
            # Re-charged independently by the cost's own rule.
            assert (c or Cost()).path_cost(states, times) == pytest.approx(got[0], rel=1e-9)
        assert found >= 2 and ctg.plans == len(pairs)
        ctg(start[None], goal[None])
        assert ctg.plans == len(pairs)  # memoised


def test_outside_the_airspace_is_inf_and_separation_is_dropped(lfpg_arrivals):
    f = lfpg_arrivals[0]
    sep = SeparationCylinders(np.array([0.0, 1.0]), np.zeros((0, 2, 3)))
    ctg = PlannedCostToGo(Cost(separation=sep), max_expansions=BUDGET)
    assert ctg.cost.separation is None
    out = f.states[:2].copy()
    out[0, 0] = 1e6  # far beyond the radius
    out[1, 2] = -5e3  # below the floor
    got = ctg(out, np.stack([f.states[-1]] * 2))
    assert np.all(np.isinf(got)) and ctg.plans == 0


def test_the_env_charges_the_minimum_of_plan_and_dubins(lfpg_arrivals):
    ctg = PlannedCostToGo(max_expansions=BUDGET)
    env = arrivals.parallel_env(agents=1, max_cycles=3, cost_to_go=ctg)
    env.reset(seed=0)
    while env.agents:
        _, _, _, trunc, infos = env.step({a: 7 for a in env.agents})
    (a,) = infos
    assert trunc[a]
    state, goal = env.agent_state(a), env.goal(a)
    planned = plan(state, goal, None, time_limit=None, max_expansions=BUDGET).cost
    dubins = cost_to_go_bound(state[None], goal[None], env.model)[0]
    assert math.isfinite(planned) and planned < dubins
    assert infos[a]["rewards"]["terminal"] == pytest.approx(-1e-3 * planned, rel=1e-12)
