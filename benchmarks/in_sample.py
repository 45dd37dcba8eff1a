"""How well each cross-validation fold's model reproduces its own training flights, beside the
flights it held out: the ceiling a held-out figure cannot beat.

For every fold of an `atc-irl crossval` folder, the fold's model plans each of its flights, the
ones it trained on and the ones it held out, at the evaluation's budget (4 x training's
expansions, bound by expansions, so the result does not depend on the machine or on
`--workers`). Each plan is scored like the evaluation (`irl.evaluate.score_plan`: the paper's
mean minimum path difference) and again with heights dropped (the horizontal part). Pooled
means with 95% bootstrap intervals (`irl.crossval.bootstrap_interval`) go to
DIR/in_sample.json and are printed; a rerun keeps the folds already done.

    python benchmarks/in_sample.py --crossval runs/crossval [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from atc_env.atomic import atomic_write_json, json_safe
from atc_env.data.load import load_arrivals
from irl.crossval import FOLDS_FILE, bootstrap_interval, read_folds
from irl.evaluate import evaluation_planners, score_plan
from irl.features import learner_trajectory, straight_line
from irl.metrics import average_min_path_difference
from irl.model_folder import COST_META_FILE, check_model_folder, file_sha256, load_cost
from irl.parallel import Workers, plan_item, plan_task

OUT_FILE = "in_sample.json"
SIDES = ("trained", "held_out")


def fold_of_each(crossval: Path) -> tuple[list, np.ndarray]:
    """The arrivals the cross-validation drew its folds from, and the fold of each: the data
    DIR/folds.json names, checked against it by `irl.crossval.read_folds`."""
    saved = json.loads((crossval / FOLDS_FILE).read_text())
    flights = load_arrivals(saved["airport"], saved["data"])
    folds = read_folds(
        crossval, flights, saved["folds"], saved["seed"], saved["airport"], saved["data"]
    )
    return flights, folds


def horizontal(states: np.ndarray) -> np.ndarray:
    """States with their heights set to 0, so a path difference measures only x and y."""
    flat = np.array(states, dtype=np.float64)
    flat[:, 2] = 0.0
    return flat


def score(flight, result, routing_only, spacing: float) -> dict:
    """The evaluation's row of one plan, with `horizontal_diff_m` beside its 3-D difference
    (a time-out is charged the straight line, as the evaluation charges it)."""
    row = score_plan(flight, result, routing_only, spacing).as_dict()
    if result.timed_out:  # the evaluation's rule: a time-out flew the straight line
        states = straight_line(flight.states[0], flight.states[-1], spacing)
    else:
        states, _ = learner_trajectory(result)
    row["horizontal_diff_m"] = average_min_path_difference(
        horizontal(states), horizontal(flight.states), flight.t
    )
    return row


def run_fold(
    model: Path, sha: str, flights: list, folds: np.ndarray, k: int, workers: Workers
) -> dict:
    """Plans of fold k's model from every flight, scored, split into trained and held out."""
    _, cfg, _ = check_model_folder(model)
    routing_only = dataclasses.replace(load_cost(model), separation=None)
    comparison, _ = evaluation_planners(cfg.planner, None, None)
    bar = tqdm(total=len(flights), desc=f"fold {k}", unit="plan")
    results = workers.map(
        plan_task,
        [plan_item(f, comparison) for f in flights],
        shared=routing_only,
        each=lambda: bar.update(1),
    )
    bar.close()
    rows: dict[str, list] = {side: [] for side in SIDES}
    for f, fold, result in zip(flights, folds, results):
        rows["held_out" if fold == k else "trained"].append(
            score(f, result, routing_only, cfg.spacing)
        )
    return {
        "model_cost_sha256": sha,
        "max_expansions": comparison.max_expansions,
        "rows": rows,
    }


def pooled(done: list[dict], seed: int = 0) -> dict:
    """Per side, the mean over flights (every fold's rows together) with 95% intervals."""
    out = {}
    for side in SIDES:
        rows = [r for fold in done for r in fold["rows"][side]]
        out[side] = {"n_flights": len(rows)}
        for name in ("min_path_diff_m", "horizontal_diff_m"):
            values = np.array([r[name] for r in rows], dtype=np.float64)
            lo, hi = bootstrap_interval(values, np.mean, np.random.default_rng(seed))
            out[side][name] = {"mean": float(values.mean()), "ci95": [lo, hi]}
        out[side]["timed_out"] = int(sum(r["timed_out"] for r in rows))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--crossval", type=Path, required=True, help="an atc-irl crossval --out")
    parser.add_argument("--workers", type=int, default=1, help="plans at once (threads)")
    args = parser.parse_args()
    flights, folds = fold_of_each(args.crossval)
    path = args.crossval / OUT_FILE
    kept = json.loads(path.read_text()) if path.exists() else {"folds": {}}
    done = []
    with Workers(args.workers) as workers:
        for k in range(int(folds.max()) + 1):
            model = args.crossval / f"fold-{k}" / "model"
            sha = file_sha256(model / COST_META_FILE)
            previous = kept["folds"].get(str(k))
            if previous and previous["model_cost_sha256"] == sha:
                done.append(previous)
                continue
            done.append(run_fold(model, sha, flights, folds, k, workers))
            kept["folds"][str(k)] = done[-1]
            atomic_write_json(path, json_safe(kept))
    kept["pooled"] = pooled(done)
    atomic_write_json(path, json_safe(kept))
    for side, p in kept["pooled"].items():
        d, h = p["min_path_diff_m"], p["horizontal_diff_m"]
        print(
            f"{side:9s} {p['n_flights']:3d} flights  path difference {d['mean'] / 1e3:.2f} km "
            f"({d['ci95'][0] / 1e3:.2f}-{d['ci95'][1] / 1e3:.2f})  horizontal "
            f"{h['mean'] / 1e3:.2f} km  timed out {p['timed_out']}"
        )


if __name__ == "__main__":
    main()
