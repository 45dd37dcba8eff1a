"""The Gaussian spread of routing features (irl.features.gaussian_spread)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from atc_env.grid import Grid, unpack_keys
from irl.costs import RoutingCost
from irl.features import features, gaussian_spread

GRID = Grid((500.0, 500.0, 250.0, 0.25))
SIGMA = (500.0, 500.0, 250.0, 0.25)


def _plain_spread(
    point: np.ndarray, grid: Grid, sigma: tuple[float, ...]
) -> dict[tuple[int, ...], float]:
    """The same kernel written plainly, cell by cell, for one point of weight 1."""
    rho = grid.resolution
    own = [math.floor(point[a] / rho[a]) for a in range(4)]
    half = [math.ceil(1.5 * sigma[a] / rho[a]) for a in range(4)]
    raw = {}
    for offset in itertools.product(*[range(-h, h + 1) for h in half]):
        cell = [own[a] + offset[a] for a in range(4)]
        z2 = sum(((cell[a] + 0.5) * rho[a] - point[a]) ** 2 / sigma[a] ** 2 for a in range(4))
        raw[tuple(cell)] = math.exp(-0.5 * z2)
    total = sum(raw.values())
    return {cell: w / total for cell, w in raw.items()}


def test_spread_matches_a_plain_cell_by_cell_kernel():
    rng = np.random.default_rng(5)
    for _ in range(25):
        point = np.array(
            [
                rng.uniform(-50e3, 50e3),
                rng.uniform(-50e3, 50e3),
                rng.uniform(0, 5e3),
                rng.uniform(-2.5, 2.5),
            ]
        )
        keys, shares = gaussian_spread(point[None], np.ones(1), GRID, SIGMA)
        got = {tuple(c): w for c, w in zip(unpack_keys(keys).tolist(), shares.tolist())}
        want = _plain_spread(point, GRID, SIGMA)
        assert got.keys() == want.keys()
        for cell, w in want.items():
            assert got[cell] == pytest.approx(w, rel=1e-12)


def test_spread_keeps_each_sample_weight_and_is_shift_equivariant(lfpg_arrivals):
    flight = lfpg_arrivals[3]
    plain = features(flight.states, flight.t, grid=GRID)
    spread = features(flight.states, flight.t, grid=GRID, spread=SIGMA)
    assert spread.key_weights.sum() == pytest.approx(plain.weights.sum(), rel=1e-12)
    # every sample's own cell is among its shares, with the largest share of that sample
    per_sample = len(spread.keys) // len(plain.keys)
    own = spread.keys.reshape(len(plain.keys), per_sample)[
        np.arange(len(plain.keys)), spread.key_weights.reshape(-1, per_sample).argmax(axis=1)
    ]
    assert (
        np.mean(own == plain.keys) > 0.5
    )  # the largest share is the own cell unless the point sits near an edge
    assert np.all(np.any(spread.keys.reshape(-1, per_sample) == plain.keys[:, None], axis=1))
    # moving the flight by whole cells moves every share by the same cells
    shifted = flight.states.copy()
    shifted[:, 0] += 3 * GRID.resolution[0]
    shifted[:, 2] -= 2 * GRID.resolution[2]
    moved = features(shifted, flight.t, grid=GRID, spread=SIGMA)
    delta = unpack_keys(moved.keys) - unpack_keys(spread.keys)
    assert np.all(delta == np.array([3, 0, -2, 0]))
    np.testing.assert_allclose(moved.key_weights, spread.key_weights, rtol=1e-9)


def test_routing_gradient_with_spread_is_learner_minus_expert_counts(lfpg_arrivals):
    expert_flight, learner_flight = lfpg_arrivals[0], lfpg_arrivals[1]
    expert = features(expert_flight.states, expert_flight.t, grid=GRID, spread=SIGMA)
    learner = features(learner_flight.states, learner_flight.t, grid=GRID, spread=SIGMA)
    routing = RoutingCost(resolution=GRID.resolution)
    routing.register(np.concatenate([expert.keys, learner.keys]))
    loss = routing(expert) - routing(learner)
    loss.backward()
    counts = {}
    for feats, sign in ((learner, 1.0), (expert, -1.0)):
        for key, w in zip(feats.keys.tolist(), feats.key_weights.tolist()):
            counts[key] = counts.get(key, 0.0) + sign * w
    # descent on the loss moves each weight by step * (learner - expert) count
    rows = routing.index.find(np.array(list(counts), dtype=np.int64))
    np.testing.assert_allclose(
        -routing.weight.grad.numpy()[rows], np.array(list(counts.values())), atol=1e-9
    )
    assert torch.all(torch.isfinite(routing.weight.grad))


def test_spread_rejects_bad_sigma_and_noise_together(lfpg_arrivals):
    flight = lfpg_arrivals[0]
    with pytest.raises(ValueError, match="spread"):
        features(flight.states, flight.t, grid=GRID, spread=(500.0, 500.0, -1.0, 0.25))
    with pytest.raises(ValueError, match="not both"):
        features(
            flight.states,
            flight.t,
            grid=GRID,
            spread=SIGMA,
            noise_std=(250, 250, 125),
            rng=np.random.default_rng(0),
        )
