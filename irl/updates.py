"""The update steps of MaxEnt IRL, which `irl.maxent.MaxEntTrainer` applies flight by flight:
one projected SGD step on J_a with loss J_a(expert) - J_a(learner) (`update_routing`), one on
the separation thresholds with loss J_o(expert) - J_o(learner) (`update_separation`), and the
SGD step with element-wise clipped gradients both take (`sgd_step`).

A learner of None is an expert-only update (warm-up epochs and planner time-outs: the paper's
"learner cost of zero").
"""

from __future__ import annotations

import numpy as np
import torch

from atc_env.grid import key_levels
from irl.config import TrainConfig
from irl.costs import RoutingCost, SeparationCost
from irl.features import TrajectoryFeatures


def update_routing(
    routing: RoutingCost,
    config: TrainConfig,
    expert: TrajectoryFeatures,
    learner: TrajectoryFeatures | None,
) -> tuple[float, float]:
    """One projected SGD step on J_a with loss J_a(expert) - J_a(learner); returns both costs.

    The gradient is zero outside the cells the two trajectories touch, so the step runs on
    those rows alone: a leaf copy of them carries the loss, its gradient is clipped, stepped
    and projected, and the rows are written back. Per flight that is work in the flight's
    cells, not in every cell seen so far, and each row goes through the same element-wise
    operations as in a step over the whole vector: the same parameters bit for bit
    (tests/irl/test_maxent.py checks it against the dense step).
    """
    rows, local = routing.touch([expert] if learner is None else [expert, learner])
    touched = torch.nn.Parameter(routing.weight.detach()[torch.from_numpy(rows)])  # (U,) leaf
    expert_cost = routing.cost_on(expert, touched, local[0])
    learner_cost = (
        routing.cost_on(learner, touched, local[1])
        if learner is not None
        else torch.zeros((), dtype=torch.float64)
    )
    scale = None
    if routing.coarse:  # level l steps routing_step x level_step^l (TrainConfig)
        scale = torch.from_numpy(config.level_steps()[key_levels(routing.index.keys[rows])])
    sgd_step([touched], expert_cost - learner_cost, config.routing_step, config.grad_clip, scale)
    with torch.no_grad():
        touched.clamp_(min=0.0)  # the projection: rows not touched did not move
    routing.write_rows_(rows, touched.detach())
    return float(expert_cost.detach()), float(learner_cost.detach())


def update_separation(
    separation: SeparationCost,
    config: TrainConfig,
    expert: tuple[np.ndarray, np.ndarray, np.ndarray],
    learner: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> tuple[float, float]:
    """One projected SGD step on (v_xy, v_z) with loss J_o(expert) - J_o(learner).

    Each of `expert` and `learner` is (weights (M,), d_xy (M, K), d_z (M, K)).
    """
    expert_cost = separation(*expert)
    learner_cost = (
        separation(*learner) if learner is not None else torch.zeros((), dtype=torch.float64)
    )
    sgd_step(
        [separation.v_xy, separation.v_z],
        expert_cost - learner_cost,
        config.separation_step,
        config.grad_clip,
    )
    separation.project_()
    return float(expert_cost.detach()), float(learner_cost.detach())


def sgd_step(
    params: list[torch.nn.Parameter],
    loss: torch.Tensor,
    lr: float,
    grad_clip: float,
    scale: torch.Tensor | None = None,
) -> None:
    """SGD on the loss, gradients clipped element-wise at `grad_clip`; `scale` multiplies the
    first parameter's clipped gradient element by element (a step size per row)."""
    for p in params:
        p.grad = None
    if not loss.requires_grad:  # nothing in reach (no other aircraft near): no step
        return
    loss.backward()
    torch.nn.utils.clip_grad_value_(params, grad_clip)
    if scale is not None:
        params[0].grad.mul_(scale)
    # Plain SGD keeps no state, so a fresh optimiser per step is the paper's update exactly
    # and fits a parameter made for this step (the routing rows a flight touches).
    torch.optim.SGD(params, lr=lr).step()
