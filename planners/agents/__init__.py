"""Agents that fly the environments by planning, and what they and RL policies build on.

`agent` (`PlannerAgent`, `act_all`, `greedy_action`, `obstacle_clock`), `delays` (speed
control: a plan flown later by slowing down), `lookahead` (`LookAhead`, `CostToGoObservation`:
per-primitive look-ahead features for RL observations), `rollout` (`fly`: planner agents fly a
window of recorded arrivals, the report of its separation), `cost_to_go` (`PlannedCostToGo`:
the env's terminal bound as the cost of a plan). Nothing is imported here.
"""
