"""Learning (MaxEnt IRL in torch) and, on top, the commands of `atc-irl` (irl/commands/).

`load_cost(DIR)` gives a trained model's planner-ready `atc_env.costs.Cost`, which carries the
search settings it was trained with, and `trained_planner(DIR)` that whole planner
configuration; `TrainConfig`, `MaxEntTrainer` and `LearnedCost` train one in Python.

- `irl.config`: `TrainConfig`, `TRAINING_PLANNER`; `irl.features` (trajectories to feature
  counts), `irl.costs` (the torch costs), `irl.maxent` (the trainer's loop), `irl.updates` (its
  SGD steps), `irl.checkpoint` (its log and checkpoint), `irl.model_folder` (the files of a
  trained model), `irl.cost_files` (the learned cost's files in it: cost.npz and cost.json),
  `irl.split`, `irl.metrics`, `irl.parallel` (where plans run), `irl.evaluate` (the held-out
  comparison), `irl.figures`, `irl.folder_lock` (one training at a time in a folder).
- `irl.commands`: `atc-irl data | plan | fly | train | evaluate | spacing | figures`.

The names below load on first use (module `__getattr__`), so `import irl` stays light (no torch).
"""

from __future__ import annotations

from atc_env import lazy_exports

# public name -> the module that owns it
_OWNERS = {
    "load_cost": "irl.cost_files",
    "trained_planner": "irl.cost_files",
    "TrainConfig": "irl.config",
    "MaxEntTrainer": "irl.maxent",
    "LearnedCost": "irl.costs",
}

__getattr__, __dir__ = lazy_exports(__name__, _OWNERS)
__all__ = sorted(_OWNERS)
