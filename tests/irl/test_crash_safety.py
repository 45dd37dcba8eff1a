"""Model folders and checkpoints cannot be half-written or mixed; bad model files get one clear
line from the command line (issue cases 1, 2 and 5), on small real training runs."""

from __future__ import annotations

import dataclasses
import io
import json
import os
import re
import shutil

import numpy as np
import pytest
from quick_training import QUICK  # tests/ is on sys.path

from atc_env import atomic
from atc_env.errors import InputError
from irl import load_cost
from irl.checkpoint import CHECKPOINT_FILE
from irl.commands.cli import main
from irl.commands.evaluate import run as evaluate
from irl.commands.options import EvaluateCommand, TrainCommand
from irl.commands.train import run as train
from irl.maxent import MaxEntTrainer
from irl.folder_lock import LOCK_FILE
from irl.model_folder import (
    CONFIG_FILE,
    CONTENT_FIELD,
    COST_META_FILE,
    COST_WEIGHTS_FILE,
    HASHES_FIELD,
    check_model_folder,
    content_sha256,
    load_learned_cost,
    save_cost,
)
from irl.split import SPLIT_FILE

# Expert-only epochs: no planning, so a run takes seconds and still learns (every epoch moves
# weights).


class Killed(BaseException):
    """Stands for the process dying: not an Exception, so nothing on the way catches it."""


def die_after_replaces(monkeypatch, n: int) -> None:
    """The process dies right after its next `n` completed file renames (atomic writes)."""
    real = os.replace
    left = [n]

    def replace(src, dst):
        real(src, dst)
        left[0] -= 1
        if left[0] == 0:
            raise Killed(dst)

    monkeypatch.setattr(os, "replace", replace)


def arrays_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


# ------------------------------------------------------------------ case 1: the checkpoint pair


def test_kill_between_checkpoint_files_resumes_to_the_uninterrupted_result(
    tmp_path, lfpg_arrivals, monkeypatch
):
    whole = MaxEntTrainer(
        lfpg_arrivals, range(10), QUICK, seed=1, checkpoint_dir=tmp_path / "whole"
    )
    whole.run()
    part = MaxEntTrainer(lfpg_arrivals, range(10), QUICK, seed=1, checkpoint_dir=tmp_path / "part")
    part.run(until_epoch=1)
    die_after_replaces(monkeypatch, 1)  # the second epoch's checkpoint: dead after its first file
    with pytest.raises(Killed):
        MaxEntTrainer(
            lfpg_arrivals, range(10), QUICK, seed=1, checkpoint_dir=tmp_path / "part"
        ).run(resume=True)
    monkeypatch.undo()
    resumed = MaxEntTrainer(
        lfpg_arrivals, range(10), QUICK, seed=1, checkpoint_dir=tmp_path / "part"
    )
    resumed.run(resume=True)
    arrays_equal(whole.model.state_arrays(), resumed.model.state_arrays())
    assert resumed.epochs_done == whole.epochs_done == 2
    assert sorted(p.name for p in (tmp_path / "part").iterdir()) == [CHECKPOINT_FILE]


