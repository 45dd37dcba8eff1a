"""Learning changes what the planner does: after training on real arrivals, plans follow them."""

from __future__ import annotations

import numpy as np

from irl.config import TRAINING_PLANNER, TrainConfig
from irl.maxent import MaxEntTrainer
from irl.metrics import average_min_path_difference
from irl.split import flow_of
from planners import plan

BUDGET = 150_000  # expansions: deterministic plans


def _plan_difference(flight, cost) -> float:
    # The 3-D cost-to-go heuristic, as when this test was written: it asserts what learning does
    # to plans, so a change of the planner's default search must not move it (docs/design.md,
    # "The planner's passes").
    result = plan(
        flight.states[0],
        flight.states[-1],
        cost,
        TRAINING_PLANNER,
        t0=float(flight.t0),
        time_limit=None,
        max_expansions=BUDGET,
        heuristic="cost3d",
    )
    assert not result.timed_out
    dense, _ = result.dense()
    return average_min_path_difference(dense, flight.states, flight.t)


def test_learned_routing_cost_pulls_plans_onto_the_recorded_routes(lfpg_arrivals):
    east = [i for i, f in enumerate(lfpg_arrivals) if flow_of(f) == "east"][:10]
    config = TrainConfig(
        epochs=1,
        warmup_epochs=1,
        stage_two_epochs=0,
        planner=TRAINING_PLANNER.replace(max_expansions=BUDGET),
    )
    trainer = MaxEntTrainer(lfpg_arrivals, east, config, seed=0)
    trainer.run()
    learned = trainer.model.snapshot()
    # the expert-only epoch made every recorded route cheap and left the rest at the default
    for i in east[:3]:
        f = lfpg_arrivals[i]
        on_route = learned.rate(f.states[::30])
        assert np.median(on_route) < 0.5 * config.default_weight
    far = lfpg_arrivals[east[0]].states[::60].copy()
    far[:, 2] += 4_000.0  # the same ground track 4 km higher: never flown
    assert np.all(learned.rate(far) == config.default_weight)

    # Planned under the learned cost, trained routes are flown within a few hundred metres,
    # where path length alone cuts corners by 5-12 km. Not every one: on some (AFR15AH here)
    # the budget ends before the search beats its first, greedy solution.
    ratios = []
    for i in east[:4]:
        f = lfpg_arrivals[i]
        ratios.append(_plan_difference(f, learned) / _plan_difference(f, None))
    assert sum(r < 0.25 for r in ratios) >= 3, ratios
    assert np.mean(ratios) < 0.5, ratios
