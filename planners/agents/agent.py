"""A planner agent: flies one aircraft of `atc_env.envs.arrivals` by planning with ARA*.

The agent plans from its current state to its goal (the recorded final state) under a cost,
and returns the plan's primitives one per step. As in the paper's second stage, aircraft are
planned in arrival order: the replayed aircraft's recorded future and the current plans of the
other agents enter the cost as moving obstacles, so later arrivals give way to earlier ones.

Separation is kept two ways against every aircraft whose trajectory the agent knows:
- a hard constraint: a state closer than the minima (`hard_xy`, `hard_z`; 3 NM / 1,000 ft by
  default, atc_env/separation.py) to a known aircraft at that time is never expanded
  (`SeparationCylinders.hard_xy`, atc_env/costs.py); the learned J_o (or, without one, cylinders
  of the minima's size) stays the soft preference on top. Start rule: against an aircraft the
  agent already is within the minima of when it plans, the minimum becomes hard only `grace`
  seconds after the plan's start, so the plan can leave it; if no plan is found with the hard
  minima, the agent plans once more with the soft cost alone (counted in `unconstrained`).
- speed control, when the env's model has a slow speed of speed k / (k + 1) (`slow_speeds`):
  the agent also plans without traffic and tries that plan slowed down by delay units
  (`planners.agents.delays`: the same path, later), keeping whichever of it and the search among
  traffic costs less under the cost with the minima (counted in `delayed`, `delay_units`);
  the search itself keeps the constant-speed primitives.
- a look-ahead check every step: the rest of its plan against the current plans of the other
  agents it did not plan against (new arrivals, agents that replanned since), segment by segment
  with the closest point of approach of `atc_env.separation`; a conflict within `lookahead`
  seconds makes it replan with those trajectories as obstacles.
When the plan runs out (or the planner found nothing) the agent flies a few greedy primitives
toward the goal and plans again.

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
from atc_env.separation import LOOKAHEAD, SEPARATION_XY, SEPARATION_Z, segment_conflicts
from planners.heuristics.dubins import dubins_airplane_heuristics
from planners.search.config import PlannerConfig


@dataclass
class PlannerAgent:
    """Plans and flies one agent of an ArrivalsParallelEnv."""

    agent: str  # env agent name, aircraft_<n>
    cost: Cost | None = None  # None: path length only (plus traffic cylinders if avoid_traffic)
    time_limit: float = 5.0  # s of wall clock per plan
    max_expansions: int | None = None  # with time to spare, this makes plans deterministic
    # Of each plan's budget, what proves its bound (PlannerConfig.proof_share): none, an agent
    # flies its plan and needs no proof (as training).
    proof_share: float = 0.0
    avoid_traffic: bool = True  # charge separation cylinders around known traffic
    # Cylinders used when `cost` has no separation part: the separation minima (3 NM, 1,000 ft).
    # The paper's initial 7.5 km x 3 km with u = 1 made every plan here time out at 5 s.
    traffic_xy: float = SEPARATION_XY  # m, cylinder radius
    traffic_z: float = SEPARATION_Z  # m, cylinder half-height
    traffic_u: float = 1.0  # scale
    greedy_steps: int = 5  # primitives flown greedily after a failed plan before trying again
    # Hard separation minima against known traffic (None: soft cylinders only, as before issue 13).
    hard_xy: float | None = SEPARATION_XY  # m
    hard_z: float | None = SEPARATION_Z  # m
    grace: float = 60.0  # s after a plan's start before a minimum it starts inside becomes hard
    lookahead: float = LOOKAHEAD  # s of its plan checked against newly known plans every step
    # Search settings; None: the cost's own (a trained model's, from irl.load_cost) or the
    # defaults. The budgets above, the env's model, goal region and airspace always apply.
    config: PlannerConfig | None = None
    plan: Any = field(default=None, init=False)  # the current PlanResult
    plans: int = field(default=0, init=False)  # plans made
    timeouts: int = field(default=0, init=False)  # plans that found no solution
    unconstrained: int = field(
        default=0, init=False
    )  # plans made with the soft cost alone (start rule)
    lookahead_replans: int = field(default=0, init=False)  # replans the look-ahead check asked for
    delayed: int = field(
        default=0, init=False
    )  # plans flown as a traffic-free plan slowed down (speed control)
    delay_units: int = field(default=0, init=False)  # their delay units (30 s each)
    version: int = field(default=0, init=False)  # bumped at every new plan (others see it changed)
    _known: dict = field(default_factory=dict, init=False)  # agent -> plan version planned against
    _cursor: int = field(default=0, init=False)
    _dense: Any = field(default=None, init=False)  # (plan, states, times) of `plan.dense()`
    _greedy_left: int = field(default=0, init=False)

    def act(self, env, others: list["PlannerAgent"] = ()) -> int:
        """The next primitive index for this agent; the `others`' current plans are obstacles.

        The plan it flies (None while it flies greedily) is shown in the env's frames
        (`set_planned_path`, with its times, so a frame draws it from the clock on)."""
        action = self._next_action(env, others)
        show = getattr(env, "set_planned_path", None)
        if show is not None and self.agent in env.agents:
            if self.plan is None:
                show(self.agent, None)
            else:
                show(self.agent, *self._dense_plan())
        return action

    def _next_action(self, env, others: list["PlannerAgent"]) -> int:
        if self.plan is not None and self._cursor < len(self.plan.actions):
            if self.avoid_traffic and self.hard_xy is not None and self.conflict_ahead(env, others):
                self.lookahead_replans += 1
                self.replan(env, others)
                if self.plan is not None:
                    self._cursor = 1
                    return int(self.plan.actions[0])
                self._greedy_left = self.greedy_steps - 1
                return greedy_action(env, self.agent)
            self._cursor += 1
            return int(self.plan.actions[self._cursor - 1])
        if self._greedy_left > 0:
            self._greedy_left -= 1
            return greedy_action(env, self.agent)
        self.replan(env, others)
        if self.plan is None:
            self._greedy_left = self.greedy_steps - 1
            return greedy_action(env, self.agent)
        self._cursor = 1
        return int(self.plan.actions[0])

    def replan(self, env, others: list["PlannerAgent"] = ()) -> None:
        """Plan from the agent's state now to its goal; `self.plan` is None on a time-out.

        With hard minima, a search that finds nothing is retried once with the soft cost alone."""
        from planners.agents.delays import slow_down
        from planners.search.arastar import (
            plan,
            planner_config,
        )  # the search (numba) loads on first use

        cost = self.planning_cost(env, others)
        # The env's own goal region and airspace and its constant-speed primitives (the first 15
        # of its model's; slow ones only through speed control): a plan the env truncates is no
        # plan.
        search_model = dataclasses.replace(env.model, slow_speeds=())
        config = planner_config(
            cost,
            self.config,
            time_limit=self.time_limit,
            max_expansions=self.max_expansions,
            proof_share=self.proof_share,
            model=search_model,
            goal_tolerance=tuple(env.config.goal_tolerance),
            airspace=env.config.airspace,
        )
        start, goal = env.agent_state(self.agent), env.goal(self.agent)
        result = plan(start, goal, cost, config, t0=env.time)
        self.plans += 1
        hard = cost.separation is not None and cost.separation.hard_xy is not None
        soft_only = False
        if hard and (result.timed_out or len(result.actions) == 0):
            soft = dataclasses.replace(
                cost,
                separation=dataclasses.replace(
                    cost.separation, hard_xy=None, hard_z=None, hard_from=None
                ),
            )
            result = plan(start, goal, soft, config, t0=env.time)
            self.plans += 1
            self.unconstrained += 1
            soft_only = True
        if hard and env.model.slow_speeds:  # speed control: the traffic-free plan, slowed down
            free = plan(
                start, goal, dataclasses.replace(cost, separation=None), config, t0=env.time
            )
            self.plans += 1
            slowed = slow_down(free, env.model, cost, env.time)
            if slowed is not None and (
                soft_only or result.timed_out or slowed[0].cost < result.cost
            ):
                result, units = slowed
                self.delayed += 1
                self.delay_units += units
        self._known = {o.agent: o.version for o in others if o is not self and o.plan is not None}
        if result.timed_out or len(result.actions) == 0:
            self.timeouts += int(result.timed_out)
            self.plan = None
        else:
            self.plan = result
            self.version += 1
        self._cursor = 0

    def planning_cost(self, env, others: list["PlannerAgent"] = ()) -> Cost:
        """The cost this agent plans under: its routing cost, plus cylinders (and hard minima)
        around the traffic it knows (replayed aircraft's recorded future, the others' current
        plans) on the env clock."""
        base = self.cost or Cost()
        if not self.avoid_traffic:
            return base
        clock = obstacle_clock(env)
        replay = np.full((env.replay_states.shape[0], clock.size, 3), np.nan)
        replay[:, : env.clock.size] = env.replay_states[:, :, :3]
        tracks = [replay]
        for other in others:
            if other is not self and other.plan is not None and other.agent in env.agents:
                tracks.append(other.positions_on(clock)[None])
        positions = np.ascontiguousarray(np.concatenate(tracks, axis=0))
        params = base.separation
        if params is None:
            shape = dict(v_xy=self.traffic_xy, v_z=self.traffic_z, u=self.traffic_u)
        else:
            shape = dict(
                v_xy=params.v_xy,
                v_z=params.v_z,
                u=params.u,
                unit_xy=params.unit_xy,
                unit_z=params.unit_z,
            )
        if self.hard_xy is not None:
            shape.update(
                hard_xy=self.hard_xy,
                hard_z=self.hard_z,
                hard_from=self._hard_from(env, clock, positions),
            )
        cyl = SeparationCylinders(clock=clock, positions=positions, **shape)
        return dataclasses.replace(base, separation=cyl)

    def _hard_from(self, env, clock: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """(K,) UNIX s from which each known aircraft's minimum is hard: now, or now + grace
        for one the agent is already within the minima of (the start rule)."""
        k = min(int(np.searchsorted(clock, env.time - 1e-6)), positions.shape[1] - 1)
        here = env.agent_state(self.agent)[:3]
        with np.errstate(invalid="ignore"):
            inside = (
                np.hypot(positions[:, k, 0] - here[0], positions[:, k, 1] - here[1]) < self.hard_xy
            ) & (np.abs(positions[:, k, 2] - here[2]) < self.hard_z)
        return np.where(inside, env.time + self.grace, -np.inf)

    def conflict_ahead(self, env, others: list["PlannerAgent"]) -> bool:
        """Whether the rest of the plan meets, within `lookahead`, the plan of another agent
        that this plan was not made against (closest point of approach per 30 s segment)."""
        clock = obstacle_clock(env)
        now = int(np.searchsorted(clock, env.time - 1e-6))
        ticks = clock[now : now + int(self.lookahead // env.config.dt) + 1]
        if ticks.size < 2:
            return False
        mine = None
        for other in others:
            if other is self or other.plan is None or other.agent not in env.agents:
                continue
            if self._known.get(other.agent) == other.version:
                continue  # planned against this very plan (its minimum was hard already)
            mine = self.positions_on(ticks) if mine is None else mine
            theirs = other.positions_on(ticks)
            both = np.isfinite(mine).all(axis=1) & np.isfinite(theirs).all(axis=1)
            if (
                both.sum() >= 2
                and segment_conflicts(
                    mine[both], theirs[both], env.config.dt, self.hard_xy, self.hard_z
                )[0]
            ):
                return True
        return False

    def positions_on(self, clock: np.ndarray) -> np.ndarray:
        """The planned positions at clock times, NaN outside the plan.  (T,) -> (T, 3)"""
        out = np.full((len(clock), 3), np.nan)
        if self.plan is None:
            return out
        states, times = self._dense_plan()
        inside = (clock >= times[0]) & (clock <= times[-1])
        for j in range(3):
            out[inside, j] = np.interp(clock[inside], times, states[:, j])
        return out

    def _dense_plan(self) -> tuple[np.ndarray, np.ndarray]:
        """The plan's states and times at its sample points, start included (cached per plan)."""
        if self._dense is None or self._dense[0] is not self.plan:  # one densification per plan
            self._dense = (self.plan, *self.plan.dense())
        return self._dense[1], self._dense[2]


def obstacle_clock(env) -> np.ndarray:
    """(T,) UNIX s: the env's replay clock extended to the episode's last cycle. Agents may fly
    on past the last recording (longer paths than recorded), and a position off the clock is no
    obstacle (atc_env/costs.py), so plans are known on this longer clock."""
    clock = np.asarray(env.clock, dtype=np.float64)
    dt = env.config.dt
    last = env.start + (env.config.max_cycles + 1) * dt
    extra = max(int(np.ceil((last - clock[-1]) / dt)), 0)
    return np.concatenate([clock, clock[-1] + dt * np.arange(1, extra + 1)]) if extra else clock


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
    """Actions for every live agent, planning in arrival order (earlier arrivals first, so a
    new arrival plans around the plans of those already flying)."""
    live = [p for p in agents if p.agent in env.agents]
    live.sort(key=lambda p: (env.appear_time(p.agent), p.agent))
    return {p.agent: p.act(env, others=live) for p in live}
