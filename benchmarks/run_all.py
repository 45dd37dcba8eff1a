"""Run every benchmark script in this folder, one process each, and print their figures.

Each `bench_<topic>.py` measures its part against a baseline run in the same process and
prints figures and ratios; this runner only collects them (`make bench`). The learning
benchmarks (`bench_rl.py`, `bench_marl.py`, `bench_clone.py`) train into an `--out` folder
(tens of minutes for the first two) and are run on their own (docs/results.md, "RL from
scratch on Arrivals-v1").
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

# run on their own: they train into --out
LEARNING = {"bench_rl.py", "bench_marl.py", "bench_clone.py"}


def main() -> int:
    here = Path(__file__).resolve().parent
    failures = 0
    for script in sorted(p for p in here.glob("bench_*.py") if p.name not in LEARNING):
        print(f"\n=== {script.name}", flush=True)
        start = time.perf_counter()
        completed = subprocess.run([sys.executable, str(script)], cwd=here.parent)
        print(
            f"--- {script.name}: exit {completed.returncode} "
            f"in {time.perf_counter() - start:.1f} s",
            flush=True,
        )
        failures += completed.returncode != 0
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
