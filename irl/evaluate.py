"""`atc-irl evaluate`: the path-length-only planner versus the learned cost on held-out flights.

Writes `metrics.json` ({"baseline", "learned", "learned_separation", "heldout", ...}), prints a
table, and draws the figures (`irl/evaluate_figures.py`).

Every held-out flight counts: a time-out is a failure (see `irl.metrics.TIMEOUT_POLICY`).
Separation is checked by planning the held-out flights in arrival order, each among the
earlier ones as planned (J_a + J_o), and counting losses of 3 NM / 1,000 ft among the plans,
next to the same count for J_a-only plans and for the recordings.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
from tqdm import tqdm

from atc_env.atomic import atomic_write_json
from atc_env.costs import Cost
from atc_env.data.flight import Flight
from atc_env.data.load import load_arrivals
from atc_env.errors import InputError, output_folder
from irl.costs import COST_META_FILE, load_cost, with_traffic
from irl.features import expert_trajectory, features, learner_trajectory, obstacle_tracks, straight_line
from irl.maxent import TrainConfig, _json_safe
from irl.metrics import (
    TIMEOUT_POLICY, FlightResult, average_min_path_difference, cost_margin, final_state_error, path_length_ratio,
    separation_losses, summarize,
)
from irl.evaluate_figures import draw_figures
from irl.model_folder import check_model_folder, file_sha256
from irl.parallel import Workers, plan_item, plan_task, waves
from irl.split import flight_id, flow_of, read_split
from planners import PlannerConfig, PlanResult


def _evaluate_plan(flight: Flight, result: PlanResult, routing_cost: Cost, spacing: float) -> FlightResult:
    if result.timed_out:
        line = straight_line(flight.states[0], flight.states[-1], spacing)
        diff = average_min_path_difference(line, flight.states, flight.t)
        final, bearing, ratio, margin = np.nan, np.nan, np.nan, np.nan
    else:
        states, times = learner_trajectory(result)
        diff = average_min_path_difference(states, flight.states, flight.t)
        final, bearing = final_state_error(states[-1], flight.states[-1])
        ratio = path_length_ratio(states, flight.states)
        margin = cost_margin(routing_cost, features(states, times, spacing=spacing), features(*expert_trajectory(flight), spacing=spacing))
    return FlightResult(
        icao24=flight.icao24, callsign=flight.callsign, t0=float(flight.t0), flow=flow_of(flight),
        timed_out=bool(result.timed_out), min_path_diff_m=float(diff), final_error_m=final,
        final_bearing_error_rad=bearing, length_ratio=ratio, margin_m=margin, seconds=float(result.seconds),
        expansions=int(result.expansions), bound=np.nan if result.timed_out else float(result.epsilon),
    )


# The held-out comparison gets four times the training budget (600,000 expansions by default,
# 15-20 s here, within the paper's 30 s): training plans 180 times and needs speed, evaluation
# plans 24 times. The separation sequences keep the training budget.
EVAL_BUDGET_FACTOR = 4


def plan_named(item: tuple, costs: dict[str, Cost]) -> PlanResult:
    """A worker's plan under one of the shared costs: item = (cost name, `plan_item`)."""
    name, planned = item
    return plan_task(planned, costs[name])


