"""Cross-validation: folds that hold every arrival out once, pooled figures, a resumable command."""

from __future__ import annotations

import json
from pathlib import Path
from collections import Counter

import numpy as np
import pytest

from atc_env.errors import InputError
from irl.commands.cli import main
from irl.crossval import (
    assign_folds,
    bootstrap_interval,
    fold_split,
    pool_sides,
    read_folds,
    write_folds,
)
from irl.split import route_of


@pytest.mark.parametrize("k, seed", [(2, 0), (4, 0), (4, 7), (5, 3)])
def test_folds_hold_every_arrival_out_once_and_share_every_route(lfpg_arrivals, k, seed):
    folds = assign_folds(lfpg_arrivals, k, seed)
    assert folds.shape == (len(lfpg_arrivals),) and set(folds.tolist()) == set(range(k))
    sizes = np.bincount(folds, minlength=k)
    assert sizes.max() - sizes.min() <= 1
    held = sorted(i for fold in range(k) for i in fold_split(folds, fold).heldout)
    assert held == list(range(len(lfpg_arrivals)))  # each once
    for fold in range(k):
        split = fold_split(folds, fold)
        assert not set(split.train) & set(split.heldout) and len(split.train) + len(
            split.heldout
        ) == len(folds)
    routes = [route_of(f) for f in lfpg_arrivals]
    for route in set(routes):
        per_fold = Counter(int(folds[i]) for i, r in enumerate(routes) if r == route)
        counts = [per_fold.get(fold, 0) for fold in range(k)]
        assert max(counts) - min(counts) <= 1, (route, counts)  # dealt in turn
    np.testing.assert_array_equal(assign_folds(lfpg_arrivals, k, seed), folds)  # seeded


def test_saved_folds_are_checked_against_the_run(tmp_path, lfpg_arrivals):
    folds = assign_folds(lfpg_arrivals, 4, 1)
    write_folds(tmp_path, lfpg_arrivals, folds, 1, "LFPG", None)
    np.testing.assert_array_equal(read_folds(tmp_path, lfpg_arrivals, 4, 1, "LFPG", None), folds)
    assert read_folds(tmp_path / "none", lfpg_arrivals, 4, 1, "LFPG", None) is None
    for args, match in (
        ((4, 2, "LFPG", None), "seed"),
        ((3, 1, "LFPG", None), "folds"),
        ((4, 1, "LFPO", None), "airport"),
    ):
        with pytest.raises(InputError, match=match):
            read_folds(tmp_path, lfpg_arrivals, *args)
    with pytest.raises(InputError, match="other data"):
        read_folds(tmp_path, lfpg_arrivals[:-1], 4, 1, "LFPG", None)
    with pytest.raises(InputError, match="folds"):
        assign_folds(lfpg_arrivals, 1)


def test_pooled_figures_against_a_plain_computation():
    rng = np.random.default_rng(0)
    n = 40
    base = rng.uniform(3_000, 12_000, n)
    learn = base * rng.uniform(0.05, 1.2, n)

    def row(i, d, b):
        return {
            "callsign": f"F{i}",
            "min_path_diff_m": float(d),
            "symmetric_diff_m": float(d) * 1.1,
            "frechet_m": float(d) * 3,
            "final_error_m": 400.0,
            "length_ratio": 1.0,
            "bound": b,
            "timed_out": False,
        }

    baseline = [row(i, b, 1.0) for i, b in enumerate(base)]
    learned = [row(i, v, bd) for i, (v, bd) in enumerate(zip(learn, rng.uniform(1.0, 3.0, n)))]
    pooled = pool_sides(baseline, learned, seed=3)
    assert pooled["learned"]["min_path_diff_m"]["mean"] == pytest.approx(learn.mean())
    assert pooled["ratio_learned_to_baseline"]["value"] == pytest.approx(learn.mean() / base.mean())
    lo, hi = pooled["learned"]["min_path_diff_m"]["ci95"]
    assert lo < learn.mean() < hi and hi - lo < learn.std() * 2  # about 4 standard errors wide
    rlo, rhi = pooled["ratio_learned_to_baseline"]["ci95"]
    assert rlo < pooled["ratio_learned_to_baseline"]["value"] < rhi
    assert pooled["n_learned_farther_than_baseline"] == int((learn > base).sum())
    assert pooled["learned"]["n_bound_at_most_2"] == int(sum(r["bound"] <= 2 for r in learned))
    assert pool_sides(baseline, learned, seed=3) == pooled  # seeded bootstrap
    # the interval of the mean of a normal sample covers its mean about 95% of the time
    hits = 0
    for trial in range(200):
        sample = np.random.default_rng(100 + trial).normal(5.0, 2.0, 30)
        a, b = bootstrap_interval(sample, np.mean, np.random.default_rng(trial), n=400)
        hits += a <= 5.0 <= b
    assert 0.88 <= hits / 200 <= 0.99


def test_crossval_command_resumes_fold_by_fold(tmp_path):
    out = tmp_path / "cv"
    args = [
        "crossval",
        "--out",
        str(out),
        "--folds",
        "2",
        "--train.epochs",
        "2",
        "--train.warmup-epochs",
        "1",
        "--train.stage-two-epochs",
        "0",
        "--train.max-train-flights",
        "3",
        "--train.planner.max-expansions",
        "3000",
        "--max-expansions",
        "3000",
        "--plain-call",
        "0.1",
    ]
    assert main(args) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    pooled = metrics["pooled"]
    assert set(pooled) == {"evaluation", "training_budget", "plain_call_0.1s"}
    assert pooled["evaluation"]["n_flights"] == 48  # every arrival, once
    held = [
        r["icao24"]
        for fold in range(2)
        for r in json.loads((out / f"fold-{fold}" / "eval" / "metrics.json").read_text())["heldout"]
    ]
    assert len(held) == len(set(held)) == 48
    assert (out / "path_difference.png").stat().st_size > 1000
    stamp = (out / "fold-1" / "model" / "cost.npz").stat().st_mtime_ns
    (out / "fold-0" / "eval" / "metrics.json").unlink()  # an evaluation lost: only it is redone
    assert main(args) == 0
    assert (out / "fold-1" / "model" / "cost.npz").stat().st_mtime_ns == stamp
    assert (
        json.loads((out / "metrics.json").read_text())["pooled"]["evaluation"]
        == pooled["evaluation"]
    )
    assert (
        main([*args[:4], "3", *args[5:]]) == 2
    )  # another number of folds into the same folder: refused
    # two folds at once, on two threads of this process: the same models and pooled figures
    side = tmp_path / "cv-two-workers"
    assert main([args[0], "--out", str(side), *args[3:], "--workers", "2"]) == 0
    for fold in range(2):
        model = Path("fold-" + str(fold)) / "model" / "cost.npz"
        assert (side / model).read_bytes() == (out / model).read_bytes()
    assert (
        json.loads((side / "metrics.json").read_text())["pooled"]["evaluation"]
        == pooled["evaluation"]
    )
