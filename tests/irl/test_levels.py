"""Coarse routing levels in the learner: features, new rows, per-level steps, snapshots, files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from atc_env.grid import key_levels, pack_level_cells
from atc_env.routing import CoarseLevel
from irl.config import TrainConfig
from irl.costs import LearnedCost, RoutingCost, SeparationCost
from irl.features import features
from irl.maxent import MaxEntTrainer
from irl.model_folder import content_sha256, load_cost, load_learned_cost, save_cost

LEVELLED = TrainConfig(
    routing_levels=3,
    level_growth=(2, 2, 2, 2),
    level_default_share=0.4,
    level_step=0.5,
    default_weight=50.0,
)


def test_config_splits_the_default_and_grows_the_cells():
    assert LEVELLED.base_default == pytest.approx(30.0)
    levels = LEVELLED.coarse_levels()
    assert [lv.factor for lv in levels] == [(2, 2, 2, 2), (4, 4, 4, 4)]
    assert sum(lv.default for lv in levels) + LEVELLED.base_default == pytest.approx(50.0)
    np.testing.assert_array_equal(LEVELLED.level_steps(), [1.0, 0.5, 0.25])
    one = TrainConfig()
    assert one.coarse_levels() == () and one.base_default == one.default_weight
    back = TrainConfig.from_json(json.loads(json.dumps(LEVELLED.to_json())))
    assert back == LEVELLED
    old = {
        k: v
        for k, v in one.to_json().items()
        if k not in ("routing_levels", "level_growth", "level_default_share", "level_step")
    }
    assert (
        TrainConfig.from_json(old).routing_levels == 1
    )  # configs saved before levels keep one grid
    for bad in (
        dict(routing_levels=0),
        dict(level_growth=(2, 2, 0, 2)),
        dict(level_default_share=1.0),
        dict(level_step=0.0),
    ):
        with pytest.raises(ValueError):
            TrainConfig(**bad)


def test_features_charge_every_level_with_the_base_weights(lfpg_arrivals):
    f = lfpg_arrivals[3]
    factors = np.array([(1, 1, 1, 1), (2, 2, 2, 2), (4, 4, 4, 4)])
    one = features(f.states, f.t, spread=(500.0, 500.0, 250.0, 0.25))
    three = features(f.states, f.t, spread=(500.0, 500.0, 250.0, 0.25), levels=factors)
    n = one.keys.size
    assert three.keys.size == 3 * n
    np.testing.assert_array_equal(three.keys[:n], one.keys)  # the base level's keys as before
    np.testing.assert_array_equal(three.key_weights, np.tile(one.key_weights, 3))
    assert set(key_levels(three.keys[n : 2 * n]).tolist()) == {1}
    from atc_env.grid import unpack_level_keys

    _, base_cells = unpack_level_keys(one.keys)
    np.testing.assert_array_equal(three.keys[2 * n :], pack_level_cells(2, base_cells // 4))


def test_new_rows_start_at_their_level_default_and_snapshot_sums_them(lfpg_arrivals):
    routing = RoutingCost(
        resolution=(500.0, 500.0, 250.0, 0.25),
        default=30.0,
        coarse=(CoarseLevel((2, 2, 2, 2), 12.0), CoarseLevel((4, 4, 4, 4), 8.0)),
    )
    f = lfpg_arrivals[5]
    feats = features(f.states, f.t, levels=routing.factors)
    rows = routing.register(feats.keys)
    w = routing.weight.detach().numpy()[rows]
    np.testing.assert_array_equal(w, routing.defaults[key_levels(feats.keys)])
    snap = routing.snapshot()
    assert snap.unseen == 50.0
    np.testing.assert_allclose(snap.values(f.states), 50.0)  # every level at its default
    far = f.states.copy()
    far[:, 0] += 60_000.0
    np.testing.assert_allclose(snap.values(far), 50.0)


def test_a_coarse_row_steps_by_its_level_factor(lfpg_arrivals):
    """Expert-only step (a time-out): a level-l row drops by routing_step x level_step^l x its
    clipped count, as a dense computation from the features says."""
    cfg = TrainConfig(
        routing_levels=3,
        default_weight=100.0,
        level_default_share=0.5,
        level_step=0.5,
        routing_step=2.0,
    )
    trainer = MaxEntTrainer(lfpg_arrivals, [0], cfg, seed=0)
    expert = trainer._features(lfpg_arrivals[0].states, lfpg_arrivals[0].t, None)
    trainer.routing_update(expert, None)
    routing = trainer.model.routing
    counts = expert.routing_counts()
    keys = np.array(list(counts), dtype=np.int64)
    levels = key_levels(keys)
    start = routing.defaults[levels]
    step = (
        cfg.routing_step
        * cfg.level_steps()[levels]
        * np.minimum(np.array([counts[k] for k in keys.tolist()]), 100.0)
    )
    np.testing.assert_allclose(routing.values(keys), np.maximum(start - step, 0.0), rtol=1e-12)
    assert (levels > 0).sum() > 0 and (levels == 0).sum() > 0


def test_levelled_model_round_trips_through_its_files(tmp_path, lfpg_arrivals):
    levels = (CoarseLevel((2, 2, 2, 2), 25.0), CoarseLevel((4, 4, 4, 4), 25.0))
    model = LearnedCost(
        RoutingCost(resolution=(500.0, 500.0, 250.0, 0.25), default=50.0, coarse=levels),
        SeparationCost(),
    )
    rng = np.random.default_rng(1)
    for f in lfpg_arrivals[:3]:
        model.routing.register(features(f.states, f.t, levels=model.routing.factors).keys)
    with torch.no_grad():
        model.routing.weight.copy_(torch.from_numpy(rng.uniform(0, 40, len(model.routing))))
    save_cost(model, tmp_path, extra={"airport": "LFPG"})
    meta = json.loads((tmp_path / "cost.json").read_text())
    assert meta["routing"]["coarse_levels"] == [
        {"factor": [2, 2, 2, 2], "default_weight": 25.0},
        {"factor": [4, 4, 4, 4], "default_weight": 25.0},
    ]
    reloaded = load_learned_cost(tmp_path)
    assert reloaded.routing.coarse == levels
    probe = np.vstack([f.states[::9] for f in lfpg_arrivals[:6]])
    np.testing.assert_array_equal(
        load_cost(tmp_path).routing.values(probe), model.snapshot().routing.values(probe)
    )
    meta["routing"]["coarse_levels"][0]["factor"] = [2, 2, 0, 2]
    meta["content_sha256"] = content_sha256(
        meta
    )  # re-stamped: the validator, not the hash, must catch it
    (tmp_path / "cost.json").write_text(json.dumps(meta))
    from atc_env.errors import InputError

    with pytest.raises(InputError, match="coarse_levels"):
        load_cost(tmp_path)


def test_configs_saved_before_levels_load_strictly_as_one_grid(tmp_path):
    """A config.json of a model trained before the levels existed reads (strictly) as one grid."""
    from atc_env.errors import dataclass_from_json

    old = json.loads(json.dumps(TrainConfig().to_json()))
    for name in ("routing_levels", "level_growth", "level_default_share", "level_step"):
        del old[name]
    cfg = dataclass_from_json(TrainConfig, old, tmp_path / "config.json", "train")
    assert cfg.routing_levels == 1 and cfg.coarse_levels() == ()
    assert TrainConfig.from_json(old) == cfg
