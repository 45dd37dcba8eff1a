"""Fault injection: a real training run SIGKILLed at seeded random points, resumed each time,
ends bit-identical to an uninterrupted run (docs/robustness.md, "What a kill can lose").

The run (tests/train_until_killed.py) numbers its kill points: before and after every rename
of a file into the model folder, and before every logged iteration. Each life draws its point
from a seeded generator; the count of points is deterministic (expansion budgets bind), so so
is the whole sequence of kills.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from irl.checkpoint import CHECKPOINT_FILE
from irl.model_folder import CONFIG_FILE, CONTENT_FIELD, COST_META_FILE, COST_WEIGHTS_FILE, LOG_FILE
from irl.split import SPLIT_FILE

DRIVER = Path(__file__).resolve().parents[1] / "train_until_killed.py"  # a shared helper of tests/
ROOT = DRIVER.parent.parent
KILLS = 3
SEED = 11


def life(out: Path, kill_at: int) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run(
        [sys.executable, str(DRIVER), str(out), str(kill_at)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def without_wall_clock(folder: Path) -> dict:
    """Everything the folder holds except seconds measured on the wall clock."""
    with np.load(folder / CHECKPOINT_FILE) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays.pop("meta")))
    for r in meta["records"]:
        r.pop("plan_seconds")
    cost = json.loads((folder / COST_META_FILE).read_text())
    cost.pop("train_seconds_this_run")
    cost.pop(CONTENT_FIELD)  # a hash over every field, the seconds included
    for e in cost["epochs"]:
        e.pop("plan_seconds")
    with (folder / LOG_FILE).open() as fh:
        log = [{k: v for k, v in row.items() if k != "plan_seconds"} for row in csv.DictReader(fh)]
    return {
        "checkpoint arrays": {k: v.tolist() for k, v in arrays.items()},
        "checkpoint meta": meta,
        "cost.json": cost,
        "log": log,
        **{
            name: (folder / name).read_bytes()
            for name in (COST_WEIGHTS_FILE, CONFIG_FILE, SPLIT_FILE)
        },
    }


def test_random_sigkills_then_resume_end_bit_identical(tmp_path):
    reference = tmp_path / "uninterrupted"
    # never killed: the result to reach, and its points. In a fresh process like every life: this
    # one may carry state of earlier tests (examples/train_ppo.py sets torch's threads to 1, which
    # changes the summation order of the logged costs in the last bits)
    done = life(reference, 0)
    assert done.returncode == 0, done.stderr
    points = int(done.stdout.split()[-1])
    out = tmp_path / "killed"
    rng = np.random.default_rng(SEED)
    kills = []
    for _ in range(KILLS):
        kill_at = int(rng.integers(1, points + 1))
        done = life(out, kill_at)
        if done.returncode == 0:  # a resumed run has fewer points: it finished before this one
            break
        assert done.returncode == -signal.SIGKILL, done.stderr
        kills.append(kill_at)
    final = life(out, 0)
    assert final.returncode == 0, final.stderr
    assert len(kills) >= 2, kills
    assert without_wall_clock(out) == without_wall_clock(reference)
    assert not list(out.glob(".*.tmp"))
