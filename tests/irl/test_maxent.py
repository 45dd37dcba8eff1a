"""The MaxEnt trainer on small real extracts: the last minutes of real LFPG arrivals.

The expansion budget (not the wall clock) binds, so plans and therefore runs are deterministic.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

from atc_env.routing import RoutingGrid
from irl.costs import RoutingCost
from irl.features import expert_trajectory, features
from irl.config import TRAINING_PLANNER, TrainConfig
from irl.maxent import MaxEntTrainer
from irl.split import flow_of, split_flights
from training_logs import comparable_log, tail  # tests/ is on sys.path

SMALL = TrainConfig(
    epochs=2,
    warmup_epochs=1,
    stage_two_epochs=1,
    planner=TRAINING_PLANNER.replace(max_expansions=15_000, time_limit=600.0),
    plan_during_warmup=False,
    max_train_flights=4,
)


@pytest.fixture(scope="module")
def extracts(lfpg_arrivals):
    # flights 16-19 overlap in time, so stage two has other aircraft to count
    return [tail(f) for f in lfpg_arrivals[14:20]]


def test_routing_update_lowers_expert_cost_relative_to_learner(lfpg_arrivals):
    trainer = MaxEntTrainer(lfpg_arrivals, [0, 1], TrainConfig(), seed=0)
    expert_f, other = lfpg_arrivals[0], lfpg_arrivals[1]
    expert = features(
        expert_f.states, expert_f.t, noise_std=(250, 250, 125), rng=np.random.default_rng(0)
    )
    learner = features(
        other.states, other.t, noise_std=(250, 250, 125), rng=np.random.default_rng(1)
    )
    e0, l0 = trainer.routing_update(expert, learner)
    routing = trainer.model.routing
    with torch.no_grad():
        e1, l1 = float(routing(expert)), float(routing(learner))
    assert e1 - l1 < e0 - l0
    assert e1 < e0 and l1 > l0  # expert cells cheaper, learner-only cells dearer
    assert float(routing.weight.detach().min()) >= 0.0


def test_expert_only_update_on_timeout(lfpg_arrivals):
    config = TrainConfig(routing_step=10.0, default_weight=100.0)  # the paper's start and step
    trainer = MaxEntTrainer(lfpg_arrivals, [0], config, seed=0)
    expert = features(lfpg_arrivals[0].states, lfpg_arrivals[0].t)
    trainer.routing_update(expert, None)
    values = trainer.model.routing.values(expert.keys)
    # each cell drops by step x its (clipped) count from the default, nothing rises
    counts = expert.routing_counts()
    expected = np.array(
        [max(100.0 - 10.0 * min(counts[k], 100.0), 0.0) for k in expert.keys.tolist()]
    )
    np.testing.assert_allclose(values, expected)


class _DenseRoutingCost(RoutingCost):
    """J_a as it was before steps over the touched rows: the parameter regrown by concatenation
    whenever cells are new, and each snapshot's table rebuilt from the keys (the oracle)."""

    def register(self, keys):
        n_old = len(self.index)
        self.index.add(keys)
        if len(self.index) > n_old:
            extra = torch.full((len(self.index) - n_old,), self.default, dtype=torch.float64)
            self.weight = nn.Parameter(torch.cat([self.weight.detach(), extra]))

    def snapshot(self):
        return RoutingGrid.from_weights(
            self.index.keys.copy(),
            self.weight.detach().numpy().copy(),
            grid=self.grid,
            default=self.default,
        )


def _dense_routing_update(trainer, expert, learner):
    """The step over the whole weight vector: dense loss and gradient, clip, SGD, project all."""
    routing = trainer.model.routing
    routing.register(expert.keys)
    if learner is not None:
        routing.register(learner.keys)
    expert_cost = routing(expert)
    learner_cost = routing(learner) if learner is not None else torch.zeros((), dtype=torch.float64)
    routing.weight.grad = None
    (expert_cost - learner_cost).backward()
    torch.nn.utils.clip_grad_value_([routing.weight], trainer.config.grad_clip)
    torch.optim.SGD([routing.weight], lr=trainer.config.routing_step).step()
    routing.project_()
    return float(expert_cost.detach()), float(learner_cost.detach())


