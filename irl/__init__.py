"""Learned costs (torch) and the MaxEnt IRL trainer; `load_cost(DIR)` gives a trained model's
planner-ready `atc_env.costs.Cost`, which carries the search settings it was trained with, and
`trained_planner(DIR)` that whole planner configuration."""

from irl.costs import load_cost, trained_planner

__all__ = ["load_cost", "trained_planner"]