def test_kill_between_cost_files_is_refused_not_mixed(tmp_path, lfpg_arrivals, monkeypatch):
    first = MaxEntTrainer(
        lfpg_arrivals, range(5), dataclasses.replace(QUICK, epochs=1, warmup_epochs=1), seed=0
    )
    first.run()
    save_cost(first.model, tmp_path)
    second = MaxEntTrainer(lfpg_arrivals, range(5), QUICK, seed=0)
    second.run()
    die_after_replaces(monkeypatch, 1)  # cost.npz of the second model in place, cost.json not yet
    with pytest.raises(Killed):
        save_cost(second.model, tmp_path)
    monkeypatch.undo()
    with pytest.raises(InputError, match="SHA-256"):
        load_cost(tmp_path)
    save_cost(second.model, tmp_path)  # writing again (as --resume does) makes the pair whole
    arrays_equal(load_learned_cost(tmp_path).state_arrays(), second.model.state_arrays())


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "split.json"
    atomic.atomic_write_json(target, {"old": True})

    def half_then_die(fh):
        fh.write(b'{"new": ')
        raise Killed("mid-write")

    with pytest.raises(Killed):
        atomic.atomic_write(target, half_then_die)
    assert json.loads(target.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["split.json"]


def test_every_model_and_evaluation_file_is_written_atomically(tmp_path, monkeypatch):
    renamed = []
    real = os.replace
    monkeypatch.setattr(
        os, "replace", lambda src, dst: (renamed.append(os.path.basename(dst)), real(src, dst))[1]
    )
    model = tmp_path / "model"
    train(
        TrainCommand(out=model, train=dataclasses.replace(QUICK, epochs=1, warmup_epochs=1)),
        quiet=True,
    )
    assert renamed[-1] == COST_META_FILE  # the manifest comes last
    evaluate(
        EvaluateCommand(
            model=model,
            out=tmp_path / "eval",
            max_flights=1,
            separation=False,
            max_expansions=3_000,
        ),
        quiet=True,
    )
    written = {p.name for p in model.iterdir()} | {p.name for p in (tmp_path / "eval").iterdir()}
    # the log is appended row by row between checkpoints, the lock file is one file for good (never
    # replaced: irl/folder_lock.py) and holds no model; every other file is only ever replaced whole
    assert written - set(renamed) <= {"train_log.csv", LOCK_FILE}
    assert {
        "metrics.json",
        SPLIT_FILE,
        CONFIG_FILE,
        COST_WEIGHTS_FILE,
        CHECKPOINT_FILE,
        "path_difference.png",
    } <= set(renamed)


# ------------------------------------------------------------------ case 2: a folder is one run


def test_training_into_a_used_folder_needs_resume_or_overwrite(copy):
    before = (copy / COST_WEIGHTS_FILE).read_bytes()
    with pytest.raises(InputError, match="--resume to continue it, --overwrite to replace it"):
        train(TrainCommand(out=copy, seed=1, train=QUICK), quiet=True)
    assert (copy / COST_WEIGHTS_FILE).read_bytes() == before  # nothing touched
    with pytest.raises(InputError, match="not both"):
        train(TrainCommand(out=copy, seed=1, train=QUICK, resume=True, overwrite=True), quiet=True)


def test_overwrite_interrupted_leaves_no_model_to_evaluate(copy, tmp_path, monkeypatch):
    def interrupt(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(MaxEntTrainer, "save_checkpoint", interrupt)
    with pytest.raises(KeyboardInterrupt):
        train(TrainCommand(out=copy, seed=1, train=QUICK, overwrite=True), quiet=True)
    monkeypatch.undo()
    assert json.loads((copy / CONFIG_FILE).read_text())["seed"] == 1
    # the old seed-0 cost is gone with its manifest; evaluate does not run a seed-1 split on it
    with pytest.raises(InputError, match="cost.json not found.*--resume"):
        evaluate(EvaluateCommand(model=copy, out=tmp_path / "eval"), quiet=True)
    train(TrainCommand(out=copy, seed=1, train=QUICK, resume=True), quiet=True)
    settings, _, meta = check_model_folder(copy)
    assert settings["seed"] == 1 and meta["seed"] == 1


def test_evaluate_refuses_a_folder_mixing_two_runs(finished, copy, tmp_path):
    other = tmp_path / "other"
    train(TrainCommand(out=other, seed=3, train=QUICK), quiet=True)
    for name in (SPLIT_FILE, CONFIG_FILE, COST_WEIGHTS_FILE):
        mixed = tmp_path / f"mixed-{name}"
        shutil.copytree(finished, mixed)
        shutil.copyfile(other / name, mixed / name)
        with pytest.raises(InputError, match="SHA-256|mixes two"):
            evaluate(EvaluateCommand(model=mixed, out=tmp_path / "eval"), quiet=True)
    # a hand-edited config is another run too
    settings = json.loads((copy / CONFIG_FILE).read_text())
    settings["train"]["routing_step"] = 1.0
    (copy / CONFIG_FILE).write_text(json.dumps(settings, indent=2))
    with pytest.raises(InputError, match="config.json is not the one"):
        evaluate(EvaluateCommand(model=copy, out=tmp_path / "eval"), quiet=True)


def test_resume_refuses_other_data(copy, tmp_path, capsys):
    table = tmp_path / "other.csv"
    table.write_text("timestamp,icao24,latitude,longitude,altitude\n")
    with pytest.raises(
        InputError, match="trained on --data .*embedded sample.*resume keeps the data"
    ):
        train(TrainCommand(out=copy, data=table, resume=True), quiet=True)
    assert main(["train", "--out", str(copy), "--resume", "--data", str(table)]) == 2
    assert "resume keeps the data" in capsys.readouterr().err


def test_resume_of_a_finished_run_changes_nothing(copy):
    before = {
        name: (copy / name).read_bytes()
        for name in (COST_WEIGHTS_FILE, CHECKPOINT_FILE, SPLIT_FILE, CONFIG_FILE)
    }
    train(TrainCommand(out=copy, resume=True), quiet=True)
    for name, data in before.items():
        assert (copy / name).read_bytes() == data, name


# ------------------------------------------------------------------ case 5: one line, exit 2


def restamp(folder):
    """Re-write cost.json's hash of cost.npz (as if the npz had been edited on purpose), and its
    own."""
    import hashlib

    meta = json.loads((folder / COST_META_FILE).read_text())
    meta[HASHES_FIELD][COST_WEIGHTS_FILE] = hashlib.sha256(
        (folder / COST_WEIGHTS_FILE).read_bytes()
    ).hexdigest()
    meta[CONTENT_FIELD] = content_sha256(meta)
    (folder / COST_META_FILE).write_text(json.dumps(meta))


def edit_cost_json(folder, edit, stamp=True):
    """Edit cost.json; `stamp` re-stamps its own content hash, so the validators must catch the
    edit."""
    meta = edit(json.loads((folder / COST_META_FILE).read_text()))
    if stamp:
        meta[CONTENT_FIELD] = content_sha256(meta)
    (folder / COST_META_FILE).write_text(json.dumps(meta))


def rewrite_npz(folder, **changes):
    with np.load(folder / COST_WEIGHTS_FILE) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    (folder / COST_WEIGHTS_FILE).write_bytes(buffer.getvalue())
    restamp(folder)


def set_routing(key, value):
    def edit(meta):
        meta["routing"][key] = value
        return meta

    return edit


CASES = {
    "truncated cost.npz": (
        lambda f: (f / COST_WEIGHTS_FILE).write_bytes((f / COST_WEIGHTS_FILE).read_bytes()[:300]),
        "cost.npz.*SHA-256",
    ),
    "truncated cost.npz, hash re-stamped": (
        lambda f: (
            (f / COST_WEIGHTS_FILE).write_bytes((f / COST_WEIGHTS_FILE).read_bytes()[:300]),
            restamp(f),
        ),
        "cost.npz: cost weights is not a readable .npz",
    ),
    "empty cost.npz, hash re-stamped": (
        lambda f: ((f / COST_WEIGHTS_FILE).write_bytes(b""), restamp(f)),
        "cost.npz: cost weights is not a readable .npz",
    ),
    "cost.npz a bare .npy array, hash re-stamped": (
        lambda f: (
            np.save(f / "bare.npy", np.zeros(3)),
            (f / "bare.npy").replace(f / COST_WEIGHTS_FILE),
            restamp(f),
        ),
        "cost.npz: cost weights is a bare .npy array",
    ),
    "cost.json a list": (
        lambda f: (f / COST_META_FILE).write_text("[1, 2]"),
        "cost.json: cost.json must be a JSON object",
    ),
    "cost.json not JSON": (
        lambda f: (f / COST_META_FILE).write_text('{"routing": '),
        "cost.json: cost.json is not valid JSON",
    ),
    "wrong-typed field": (
        lambda f: edit_cost_json(f, set_routing("default_weight", "high")),
        "routing.default_weight' must be a number",
    ),
    "grid_resolution of length 2": (
        lambda f: edit_cost_json(f, set_routing("grid_resolution", [500, 500])),
        "grid_resolution must be a list of 4",
    ),
    "negative grid_resolution": (
        lambda f: edit_cost_json(f, set_routing("grid_resolution", [500, -500, 250, 0.25])),
        r"grid_resolution\[1\]' must be > 0",
    ),
    "grid_resolution edited 500 -> 1000 m": (
        lambda f: edit_cost_json(
            f, set_routing("grid_resolution", [1000.0, 500.0, 250.0, 0.25]), stamp=False
        ),
        "cost.json: content differs from the SHA-256 it was saved with.*edited or mixes two saves",
    ),
    "an older cost.json without its own hash": (
        lambda f: edit_cost_json(
            f,
            lambda m: {**{k: v for k, v in m.items() if k != CONTENT_FIELD}, "format_version": 2},
            stamp=False,
        ),
        "cost.json: format_version 2 was written by an older atc-irl.*atc-irl train --resume",
    ),
    "thresholds of length 1": (
        lambda f: rewrite_npz(f, thresholds_cells=np.array([60.0])),
        "thresholds_cells must hold 2 values",
    ),
    "weights of another length": (lambda f: rewrite_npz(f, weights=np.zeros(3)), "differ in shape"),
    "split.json not JSON": (lambda f: (f / SPLIT_FILE).write_text("{"), "split.json"),
    "config.json a string": (lambda f: (f / CONFIG_FILE).write_text('"x"'), "config.json"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_cli_prints_one_line_for_a_bad_model(copy, tmp_path, capsys, case):
    damage, message = CASES[case]
    damage(copy)
    for argv in (
        ["evaluate", "--model", str(copy), "--out", str(tmp_path / "eval")],
        ["plan", "--model", str(copy), "--out", str(tmp_path / "plan")],
    ):
        if argv[0] == "plan" and case.startswith(("split", "config")):
            continue  # `plan` reads only the cost
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert err.startswith(f"atc-irl {argv[0]}: error: ")
        assert re.search(message, err), (message, err)


def test_cli_out_naming_a_file(copy, tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    for argv in (
        ["evaluate", "--model", str(copy), "--out", str(a_file)],
        ["train", "--out", str(a_file)],
        ["data", "--out", str(a_file)],
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "a_file: is a file; --out must name a folder" in err, err


def test_checkpoint_of_an_older_version_is_refused(copy):
    (copy / "checkpoint.json").write_text("{}")
    with pytest.raises(InputError, match="older atc-irl.*--overwrite"):
        train(TrainCommand(out=copy, resume=True), quiet=True)