class _DenseTrainer(MaxEntTrainer):
    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        c = self.config
        self.model.routing = _DenseRoutingCost(
            resolution=c.routing_resolution, default=c.default_weight
        )

    def routing_update(self, expert, learner):
        return _dense_routing_update(self, expert, learner)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize(
    "config",
    [
        TrainConfig(),  # the default spread: ~400,000 keys on ~60,000 cells a flight
        TrainConfig(
            routing_step=3000.0, grad_clip=0.2
        ),  # clipping binds, weights reach 0 (and rise again)
        TrainConfig(spread=None, noise_std=(250.0, 250.0, 125.0)),  # sampled noise
    ],
    ids=["spread", "clip-and-zero", "noise"],
)
def test_step_on_touched_rows_equals_the_dense_step_bit_for_bit(lfpg_arrivals, config):
    """Real LFPG flights as experts and learners, expert-only steps among them: after every step
    the weights (every row) and both logged costs equal the dense step's to the last bit."""
    sparse = MaxEntTrainer(lfpg_arrivals, [0], config, seed=0)
    dense = _DenseTrainer(lfpg_arrivals, [0], config, seed=0)
    rng = np.random.default_rng(5)
    feats = [sparse._features(*expert_trajectory(f), rng) for f in lfpg_arrivals[:6]]
    at_zero = np.zeros(0, dtype=bool)  # rows the projection has held at 0 so far
    rose = False
    for k in range(12):
        expert, learner = feats[k % 6], (feats[(5 * k + 1) % 6] if k % 4 else None)
        assert sparse.routing_update(expert, learner) == _dense_routing_update(
            dense, expert, learner
        )
        a, b = sparse.model.routing, dense.model.routing
        np.testing.assert_array_equal(a.index.keys, b.index.keys)
        w = a.weight.detach().numpy()
        assert _same_bits(w, b.weight.detach().numpy()), f"step {k}"
        rose |= bool(np.any(at_zero & (w[: at_zero.size] > 0)))
        at_zero = np.concatenate([at_zero, np.zeros(w.size - at_zero.size, dtype=bool)]) | (
            w == 0.0
        )
    assert len(sparse.model.routing) > 2_000
    if config.grad_clip < 1.0:
        assert at_zero.any() and rose


def test_training_with_steps_on_touched_rows_is_bit_identical_to_dense_training(extracts):
    """Four real flights, a warm-up and a planned epoch, one snapshot a flight: the parameters
    and the log equal those of the trainer as it was (dense steps, rebuilt snapshots)."""
    cfg = dataclasses.replace(SMALL, stage_two_epochs=0, batch_size=1)
    sparse = MaxEntTrainer(extracts, range(len(extracts)), cfg, seed=3)
    sparse.run()
    dense = _DenseTrainer(extracts, range(len(extracts)), cfg, seed=3)
    dense.run()
    assert any(not r.expert_only for r in sparse.records)  # learner steps happened
    a, b = sparse.model.state_arrays(), dense.model.state_arrays()
    for name in a:
        assert _same_bits(a[name], b[name]), name
    assert comparable_log(sparse) == comparable_log(dense)


def test_resume_reaches_the_uninterrupted_result(tmp_path, extracts):
    whole = MaxEntTrainer(
        extracts, range(len(extracts)), SMALL, seed=3, checkpoint_dir=tmp_path / "a"
    )
    whole.run()
    part = MaxEntTrainer(
        extracts, range(len(extracts)), SMALL, seed=3, checkpoint_dir=tmp_path / "b"
    )
    part.run(until_epoch=2)  # stop after stage one, as an interrupted run would
    resumed = MaxEntTrainer(
        extracts, range(len(extracts)), SMALL, seed=3, checkpoint_dir=tmp_path / "b"
    )
    resumed.run(resume=True)
    a, b = whole.model.state_arrays(), resumed.model.state_arrays()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    assert comparable_log(whole) == comparable_log(resumed)
    # learning happened: some plans solved, thresholds moved, corridor cells below the default
    assert any(not r.timed_out for r in whole.records if r.expansions)
    assert (
        whole.model.separation.v_xy_m != SMALL.v_xy_m or whole.model.separation.v_z_m != SMALL.v_z_m
    )
    assert float(whole.model.routing.weight.detach().min()) < SMALL.default_weight
    # a different seed gives a different run (noise and order are seeded)
    other = MaxEntTrainer(
        extracts,
        range(len(extracts)),
        dataclasses.replace(SMALL, stage_two_epochs=0, epochs=1),
        seed=4,
    )
    other.run()
    first = MaxEntTrainer(
        extracts,
        range(len(extracts)),
        dataclasses.replace(SMALL, stage_two_epochs=0, epochs=1),
        seed=3,
    )
    first.run()
    assert not np.array_equal(other.model.routing.index.keys, first.model.routing.index.keys)


def test_resume_refuses_another_config(tmp_path, extracts):
    cfg = dataclasses.replace(SMALL, epochs=1, stage_two_epochs=0)
    MaxEntTrainer(extracts, range(len(extracts)), cfg, seed=0, checkpoint_dir=tmp_path).run()
    with pytest.raises(ValueError, match="another seed or config"):
        MaxEntTrainer(extracts, range(len(extracts)), cfg, seed=1, checkpoint_dir=tmp_path).run(
            resume=True
        )


