r"""Scale out: 1 versus 2 workers, and growth with the amount of data, in one run.

Part "speed" (real LFPG arrivals, the default training planner, 150,000 expansions a plan):
one planned stage-one epoch over the 36 training flights at batch size 8 with 1 and with 2
workers (the same parameters, checked), the same epoch at batch size 1 (today's per-flight SGD,
the baseline of what a batch changes, measured on the held-out flights), and `evaluate` of a
model folder with 1 and 2 workers (the comparison at the training budget, plus the separation
sequences).

Part "scale" (a scale test, never learning data): the sample replayed as 1, 4 and 16 synthetic
days (timestamps shifted by whole days, hourly parquet files): the multi-file loader cold and
cached, and one planned epoch (small budget, 2 workers, batch 16), each in a fresh process
whose peak memory (VmHWM of the driver; Ray workers not included) is recorded.

Part "epoch-cpu": the same epoch at 1, 4 and 16 days in one process (1 worker, so the plans run
in it too), in CPU time (user + sys: the machine is shared, wall clock would mislead), split
into plans, snapshots and the rest (features and updates). `--code DIR` times another checkout's
code with this script (e.g. the commit before a change, for the ratio on the same machine).

    python benchmarks/bench_scale.py [--part speed|evaluate|scale|epoch-cpu|all] \
        [--out runs/bench_scale] [--code DIR]

Prints the figures and writes them to OUT/bench_scale.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from atc_env.costs import Cost  # noqa: E402
from atc_env.data.load import load_arrivals  # noqa: E402
from irl.features import learner_trajectory, straight_line  # noqa: E402
from irl.config import TrainConfig  # noqa: E402
from irl.maxent import MaxEntTrainer  # noqa: E402
from irl.metrics import average_min_path_difference  # noqa: E402
from irl.parallel import Workers, plan_item, plan_task  # noqa: E402
from irl.split import split_flights  # noqa: E402

EPOCH = TrainConfig(epochs=2, warmup_epochs=1, stage_two_epochs=0, batch_size=8)
DAYS = (1, 4, 16)
SCALE_EXPANSIONS = 2_000
SCALE_BATCH = 16


def warm(pool: Workers, flight) -> float:
    """Start the workers and load the planner in each (seconds; threads: nothing to start):
    not part of an epoch."""
    start = time.perf_counter()
    item = plan_item(flight, EPOCH.planner.replace(max_expansions=20_000))
    pool.map(plan_task, [item] * 4, shared=None)
    return time.perf_counter() - start


def planned_epoch(flights, train, config, pool):
    trainer = MaxEntTrainer(flights, train, config, seed=0, workers=pool)
    trainer.run(until_epoch=1)  # the warm-up epoch: expert features only, no plans
    start = time.perf_counter()
    trainer.stage_one_epoch(1)
    return trainer, time.perf_counter() - start


def heldout_difference(trainer, flights, heldout, pool) -> float:
    """Mean min. path difference of held-out plans under the trainer's J_a (training budget)."""
    cost = Cost(routing=trainer.model.snapshot().routing)
    results = pool.map(
        plan_task, [plan_item(flights[i], trainer.config.planner) for i in heldout], shared=cost
    )
    diffs = []
    for i, r in zip(heldout, results):
        f = flights[i]
        states = (
            straight_line(f.states[0], f.states[-1]) if r.timed_out else learner_trajectory(r)[0]
        )
        diffs.append(average_min_path_difference(states, f.states, f.t))
    return float(np.mean(diffs))


def epoch_log(trainer) -> dict:
    rs = [r for r in trainer.records if r.epoch == 1]
    seconds = np.array([r.plan_seconds for r in rs])
    return {
        "plans": len(rs),
        "timeouts": int(sum(r.timed_out for r in rs)),
        "load_after": os.getloadavg()[0],
        "plan_seconds_sum": float(seconds.sum()),
        "mean_min_path_diff_m": float(np.nanmean([r.min_path_diff_m for r in rs])),
        "plan_seconds_mean": float(seconds.mean()),
        "plan_seconds_median": float(np.median(seconds)),
    }


def without_clock(value):
    """Metrics without wall-clock fields (the one thing the number of workers may change)."""
    if isinstance(value, dict):
        return {k: without_clock(v) for k, v in value.items() if "seconds" not in k}
    if isinstance(value, list):
        return [without_clock(v) for v in value]
    return value


