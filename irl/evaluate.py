"""The held-out evaluation: the path-length-only planner versus the learned cost on the flights
training never saw, and the separation of the learned cost's plans (`atc-irl evaluate`,
irl/commands/evaluate.py, writes what `evaluate_heldout` returns as metrics.json and draws its
figures with irl/figures.py).

Every held-out flight counts: a time-out is a failure (see `irl.metrics.TIMEOUT_POLICY`).
Separation is checked by planning the held-out flights in arrival order, each among the
earlier ones as planned (J_a + J_o), and counting losses of 3 NM / 1,000 ft among the plans,
next to the same count for J_a-only plans and for the recordings.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from atc_env.costs import Cost
from atc_env.data.flight import Flight
from atc_env.errors import InputError
from irl.config import TrainConfig
from irl.costs import with_traffic
from irl.features import (
    expert_trajectory,
    features,
    learner_trajectory,
    obstacle_tracks,
    straight_line,
)
from irl.metrics import (
    TIMEOUT_POLICY,
    FlightResult,
    average_min_path_difference,
    cost_margin,
    final_state_error,
    path_length_ratio,
    frechet_distance,
    separation_losses,
    summarize,
    symmetric_path_difference,
)
from irl.parallel import Workers, plan_item, plan_task, waves
from irl.split import flight_id, flow_of
from planners import PlannerConfig, PlanResult


def score_plan(
    flight: Flight, result: PlanResult, routing_cost: Cost, spacing: float
) -> FlightResult:
    if result.timed_out:
        states = straight_line(flight.states[0], flight.states[-1], spacing)
        diff = average_min_path_difference(states, flight.states, flight.t)
        final, bearing, ratio, margin = np.nan, np.nan, np.nan, np.nan
    else:
        states, times = learner_trajectory(result)
        diff = average_min_path_difference(states, flight.states, flight.t)
        final, bearing = final_state_error(states[-1], flight.states[-1])
        ratio = path_length_ratio(states, flight.states)
        margin = cost_margin(
            routing_cost,
            features(states, times, spacing=spacing),
            features(*expert_trajectory(flight), spacing=spacing),
        )
    return FlightResult(
        icao24=flight.icao24,
        callsign=flight.callsign,
        t0=float(flight.t0),
        flow=flow_of(flight),
        timed_out=bool(result.timed_out),
        min_path_diff_m=float(diff),
        final_error_m=final,
        final_bearing_error_rad=bearing,
        length_ratio=ratio,
        margin_m=margin,
        seconds=float(result.seconds),
        expansions=int(result.expansions),
        bound=np.nan if result.timed_out else float(result.epsilon),
        symmetric_diff_m=symmetric_path_difference(states, flight.states, flight.t),
        frechet_m=frechet_distance(states, flight.states, flight.t),
    )


# The held-out comparison gets four times the training budget (600,000 expansions by default,
# 15-20 s here, within the paper's 30 s): training plans 180 times and needs speed, evaluation
# plans 24 times. The separation sequences keep the training budget.
EVAL_BUDGET_FACTOR = 4


def plan_named(item: tuple, costs: dict[str, Cost]) -> PlanResult:
    """A worker's plan under one of the shared costs: item = (cost name, `plan_item`)."""
    name, planned = item
    return plan_task(planned, costs[name])


