"""`atc-irl figures`: a trained model's figures drawn again into a folder, from the model folder
and its evaluation (`atc-irl evaluate`'s metrics.json), so that the documentation's figures
come from one command: path_difference.png, training_curves.png (from train_log.csv),
expert_vs_learner_3d.png (the two held-out flights where learning helps most, planned again
with the evaluation's planner: the same plans when its expansion budget binds),
routing_cost_map.png and env_frame.png (the environment under the learned cost, by default when
most recorded arrivals are airborne at once).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from atc_env.costs import Cost
from atc_env.data.airports import get_airport
from atc_env.data.load import load_arrivals
from atc_env.envs import arrivals
from atc_env.errors import InputError, output_folder, read_json, require_mapping
from irl.commands.data import max_airborne
from irl.commands.options import FiguresCommand
from irl.figures import (
    env_frame,
    expert_vs_learner,
    gain_picks,
    path_difference,
    routing_cost_map,
    training_curves,
)
from irl.model_folder import (
    CONFIG_FILE,
    CURVES_FILE,
    check_model_folder,
    load_cost,
    read_data_options,
    read_records,
)
from planners import PlannerConfig, plan

METRICS_FILE = "metrics.json"
FIGURES = (
    "path_difference.png",
    CURVES_FILE,
    "expert_vs_learner_3d.png",
    "routing_cost_map.png",
    "env_frame.png",
)


def run(command: FiguresCommand) -> list[Path]:
    """Draw the five figures into `command.out`; returns their paths."""
    model = Path(command.model)
    settings, cfg, _ = check_model_folder(model)
    evaluation = Path(command.eval) if command.eval is not None else model / "eval"
    metrics = read_metrics(evaluation / METRICS_FILE)
    out = output_folder(command.out)
    airport = get_airport(settings["airport"])
    flights = load_arrivals(
        airport,
        settings["data"],
        **dataclasses.asdict(read_data_options(settings, model / CONFIG_FILE)),
    )
    heldout = evaluated_flights(flights, metrics, evaluation / METRICS_FILE)
    learned = load_cost(model)
    paths = [out / name for name in FIGURES]

    path_difference(metrics, len(heldout), paths[0])
    training_curves(read_records(model), paths[1])
    picks = gain_picks(metrics)
    planner = PlannerConfig.from_json(metrics["planner"], strict=True)
    costs = {"baseline": Cost(), "learned": Cost(routing=learned.routing)}
    plans = {name: [None] * len(heldout) for name in costs}
    for i in picks:
        f = heldout[i]
        for name, cost in costs.items():
            plans[name][i] = plan(f.states[0], f.states[-1], cost, planner, t0=float(f.t0))
    expert_vs_learner(heldout, plans, metrics, paths[2], picks)
    routing_cost_map(learned, heldout, paths[3])
    start = max_airborne(flights)[1] if command.frame_start is None else command.frame_start
    env = arrivals.parallel_env(
        airport=airport.icao,
        path=settings["data"],
        start=start,
        agents=0,
        fixed_agents=False,
        cost=learned,
        render_mode="rgb_array",
    )
    env.reset(seed=0)
    env_frame(env.render(), paths[4])
    env.close()
    for path in paths:
        print(path)
    return paths


def read_metrics(path: Path) -> dict:
    """metrics.json of `atc-irl evaluate`, with what the figures read."""
    metrics = require_mapping(read_json(path, METRICS_FILE), path, METRICS_FILE)
    for key in ("baseline", "learned", "per_flight", "heldout", "planner"):
        if key not in metrics:
            raise InputError(f"has no {key!r} (written by `atc-irl evaluate`?)", path)
    return metrics


def evaluated_flights(flights: list, metrics: dict, path: Path) -> list:
    """The held-out flights the evaluation planned, in its order (matched by icao24 and start
    time)."""
    found = []
    for entry in metrics["heldout"]:
        match = [
            f
            for f in flights
            if isinstance(entry, dict)
            and f.icao24 == entry.get("icao24")
            and abs(float(f.t0) - float(entry.get("t0", "nan"))) < 1.0
        ]
        if not match:
            raise InputError(
                f"held-out flight {entry!r} is not in the model's data "
                "(another model's evaluation?)",
                path,
            )
        found.append(match[0])
    if len(found) != len(metrics["per_flight"]["learned"]):
        raise InputError("its per-flight rows and held-out flights differ in number", path)
    return found
