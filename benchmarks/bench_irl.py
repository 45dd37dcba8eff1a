"""IRL hot spots: feature extraction and one routing update on the real LFPG arrivals.

Baseline in the same process: the same feature counts built with a plain Python loop over the
samples (dict of cells), the way a first implementation would.
"""

from __future__ import annotations

import time

import numpy as np

from atc_env.data.load import load_arrivals
from atc_env.grid import Grid
from irl.features import PAPER_NOISE_STD, ROUTING_GRID, features, resample_by_arc_length
from irl.config import TrainConfig
from irl.maxent import MaxEntTrainer


def python_counts(states, times):
    pts, _, lengths = resample_by_arc_length(states, times)
    counts = {}
    for p, length in zip(pts, lengths):
        key = tuple(int(v) for v in np.floor(p / ROUTING_GRID.rho))
        counts[key] = counts.get(key, 0.0) + length / 300.0
    return counts


def best_of(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    flights = load_arrivals("LFPG")
    rng = np.random.default_rng(0)
    fast = best_of(
        lambda: [features(f.states, f.t, noise_std=PAPER_NOISE_STD, rng=rng) for f in flights]
    )
    slow = best_of(lambda: [python_counts(f.states, f.t) for f in flights])
    print(
        f"features of {len(flights)} flights: {fast * 1e3:.1f} ms "
        f"(python loop {slow * 1e3:.1f} ms, ratio {slow / fast:.1f}x)"
    )
    config = TrainConfig()
    grid = Grid(config.routing_resolution)
    spread = best_of(
        lambda: [features(f.states, f.t, grid=grid, spread=config.spread) for f in flights]
    )
    print(
        "Gaussian-spread features (the training default, 81 cells a sample): "
        f"{spread * 1e3:.1f} ms ({spread / fast:.1f}x the single-cell ones)"
    )
    trainer = MaxEntTrainer(flights, range(len(flights)), config)
    feats = [features(f.states, f.t, grid=grid, spread=config.spread) for f in flights]
    t = time.perf_counter()
    for e in feats:
        trainer.routing_update(e, None)
    per = (time.perf_counter() - t) / len(feats)
    print(
        f"expert-only routing update: {per * 1e3:.2f} ms per flight, "
        f"{len(trainer.model.routing)} cells"
    )
    t = time.perf_counter()
    trainer.model.snapshot()
    print(
        f"snapshot of {len(trainer.model.routing)} cells: {(time.perf_counter() - t) * 1e3:.2f} ms"
    )


if __name__ == "__main__":
    main()
