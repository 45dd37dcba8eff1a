"""A small real training run that SIGKILLs itself at a chosen point (tests/irl/test_kill.py
drives it).

    python tests/train_until_killed.py OUT KILL_AT [GO_FILE]

Points are numbered in the order the run reaches them: just before and just after each rename
of a file into OUT (every write of the model folder is one), and before each training
iteration is logged. KILL_AT = 0 never kills and prints how many points the run passed.
The run always continues the folder (`--resume`), as a user would after a crash.
With GO_FILE the run pauses before its first logged iteration, mid-run and holding the folder's
lock, until GO_FILE exists, and says so with GO_FILE.paused (tests/irl/test_folder_lock.py: a
second training meanwhile).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

from irl.commands.options import TrainCommand
from irl.commands.train import run as train
from irl.config import TRAINING_PLANNER, TrainConfig
from irl.maxent import MaxEntTrainer

# Stage one (one warm-up epoch, one planned) and stage two on three flights, small budgets.
TINY = TrainConfig(
    epochs=2,
    warmup_epochs=1,
    stage_two_epochs=1,
    max_train_flights=3,
    planner=TRAINING_PLANNER.replace(max_expansions=3_000, time_limit=600.0),
)


PAUSE_S = 600  # a paused run whose GO_FILE never comes gives up after this long


def run(out: Path, kill_at: int, go: Path | None = None) -> int:
    """Train (continuing `out`), SIGKILLed at point `kill_at` (0: never), paused before its first
    logged iteration until `go` exists; -> points passed."""
    passed = [0]
    paused = [go]

    def point() -> None:
        passed[0] += 1
        if passed[0] == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    real_replace, real_record = os.replace, MaxEntTrainer._record

    def replace(src, dst):
        inside = Path(dst).resolve().parent == out.resolve()
        if inside:
            point()
        real_replace(src, dst)
        if inside:
            point()

    def record(self, **kw):
        point()
        if paused[0] is not None:
            paused[0].with_name(paused[0].name + ".paused").touch()  # says so to the test
            deadline = time.monotonic() + PAUSE_S
            while not paused[0].exists():
                if time.monotonic() > deadline:
                    raise SystemExit(f"{paused[0]} did not appear within {PAUSE_S} s")
                time.sleep(0.05)
            paused[0] = None
        return real_record(self, **kw)

    os.replace, MaxEntTrainer._record = replace, record
    try:
        train(TrainCommand(out=out, train=TINY, resume=True), quiet=True)
    finally:
        os.replace, MaxEntTrainer._record = real_replace, real_record
    return passed[0]


if __name__ == "__main__":
    print(
        run(Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]) if len(sys.argv) > 3 else None)
    )