def plan_in_sequence(
    flights: list[Flight],
    cost: Cost,
    cfg: TrainConfig,
    planner: PlannerConfig,
    workers: Workers | None = None,
    each=None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Plan flights in arrival order, each among the earlier ones as planned (recorded if timed
    out).

    `cost` carries the separation thresholds (`SeparationCylinders`, any traffic is replaced).
    Flights whose other aircraft are all planned go out together (`irl.parallel.waves`), so the
    plans equal the one-by-one order's.
    `each`: called once per finished plan (a progress bar).
    -> the flown trajectory of each flight [(states, times), ...].
    """
    workers = workers if workers is not None else Workers(1)
    # the earlier flights each one flies among; without cylinders none: every plan independent,
    # one wave
    others = [
        [j for j in range(k) if flights[j].t1 > flight.t0][-cfg.max_obstacles :]
        if cost.separation is not None
        else []
        for k, flight in enumerate(flights)
    ]
    routing_only = workers.share(Cost(routing=cost.routing))  # once for every wave
    flown: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(flights)
    for wave in waves(others):
        items = []
        for k in wave:
            cylinders = None
            if others[k]:
                clock, positions = obstacle_tracks(
                    [flown[j] for j in others[k]], dt=cfg.obstacle_dt
                )
                cylinders = with_traffic(cost, clock, positions).separation
            items.append(plan_item(flights[k], planner, cylinders))
        for k, result in zip(wave, workers.map(plan_task, items, shared=routing_only, each=each)):
            flown[k] = (
                expert_trajectory(flights[k]) if result.timed_out else learner_trajectory(result)
            )
    return flown


def evaluate_heldout(
    heldout: list[Flight],
    learned: Cost,
    cfg: TrainConfig,
    comparison: PlannerConfig,
    in_sequence: PlannerConfig,
    *,
    separation: bool = True,
    workers: Workers | None = None,
    each: Callable[[], None] | None = None,
) -> tuple[dict, dict[str, list[PlanResult]]]:
    """The comparison of `heldout` under path length and the learned J_a (planner `comparison`), and
    with `separation` the separation sequences (planner `in_sequence`): J_a only, J_a + J_o.

    `learned` is the model's cost (`irl.model_folder.load_cost`), `cfg` its training config.
    The sequences' waves are nearly serial on dense traffic: the comparison's plans and the other
    sequence fill the workers meanwhile (`Workers.together`; one worker: one after the other).
    `each` is called once per finished plan (2 + 2 per flight with `separation`).
    -> (metrics: budgets, summaries, per-flight rows, the ratio of the means and the separation
    losses; {side: [PlanResult per held-out flight]} of the comparison)
    """
    workers = workers if workers is not None else Workers(1)
    routing_only = Cost(routing=learned.routing)
    in_order = sorted(heldout, key=lambda f: f.t0)
    sequences = (routing_only, learned) if separation else ()

    def losses(cost: Cost) -> dict:
        return separation_losses(
            plan_in_sequence(in_order, cost, cfg, in_sequence, workers, each=each)
        )

    (compared, plans), *sequenced = workers.together(
        lambda: compare(heldout, comparison, routing_only, cfg, workers, each),
        *((lambda c=c: losses(c)) for c in sequences),
    )
    metrics = {
        "time_limit_s": comparison.time_limit,
        "max_expansions": comparison.max_expansions,
        "separation_max_expansions": in_sequence.max_expansions,
        "training_max_expansions": cfg.planner.max_expansions,
        "planner": comparison.to_json(),
        "timeout_policy": TIMEOUT_POLICY,
        **compared,
    }
    base, learn = (
        metrics["baseline"]["mean_min_path_diff_m"],
        metrics["learned"]["mean_min_path_diff_m"],
    )
    metrics["ratio_learned_to_baseline"] = learn / base if base > 0 else None
    if separation:
        metrics["separation_losses"] = {
            "recorded": separation_losses([expert_trajectory(f) for f in in_order]),
            "learned_routing_only": sequenced[0],
            "learned_routing_and_separation": sequenced[1],
            "rule": (
                "3 NM horizontal and 1,000 ft vertical at the same time, 10 s ticks, "
                "among held-out flights"
            ),
        }
    return metrics, plans


def evaluation_planners(
    trained: PlannerConfig, time_limit: float | None, max_expansions: int | None
) -> tuple[PlannerConfig, PlannerConfig]:
    """-> (the comparison's planner: EVAL_BUDGET_FACTOR times the training budget unless
    `max_expansions` says otherwise, the last share of it proving the bound as the plain
    `plan(s, g, load_cost(DIR))` call does (`PlannerConfig.proof_share`, a caller's setting);
    the separation sequences' planner: the training budget, as trained).
    The wall clock stays a safety net that scales with the budget."""
    if max_expansions is None and trained.max_expansions is not None:
        max_expansions = EVAL_BUDGET_FACTOR * trained.max_expansions
    limit = (
        trained.time_limit * EVAL_BUDGET_FACTOR
        if time_limit is None and trained.time_limit
        else time_limit
    )
    try:
        comparison = trained.replace(
            time_limit=limit, max_expansions=max_expansions, proof_share=PlannerConfig().proof_share
        )
        return comparison, trained.replace(time_limit=limit)
    except ValueError as err:  # a bad budget or clock from the command line
        raise InputError(str(err)) from None


def compare(
    heldout: list[Flight],
    planner: PlannerConfig,
    routing_only: Cost,
    cfg: TrainConfig,
    workers: Workers,
    each,
) -> tuple[dict, dict[str, list[PlanResult]]]:
    """The baseline-versus-learned plans of the held-out flights (one fan-out, in the background
    of whatever runs `together` with it; both costs shared once), scored.
    -> ({"baseline", "learned": summaries, "heldout", "per_flight"},
        {side: [PlanResult per flight]})"""
    costs = {"baseline": Cost(), "learned": routing_only}
    jobs = [(name, flight) for flight in heldout for name in costs]
    done = workers.map(
        plan_named,
        [(name, plan_item(flight, planner)) for name, flight in jobs],
        shared=costs,
        background=True,
        each=each,
    )
    results: dict[str, list[FlightResult]] = {"baseline": [], "learned": []}
    plans: dict[str, list[PlanResult]] = {"baseline": [], "learned": []}
    for (name, flight), result in zip(jobs, done):
        plans[name].append(result)
        results[name].append(score_plan(flight, result, routing_only, cfg.spacing))
    farther = sum(
        l.min_path_diff_m > b.min_path_diff_m
        for l, b in zip(results["learned"], results["baseline"])
    )
    part = {
        "baseline": summarize(results["baseline"]),
        "learned": summarize(results["learned"]),
        "n_learned_farther_than_baseline": int(farther),
        "heldout": [flight_id(f) for f in heldout],
        "per_flight": {name: [r.as_dict() for r in rs] for name, rs in results.items()},
    }
    return part, plans
