"""A finished quick model folder (tests/quick_training.py), trained once per test process, and
a fresh copy of it per test that may damage it."""

from __future__ import annotations

import shutil

import pytest
from quick_training import QUICK  # tests/ is on sys.path

from irl.commands.options import TrainCommand
from irl.commands.train import run as train


@pytest.fixture(scope="session")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "model"
    train(TrainCommand(out=out, train=QUICK), quiet=True)
    return out


@pytest.fixture()
def copy(finished, tmp_path):
    target = tmp_path / "model"
    shutil.copytree(finished, target)
    return target
