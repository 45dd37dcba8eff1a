"""`atc-irl crossval`: every arrival held out once (irl/crossval.py's folds), pooled figures.

Into `--out`: folds.json (the fold of every flight), per fold `fold-K/model` (a model folder
`evaluate` and `irl.load_cost` accept), `fold-K/eval/metrics.json` and its figures (what
`evaluate` writes, naming the held-out flights), with `training_budget` also
`fold-K/eval-training-budget/metrics.json`, with `plain_call` `fold-K/eval/plain-Ts.json` (the
plain call at T s of wall clock), and on top `metrics.json` (every budget's pooled figures with
95% bootstrap intervals, every flight's row) and `path_difference.png` (per flight, pooled).

An interrupted cross-validation resumes fold by fold: a finished model is kept, an unfinished
one continues from its checkpoint (`train --resume`), an evaluation whose metrics name the
fold's current model is kept. With `workers` > 1 the folds train and evaluate side by side, one
a worker; the plain calls then run one at a time, so their clock measures one search.

The folds train through `train` (irl/commands/train.py), so each fold's model folder is locked
while it trains; the cross-validation folder itself is locked for the whole run
(irl/folder_lock.py), so a second cross-validation into it is refused at once.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from atc_env.atomic import atomic_write_json, json_safe
from atc_env.data.airports import get_airport
from atc_env.data.load import load_arrivals
from atc_env.errors import output_folder
from irl.commands.evaluate import evaluate
from irl.commands.options import CrossvalCommand, EvaluateCommand, TrainCommand
from irl.commands.train import train
from irl.crossval import (
    assign_folds,
    fold_split,
    plot_pooled,
    pool_sides,
    pooled_rows,
    read_folds,
    write_folds,
)
from irl.evaluate import score_plan
from irl.folder_lock import FolderLock
from irl.model_folder import COST_META_FILE, check_model_folder, file_sha256, load_cost
from irl.parallel import Workers
from planners import plan

METRICS_FILE = "metrics.json"


def run(command: CrossvalCommand, quiet: bool = False) -> dict:
    """Cross-validate (resuming what a previous run left) and return the pooled metrics."""
    airport = get_airport(command.airport)
    out = output_folder(Path(command.out), "cross-validation folder")
    with FolderLock(out, "cross-validation folder"):
        return cross_validate(command, airport, out, quiet)


def cross_validate(command: CrossvalCommand, airport, out: Path, quiet: bool) -> dict:
    """`run` in its locked folder."""
    data = None if command.data is None else str(Path(command.data).resolve())
    flights = load_arrivals(airport, data, **dataclasses.asdict(command.data_options))
    folds = read_folds(out, flights, command.folds, command.seed, airport.icao, data)
    if folds is None:
        folds = assign_folds(flights, command.folds, command.seed)
        write_folds(out, flights, folds, command.seed, airport.icao, data)
    items = [(k, command, data) for k in range(command.folds)]
    with Workers(command.workers, command.ray_address) as pool:
        with tqdm(
            total=command.folds, desc=f"crossval {airport.icao}", unit="fold", disable=quiet
        ) as bar:
            inner_quiet = quiet or pool.parallel  # workers' bars would interleave
            results = pool.map(run_fold, [(*item, inner_quiet) for item in items], each=bar.update)
    plain = {
        limit: [
            plain_calls(out / f"fold-{k}", command, flights, folds == k, limit, quiet)
            for k in range(command.folds)
        ]
        for limit in command.plain_call
    }
    metrics = pooled_metrics(command, airport.icao, results, plain)
    atomic_write_json(out / METRICS_FILE, json_safe(metrics))
    baseline, learned = pooled_rows([r["evaluation"] for r in results])
    plot_pooled(
        baseline,
        learned,
        f"{airport.icao}: every arrival held out once ({command.folds} folds)",
        out / "path_difference.png",
    )
    if not quiet:
        print(format_summary(metrics))
    return metrics


def run_fold(item: tuple, _shared=None) -> dict:
    """One fold's training and evaluations (a worker's task): item = (fold, command, data path,
    quiet). -> {"evaluation": metrics.json of fold-K/eval, "training_budget": ... or None}"""
    k, command, data, quiet = item
    airport = get_airport(command.airport)
    fold_dir = Path(command.out) / f"fold-{k}"
    model = fold_dir / "model"
    if not _finished(model):
        flights = load_arrivals(airport, data, **dataclasses.asdict(command.data_options))
        folds = read_folds(
            Path(command.out), flights, command.folds, command.seed, airport.icao, data
        )
        resume = (model / "config.json").exists()
        trained = TrainCommand(
            out=model,
            airport=command.airport,
            data=command.data,
            data_options=command.data_options,
            seed=command.seed,
            resume=resume,
            train=command.train,
        )
        with Workers(1) as one:
            train(airport, trained, one, quiet=quiet, split=fold_split(folds, k))
    sha = file_sha256(model / COST_META_FILE)
    found = {
        "evaluation": _evaluated(
            model, fold_dir / "eval", sha, command, command.max_expansions, quiet, True
        )
    }
    found["training_budget"] = None
    if command.training_budget:
        _, cfg, _ = check_model_folder(model)
        found["training_budget"] = _evaluated(
            model,
            fold_dir / "eval-training-budget",
            sha,
            command,
            cfg.planner.max_expansions,
            quiet,
            False,
        )
    return found


def _finished(model: Path) -> bool:
    """Whether `model` holds a finished model whose files belong together."""
    if not (model / COST_META_FILE).exists():
        return False
    check_model_folder(model)  # a mixed or edited folder is an error, not something to train over
    return True


def _evaluated(
    model: Path,
    out: Path,
    sha: str,
    command: CrossvalCommand,
    budget: int | None,
    quiet: bool,
    separation: bool,
) -> dict:
    """The fold's evaluation at `budget` expansions: the metrics.json already there if it names
    this model and budget, else a new evaluation."""
    path = out / METRICS_FILE
    if path.exists():
        try:
            kept = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            kept = None
        if (
            isinstance(kept, dict)
            and kept.get("model_cost_sha256") == sha
            and (budget is None or kept.get("max_expansions") == budget)
        ):
            return kept
    asked = EvaluateCommand(
        model=model,
        out=out,
        max_expansions=budget,
        time_limit=command.time_limit,
        separation=separation and command.separation,
    )
    with Workers(1) as one:
        return json.loads(json.dumps(json_safe(evaluate(model, out, asked, one, quiet=True))))


def plain_calls(
    fold_dir: Path,
    command: CrossvalCommand,
    flights: list,
    held: np.ndarray,
    limit: float,
    quiet: bool,
) -> dict:
    """The plain call at `limit` s on the fold's held-out flights: `plan(s, g, load_cost(model),
    time_limit=limit)` and `plan(s, g, time_limit=limit)`, scored like the evaluation; kept in
    fold-K/eval/plain-{limit}s.json for the fold's current model."""
    model = fold_dir / "model"
    sha = file_sha256(model / COST_META_FILE)
    path = fold_dir / "eval" / f"plain-{limit:g}s.json"
    if path.exists():
        kept = json.loads(path.read_text())
        if kept.get("model_cost_sha256") == sha:
            return kept
    _, cfg, _ = check_model_folder(model)
    learned = load_cost(model)
    routing_only = dataclasses.replace(learned, separation=None)
    heldout = [f for f, h in zip(flights, held) if h]
    rows: dict[str, list] = {"baseline": [], "learned": []}
    for f in tqdm(
        heldout, desc=f"plain call {limit:g} s, {fold_dir.name}", unit="flight", disable=quiet
    ):
        for side, cost in (("baseline", None), ("learned", routing_only)):
            result = plan(f.states[0], f.states[-1], cost, time_limit=limit, t0=float(f.t0))
            rows[side].append(score_plan(f, result, routing_only, cfg.spacing).as_dict())
    found = {"model_cost_sha256": sha, "time_limit_s": limit, "per_flight": rows}
    atomic_write_json(path, json_safe(found))
    return found


def pooled_metrics(
    command: CrossvalCommand, airport: str, results: list[dict], plain: dict
) -> dict:
    """DIR/metrics.json: per budget the pooled figures (irl.crossval.pool_sides), and every row."""
    budgets = {"evaluation": [r["evaluation"] for r in results]}
    if all(r["training_budget"] is not None for r in results):
        budgets["training_budget"] = [r["training_budget"] for r in results]
    for limit, per_fold in plain.items():
        budgets[f"plain_call_{limit:g}s"] = per_fold
    pooled, rows = {}, {}
    for name, per_fold in budgets.items():
        baseline, learned = pooled_rows(per_fold)
        pooled[name] = pool_sides(baseline, learned, seed=command.seed)
        rows[name] = {"baseline": baseline, "learned": learned}
    evaluation = budgets["evaluation"]
    return {
        "airport": airport,
        "folds": command.folds,
        "seed": command.seed,
        "evaluation_max_expansions": evaluation[0].get("max_expansions"),
        "training_max_expansions": evaluation[0].get("training_max_expansions"),
        "fold_models": [
            str(Path(command.out) / f"fold-{k}" / "model") for k in range(command.folds)
        ],
        "pooled": pooled,
        "per_flight": rows,
        "method": (
            "every arrival held out once; means over flights with 95% percentile-bootstrap "
            "intervals (flights resampled, irl/crossval.py)"
        ),
    }


def format_summary(metrics: dict) -> str:
    """The pooled table: one row per budget."""
    lines = [
        f"{metrics['airport']}, {metrics['folds']} folds, every arrival held out once "
        f"({metrics['pooled']['evaluation']['n_flights']} flights)"
    ]
    header = (
        "budget",
        "length only",
        "learned J_a (95% CI)",
        "ratio",
        "both dirs",
        "bound<=2",
        "farther",
    )
    table = [header]
    for name, p in metrics["pooled"].items():
        b, l = p["baseline"]["min_path_diff_m"], p["learned"]["min_path_diff_m"]
        lo, hi = l["ci95"]
        table.append(
            (
                name.replace("_", " "),
                f"{b['mean'] / 1e3:.2f} km",
                f"{l['mean'] / 1e3:.2f} km ({lo / 1e3:.2f}-{hi / 1e3:.2f})",
                f"{p['ratio_learned_to_baseline']['value']:.2f}",
                f"{p['learned']['symmetric_diff_m']['mean'] / 1e3:.2f} km",
                f"{p['learned']['n_bound_at_most_2']}/{p['n_flights']}",
                f"{p['n_learned_farther_than_baseline']}/{p['n_flights']}",
            )
        )
    width = [max(len(r[i]) for r in table) for i in range(len(header))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, width)) for r in table]
    return "\n".join(lines)
