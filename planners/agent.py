"""A planner agent: flies one aircraft of `atc_env.arrivals` by planning with ARA*.

The agent plans from its current state to its goal (the recorded final state) under a cost,
and returns the plan's primitives one per step. As in the paper's second stage, aircraft are
planned in arrival order: the replayed aircraft's recorded future and the plans of agents that
planned before this one enter the cost as moving separation cylinders, so later arrivals give
way to earlier ones. When the plan runs out (or the planner found nothing in its budget) the
agent flies a few greedy primitives toward the goal and plans again.

    agents = [PlannerAgent(name, time_limit=2.0) for name in env.possible_agents]
    while env.agents:
        env.step(act_all(env, agents))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from atc_env.costs import Cost, SeparationCylinders
from atc_env.units import SEPARATION_XY, SEPARATION_Z
from planners.config import PlannerConfig
from planners.dubins import dubins_airplane_heuristics


@dataclass
class PlannerAgent:
    """Plans and flies one agent of an ArrivalsParallelEnv."""

    agent: str  # env agent name, aircraft_<n>
    cost: Cost | None = None  # None: path length only (plus traffic cylinders if avoid_traffic)
    time_limit: float = 5.0  # s of wall clock per plan
    max_expansions: int | None = None  # with time to spare, this makes plans deterministic
    avoid_traffic: bool = True  # charge separation cylinders around known traffic
    # Cylinders used when `cost` has no separation part: the separation minima (3 NM, 1,000 ft).
    # The paper's initial 7.5 km x 3 km with u = 1 made every plan here time out at 5 s.
    traffic_xy: float = SEPARATION_XY  # m, cylinder radius
    traffic_z: float = SEPARATION_Z  # m, cylinder half-height
    traffic_u: float = 1.0  # scale
    greedy_steps: int = 5  # primitives flown greedily after a failed plan before trying again
    # Search settings; None: the cost's own (a trained model's, from irl.load_cost) or the
    # defaults. The budgets above, the env's model, goal region and airspace always apply.
    config: PlannerConfig | None = None
    plan: Any = field(default=None, init=False)  # the current PlanResult
    plans: int = field(default=0, init=False)  # plans made
    timeouts: int = field(default=0, init=False)  # plans that found no solution
    _cursor: int = field(default=0, init=False)
    _greedy_left: int = field(default=0, init=False)

    def act(self, env, earlier: list["PlannerAgent"] = ()) -> int:
        """The next primitive index for this agent; `earlier` agents' plans are obstacles."""
        if self.plan is not None and self._cursor < len(self.plan.actions):
            self._cursor += 1
            return int(self.plan.actions[self._cursor - 1])
        if self._greedy_left > 0:
            self._greedy_left -= 1
            return greedy_action(env, self.agent)
        self.replan(env, earlier)
        if self.plan is None:
            self._greedy_left = self.greedy_steps - 1
            return greedy_action(env, self.agent)
        self._cursor = 1
        return int(self.plan.actions[0])

    def replan(self, env, earlier: list["PlannerAgent"] = ()) -> None:
        """Plan from the agent's state now to its goal; `self.plan` is None on a time-out."""
        from planners.arastar import plan, planner_config  # the search (numba) loads on first use

        cost = self.planning_cost(env, earlier)
        # The env's own model, goal region and airspace: a plan the env truncates is no plan.
        config = planner_config(
            cost, self.config, time_limit=self.time_limit, max_expansions=self.max_expansions, model=env.model,
            goal_tolerance=tuple(env.config.goal_tolerance), airspace=env.config.airspace,
        )
        result = plan(env.agent_state(self.agent), env.goal(self.agent), cost, config, t0=env.time)
        self.plans += 1
        if result.timed_out or len(result.actions) == 0:
            self.timeouts += int(result.timed_out)
            self.plan = None
        else:
            self.plan = result
        self._cursor = 0

    def planning_cost(self, env, earlier: list["PlannerAgent"] = ()) -> Cost:
        """The cost this agent plans under: its routing cost, plus cylinders around the traffic
        it knows (replayed aircraft's recorded future, earlier agents' plans) on the env clock."""
        base = self.cost or Cost()
        if not self.avoid_traffic:
            return base
        clock = env.clock
        tracks = [env.replay_states[:, :, :3]]
        for other in earlier:
            if other is not self and other.plan is not None and other.agent in env.agents:
                tracks.append(other.positions_on(clock)[None])
        positions = np.ascontiguousarray(np.concatenate(tracks, axis=0))
        params = base.separation
        if params is None:
            shape = dict(v_xy=self.traffic_xy, v_z=self.traffic_z, u=self.traffic_u)
        else:
            shape = dict(v_xy=params.v_xy, v_z=params.v_z, u=params.u, unit_xy=params.unit_xy, unit_z=params.unit_z)
        cyl = SeparationCylinders(clock=np.asarray(clock, dtype=np.float64), positions=positions, **shape)
        return dataclasses.replace(base, separation=cyl)

    def positions_on(self, clock: np.ndarray) -> np.ndarray:
        """The planned positions at clock times, NaN outside the plan.  (T,) -> (T, 3)"""
        out = np.full((len(clock), 3), np.nan)
        if self.plan is None:
            return out
        states, times = self.plan.dense()  # start included
        inside = (clock >= times[0]) & (clock <= times[-1])
        for j in range(3):
            out[inside, j] = np.interp(clock[inside], times, states[:, j])
        return out


def greedy_action(env, agent: str) -> int:
    """The allowed primitive whose end state is closest to the goal by the airplane heuristic."""
    state, goal = env.agent_state(agent), env.goal(agent)
    n = env.model.n_actions
    ends = env.model.propagate(np.repeat(state[None], n, axis=0), np.arange(n))
    h = dubins_airplane_heuristics(ends, np.repeat(goal[None], n, axis=0), env.model)
    mask = env.action_masks(state[None])[0].astype(bool)
    h[~mask] = np.inf
    return int(np.argmin(h))


def act_all(env, agents: list[PlannerAgent]) -> dict[str, int]:
    """Actions for every live agent, planning in arrival order (earlier arrivals first)."""
    live = [p for p in agents if p.agent in env.agents]
    live.sort(key=lambda p: (env.appear_time(p.agent), p.agent))
    actions = {}
    for i, p in enumerate(live):
        actions[p.agent] = p.act(env, earlier=live[:i])
    return actions