def test_split_is_seeded_balanced_and_disjoint(lfpg_arrivals):
    a = split_flights(lfpg_arrivals, 0.25, seed=0)
    b = split_flights(lfpg_arrivals, 0.25, seed=0)
    c = split_flights(lfpg_arrivals, 0.25, seed=1)
    assert a == b and a != c
    assert not set(a.train) & set(a.heldout)
    assert sorted(a.train + a.heldout) == list(range(len(lfpg_arrivals)))
    flows = [flow_of(f) for f in lfpg_arrivals]
    # routes recomputed here: landing sector and the octant of the entry point
    routes = []
    for f in lfpg_arrivals:
        octant = int(np.floor((np.degrees(np.arctan2(f.y[0], f.x[0])) + 22.5) / 45.0)) % 8
        routes.append((flow_of(f), octant))
    for route in set(routes):
        n = routes.count(route)
        held = sum(routes[i] == route for i in a.heldout)
        assert held == (0 if n < 3 else min(max(1, round(0.25 * n)), n - 2)), route
    assert {"west", "east"} <= {flows[i] for i in a.heldout}
    assert 0.15 * len(lfpg_arrivals) <= len(a.heldout) <= 0.35 * len(lfpg_arrivals)
    with pytest.raises(ValueError, match="heldout_fraction"):
        split_flights(lfpg_arrivals, 1.5)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        TrainConfig(noise_std=(250.0, 250.0, 125.0))  # the default spread is on: one or the other
    with pytest.raises(ValueError):
        TrainConfig(routing_step=0.0)
    with pytest.raises(ValueError):
        TrainConfig(planner={"max_expansions": 150_000})  # a dict is not a PlannerConfig
    with pytest.raises(ValueError, match="no training flights"):
        MaxEntTrainer([], [], TrainConfig())


def test_sampled_noise_path_is_seeded_and_spread_is_deterministic(extracts):
    # Warm-up only (no plans): each epoch updates on the expert features alone.
    base = dataclasses.replace(SMALL, epochs=1, stage_two_epochs=0)
    noisy = dataclasses.replace(base, spread=None, noise_std=(250.0, 250.0, 125.0))
    plain = dataclasses.replace(base, spread=None, noise_std=None)

    def keys(config, seed):
        trainer = MaxEntTrainer(extracts, range(len(extracts)), config, seed=seed)
        trainer.run()
        return np.sort(trainer.model.routing.index.keys)

    # sampled noise is seeded: same seed, same cells; another seed, other cells
    np.testing.assert_array_equal(keys(noisy, 0), keys(noisy, 0))
    assert not np.array_equal(keys(noisy, 0), keys(noisy, 1))
    # noise reaches cells the noise-free recording never touches
    assert not set(keys(noisy, 0).tolist()) <= set(keys(plain, 0).tolist())
    # without sampled noise the cells charged do not depend on the seed
    np.testing.assert_array_equal(keys(plain, 0), keys(plain, 1))
    np.testing.assert_array_equal(keys(base, 0), keys(base, 1))


def _stage_two_rows(trainer, thresholds):
    """Log rows of finished stage-two epochs ending at the given (v_xy, v_z) (metres)."""
    from irl.checkpoint import StepRecord

    rows = []
    for e, (vxy, vz) in enumerate(thresholds):
        epoch = trainer.config.epochs + e
        rows.append(
            StepRecord(
                epoch, 2, len(rows), 0, "x", False, False, 0.0, 0.0, 0.0, 0.0, vxy, vz, 0, 1, 0.0
            )
        )
    return rows


def test_stage_two_stopping_rule_on_the_thresholds_relative_change(lfpg_arrivals):
    cfg = dataclasses.replace(
        SMALL, v_xy_m=7500.0, v_z_m=3000.0, stage_two_epochs=5, stage_two_tolerance=0.02
    )
    trainer = MaxEntTrainer(lfpg_arrivals, [0, 1], cfg, seed=0)
    assert trainer.stage_two_changes() == [] and not trainer.stage_two_converged()
    trainer.records = _stage_two_rows(trainer, [(6000.0, 2500.0), (5950.0, 2480.0)])
    changes = trainer.stage_two_changes()
    assert changes[0] == pytest.approx(np.hypot(1500.0, 500.0) / np.hypot(7500.0, 3000.0))
    assert changes[1] == pytest.approx(
        np.hypot(50.0, 20.0) / np.hypot(6000.0, 2500.0)
    )  # 0.83% < 2%
    assert trainer.stage_two_converged()
    trainer.records = _stage_two_rows(
        trainer, [(6000.0, 2500.0), (5700.0, 2400.0)]
    )  # 5%: still moving
    assert not trainer.stage_two_converged()


