"""Learned costs (torch) and the MaxEnt IRL trainer; `load_cost(DIR)` gives a trained model's
planner-ready `atc_env.costs.Cost` and `planner_options(DIR)` the planner settings it was
trained with."""

from irl.costs import load_cost, planner_options

__all__ = ["load_cost", "planner_options"]
