"""`atc-irl evaluate`: the path-length-only planner versus the learned cost on held-out flights
(irl/evaluate.py), into OUT/metrics.json ({"baseline", "learned", "separation_losses",
"heldout", ...}), a printed table and the figures (irl/figures.py: path_difference.png,
training_curves.png, expert_vs_learner_3d.png, routing_cost_map.png).
"""

from __future__ import annotations

import dataclasses
import threading
from pathlib import Path

from tqdm import tqdm

from atc_env.atomic import atomic_write_json, json_safe
from atc_env.data.airports import get_airport
from atc_env.data.load import load_arrivals
from atc_env.errors import output_folder
from irl.commands.options import EvaluateCommand
from irl.evaluate import evaluate_heldout, evaluation_planners
from irl.figures import draw_evaluation_figures
from irl.model_folder import (
    COST_META_FILE,
    CONFIG_FILE,
    check_model_folder,
    file_sha256,
    load_cost,
    read_data_options,
)
from irl.parallel import Workers
from irl.split import read_split


def run(command: EvaluateCommand, quiet: bool = False) -> dict:
    """Evaluate the model folder `command.model` on its held-out flights (the first `max_flights`
    by start time if given); write metrics.json and the figures into `command.out`, print the
    table (unless `quiet`: no table, no progress bar); return the metrics.

    `max_expansions` is the planner budget of the baseline-versus-learned comparison (default:
    `irl.evaluate.EVAL_BUDGET_FACTOR` times the training budget). `workers` and `ray_address`
    say where the plans run (`irl.parallel.Workers`); the metrics do not depend on it."""
    with Workers(command.workers, command.ray_address) as workers:
        return evaluate(Path(command.model), Path(command.out), command, workers, quiet)


def evaluate(
    model: Path, out: Path, command: EvaluateCommand, workers: Workers, quiet: bool = False
) -> dict:
    """`run` with the workers started."""
    # cost, config and split must come from one training run (their content hashes agree)
    settings, cfg, meta = check_model_folder(model)
    comparison, in_sequence = evaluation_planners(
        cfg.planner, command.time_limit, command.max_expansions
    )
    output_folder(out)
    airport = get_airport(settings["airport"])
    options = read_data_options(settings, model / CONFIG_FILE)
    flights = load_arrivals(
        airport, settings["data"], mapper=workers.map, **dataclasses.asdict(options)
    )
    split = read_split(model, flights)  # drawn for this config.json: check_model_folder checked
    heldout = [flights[i] for i in split.heldout][: command.max_flights]
    learned = load_cost(
        model, airport=airport
    )  # cost.json's airport is config.json's, whose data this loads
    n_plans = len(heldout) * (2 + (2 if command.separation else 0))
    with _Progress(n_plans, f"evaluate {airport.icao}", quiet) as tick:
        found, plans = evaluate_heldout(
            heldout,
            learned,
            cfg,
            comparison,
            in_sequence,
            separation=command.separation,
            workers=workers,
            each=tick,
        )
    draw_evaluation_figures(model, out, heldout, plans, found, learned)
    metrics = {
        "airport": settings["airport"],
        "model": str(model),
        "model_cost_sha256": file_sha256(
            model / COST_META_FILE
        ),  # which model, even if the folder is retrained
        **found,
    }
    losses = metrics.pop("separation_losses", None)
    metrics["separation_thresholds"] = {
        "v_xy_m": meta["separation"]["v_xy_m"],
        "v_z_m": meta["separation"]["v_z_m"],
        "initial_v_xy_m": cfg.v_xy_m,
        "initial_v_z_m": cfg.v_z_m,
    }
    if losses is not None:
        metrics["separation_losses"] = losses
    atomic_write_json(out / "metrics.json", json_safe(metrics))
    if not quiet:
        print(format_table(metrics))
    return metrics


class _Progress:
    """One tqdm bar over plans; the context value is a thread-safe tick (`together`'s threads
    share it)."""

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

    rows.append(
        (
            "mean min path difference",
            f"{km(b['mean_min_path_diff_m'])} +- {km(b['std_min_path_diff_m'])}",
            f"{km(l['mean_min_path_diff_m'])} +- {km(l['std_min_path_diff_m'])}",
        )
    )
    rows.append(
        (
            "  solved only",
            km(b["solved_mean_min_path_diff_m"]),
            km(l["solved_mean_min_path_diff_m"]),
        )
    )
    if l.get("mean_symmetric_diff_m") is not None:  # metrics written before the fields have neither
        rows.append(
            ("  both directions", km(b["mean_symmetric_diff_m"]), km(l["mean_symmetric_diff_m"]))
        )
        rows.append(("discrete Frechet distance", km(b["mean_frechet_m"]), km(l["mean_frechet_m"])))
    if "n_learned_farther_than_baseline" in metrics:
        rows.append(
            (
                "farther than length only",
                "",
                f"{metrics['n_learned_farther_than_baseline']}/{l['n_flights']}",
            )
        )
    rows.append(
        ("time-outs", f"{b['n_timeouts']}/{b['n_flights']}", f"{l['n_timeouts']}/{l['n_flights']}")
    )
    rows.append(("final-state error", km(b["mean_final_error_m"]), km(l["mean_final_error_m"])))
    rows.append(
        (
            "path length / recorded",
            f"{b['mean_length_ratio'] or float('nan'):.2f}",
            f"{l['mean_length_ratio'] or float('nan'):.2f}",
        )
    )
    if "n_bound_at_most_2" in l:  # metrics written before the field have no bounds

        def bounds(side):
            median = "-" if side["median_bound"] is None else f"{side['median_bound']:.2f}"
            return f"<= 2 on {side['n_bound_at_most_2']}/{side['n_flights']} (median {median})"

        rows.append(("proven bound", bounds(b), bounds(l)))
    width = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, width)) for r in rows]
    t = metrics["separation_thresholds"]
    lines.append(
        f"learned separation thresholds: v_xy {t['v_xy_m'] / 1e3:.2f} km "
        f"(from {t['initial_v_xy_m'] / 1e3:.1f}), "
        f"v_z {t['v_z_m'] / 1e3:.2f} km (from {t['initial_v_z_m'] / 1e3:.1f})"
    )
    if "separation_losses" in metrics:
        s = metrics["separation_losses"]
        lines.append(
            "pairs losing 3 NM / 1000 ft: recorded {}, J_a only {}, J_a + J_o {}".format(
                s["recorded"]["pairs_losing_separation"],
                s["learned_routing_only"]["pairs_losing_separation"],
                s["learned_routing_and_separation"]["pairs_losing_separation"],
            )
        )
    return "\n".join(lines)
