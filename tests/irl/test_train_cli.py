"""`atc-irl train` then `atc-irl evaluate` on a few real LFPG flights with small planner budgets."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from irl import load_cost
from irl.commands.cli import main
from irl.commands.evaluate import run as evaluate
from irl.commands.options import EvaluateCommand, TrainCommand
from irl.commands.train import run as train
from irl.config import TRAINING_PLANNER, TrainConfig
from planners import plan

TINY = TrainConfig(
    epochs=2,
    warmup_epochs=1,
    stage_two_epochs=1,
    max_train_flights=4,
    planner=TRAINING_PLANNER.replace(max_expansions=8_000, time_limit=600.0),
)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("model")
    train(TrainCommand(out=out, train=TINY), quiet=True)
    return out


def test_train_writes_cost_log_split_and_curves(trained, lfpg_arrivals):
    for name in (
        "cost.npz",
        "cost.json",
        "split.json",
        "config.json",
        "train_log.csv",
        "epochs.csv",
        "checkpoint.npz",
        "training_curves.png",
    ):
        assert (trained / name).exists(), name
    with (trained / "train_log.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == TINY.total_epochs * TINY.max_train_flights
    assert {"margin_m", "timed_out", "min_path_diff_m", "v_xy_m", "v_z_m"} <= set(rows[0])
    split = json.loads((trained / "split.json").read_text())
    train_ids = {(e["icao24"], e["t0"]) for e in split["train"]}
    assert not train_ids & {(e["icao24"], e["t0"]) for e in split["heldout"]}
    meta = json.loads((trained / "cost.json").read_text())
    assert meta["airport"] == "LFPG" and meta["enu_frame"]["h0_m"] > 0
    assert meta["separation"]["v_xy_m"] == pytest.approx(float(rows[-1]["v_xy_m"]), rel=1e-6)
    # the saved cost is planner-ready: replan a held-out flight with it
    cost = load_cost(trained)
    held = split["heldout"][0]
    flight = next(
        f for f in lfpg_arrivals if f.icao24 == held["icao24"] and abs(f.t0 - held["t0"]) < 1
    )
    result = plan(
        flight.states[0],
        flight.states[-1],
        cost,
        max_expansions=2_000,
        time_limit=600.0,
        t0=flight.t0,
    )
    assert result.expansions > 0


def test_evaluate_writes_metrics_and_figures(trained, tmp_path, capsys):
    metrics = evaluate(EvaluateCommand(model=trained, out=tmp_path, max_flights=2))
    printed = capsys.readouterr()
    assert "mean min path difference" in printed.out
    assert (
        "evaluate LFPG" in printed.err and "8/8" in printed.err
    )  # one bar: 2 x 2 comparison plans, 2 x 2 in sequence
    data = json.loads((tmp_path / "metrics.json").read_text())
    for side in ("baseline", "learned"):
        for key in ("mean_min_path_diff_m", "std_min_path_diff_m", "timeout_fraction", "n_flights"):
            assert key in data[side]
        assert data[side]["n_flights"] == 2
        diffs = [r["min_path_diff_m"] for r in data["per_flight"][side]]
        assert data[side]["mean_min_path_diff_m"] == pytest.approx(np.mean(diffs))
    assert [h["icao24"] for h in data["heldout"]] and all("t0" in h for h in data["heldout"])
    assert data["separation_thresholds"]["v_xy_m"] == metrics["separation_thresholds"]["v_xy_m"]
    assert "learned_routing_and_separation" in data["separation_losses"]
    for name in (
        "path_difference.png",
        "training_curves.png",
        "expert_vs_learner_3d.png",
        "routing_cost_map.png",
    ):
        assert (tmp_path / name).stat().st_size > 1000, name


def test_resume_keeps_config_and_refuses_changes(trained, capsys):
    with pytest.raises(
        ValueError,
        match="--train.epochs 9 differs from the folder's 2: --resume keeps the folder's config",
    ):
        train(
            TrainCommand(out=trained, train=dataclasses.replace(TINY, epochs=9), resume=True),
            quiet=True,
        )
    with pytest.raises(ValueError, match="seed"):
        train(TrainCommand(out=trained, seed=5, resume=True), quiet=True)
    # the same from the command line, a nested setting and a data option among them
    for flag, value in (
        ("--train.planner.max-expansions", "9000"),
        ("--data-options.max-gap-s", "300"),
    ):
        assert main(["train", "--out", str(trained), "--resume", flag, value]) == 2
        err = capsys.readouterr().err
        assert (
            err.startswith("atc-irl train: error: ")
            and f"{flag} {value}" in err
            and "keeps the folder's config" in err
        )
    # a setting left at its default, or given as the folder has it, is no change
    before = (trained / "cost.npz").read_bytes()
    assert main(["train", "--out", str(trained), "--resume", "--train.max-train-flights", "4"]) == 0
    assert (trained / "cost.npz").read_bytes() == before


def test_cli_reports_bad_input(tmp_path, capsys):
    assert main(["train", "--airport", "ZZZZ", "--out", str(tmp_path / "x")]) == 2
    assert "ZZZZ" in capsys.readouterr().err
    assert (
        main(["evaluate", "--model", str(tmp_path / "missing"), "--out", str(tmp_path / "e")]) == 2
    )
    assert "atc-irl train" in capsys.readouterr().err


def test_a_saved_model_plans_as_it_was_trained(trained, lfpg_arrivals, tmp_path):
    """The planner configuration round-trips through the model folder, and the plain call
    `plan(start, goal, load_cost(DIR), budget)` searches exactly as with the trained config."""
    from irl import trained_planner
    from planners import PlannerConfig, plan

    assert trained_planner(trained) == TINY.planner
    cost = load_cost(trained)
    assert cost.planner_settings == TINY.planner.search_settings()
    assert not {"time_limit", "max_expansions", "proof_share"} & set(
        cost.planner_settings
    )  # the caller's
    f = lfpg_arrivals[2]
    budget = 20_000  # enough for both searches to finish, so their settings show in the expansions
    plain = plan(f.states[0], f.states[-1], cost, time_limit=None, max_expansions=budget, t0=f.t0)
    # as `atc-irl evaluate` plans: the trained search, the caller's budget and proof share
    evaluation = TINY.planner.replace(
        time_limit=None, max_expansions=budget, proof_share=PlannerConfig().proof_share
    )
    assert (
        TINY.planner.proof_share == 0.0 and evaluation.proof_share > 0.0
    )  # training proves nothing
    explicit = plan(f.states[0], f.states[-1], cost, evaluation, t0=f.t0)
    default = plan(
        f.states[0],
        f.states[-1],
        cost,
        TINY.planner.replace(heuristic="geometric", time_limit=None, max_expansions=budget),
        t0=f.t0,
    )
    np.testing.assert_array_equal(plain.actions, explicit.actions)
    assert plain.cost == explicit.cost and plain.expansions == explicit.expansions
    assert (default.cost, default.expansions) != (
        plain.cost,
        plain.expansions,
    )  # the settings did matter
    code = main(
        [
            "plan",
            "--airport",
            "LFPG",
            "--flight",
            "2",
            "--model",
            str(trained),
            "--time-limit",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    assert (tmp_path / "plan_LFPG_2.png").stat().st_size > 10_000


def test_figures_command_draws_the_model_and_its_evaluation(trained, tmp_path, capsys):
    evaluation = tmp_path / "eval"
    metrics = evaluate(
        EvaluateCommand(model=trained, out=evaluation, max_flights=2, separation=False), quiet=True
    )
    assert (
        main(
            [
                "figures",
                "--model",
                str(trained),
                "--eval",
                str(evaluation),
                "--out",
                str(tmp_path / "figures"),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    for name in (
        "path_difference.png",
        "training_curves.png",
        "expert_vs_learner_3d.png",
        "routing_cost_map.png",
        "env_frame.png",
    ):
        assert (tmp_path / "figures" / name).stat().st_size > 1000, name
        assert name in printed
    # the evaluation's figures it redraws are the evaluation's own (its plans are planned again
    # alike)
    for name in ("path_difference.png", "expert_vs_learner_3d.png", "routing_cost_map.png"):
        assert (tmp_path / "figures" / name).read_bytes() == (evaluation / name).read_bytes(), name
    assert metrics["learned"]["n_flights"] == 2
    assert (
        main(
            [
                "figures",
                "--model",
                str(trained),
                "--eval",
                str(tmp_path / "none"),
                "--out",
                str(tmp_path / "f"),
            ]
        )
        == 2
    )
    assert "metrics.json" in capsys.readouterr().err


def test_spacing_command_draws_a_models_thresholds(trained, tmp_path):
    assert main(["spacing", "--model", str(trained), "--out", str(tmp_path)]) == 0
    saved = json.loads((tmp_path / "spacing.json").read_text())
    learned = json.loads((trained / "cost.json").read_text())["separation"]
    assert saved["learned"] == {"v_xy_m": learned["v_xy_m"], "v_z_m": learned["v_z_m"]}
    assert saved == json.loads(
        (trained / "spacing.json").read_text()
    )  # what training wrote beside the model