def speed(out: Path, epochs: bool = True) -> dict:
    """`evaluate`, then (`epochs`) the planned epochs, with 1 and 2 workers."""
    from irl.commands.evaluate import run as evaluate
    from irl.commands.options import EvaluateCommand, TrainCommand
    from irl.commands.train import run as train

    flights = load_arrivals("LFPG")
    split = split_flights(flights, EPOCH.heldout_fraction, 0)
    figures: dict = {}
    with Workers(2) as pool:
        figures["ray_start_and_warm_s"] = warm(pool, flights[0])
        # evaluate: a model folder of one warm-up epoch (expert corridors; no plans to train it)
        model = out / "model"
        train(
            TrainCommand(out=model, train=dataclasses.replace(EPOCH, epochs=1), overwrite=True),
            quiet=True,
        )
        timings, metrics, load = {}, {}, {}
        for n in (1, 2):
            start = time.perf_counter()
            metrics[n] = evaluate(
                EvaluateCommand(
                    model=model,
                    out=out / f"eval_w{n}",
                    max_expansions=EPOCH.planner.max_expansions,
                    workers=n,
                ),
                quiet=True,
            )
            timings[n] = time.perf_counter() - start
            load[n] = os.getloadavg()[0]  # the machine is shared: how busy it was
        figures["evaluate"] = {
            "workers1_s": timings[1],
            "workers2_s": timings[2],
            "speedup": timings[1] / timings[2],
            "plans": 4 * len(metrics[1]["heldout"]),
            "identical_metrics": without_clock(metrics[1]) == without_clock(metrics[2]),
            "plan_seconds_median": metrics[1]["learned"]["median_planner_seconds"],
            "load_after": load,
            "plan_seconds_sum": {
                n: sum(
                    r["seconds"]
                    for side in ("baseline", "learned")
                    for r in metrics[n]["per_flight"][side]
                )
                for n in (1, 2)
            },
        }
        print(
            "evaluate (12 held-out flights, 150,000 expansions, with the separation sequences): "
            f"1 worker {timings[1]:.0f} s, 2 workers {timings[2]:.0f} s, "
            f"speed-up {timings[1] / timings[2]:.2f}x; identical metrics: "
            f"{figures['evaluate']['identical_metrics']}",
            flush=True,
        )
        (out / "speed.json").write_text(json.dumps(figures, indent=1))
        if not epochs:
            return figures

        one, t1 = planned_epoch(flights, split.train, EPOCH, None)
        two, t2 = planned_epoch(flights, split.train, EPOCH, pool)
        same = all(
            np.array_equal(a, b)
            for a, b in zip(one.model.state_arrays().values(), two.model.state_arrays().values())
        )
        figures["epoch_batch8"] = {
            "workers1_s": t1,
            "workers2_s": t2,
            "speedup": t1 / t2,
            "identical_parameters": same,
            **epoch_log(one),
        }
        print(
            f"one epoch (36 plans, batch 8): 1 worker {t1:.0f} s, 2 workers {t2:.0f} s, "
            f"speed-up {t1 / t2:.2f}x; "
            f"identical parameters: {same}",
            flush=True,
        )
        (out / "speed.json").write_text(json.dumps(figures, indent=1))
        serial, t0 = planned_epoch(
            flights, split.train, dataclasses.replace(EPOCH, batch_size=1), None
        )
        figures["epoch_batch1"] = {"workers1_s": t0, **epoch_log(serial)}
        figures["heldout_after_epoch_m"] = {
            "batch1": heldout_difference(serial, flights, split.heldout, pool),
            "batch8": heldout_difference(one, flights, split.heldout, pool),
        }
        print(
            "batch 1 vs 8 after one planned epoch: training path difference "
            f"{figures['epoch_batch1']['mean_min_path_diff_m'] / 1e3:.2f}"
            f" vs {figures['epoch_batch8']['mean_min_path_diff_m'] / 1e3:.2f} km, held-out "
            f"{figures['heldout_after_epoch_m']['batch1'] / 1e3:.2f} vs "
            f"{figures['heldout_after_epoch_m']['batch8'] / 1e3:.2f} km",
            flush=True,
        )
        (out / "speed.json").write_text(json.dumps(figures, indent=1))
    return figures


# ------------------------------------------------------------------------------------ scale