def plan_in_sequence(flights: list[Flight], cost: Cost, cfg: TrainConfig, planner: PlannerConfig,
                     workers: Workers | None = None, each=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Plan flights in arrival order, each among the earlier ones as planned (recorded if timed out).

    `cost` carries the separation thresholds (`SeparationCylinders`, any traffic is replaced).
    Flights whose other aircraft are all planned go out together (`irl.parallel.waves`), so the
    plans equal the one-by-one order's.
    `each`: called once per finished plan (a progress bar).
    -> the flown trajectory of each flight [(states, times), ...].
    """
    workers = workers if workers is not None else Workers(1)
    # the earlier flights each one flies among; without cylinders none: every plan independent, one wave
    others = [[j for j in range(k) if flights[j].t1 > flight.t0][-cfg.max_obstacles:] if cost.separation is not None else []
              for k, flight in enumerate(flights)]
    routing_only = workers.share(Cost(routing=cost.routing))  # once for every wave
    flown: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(flights)
    for wave in waves(others):
        items = []
        for k in wave:
            cylinders = None
            if others[k]:
                clock, positions = obstacle_tracks([flown[j] for j in others[k]], dt=cfg.obstacle_dt)
                cylinders = with_traffic(cost, clock, positions).separation
            items.append(plan_item(flights[k], planner, cylinders))
        for k, result in zip(wave, workers.map(plan_task, items, shared=routing_only, each=each)):
            flown[k] = expert_trajectory(flights[k]) if result.timed_out else learner_trajectory(result)
    return flown


def evaluate_command(
    model: Path, out: Path, time_limit: float | None = None, separation: bool = True,
    max_flights: int | None = None, quiet: bool = False, max_expansions: int | None = None,
    workers: int = 1, ray_address: str | None = None,
) -> dict:
    """Evaluate the model folder `model` on its held-out flights (the first `max_flights` by start
    time if given: notebook, tests); write into `out`; return the metrics.

    `max_expansions` is the planner budget of the baseline-versus-learned comparison (default:
    EVAL_BUDGET_FACTOR times the training budget). `workers` and `ray_address` say where the
    plans run (`irl.parallel.Workers`); the metrics do not depend on it."""
    with Workers(workers, ray_address) as pool:
        return _evaluate(Path(model), Path(out), time_limit, separation, max_flights, quiet, max_expansions, pool)


def _evaluate(model: Path, out: Path, time_limit: float | None, separation: bool, max_flights: int | None, quiet: bool,
              max_expansions: int | None, workers: Workers) -> dict:
    # cost, config and split must come from one training run (their content hashes agree)
    settings, cfg, meta = check_model_folder(model)
    comparison, in_sequence = _planners(cfg.planner, time_limit, max_expansions)
    output_folder(out)
    flights = load_arrivals(settings["airport"], settings["data"], mapper=workers.map)
    split = read_split(model, flights)  # drawn for this config.json: check_model_folder checked
    heldout = [flights[i] for i in split.heldout][:max_flights]
    learned = load_cost(model)
    routing_only = Cost(routing=learned.routing)
    in_order = sorted(heldout, key=lambda f: f.t0)
    sequences = (routing_only, learned) if separation else ()

    def compare() -> dict:
        part, plans = _compare(heldout, comparison, routing_only, cfg, workers, tick)
        draw_figures(model, out, heldout, plans, part, learned)
        return part

    def losses(cost: Cost) -> dict:
        return separation_losses(plan_in_sequence(in_order, cost, cfg, in_sequence, workers, each=tick))

    # The sequences' waves are nearly serial on dense traffic: the comparison's plans and the other
    # sequence fill the workers meanwhile (`Workers.together`; one worker: one after the other).
    with _Progress(len(heldout) * (2 + len(sequences)), f"evaluate {settings['airport']}", quiet) as tick:
        compared, *sequenced = workers.together(compare, *((lambda c=c: losses(c)) for c in sequences))

    metrics = {
        "airport": settings["airport"],
        "model": str(model),
        "model_cost_sha256": file_sha256(model / COST_META_FILE),  # which model, even if the folder is retrained
        "time_limit_s": comparison.time_limit,
        "max_expansions": comparison.max_expansions,
        "separation_max_expansions": in_sequence.max_expansions,
        "training_max_expansions": cfg.planner.max_expansions,
        "planner": comparison.to_json(),
        "timeout_policy": TIMEOUT_POLICY,
        **compared,
    }
    base, learn = metrics["baseline"]["mean_min_path_diff_m"], metrics["learned"]["mean_min_path_diff_m"]
    metrics["ratio_learned_to_baseline"] = learn / base if base > 0 else None
    metrics["separation_thresholds"] = {
        "v_xy_m": meta["separation"]["v_xy_m"], "v_z_m": meta["separation"]["v_z_m"],
        "initial_v_xy_m": cfg.v_xy_m, "initial_v_z_m": cfg.v_z_m,
    }
    if separation:
        metrics["separation_losses"] = {
            "recorded": separation_losses([expert_trajectory(f) for f in in_order]),
            "learned_routing_only": sequenced[0],
            "learned_routing_and_separation": sequenced[1],
            "rule": "3 NM horizontal and 1,000 ft vertical at the same time, 10 s ticks, among held-out flights",
        }
    atomic_write_json(out / "metrics.json", _json_safe(metrics))
    if not quiet:
        print(format_table(metrics))
    return metrics


def _planners(trained: PlannerConfig, time_limit: float | None, max_expansions: int | None) -> tuple[PlannerConfig, PlannerConfig]:
    """-> (the comparison's planner: EVAL_BUDGET_FACTOR times the training budget unless
    `max_expansions` says otherwise, the last share of it proving the bound as the plain
    `plan(s, g, load_cost(DIR))` call does (`PlannerConfig.proof_share`, a caller's setting);
    the separation sequences' planner: the training budget, as trained).
    The wall clock stays a safety net that scales with the budget."""
    if max_expansions is None and trained.max_expansions is not None:
        max_expansions = EVAL_BUDGET_FACTOR * trained.max_expansions
    limit = trained.time_limit * EVAL_BUDGET_FACTOR if time_limit is None and trained.time_limit else time_limit
    try:
        comparison = trained.replace(time_limit=limit, max_expansions=max_expansions,
                                     proof_share=PlannerConfig().proof_share)
        return comparison, trained.replace(time_limit=limit)
    except ValueError as err:  # a bad budget or clock from the command line
        raise InputError(str(err)) from None


def _compare(heldout: list[Flight], planner: PlannerConfig, routing_only: Cost, cfg: TrainConfig, workers: Workers,
             each) -> tuple[dict, dict[str, list[PlanResult]]]:
    """The baseline-versus-learned plans of the held-out flights (one fan-out, in the background
    of whatever runs `together` with it; both costs shared once), scored.
    -> ({"baseline", "learned": summaries, "heldout", "per_flight"}, {side: [PlanResult per flight]})"""
    costs = {"baseline": Cost(), "learned": routing_only}
    jobs = [(name, flight) for flight in heldout for name in costs]
    done = workers.map(plan_named, [(name, plan_item(flight, planner)) for name, flight in jobs], shared=costs,
                       background=True, each=each)
    results: dict[str, list[FlightResult]] = {"baseline": [], "learned": []}
    plans: dict[str, list[PlanResult]] = {"baseline": [], "learned": []}
    for (name, flight), result in zip(jobs, done):
        plans[name].append(result)
        results[name].append(_evaluate_plan(flight, result, routing_only, cfg.spacing))
    part = {"baseline": summarize(results["baseline"]), "learned": summarize(results["learned"]),
            "heldout": [flight_id(f) for f in heldout],
            "per_flight": {name: [r.as_dict() for r in rs] for name, rs in results.items()}}
    return part, plans


class _Progress:
    """One tqdm bar over plans; the context value is a thread-safe tick (`together`'s threads share it)."""

    def __init__(self, total: int, label: str, quiet: bool) -> None:
        self._bar = tqdm(total=total, desc=label, unit="plan", disable=quiet)
        self._lock = threading.Lock()

    def tick(self) -> None:
        with self._lock:
            self._bar.update(1)

    def __enter__(self):
        return self.tick

    def __exit__(self, *exc) -> None:
        self._bar.close()


def format_table(metrics: dict) -> str:
    rows = [("", "baseline (length only)", "learned J_a")]
    b, l = metrics["baseline"], metrics["learned"]

    def km(v):
        return "-" if v is None else f"{v / 1e3:.2f} km"

    rows.append(("mean min path difference", f"{km(b['mean_min_path_diff_m'])} +- {km(b['std_min_path_diff_m'])}",
                 f"{km(l['mean_min_path_diff_m'])} +- {km(l['std_min_path_diff_m'])}"))
    rows.append(("  solved only", km(b["solved_mean_min_path_diff_m"]), km(l["solved_mean_min_path_diff_m"])))
    rows.append(("time-outs", f"{b['n_timeouts']}/{b['n_flights']}", f"{l['n_timeouts']}/{l['n_flights']}"))
    rows.append(("final-state error", km(b["mean_final_error_m"]), km(l["mean_final_error_m"])))
    rows.append(("path length / recorded", f"{b['mean_length_ratio'] or float('nan'):.2f}", f"{l['mean_length_ratio'] or float('nan'):.2f}"))
    if "n_bound_at_most_2" in l:  # metrics written before the field have no bounds

        def bounds(side):
            median = "-" if side["median_bound"] is None else f"{side['median_bound']:.2f}"
            return f"<= 2 on {side['n_bound_at_most_2']}/{side['n_flights']} (median {median})"

        rows.append(("proven bound", bounds(b), bounds(l)))
    width = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, width)) for r in rows]
    t = metrics["separation_thresholds"]
    lines.append(f"learned separation thresholds: v_xy {t['v_xy_m'] / 1e3:.2f} km (from {t['initial_v_xy_m'] / 1e3:.1f}), "
                 f"v_z {t['v_z_m'] / 1e3:.2f} km (from {t['initial_v_z_m'] / 1e3:.1f})")
    if "separation_losses" in metrics:
        s = metrics["separation_losses"]
        lines.append("pairs losing 3 NM / 1000 ft: recorded {}, J_a only {}, J_a + J_o {}".format(
            s["recorded"]["pairs_losing_separation"], s["learned_routing_only"]["pairs_losing_separation"],
            s["learned_routing_and_separation"]["pairs_losing_separation"]))
    return "\n".join(lines)
