"""One training at a time in a model folder (issue 25, case 1): the folder's lock
(irl/folder_lock.py), with real training subprocesses.

A second training into a folder another one holds, `--overwrite` and `--resume` included, is
refused at once naming the holder, and touches nothing; a lock left by a SIGKILLed training
blocks nothing; cross-validation's folds and its own folder are locked alike. The subprocess
(tests/train_until_killed.py) pauses mid-run, holding the lock, until the test lets it go, so
nothing here depends on timing: the tests poll the lock file with a timeout.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from train_until_killed import TINY

from irl.commands.cli import main
from irl.commands.options import TrainCommand
from irl.commands.train import run as train
from irl.config import TrainConfig
from irl.folder_lock import LOCK_FILE, FolderLock, FolderLocked
from irl.model_folder import CONFIG_FILE, COST_WEIGHTS_FILE, LOG_FILE, check_model_folder

DRIVER = Path(__file__).resolve().parents[1] / "train_until_killed.py"
ROOT = DRIVER.parent.parent
QUICK = TrainConfig(epochs=2, warmup_epochs=2, stage_two_epochs=0, max_train_flights=3)
# for the subprocess to take the lock (imports, data, numba's cache): a timeout, not a timing
WAIT_S = 300


def start_training(out: Path, go: Path) -> subprocess.Popen:
    """A real small training into `out` (the driver's TINY config, --resume) that pauses, holding
    the lock, before its first logged iteration until `go` exists."""
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.Popen(
        [sys.executable, str(DRIVER), str(out), "0", str(go)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def paused(go: Path) -> Path:
    """The file the paused driver writes (tests/train_until_killed.py)."""
    return go.with_name(go.name + ".paused")


def poll(proc: subprocess.Popen, found, what: str):
    """found()'s first true value (polled; fails if `proc` ends first or WAIT_S pass)."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the training ended before {what}: {proc.communicate()}")
        value = found()
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"the training did not reach {what} within {WAIT_S} s")


def wait_for_holder(out: Path, proc: subprocess.Popen) -> dict:
    """The lock file's content once it names `proc`."""

    def holder():
        try:
            found = json.loads((out / LOCK_FILE).read_text())
        except (OSError, ValueError):
            return None
        return found if isinstance(found, dict) and found.get("pid") == proc.pid else None

    return poll(proc, holder, "holding the lock")


@pytest.fixture()
def training(tmp_path):
    """(folder, process, go file) of a paused real training; killed at the end if still running."""
    out, go = tmp_path / "model", tmp_path / "go"
    proc = start_training(out, go)
    yield out, proc, go
    if proc.poll() is None:
        proc.kill()
    proc.communicate()


def test_a_second_training_into_a_held_folder_is_refused_naming_the_holder(training, capsys):
    out, proc, go = training
    holder = wait_for_holder(out, proc)
    assert holder["host"] == socket.gethostname() and "train_until_killed.py" in holder["command"]
    poll(proc, paused(go).exists, "its pause")  # mid-run: config.json and split.json written
    config = (out / CONFIG_FILE).read_bytes()
    for command in (
        TrainCommand(out=out, seed=1, overwrite=True, train=QUICK),
        TrainCommand(out=out, resume=True),
        TrainCommand(out=out),
    ):
        with pytest.raises(
            FolderLocked,
            match=rf"another training holds this model folder \(pid {proc.pid} on host ",
        ):
            train(command, quiet=True)
    assert main(["train", "--out", str(out), "--seed", "1", "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"pid {proc.pid}" in err and holder["started"] in err, err
    assert "train_until_killed.py" in err and "--resume and --overwrite too" in err
    assert (
        out / CONFIG_FILE
    ).read_bytes() == config  # nothing touched: not even --overwrite removed anything
    go.touch()
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    _, cfg, _ = check_model_folder(out)  # one run's files, vouched for
    with (out / LOG_FILE).open() as fh:
        assert (
            len(list(csv.DictReader(fh))) == cfg.total_epochs * cfg.max_train_flights
        )  # one run's rows
    assert (out / LOCK_FILE).read_text() == ""  # released: no holder named
    before = (out / COST_WEIGHTS_FILE).read_bytes()
    train(TrainCommand(out=out, resume=True, train=cfg), quiet=True)  # the lock is free again
    assert (out / COST_WEIGHTS_FILE).read_bytes() == before


def test_a_lock_left_by_a_killed_training_blocks_nothing(training):
    out, proc, go = training
    wait_for_holder(out, proc)
    poll(proc, paused(go).exists, "its pause")  # mid-run, holding the lock
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert (
        json.loads((out / LOCK_FILE).read_text())["pid"] == proc.pid
    )  # the dead holder's name stays ...
    settings = json.loads((out / CONFIG_FILE).read_text())
    train(
        TrainCommand(out=out, resume=True, train=TINY), quiet=True
    )  # ... and blocks nothing: the OS released it
    assert check_model_folder(out)[0]["seed"] == settings["seed"]


def test_the_lock_is_taken_before_overwrite_removes_anything(tmp_path):
    out = tmp_path / "model"
    train(TrainCommand(out=out, train=QUICK), quiet=True)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.name != LOCK_FILE}
    with FolderLock(
        out
    ):  # another holder (this process, another open file: flock refuses it alike)
        with pytest.raises(FolderLocked, match=f"pid {os.getpid()}"):
            train(TrainCommand(out=out, seed=1, overwrite=True, train=QUICK), quiet=True)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name != LOCK_FILE} == before
    check_model_folder(out)


def test_crossval_locks_its_folder_and_its_folds(tmp_path, capsys):
    out = tmp_path / "cv"
    args = [
        "crossval",
        "--out",
        str(out),
        "--folds",
        "2",
        "--train.epochs",
        "1",
        "--train.warmup-epochs",
        "1",
        "--train.stage-two-epochs",
        "0",
        "--train.max-train-flights",
        "2",
    ]
    fold = out / "fold-0" / "model"
    fold.mkdir(parents=True)
    with FolderLock(fold):  # a fold's training goes through `train`: its folder is locked
        assert main(args) == 2
    err = capsys.readouterr().err
    assert f"{fold}: another training holds this model folder (pid {os.getpid()}" in err, err
    assert not (fold / CONFIG_FILE).exists()
    with FolderLock(out):
        assert main(args) == 2
    assert f"{out}: another training holds this cross-validation folder" in capsys.readouterr().err