CHILD = r"""
import json, os, sys, time
sys.path.insert(0, {root!r})
task, folder, days = sys.argv[1], sys.argv[2], int(sys.argv[3])
from atc_env.data.load import load_arrivals
out = {{}}
if task == "load":
    workers = int(sys.argv[4])
    from irl.parallel import Workers
    with Workers(workers) as pool:
        pool.ready()  # start the Ray workers outside the clock
        t = time.perf_counter()
        flights = load_arrivals("LFPG", folder, mapper=pool.map)
        out["cold_s"] = time.perf_counter() - t
        t = time.perf_counter()
        load_arrivals("LFPG", folder, mapper=pool.map)
        out["cached_s"] = time.perf_counter() - t
    out["arrivals"] = len(flights)
else:
    from irl.config import TrainConfig
    from irl.maxent import MaxEntTrainer
    from irl.parallel import Workers, plan_item, plan_task
    from irl.split import split_flights
    flights = load_arrivals("LFPG", folder)
    split = split_flights(flights, 0.25, 0)
    base = TrainConfig()
    cfg = TrainConfig(
        epochs=1, warmup_epochs=0, stage_two_epochs=0, batch_size={batch},
        planner=base.planner.replace(max_expansions={budget}),
    )
    with Workers(2) as pool:
        pool.map(plan_task, [plan_item(flights[0], cfg.planner)] * 4)  # start and warm the workers
        trainer = MaxEntTrainer(flights, split.train, cfg, seed=0, workers=pool)
        t = time.perf_counter(); trainer.run(); out["epoch_s"] = time.perf_counter() - t
    out["train_flights"] = len(trainer.train)
    out["cells"] = len(trainer.model.routing)
# VmHWM: this process's own peak (ru_maxrss would include the parent's memory at fork)
out["peak_rss_mb"] = next(
    int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")
) / 1024
print(json.dumps(out))
"""


CHILD_CPU = r"""
import json, sys, time
sys.path.insert(0, {root!r})
folder = sys.argv[1]
from atc_env.data.load import load_arrivals
import irl.maxent as maxent
from irl.config import TrainConfig
from irl.costs import LearnedCost
from irl.split import split_flights
flights = load_arrivals("LFPG", folder)
split = split_flights(flights, 0.25, 0)
base = TrainConfig()
cfg = TrainConfig(
    epochs=1, warmup_epochs=0, stage_two_epochs=0, batch_size={batch},
    planner=base.planner.replace(max_expansions={budget}),
)
spent = {{"plans": 0.0, "snapshots": 0.0}}
def timed(name, fn):
    def wrapper(*args, **kw):
        t = time.process_time()
        try:
            return fn(*args, **kw)
        finally:
            spent[name] += time.process_time() - t
    return wrapper
maxent.plan_task = timed("plans", maxent.plan_task)
LearnedCost.snapshot = timed("snapshots", LearnedCost.snapshot)
# compile and import outside the clock
maxent.MaxEntTrainer(flights, split.train[:2], cfg, seed=0).run()
spent.update(plans=0.0, snapshots=0.0)
trainer = maxent.MaxEntTrainer(flights, split.train, cfg, seed=0)
t = time.process_time(); trainer.run(); total = time.process_time() - t
out = {{
    "epoch_cpu_s": total,
    "plans_cpu_s": spent["plans"],
    "snapshots_cpu_s": spent["snapshots"],
    "driver_cpu_s": total - spent["plans"] - spent["snapshots"],
    "train_flights": len(trainer.train),
    "cells": len(trainer.model.routing),
}}
out["peak_rss_mb"] = next(
    int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM")
) / 1024
print(json.dumps(out))
"""


