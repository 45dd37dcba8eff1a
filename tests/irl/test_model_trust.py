"""A model folder the user can trust (issue 25, the cases after the lock:
tests/irl/test_folder_lock.py).

- the manifest vouches for the bytes its own run wrote, not for what lies in the folder at the end;
- cost.json hashes its own content: an edit of a field that changes the cost or the search is
  refused, an older folder is refused with the way to a trusted one;
- a model is bound to its airport (`load_cost`, `plan`, `fly`, `evaluate`, the environment);
- too few arrivals for a held-out split is said before anything is written;
- a training that fails before it started leaves nothing that blocks the corrected command.
"""

from __future__ import annotations

import json
import shutil

import pytest
from quick_training import QUICK  # tests/ is on sys.path

from atc_env.envs import arrivals_v0
from atc_env.envs.config import ArrivalsConfig
from atc_env.errors import InputError
from irl import load_cost, trained_planner
from irl.commands.cli import main
from irl.commands.evaluate import run as evaluate
from irl.commands.options import EvaluateCommand, TrainCommand
from irl.commands.train import run as train
from irl.folder_lock import LOCK_FILE
from irl.maxent import MaxEntTrainer
from irl.model_folder import (
    CONFIG_FILE,
    CONTENT_FIELD,
    COST_META_FILE,
    COST_WEIGHTS_FILE,
    check_model_folder,
    content_sha256,
    present_model_files,
)
from irl.split import SPLIT_FILE


def edit_cost_json(folder, edit, stamp: bool = False) -> None:
    """Edit cost.json's fields in place; `stamp`: re-stamp its content hash (a deliberate
    forgery)."""
    meta = json.loads((folder / COST_META_FILE).read_text())
    edit(meta)
    if stamp:
        meta[CONTENT_FIELD] = content_sha256(meta)
    (folder / COST_META_FILE).write_text(json.dumps(meta, indent=2))


def one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# ------------------------------------------------------ the manifest vouches for what its run wrote


def test_the_manifest_vouches_for_the_bytes_its_run_wrote(tmp_path, monkeypatch):
    other = tmp_path / "other"
    train(TrainCommand(out=other, seed=3, train=QUICK), quiet=True)
    out = tmp_path / "model"
    real_run = MaxEntTrainer.run

    def others_files_land_midway(self, *args, **kwargs):
        # what a second training without the lock did: its config.json and split.json replace the
        # first's
        for name in (CONFIG_FILE, SPLIT_FILE):
            shutil.copyfile(other / name, out / name)
        return real_run(self, *args, **kwargs)

    monkeypatch.setattr(MaxEntTrainer, "run", others_files_land_midway)
    train(TrainCommand(out=out, train=QUICK), quiet=True)
    monkeypatch.undo()
    # hashes read back from disk at save time vouched for the other run's files; these are the
    # run's own
    with pytest.raises(InputError, match="config.json is not the one cost.json was trained with"):
        check_model_folder(out)
    with pytest.raises(InputError, match="mixes two training runs"):
        evaluate(EvaluateCommand(model=out, out=tmp_path / "eval"), quiet=True)


# ----------------------------------------------------------------- cost.json hashes its own content


MEANINGFUL_EDITS = {  # fields of cost.json that change the cost or the search
    "routing.grid_resolution 500 -> 1000 m": lambda m: m["routing"]["grid_resolution"].__setitem__(
        0, 1000.0
    ),
    "routing.default_weight": lambda m: m["routing"].__setitem__("default_weight", 50.0),
    "routing.coarse_levels": lambda m: m["routing"]["coarse_levels"].append(
        {"factor": [2, 2, 2, 2], "default_weight": 5.0}
    ),
    "separation.u": lambda m: m["separation"].__setitem__("u", 3.0),
    "separation.v_xy_m": lambda m: m["separation"].__setitem__("v_xy_m", 9000.0),
    "train.planner.heuristic": lambda m: m["train"]["planner"].__setitem__(
        "heuristic", "geometric"
    ),
    "train.planner.guided_share": lambda m: m["train"]["planner"].__setitem__("guided_share", 0.3),
    "airport": lambda m: m.__setitem__("airport", "LFPO"),
    "enu_frame.lat0_deg": lambda m: m["enu_frame"].__setitem__("lat0_deg", 48.7),
    "data": lambda m: m.__setitem__("data", "/elsewhere/states.csv"),
    "data_options.max_gap_s": lambda m: m["data_options"].__setitem__("max_gap_s", 300.0),
    "a hash of a vouched file": lambda m: m["sha256"].__setitem__(CONFIG_FILE, "0" * 64),
}


@pytest.mark.parametrize("field", sorted(MEANINGFUL_EDITS))
def test_an_edited_field_of_cost_json_is_refused(copy, tmp_path, capsys, field):
    edit_cost_json(copy, MEANINGFUL_EDITS[field])
    message = (
        rf"{COST_META_FILE}: content differs from the SHA-256 it was saved with "
        r".*edited or mixes two saves"
    )
    for read in (load_cost, trained_planner, check_model_folder):
        with pytest.raises(InputError, match=message):
            read(copy)
    err = one_line_error(
        capsys, ["evaluate", "--model", str(copy), "--out", str(tmp_path / "eval")]
    )
    assert "edited or mixes two saves" in err and "--resume" in err


