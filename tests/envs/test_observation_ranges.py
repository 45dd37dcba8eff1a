"""Observation ranges of `atc_env/Arrivals-v0` on real episodes: no entry sits at the clip, and
the squash of the goal's approach-scale offsets (entries 10-12) is monotonic and inverts."""

from __future__ import annotations

import numpy as np
import pytest
from repo_scripts import load_script  # tests/ is on sys.path

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)
from atc_env.envs.observation import GOAL_SCALE, OBS_BOUND, squash, unsquash

EPISODES = 30  # seeds 0..29: a few thousand steps (benchmarks/obs_ranges.py runs 100)
BENCH = load_script("benchmarks/obs_ranges.py")
CLIP_LIMIT = BENCH.CLIP_LIMIT  # the limit, which the benchmark reports against


def episode_observations(policy: str, episodes: int = EPISODES) -> np.ndarray:
    """(N, D) every observation of whole episodes, the reset's included: the benchmark's own
    collection, on fewer episodes."""
    return BENCH.observations(policy, episodes)


@pytest.mark.parametrize("policy", ["random", "straight-and-level"])
def test_no_entry_sits_at_the_clip(policy):
    obs = episode_observations(policy)
    assert obs.dtype == np.float32 and obs.shape[1] == 38 and len(obs) > 1000
    at_clip = (np.abs(obs) >= OBS_BOUND - 1e-6).mean(axis=0)
    over = {j: round(float(f), 3) for j, f in enumerate(at_clip) if f > CLIP_LIMIT}
    assert not over, f"entries at the clip on more than {CLIP_LIMIT:.0%} of steps: {over}"
    # Entries 10-12 spread over the box instead of piling up at its ends: their middle 98 % spans
    # a good part of it, and they vary within every episode's approach (not a constant).
    p1, p99 = np.percentile(obs[:, 10:13], [1, 99], axis=0)
    assert np.all(p99 - p1 > 0.1) and np.all(np.abs(obs[:, 10:13]).max(axis=0) < OBS_BOUND - 0.2)


def reference_squash(x: np.ndarray, scale: float) -> np.ndarray:
    """The card's formula, written out: 0.5 sign(x) log(1 + |x| / (0.5 scale))."""
    return 0.5 * np.sign(x) * np.log(1.0 + np.abs(x) / (0.5 * scale))


@pytest.mark.parametrize("scale", sorted(set(GOAL_SCALE)))
def test_the_squash_is_monotonic_odd_and_inverts(scale):
    rng = np.random.default_rng(7)
    # Offsets of every magnitude, from millimetres to far beyond the airspace, both signs.
    x = rng.choice([-1.0, 1.0], 20_000) * 10.0 ** rng.uniform(-3, 7, 20_000)
    x = np.concatenate([x, [0.0]])
    y = squash(x, scale)
    np.testing.assert_allclose(y, reference_squash(x, scale), rtol=1e-12, atol=1e-15)
    order = np.argsort(x)
    assert np.all(np.diff(y[order]) > 0)  # strictly increasing
    np.testing.assert_array_equal(squash(-x, scale), -y)
    np.testing.assert_allclose(unsquash(y, scale), x, rtol=1e-9, atol=1e-9)
    inside = rng.uniform(-OBS_BOUND, OBS_BOUND, 20_000)
    np.testing.assert_allclose(squash(unsquash(inside, scale), scale), inside, rtol=1e-12)
    # Near the goal it is the linear offset / scale (the goal region's resolution is kept) ...
    small = np.array([-0.05, -0.01, 0.01, 0.05]) * scale  # the goal region's size or less
    np.testing.assert_allclose(squash(small, scale), small / scale, rtol=0.05)
    # ... and every offset inside the default airspace (260 km across, 15.2 km up) stays below 2.
    far = 260_000.0 if scale == 10_000.0 else 15_200.0
    assert squash(far, scale) < 2.0
