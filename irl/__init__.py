"""Learned costs (torch) and the MaxEnt IRL trainer; `load_cost(DIR)` gives a trained model's
planner-ready `atc_env.costs.Cost`."""

from irl.costs import load_cost

__all__ = ["load_cost"]
