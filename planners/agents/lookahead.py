"""What each action leads to under the cost: per-primitive look-ahead features for RL observations.

The observation of `atc_env/Arrivals-v0` (atc_env/envs/arrivals.py) holds the aircraft, its goal and
its neighbours, but not the routing cost: where the learned corridors run cannot be read from
it, so a policy cannot predict which way the planner agent turns (examples/train_ppo.py's
behaviour cloning fitted it at 1.86 nats a step). `CostToGoObservation` appends, for every
primitive a of the Dubins airplane (15),

- the look-ahead gap: q_a, the cheapest over sequences of `depth` primitives starting with a
  (2 by default: 225 sequences) of their cost plus V at their end, with V the cost still to go
  that the planner's greedy pass follows (`value`), and the feature log(1 + (q_a - min_b q_b) / L)
  with L the cost of one straight primitive at the cheapest rate; 0 is the best action by this
  estimate, masked actions get the largest gap of the allowed ones;
- whether that cheapest sequence reaches the goal region (the env terminates at the first
  sample inside it, so the arrival ends within `depth` steps);

and log(1 + V(now) / L), the primitives' worth of cost still to go. V is the largest of the
planner's estimates (planners/heuristics/kernels.py: the heading-aware and 3-D tables' guides
along the learned corridors, the straight line, climb and turn bounds) and (1 + the cheapest
J_a) times the Dubins airplane's path length to the goal pose (paper Algorithm 1,
`dubins_airplane_heuristic_nb`). The planner's own bounds must stay admissible, so near the goal
they aim at a virtual target and give up the goal's heading; V need not bound anything (it
ranks actions and shapes rewards), and the path to the pose is what tells a policy where to
turn to line up: with it, greedy on one primitive reaches the goal on 7 of the 10 evaluation
seeds of Arrivals-v1 instead of none, and on two on all 10 instead of 7 (docs/design.md,
"Arrivals-v1: the RL set-up"). Under path length alone V is metres. The tables are built once
per (cost, goal) and cached (planners/heuristics/).

Why a look-ahead of two: one primitive is 3 km and the turn radius 4 km, and a descent drops
180 m a primitive against the goal region's +-25 m: which single step lines the aircraft up
with the +-500 m, +-25 m, +-0.125 rad region often shows only a step later, so the greedy
policy on one step still circles the goal on 3 of the 10 seeds, on two it reaches every goal.

    env = CostToGoObservation(gymnasium.make("atc_env/Arrivals-v0", config={"cost": cost}))
"""

from __future__ import annotations

import math

import gymnasium
import numba
import numpy as np
from gymnasium import spaces

from atc_env.airspace import Airspace, in_goal_region
from atc_env.envs.rewards import primitive_costs
from planners.heuristics.dubins import dubins_airplane_heuristic_nb
from planners.heuristics.kernels import (
    H_CLIMB,
    H_GUIDE_ON,
    H_LINE_SCALE,
    H_SPEED,
    H_TURN,
    dubins_heuristic,
    greedy_guide,
    heuristic_params,
    length_bound,
)
from planners.search.arastar import check_cost, planner_config

GAP_CAP = 8.0  # log(1 + gap / L) above this (a gap of ~3,000 straight primitives) is clipped


@numba.njit(cache=True, nogil=True)
def values_nb(states, hp, guide, guide3d, goal):
    """V at each state (cost units): max(the tables' guides, cheapest rate x metres to fly, and
    cheapest rate x the Dubins airplane path to the goal pose).  (N, 4), (4,) -> (N,)"""
    out = np.empty(states.shape[0])
    for n in range(states.shape[0]):
        x, y, z, phi = states[n, 0], states[n, 1], states[n, 2], states[n, 3]
        to_pose = dubins_airplane_heuristic_nb(
            x, y, z, phi, goal[0], goal[1], goal[2], goal[3], hp[H_SPEED], hp[H_TURN], hp[H_CLIMB]
        )
        v = max(
            max(length_bound(x, y, z, phi, hp), to_pose) * hp[H_LINE_SCALE],
            dubins_heuristic(x, y, z, phi, hp),
        )
        if hp[H_GUIDE_ON] != 0.0:
            v = max(v, greedy_guide(x, y, z, phi, hp, guide, guide3d))
        out[n] = v
    return out