def write_days(folder: Path, days: int) -> None:
    """The sample's rows as `days` days of hourly parquet files, day d shifted by d x 24 h."""
    from atc_env.data import readers

    raw = readers.read_table(readers.sample_path())[0]
    folder.mkdir(parents=True, exist_ok=True)
    hour_ms = 3_600_000
    for d in range(days):
        shifted = raw.assign(timestamp=raw["timestamp"] + d * 24 * hour_ms)
        for hour, part in shifted.groupby(shifted["timestamp"] // hour_ms):
            part.to_parquet(folder / f"states_{hour}.parquet")


def child(task: str, folder: Path, days: int, *extra: str, cache: Path) -> dict:
    code = CHILD.format(
        root=str(Path(__file__).resolve().parents[1]), batch=SCALE_BATCH, budget=SCALE_EXPANSIONS
    )
    env = {**os.environ, "ATC_IRL_CACHE_DIR": str(cache)}
    done = subprocess.run(
        [sys.executable, "-c", code, task, str(folder), str(days), *extra],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def scale(out: Path) -> dict:
    figures: dict = {"loader": {}, "epoch": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for days in DAYS:
            folder = Path(tmp) / f"days{days}"
            write_days(folder, days)
            load = child("load", folder, days, "1", cache=Path(tmp) / f"cache{days}")
            load2 = child("load", folder, days, "2", cache=Path(tmp) / f"cache{days}_w2")
            load["cold_2_workers_s"] = load2["cold_s"]
            figures["loader"][days] = load
            print(
                f"{days:2d} day(s), {3 * days} files: {load['arrivals']} arrivals, "
                f"load cold {load['cold_s']:.1f} s (2 workers {load2['cold_s']:.1f} s), "
                f"cached {load['cached_s']:.2f} s, peak {load['peak_rss_mb']:.0f} MB",
                flush=True,
            )
            epoch = child("epoch", folder, days, cache=Path(tmp) / f"cache{days}")
            figures["epoch"][days] = epoch
            print(
                f"{days:2d} day(s): one epoch over {epoch['train_flights']} flights "
                f"({SCALE_EXPANSIONS:,} expansions, batch {SCALE_BATCH}, 2 workers) "
                f"{epoch['epoch_s']:.0f} s, peak {epoch['peak_rss_mb']:.0f} MB",
                flush=True,
            )
    base = DAYS[0]
    for part, key in (
        ("loader", "cold_s"),
        ("loader", "peak_rss_mb"),
        ("epoch", "epoch_s"),
        ("epoch", "peak_rss_mb"),
    ):
        for days in DAYS[1:]:
            ratio = figures[part][days][key] / figures[part][base][key]
            figures[part][days][f"{key}_per_day_vs_1"] = ratio / days
            print(f"{part} {key}: {days} days / 1 day = {ratio:.2f} ({ratio / days:.2f} per day)")
    return figures


def epoch_cpu(out: Path, code: Path) -> dict:
    """One planned epoch (the scale part's settings, 1 worker) at each size, CPU time, fresh
    processes."""
    figures: dict = {"code": str(code)}
    script = CHILD_CPU.format(root=str(code), batch=SCALE_BATCH, budget=SCALE_EXPANSIONS)
    with tempfile.TemporaryDirectory() as tmp:
        for days in DAYS:
            folder = Path(tmp) / f"days{days}"
            write_days(folder, days)
            env = {**os.environ, "ATC_IRL_CACHE_DIR": str(Path(tmp) / f"cache{days}")}
            done = subprocess.run(
                [sys.executable, "-c", script, str(folder)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
                cwd=code,
            )
            f = figures[days] = json.loads(done.stdout.strip().splitlines()[-1])
            n = f["train_flights"]
            print(
                f"{days:2d} day(s), {n} flights, {f['cells'] / 1e6:.2f} M cells: "
                f"epoch {f['epoch_cpu_s']:.0f} s CPU "
                f"({f['epoch_cpu_s'] / n:.3f} s a flight: plans {f['plans_cpu_s'] / n:.3f}, "
                f"snapshots {f['snapshots_cpu_s'] / n:.3f}, the rest {f['driver_cpu_s'] / n:.3f}), "
                f"peak {f['peak_rss_mb']:.0f} MB",
                flush=True,
            )
    for days in DAYS[1:]:
        ratio = figures[days]["epoch_cpu_s"] / figures[DAYS[0]]["epoch_cpu_s"]
        figures[days]["epoch_cpu_s_per_day_vs_1"] = ratio / days
        print(f"epoch CPU: {days} days / 1 day = {ratio:.2f} ({ratio / days:.2f} per day)")
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--part",
        choices=("speed", "evaluate", "scale", "epoch-cpu", "all"),
        default="all",
        help="evaluate: the first figure of speed alone",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/bench_scale"))
    parser.add_argument(
        "--code",
        type=Path,
        default=Path(__file__).resolve().parents[1],
        help="checkout whose code part epoch-cpu times (default: this one)",
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    figures = {"cpus": os.cpu_count()}
    if args.part in ("speed", "evaluate", "all"):
        figures["speed"] = speed(args.out, epochs=args.part != "evaluate")
    if args.part in ("scale", "all"):
        figures["scale"] = scale(args.out)
    if args.part in ("epoch-cpu", "all"):
        figures["epoch_cpu"] = epoch_cpu(args.out, args.code.resolve())
    (args.out / "bench_scale.json").write_text(json.dumps(figures, indent=1))
    print(f"-> {args.out / 'bench_scale.json'}")


if __name__ == "__main__":
    main()
