"""irl.parallel on 2 threads of this process and on a local Ray instance (2 CPUs): training,
resume and evaluation give the same results with 1 and 2 workers, on real LFPG arrivals; the
fan-out helpers against plain loops.

One Ray instance serves the module (started by the first `Workers(2, address="local")`, stopped
at teardown); the module runs in one xdist group (`--dist loadgroup`, Makefile) so a CI run
starts one.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from atc_env.costs import Cost
from atc_env.data.load import load_arrivals
from atc_env.errors import InputError
from irl.commands.cli import main
from irl.commands.evaluate import run as evaluate
from irl.commands.options import EvaluateCommand, TrainCommand
from irl.commands.train import run as train
from irl.config import TRAINING_PLANNER, TrainConfig
from irl.maxent import MaxEntTrainer
from irl.parallel import LOCAL_RAY, Workers, _worker_pid, plan_item, plan_task, waves
from training_logs import comparable_log, tail  # tests/ is on sys.path

pytestmark = pytest.mark.xdist_group("ray")

# Stage one plans in batches of 3 against one snapshot; stage two's one batch holds flights that
# fly among each other (waves) and flights that do not (planned together).
BATCHED = TrainConfig(
    epochs=2,
    warmup_epochs=1,
    stage_two_epochs=1,
    batch_size=3,
    stage_two_batch_size=6,
    max_train_flights=6,
    planner=TRAINING_PLANNER.replace(max_expansions=15_000, time_limit=600.0),
)


def _same_model(a, b):
    x, y = a.model.state_arrays(), b.model.state_arrays()
    assert x.keys() == y.keys()
    for name in x:
        np.testing.assert_array_equal(x[name], y[name])
    assert comparable_log(a) == comparable_log(b)


@pytest.fixture(scope="module", params=["threads", "ray"])
def pool(request):
    """Two workers: threads of this process, or a local Ray instance."""
    workers = Workers(2) if request.param == "threads" else Workers(2, address=LOCAL_RAY)
    yield workers
    workers.close()


@pytest.fixture(scope="module")
def threads():
    """Two threads of this process (what `--workers 2` runs on)."""
    with Workers(2) as workers:
        yield workers


@pytest.fixture(scope="module")
def extracts(lfpg_arrivals):
    return [tail(f) for f in lfpg_arrivals[12:20]]


def test_map_keeps_input_order_and_shares_one_object(pool, lfpg_arrivals):
    flights = lfpg_arrivals[14:18]
    config = TRAINING_PLANNER.replace(max_expansions=3_000, time_limit=600.0)
    items = [plan_item(tail(f), config) for f in flights]
    here = [plan_task(item, None) for item in items]
    there = pool.map(plan_task, items, shared=None)
    for a, b in zip(here, there):  # the same plans, in input order, from other processes
        np.testing.assert_array_equal(a.actions, b.actions)
        assert a.cost == b.cost and a.expansions == b.expansions


def test_shared_handles_and_side_by_side_calls(pool, lfpg_arrivals):
    flight = tail(lfpg_arrivals[14])
    config = TRAINING_PLANNER.replace(max_expansions=3_000, time_limit=600.0)
    cost = Cost()
    once = pool.share(cost)
    assert pool.share(once) is once  # a handle passes through
    plain = pool.map(plan_task, [plan_item(flight, config)], shared=cost)[0]
    for handle in (
        once,
        Workers(1).share(cost),
    ):  # one made without Ray is put when a Ray map needs it (threads read it as it is)
        again = pool.map(plan_task, [plan_item(flight, config)], shared=handle)[0]
        np.testing.assert_array_equal(again.actions, plain.actions)
    assert Workers(1).share(cost).value is cost

    # side by side: the first call waits for the second, which a one-after-the-other run never
    # starts in time
    signal = threading.Event()
    assert pool.together(lambda: signal.wait(20.0), lambda: signal.set() or "set", lambda: 3) == [
        True,
        "set",
        3,
    ]
    signal.clear()
    assert Workers(1).together(lambda: signal.wait(0.1), signal.set) == [
        False,
        None,
    ]  # in order, with one worker
    with pytest.raises(ZeroDivisionError):
        pool.together(lambda: 1, lambda: 1 / 0)


def test_background_tasks_go_out_only_to_free_workers(pool):
    with pool._lock:
        pool._running += pool.slots  # as if the other calls held every worker
    with ThreadPoolExecutor(1) as thread:
        waiting = thread.submit(pool.map, _worker_pid, [0.0, 0.0], None, True)
        time.sleep(1.5)
        assert not waiting.done()
        with pool._lock:
            pool._running -= pool.slots  # the workers are free again
        assert len(waiting.result(timeout=120)) == 2
    assert pool.map(_worker_pid, [0.0] * 3, background=True)  # alone: all of them, in order
    with pytest.raises(Exception, match="division by zero"):
        pool.map(lambda item, _: 1 / item, [1, 0, 2], background=True)
    assert pool._running == 0  # an error leaves nothing counted


def test_waves_against_a_plain_recursion():
    deps = [[], [0], [], [1, 2], [], [0, 4]]
    depth = {}
    for k, ds in enumerate(deps):
        depth[k] = 0 if not ds else 1 + max(depth[d] for d in ds)
    got = waves(deps)
    assert got == [
        [k for k in range(len(deps)) if depth[k] == level]
        for level in range(max(depth.values()) + 1)
    ]
    assert sorted(k for wave in got for k in wave) == list(range(len(deps)))
    with pytest.raises(ValueError, match="earlier"):
        waves([[1], []])


def test_training_is_identical_with_one_and_two_workers_and_resumes(pool, extracts, tmp_path):
    train = range(len(extracts))
    one = MaxEntTrainer(extracts, train, BATCHED, seed=3)
    one.run()
    two = MaxEntTrainer(extracts, train, BATCHED, seed=3, workers=pool)
    two.run()
    _same_model(one, two)
    # stage two had a wave of more than one flight (something ran in parallel), and a chain
    size = BATCHED.stage_two_batch_size
    batches = [list(range(len(two.train)))[k : k + size] for k in range(0, len(two.train), size)]
    sizes = []
    for batch in batches:
        local = {two.train[p]: k for k, p in enumerate(batch)}
        sizes += [
            len(w) for w in waves([[local[j] for j in two._others(p) if j in local] for p in batch])
        ]
    assert max(sizes) >= 2 and len(sizes) > len(batches)
    # resumed from the stage-one checkpoint on one worker: the same end
    part = MaxEntTrainer(extracts, train, BATCHED, seed=3, checkpoint_dir=tmp_path, workers=pool)
    part.run(until_epoch=2)
    resumed = MaxEntTrainer(extracts, train, BATCHED, seed=3, checkpoint_dir=tmp_path)
    resumed.run(resume=True)
    _same_model(one, resumed)
    # the batch size is part of the algorithm (plans read a cost up to two updates old)
    serial = MaxEntTrainer(extracts, train, dataclasses.replace(BATCHED, batch_size=1), seed=3)
    serial.run()
    assert not np.array_equal(
        serial.model.routing.weight.detach().numpy(), one.model.routing.weight.detach().numpy()
    )


CLOCK_FIELDS = ("seconds", "median_planner_seconds")  # wall time: the one thing workers may change


def _without_clock(value):
    if isinstance(value, dict):
        return {k: _without_clock(v) for k, v in value.items() if k not in CLOCK_FIELDS}
    if isinstance(value, list):
        return [_without_clock(v) for v in value]
    return value


def test_train_and_evaluate_commands_identical_with_one_and_two_workers(tmp_path):
    tiny = TrainConfig(
        epochs=2,
        warmup_epochs=1,
        stage_two_epochs=1,
        max_train_flights=4,
        planner=TRAINING_PLANNER.replace(max_expansions=8_000, time_limit=600.0),
    )
    batched = dataclasses.replace(tiny, batch_size=2)
    a = train(TrainCommand(out=tmp_path / "a", train=batched), quiet=True)
    b = train(TrainCommand(out=tmp_path / "b", train=batched, workers=2), quiet=True)
    for name in ("cost.npz", "split.json", "config.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert json.loads((a / "config.json").read_text())["train"]["batch_size"] == 2
    one = evaluate(
        EvaluateCommand(model=a, out=tmp_path / "e1", max_flights=3, max_expansions=8_000),
        quiet=True,
    )
    two = evaluate(
        EvaluateCommand(
            model=a, out=tmp_path / "e2", max_flights=3, max_expansions=8_000, workers=2
        ),
        quiet=True,
    )
    assert one["learned"]["n_flights"] == 3
    assert _without_clock(one) == _without_clock(two)
    written = [json.loads((tmp_path / e / "metrics.json").read_text()) for e in ("e1", "e2")]
    assert _without_clock(written[0]) == _without_clock(written[1])


def test_bad_worker_settings_name_the_fix(tmp_path, capsys, monkeypatch):
    for bad in (0, -1, True, 1.5):
        with pytest.raises(InputError, match="--workers"):
            Workers(bad)
    assert main(["train", "--out", str(tmp_path / "m"), "--workers", "0"]) == 2
    assert "--workers must be a whole number >= 1" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()  # refused before anything was written
    # a training setting the config's own checks refuse: the parser says so (exit 2), nothing
    # written
    assert main(["train", "--out", str(tmp_path / "m"), "--train.batch-size", "0"]) == 2
    assert "batch_size must be a whole number >= 1" in capsys.readouterr().err
    assert main(["train", "--out", str(tmp_path / "m"), "--train.stage-two-batch-size", "-2"]) == 2
    assert "stage_two_batch_size must be" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
    monkeypatch.setitem(sys.modules, "ray", None)  # as if ray were not installed
    for address in (LOCAL_RAY, "auto"):
        with pytest.raises(InputError, match=r"pip install -e '\.\[ray\]'"):
            Workers(2, address=address)
    assert Workers(1).map(plan_task, []) == []  # one worker needs no Ray, nor do threads:
    with Workers(2) as two:
        assert two.map(lambda item, shared: item + shared, [1, 2, 3], shared=10) == [11, 12, 13]


def test_many_files_through_the_workers_give_the_same_flights(
    threads, lfpg_arrivals, tmp_path, monkeypatch
):
    from atc_env.data import readers

    monkeypatch.setenv("ATC_IRL_CACHE_DIR", str(tmp_path / "cache"))
    raw, _ = readers.read_table(readers.sample_path())
    for hour, part in raw.groupby(raw["timestamp"] // 3_600_000):
        part.to_parquet(tmp_path / f"states_{hour}.parquet")
    flights = load_arrivals("LFPG", str(tmp_path / "states_*.parquet"), mapper=threads.map)
    assert [(f.icao24, f.t0) for f in flights] == [(f.icao24, f.t0) for f in lfpg_arrivals]
    for f, g in zip(flights, lfpg_arrivals):
        np.testing.assert_array_equal(f.states, g.states)


def test_a_config_written_before_batches_reads_as_per_flight_sgd():
    from atc_env.errors import dataclass_from_json

    data = json.loads(json.dumps(BATCHED.to_json()))  # as a config.json holds it
    del data["batch_size"], data["stage_two_batch_size"]
    old = dataclass_from_json(TrainConfig, data, "config.json", "train")
    assert old == dataclasses.replace(BATCHED, batch_size=1, stage_two_batch_size=None)
    with pytest.raises(ValueError, match="stage_two_batch_size"):
        TrainConfig(stage_two_batch_size=0)