def test_cost_json_written_again_in_another_layout_still_loads(copy):
    meta = json.loads((copy / COST_META_FILE).read_text())
    (copy / COST_META_FILE).write_text(
        json.dumps(dict(reversed(list(meta.items()))))
    )  # one line, keys reversed
    check_model_folder(copy)  # the hash is of the canonical content, not of the layout


def test_an_older_folder_is_refused_with_the_way_to_a_trusted_one(copy, tmp_path, capsys):
    def older(meta):
        meta["format_version"] = 2
        del meta[CONTENT_FIELD]

    edit_cost_json(copy, older)
    with pytest.raises(
        InputError,
        match="format_version 2 was written by an older atc-irl without a hash of its own "
        r"content.*`atc-irl train --resume`",
    ):
        load_cost(copy)
    one_line_error(capsys, ["evaluate", "--model", str(copy), "--out", str(tmp_path / "eval")])
    weights = (copy / COST_WEIGHTS_FILE).read_bytes()
    train(
        TrainCommand(out=copy, resume=True, train=QUICK), quiet=True
    )  # rewrites cost.json from the checkpoint
    assert (copy / COST_WEIGHTS_FILE).read_bytes() == weights  # nothing trained again
    assert json.loads((copy / COST_META_FILE).read_text())["format_version"] == 3
    check_model_folder(copy)


# ------------------------------------------------------------------ a model is bound to its airport


def test_load_cost_and_the_environment_refuse_a_model_of_another_airport(finished):
    cost = load_cost(finished)
    assert cost.airport == "LFPG" and load_cost(finished, airport="lfpg").airport == "LFPG"
    with pytest.raises(
        InputError, match="this model was trained at LFPG, not at LFPO.*allow_other_airport=True"
    ):
        load_cost(finished, airport="LFPO")
    assert (
        load_cost(finished, airport="LFPO", allow_other_airport=True).airport == "LFPG"
    )  # asked for: it keeps its own
    with pytest.raises(ValueError, match="cost was learned at LFPG, this env flies LFPO"):
        arrivals_v0.parallel_env(airport="LFPO", cost=cost)
    assert ArrivalsConfig(airport="LFPO", cost=cost, allow_other_airport=True).cost is cost
    assert ArrivalsConfig(airport="LFPG", cost=cost).cost is cost


def test_plan_and_fly_refuse_a_model_of_another_airport_unless_asked(finished, tmp_path, capsys):
    for command in ("plan", "fly"):
        err = one_line_error(
            capsys, [command, "--airport", "LFPO", "--model", str(finished), "--out", str(tmp_path)]
        )
        assert "trained at LFPG, not at LFPO" in err and "--any-airport" in err, err
    assert (
        main(
            [
                "plan",
                "--airport",
                "LFPO",
                "--model",
                str(finished),
                "--any-airport",
                "--time-limit",
                "0.5",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert "LFPO flight 0" in capsys.readouterr().out
    assert (
        main(
            [
                "fly",
                "--airport",
                "LFPO",
                "--model",
                str(finished),
                "--any-airport",
                "--agents",
                "1",
                "--duration",
                "300",
                "--time-limit",
                "None",
                "--max-expansions",
                "2000",
                "--constant-speed",
                "--frame-every",
                "100",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "separation.json").read_text())["airport"] == "LFPO"


def test_evaluate_refuses_a_cost_of_another_airport_than_its_data(copy, tmp_path):
    edit_cost_json(
        copy, lambda m: m.__setitem__("airport", "LFPO"), stamp=True
    )  # forged, hash and all
    with pytest.raises(InputError, match="trained at LFPO, not at LFPG"):
        evaluate(EvaluateCommand(model=copy, out=tmp_path / "eval"), quiet=True)


# ------------------------------------------------------------------ failed starts


def test_too_few_arrivals_for_a_held_out_split_is_said_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "model"
    err = one_line_error(
        capsys, ["train", "--airport", "LFOB", "--out", str(out)]
    )  # 2 arrivals in the sample
    assert "2 arrival(s) at LFOB, too few for a held-out split" in err and "at least 3" in err, err
    assert present_model_files(out) == []


def test_a_failed_start_leaves_nothing_that_blocks_the_corrected_command(tmp_path, capsys):
    out = tmp_path / "model"
    missing = tmp_path / "missing.csv"
    for argv, message in (
        (["--data", str(missing)], "missing.csv"),
        (["--seed", "-1"], "--seed must be a whole number"),
        (["--airport", "EGLL"], "no complete arrivals at EGLL"),
    ):
        err = one_line_error(capsys, ["train", "--out", str(out), *argv])
        assert message in err, err
        assert present_model_files(out) == [] and sorted(p.name for p in out.iterdir()) == [
            LOCK_FILE
        ]
    train(TrainCommand(out=out, train=QUICK), quiet=True)  # neither --resume nor --overwrite needed
    check_model_folder(out)


def test_overwrite_with_bad_data_keeps_the_good_model(copy, tmp_path, capsys):
    before = {p.name: p.read_bytes() for p in copy.iterdir()}
    one_line_error(
        capsys,
        ["train", "--out", str(copy), "--overwrite", "--data", str(tmp_path / "missing.csv")],
    )
    assert {p.name: p.read_bytes() for p in copy.iterdir()} == before
    check_model_folder(copy)