def test_stage_two_stops_when_converged_and_runs_the_cap_otherwise(extracts):
    # Flights 16-19 overlap; with a tolerance of 0.99 the first stage-two epoch already counts as
    # converged, with 0 (the old behaviour) every capped epoch runs.
    base = dataclasses.replace(SMALL, epochs=1, warmup_epochs=1, stage_two_epochs=3)
    early = MaxEntTrainer(
        extracts, range(len(extracts)), dataclasses.replace(base, stage_two_tolerance=0.99), seed=0
    )
    early.run()
    assert early.epochs_done == 2 and early.stage_two_converged()
    capped = MaxEntTrainer(
        extracts, range(len(extracts)), dataclasses.replace(base, stage_two_tolerance=0.0), seed=0
    )
    capped.run()
    assert capped.epochs_done == 4 and len(capped.stage_two_changes()) == 3
    assert capped.stage_two_changes()[0] > 0  # the thresholds did move
    with pytest.raises(ValueError, match="stage_two_tolerance"):
        TrainConfig(stage_two_tolerance=1.5)


def test_configs_saved_before_the_stopping_rule_still_load(tmp_path):
    from atc_env.errors import dataclass_from_json

    import json

    old = json.loads(json.dumps(TrainConfig(stage_two_epochs=1).to_json()))
    del old["stage_two_tolerance"]  # what models saved before the stopping rule hold
    cfg = dataclass_from_json(TrainConfig, old, tmp_path / "config.json", "train")
    assert (
        cfg.stage_two_tolerance == 0.0 and cfg.stage_two_epochs == 1
    )  # exactly one epoch, as they ran
    assert TrainConfig.from_json(old) == cfg
    assert TrainConfig.from_json(TrainConfig().to_json()) == TrainConfig()


@pytest.mark.parametrize("rule", ["recorded", "planned"])
def test_stage_two_traffic_is_the_recordings_or_the_plans(extracts, rule):
    """What the other aircraft of a stage-two plan fly: by default the earlier flights' recorded
    tracks (so the expert and the learner meet the same traffic), or their plans of this epoch;
    checked against obstacle tracks built here from the flights and the plans themselves."""
    from irl.features import expert_trajectory, learner_trajectory, obstacle_tracks, positions_at

    cfg = dataclasses.replace(SMALL, epochs=1, warmup_epochs=1, stage_two_obstacles=rule)
    trainer = MaxEntTrainer(extracts, range(len(extracts)), cfg, seed=0)
    trainer.run(until_epoch=1)
    flown: dict = {}
    planned = trainer._plan_stage_two_batch(
        list(range(len(trainer.train))), trainer.model.snapshot(), flown
    )
    with_traffic = [p for p in planned if trainer._others(p)]
    assert with_traffic  # the extracts overlap in time
    for p in with_traffic:
        others = trainer._others(p)
        traffic = [
            expert_trajectory(extracts[j]) if rule == "recorded" else flown[j] for j in others
        ]
        clock, positions = obstacle_tracks(traffic, dt=cfg.obstacle_dt)
        np.testing.assert_array_equal(planned[p][0], clock)
        np.testing.assert_array_equal(planned[p][1], positions)
    if rule == "planned":  # the plans are not the recordings: the two rules put traffic elsewhere
        p = with_traffic[0]
        j = trainer._others(p)[0]
        np.testing.assert_array_equal(
            flown[j][0], learner_trajectory(planned[trainer.train.index(j)][2])[0]
        )
        rec_clock, rec_positions = obstacle_tracks(
            [expert_trajectory(extracts[j])], dt=cfg.obstacle_dt
        )
        times = rec_clock[(rec_clock >= planned[p][0][0]) & (rec_clock <= planned[p][0][-1])]
        gap = positions_at(planned[p][0], planned[p][1][:1], times) - positions_at(
            rec_clock, rec_positions, times
        )
        assert times.size > 10 and np.nanmax(np.linalg.norm(gap, axis=-1)) > 100.0  # metres
    with pytest.raises(ValueError, match="stage_two_obstacles"):
        TrainConfig(stage_two_obstacles="replayed")


def test_models_saved_before_the_obstacle_rule_keep_planned_traffic():
    old = TrainConfig().to_json()
    del old["stage_two_obstacles"]
    assert TrainConfig.from_json(old).stage_two_obstacles == "planned"
    assert TrainConfig.from_json(TrainConfig().to_json()).stage_two_obstacles == "recorded"