class LookAhead:
    """V and the look-ahead over `depth` primitives for one goal under one cost (module
    docstring)."""

    def __init__(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        cost=None,
        model=None,
        depth: int = 2,
        airspace: Airspace | None = None,
    ) -> None:
        if int(depth) != depth or not 1 <= depth <= 3:
            raise ValueError(
                f"depth must be 1, 2 or 3 primitives (15^depth sequences a step), got {depth}"
            )
        self.cost = check_cost(cost)
        config = planner_config(self.cost)
        if model is not None or airspace is not None:
            config = config.replace(
                model=model or config.model, airspace=airspace or config.airspace
            )
        self.model, self.depth, self.airspace = config.model, int(depth), config.airspace
        self.goal = np.asarray(goal, dtype=np.float64)
        self.tolerance = np.asarray(config.goal_tolerance, dtype=np.float64)
        hp, _, _, self.guide, self.guide3d = heuristic_params(
            np.asarray(start, dtype=np.float64), self.goal, self.cost, config
        )
        hp = hp.copy()
        hp[H_GUIDE_ON] = 1.0 if self.cost.routing is not None else 0.0
        self.hp = hp
        # L: one straight, level primitive at the cheapest rate, the unit of the features
        self.unit = float(hp[H_LINE_SCALE] * self.model.speed * self.model.dt)
        self.episode = None  # set by `for_episode`: which env episode this look-ahead is for

    @classmethod
    def for_episode(
        cls, env: gymnasium.Env, depth: int = 2, previous: "LookAhead | None" = None
    ) -> "LookAhead":
        """The look-ahead of an `Arrivals-v0` env's current episode (its ego's goal, the env's
        cost, model and airspace): `previous` again while the episode is the same one."""
        single = env.unwrapped
        core, agent = single.core, single.agent
        key = (id(core), core.start, agent, depth)
        if previous is not None and previous.episode == key:
            return previous
        look = cls(
            core.agent_state(agent),
            core.goal(agent),
            core.config.cost,
            core.model,
            depth,
            core.config.airspace,
        )
        look.episode = key
        return look

    def value(self, states: np.ndarray) -> np.ndarray:
        """V (cost units) at states.  (N, 4) -> (N,)"""
        s = np.ascontiguousarray(np.atleast_2d(states), dtype=np.float64)
        return values_nb(s, self.hp, self.guide, self.guide3d, self.goal)

    def actions(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each first primitive a: q_a, the cheapest over continuations of `depth` - 1 more
        primitives of (their cost + V at the end; no V once a sample reaches the goal region,
        no cost after it; inf once it leaves the airspace), and whether that cheapest sequence
        finishes.
        (4,) -> (15,) float, (15,) bool"""
        n = self.model.n_actions
        ends = np.asarray(state, dtype=np.float64)[None]  # (S, 4) ends of the sequences so far
        flown, finished, first = np.zeros(1), np.zeros(1, dtype=bool), np.zeros(1, dtype=np.int64)
        for level in range(self.depth):
            before = np.repeat(ends, n, axis=0)  # sequence s continued by every primitive: s n + a
            action = np.tile(np.arange(n), ends.shape[0])
            samples = self.model.sample(before, action)  # (S n, k, 4)
            parts = primitive_costs(before, samples, self.cost.routing)
            reaches = in_goal_region(samples, self.goal, self.tolerance).any(axis=1)
            was = np.repeat(finished, n)
            # The env charges a finishing primitive whole and ends the arrival there: no more cost.
            flown = np.repeat(flown, n) + np.where(was, 0.0, parts["length"] + parts["routing"])
            finished = was | reaches
            first = action if level == 0 else np.repeat(first, n)
            ends = samples[:, -1]
            flown[~finished & ~self.airspace.contains(ends)] = np.inf  # the env truncates there
        q_seq = flown + np.where(finished, 0.0, self.value(ends))
        order = np.lexsort((q_seq, first))  # by first action, cheapest first
        head = order[
            np.r_[0, np.flatnonzero(np.diff(first[order])) + 1]
        ]  # cheapest per first action
        return q_seq[head], finished[head]


class CostToGoObservation(gymnasium.ObservationWrapper):
    """`atc_env/Arrivals-v0` with the look-ahead features appended (module docstring):
    observation = env's (D,), 15 gaps, 15 finish flags, V(now); shape (D + 31,)."""

    def __init__(self, env: gymnasium.Env, depth: int = 2) -> None:
        super().__init__(env)
        self.depth = depth
        base = env.observation_space
        n = env.action_space.n
        low = np.concatenate([base.low, np.zeros(2 * n + 1, dtype=np.float32)])
        high = np.concatenate(
            [
                base.high,
                np.full(n, GAP_CAP, np.float32),
                np.ones(n, np.float32),
                [np.float32(GAP_CAP)],
            ]
        )
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._lookahead: LookAhead | None = None

    def lookahead(self) -> LookAhead:
        """The current episode's `LookAhead` (built on the first call of an episode; the tables
        of its goal are cached across episodes)."""
        self._lookahead = LookAhead.for_episode(self.env, self.depth, self._lookahead)
        return self._lookahead

    def features(self) -> np.ndarray:
        """(31,) float32: gaps, finish flags, V(now), for the current state."""
        look = self.lookahead()
        single = self.env.unwrapped
        state = single.core.agent_state(single.agent)
        q, finishes = look.actions(state)
        allowed = single.action_masks().astype(bool)
        best = q[allowed].min()
        # inf: every sequence from there leaves the airspace (the largest gap, GAP_CAP)
        gaps = q - best if np.isfinite(best) else np.full(q.size, np.inf)
        gaps[~allowed] = gaps[allowed].max()
        out = np.empty(2 * q.size + 1)
        out[: q.size] = np.log1p(np.maximum(gaps, 0.0) / look.unit)
        out[q.size : 2 * q.size] = finishes & allowed
        out[-1] = math.log1p(float(look.value(state)[0]) / look.unit)
        return np.minimum(out, GAP_CAP).astype(np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.concatenate([observation, self.features()])

    def action_masks(self) -> np.ndarray:
        return self.env.unwrapped.action_masks()
