"""`atc_env/Arrivals-v1`: the single-aircraft arrivals task set up for RL from scratch.

The task is Arrivals-v0's (atc_env/envs/single.py): the same egos, traffic, primitives (the 15
actions), goal region and path cost. What v1 changes is what a learner is told (docs/design.md,
"Arrivals-v1: the RL set-up"):

- the observation is v0's plus the look-ahead features (planners/agents/lookahead.py: for each
  primitive, how much more the cheapest two-primitive continuation costs than the best one, and
  whether it reaches the goal; the cost still to go). They price actions under the env's cost,
  which v0's observation cannot show (where the learned corridors run); no planned action is in
  them;
- rewards are shaped with the potential Phi = -V, V the look-ahead's cost-to-go estimate (the
  planner's estimates and the Dubins airplane path to the goal pose; `PlannerPotential`), at
  discount `gamma` (SB3's default 0.99); any potential keeps the optimal policies (Ng, Harada
  and Russell 1999);
- an arrival that ends outside the goal is charged the cost of a planned path from where it ended
  (`planners.agents.cost_to_go.PlannedCostToGo`, at most the Dubins bound): an upper bound on the
  cost still to go, so ending early never pays more than landing; such an end is reported as
  `terminated` (the charge stands for the rest of the arrival: a learner must not add a
  bootstrapped value to it), with `info["outcome"]` saying why;
- an arrival that leaves the airspace (through its floor, its ceiling or its edge) has failed:
  beyond the cost of a path from where it left (the Dubins bound: no path inside the airspace
  starts there) it is charged `exit_charge` (default 1) times V at the episode's start, as if it
  had to fly its arrival again, so that every exit returns at least one start estimate less
  than the best landing (`info["rewards"]["exit"]`, 0 at other steps; docs/design.md,
  "Arrivals-v1: the RL set-up");
- rewards are divided by V at the episode's start (in metres, `info["return_scale"]` holds the
  factor): under path length the planner's arrival returns about -1 unshaped and about 0
  shaped, whatever its length; under a learned cost a few times more, V being an estimate at
  the corridors' cheapest. `info["rewards"]` keeps the env's unscaled parts (reward_scale
  units: km of IRL path cost), `info["rewards"]["shaping"]` included.

    import gymnasium, atc_env
    env = gymnasium.make("atc_env/Arrivals-v1")                          # path length
    env = gymnasium.make("atc_env/Arrivals-v1", config={"cost": irl.load_cost(DIR)})

`lookahead=False`, `shaping=False`, `scale_rewards=False`, `planned_terminal=False` and
`exit_charge=0` turn each change off (all five off: v0's rewards and observations, with charged
ends as terminations).

Version history (the task's own: atc_env/envs/arrivals.py)
* v1, 2026-12-22: first version.
* v1, 2026-12-22, later: V (the look-ahead features, the shaping potential, the return scale)
  also takes the Dubins airplane path to the goal pose; leaving the airspace pays
  `exit_charge` (1) start estimates. Same id and spaces.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np

from atc_env.airspace import Airspace
from atc_env.dynamics import DubinsAirplane
from atc_env.envs.config import ArrivalsConfig
from atc_env.envs.limits import check_number
from atc_env.envs.single import SingleArrivalEnv
from planners.agents.cost_to_go import PlannedCostToGo
from planners.agents.lookahead import CostToGoObservation, LookAhead

__all__ = ["EXIT_CHARGE", "ArrivalsV1", "PlannerPotential", "TERMINAL_EXPANSIONS"]

TERMINAL_EXPANSIONS = 20_000  # budget of the planned terminal charge's plan (one per early end)
EXIT_CHARGE = 1.0  # what leaving the airspace costs on top of its cost to go, in V(start)s


class PlannerPotential:
    """`ArrivalsConfig.potential` hook: (states (N, 4), goals (N, 4)) -> (N,) V (m,
    (1 + J)-weighted), the look-ahead's cost-to-go estimate, built once per goal around the first
    state asked for it (in the env: the episode's start) and kept."""

    def __init__(self, cost=None, model=None, airspace: Airspace | None = None) -> None:
        self.cost, self.model, self.airspace = cost, model, airspace
        self._lookaheads: dict[bytes, LookAhead] = {}

    def __call__(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(np.asarray(states, dtype=np.float64))
        g = np.atleast_2d(np.asarray(goals, dtype=np.float64))
        out = np.empty(s.shape[0])
        for n in range(s.shape[0]):
            key = g[n].tobytes()
            look = self._lookaheads.get(key)
            if look is None:
                look = LookAhead(s[n], g[n], self.cost, self.model, 1, self.airspace)
                self._lookaheads[key] = look
            out[n] = look.value(s[n])[0]
        return out


class ArrivalsV1(gymnasium.Wrapper):
    """Arrivals-v0 with look-ahead observations, planner-potential shaping, a planned terminal
    charge, a charge for leaving the airspace and per-episode reward scaling (module docstring).
    Arguments as for `SingleArrivalEnv` (config, render_mode, ego, overrides), plus the switches,
    `gamma` (the shaping discount: set it to the learner's), `terminal_expansions` and
    `exit_charge` (>= 0, in units of V at the start)."""

    def __init__(
        self,
        config: ArrivalsConfig | dict | None = None,
        render_mode: str | None = None,
        ego: int | str | None = None,
        *,
        lookahead: bool = True,
        shaping: bool = True,
        scale_rewards: bool = True,
        planned_terminal: bool = True,
        gamma: float = 0.99,
        terminal_expansions: int = TERMINAL_EXPANSIONS,
        exit_charge: float = EXIT_CHARGE,
        **overrides: Any,
    ) -> None:
        exit_charge = check_number("exit_charge", exit_charge, 0.0, math.inf, unit="V(start)s")
        base = ArrivalsConfig.build(config, **overrides)
        model = DubinsAirplane(dt=base.dt, slow_speeds=base.slow_speeds)  # the env's own
        # V: the shaping potential and the reward's scale at the start (one per env, its tables
        # built once per goal)
        value = base.potential or PlannerPotential(base.cost, model, base.airspace)
        hooks: dict[str, Any] = {}
        if planned_terminal and base.cost_to_go is None:
            hooks["cost_to_go"] = PlannedCostToGo(
                base.cost,
                model,
                terminal_expansions,
                airspace=base.airspace,
                goal_tolerance=base.goal_tolerance,
            )
        if shaping:
            hooks.update(shaping_gamma=float(gamma), potential=value)
        single = SingleArrivalEnv(replace(base, **hooks), render_mode=render_mode, ego=ego)
        super().__init__(CostToGoObservation(single) if lookahead else single)
        self.scale_rewards = scale_rewards
        self.exit_charge = exit_charge
        self._value = value
        self.return_scale = 1.0
        self._start_value = 1.0  # V at the episode's start (m), at least a metre

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.return_scale = 1.0
        core, agent = self.unwrapped.core, self.unwrapped.agent
        if self.scale_rewards or self.exit_charge:
            start = float(self._value(core.agent_state(agent), core.goal(agent))[0])
            self._start_value = max(start, 1.0)
        if self.scale_rewards:
            # reward (reward_scale per metre) -> metres -> fractions of the start's cost to go
            self.return_scale = 1.0 / (core.config.reward_scale * self._start_value)
        info["return_scale"] = self.return_scale
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["return_scale"] = self.return_scale
        if self.exit_charge:  # a part at every step, nonzero on leaving the airspace
            charge = 0.0
            if info.get("outcome") == "airspace":
                scale = self.unwrapped.core.config.reward_scale
                charge = -scale * self.exit_charge * self._start_value
            info["rewards"] = {**info["rewards"], "exit": charge}
            reward = float(reward) + charge
        # A charged end is the end of the task's cost: report it as terminal (module docstring).
        return obs, float(reward) * self.return_scale, terminated or truncated, False, info

    def action_masks(self) -> np.ndarray:
        """int8 (15,): the allowed primitives (sb3-contrib's MaskablePPO calls this)."""
        return self.unwrapped.action_masks()
