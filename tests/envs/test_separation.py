"""Separation (atc_env/separation.py): loss of separation and the closest approach against brute
force, conflict prediction against closed forms and a brute-force sampled minimum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.separation import (
    SEPARATION_XY,
    SEPARATION_Z,
    SeparationTracker,
    closest_approach,
    cpa,
    segment_conflicts,
    separation_lost,
)
from atc_env.units import FT, NM


def test_separation_lost_against_brute_force():
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(-20_000, 20_000, (300, 2)), rng.uniform(0, 2_000, 300)])
    b = np.column_stack([rng.uniform(-20_000, 20_000, (200, 2)), rng.uniform(0, 2_000, 200)])
    b[0] = np.nan
    got = separation_lost(a[:, None], b[None, :])
    assert got.shape == (300, 200) and got.any() and not got.all()
    for i in range(0, 300, 7):
        for j in range(200):
            dxy, dz = math.hypot(*(a[i, :2] - b[j, :2])), abs(a[i, 2] - b[j, 2])
            assert got[i, j] == (dxy < 3 * 1852.0 and dz < 1000 * 0.3048)
    assert SEPARATION_XY == 3 * NM and SEPARATION_Z == 1000 * FT
    # The minima are strict: exactly 3 NM apart is separated.
    assert not separation_lost([0.0, 0.0, 0.0], [SEPARATION_XY, 0.0, 0.0])
    assert separation_lost([0.0, 0.0, 0.0], [SEPARATION_XY - 1.0, 0.0, SEPARATION_Z - 1.0])


def test_closest_approach_against_brute_force(lfpg_arrivals):
    """The closest horizontal distance over the samples within the vertical minimum, on real tracks
    on one clock (NaN where not airborne), against a loop over the samples."""
    from atc_env.data.flight import synchronize

    traffic = synchronize(lfpg_arrivals[:12], dt=20.0)
    checked = 0
    for i in range(12):
        for j in range(i + 1, 12):
            a, b = traffic.states[i], traffic.states[j]
            for min_z in (SEPARATION_Z, 1_000.0):
                want, first = math.inf, -1
                for k in range(a.shape[0]):
                    if abs(a[k, 2] - b[k, 2]) < min_z:
                        d = float(np.hypot(a[k, 0] - b[k, 0], a[k, 1] - b[k, 1]))
                        if d < want:
                            want, first = d, k
                got = closest_approach(a, b, min_z)
                assert got == (want, first)
                checked += first >= 0
                # `among` narrows the samples: only the second half of the clock
                half = np.arange(a.shape[0]) >= a.shape[0] // 2
                d, k = closest_approach(a, b, min_z, among=half)
                assert k < 0 or (k >= a.shape[0] // 2 and d >= want)
    assert checked > 5
    assert closest_approach(np.zeros((0, 3)), np.zeros((0, 3))) == (math.inf, -1)


def test_head_on_closed_form():
    # 20 km apart head-on at 100 m/s each, same height: CPA after 100 s at 0 m; loss when the
    # gap is 3 NM, (20,000 - 5,556) / 200 s after now.
    p = cpa(
        np.array([0.0, 0.0, 1000.0]),
        np.array([100.0, 0.0, 0.0]),
        np.array([20_000.0, 0.0, 1000.0]),
        np.array([-100.0, 0.0, 0.0]),
    )
    assert p.conflict
    assert p.t_cpa == pytest.approx(100.0)
    assert p.d_cpa == pytest.approx(0.0, abs=1e-9)
    assert p.t_in == pytest.approx((20_000.0 - SEPARATION_XY) / 200.0)
    assert p.t_out == pytest.approx((20_000.0 + SEPARATION_XY) / 200.0)


def test_crossing_offset_and_vertical_miss():
    # b passes 4 km abeam: CPA distance 4 km (< 3 NM), t_cpa = 150 s; 400 m above is a conflict,
    # 400 m above and climbing away at 5 m/s leaves the 1,000 ft band after (304.8 - 400)...
    # never in.
    a, va = np.zeros(3), np.zeros(3)
    b, vb = np.array([-15_000.0, 4_000.0, 200.0]), np.array([100.0, 0.0, 0.0])
    p = cpa(a, va, b, vb)
    assert p.t_cpa == pytest.approx(150.0) and p.d_cpa == pytest.approx(4_000.0)
    assert p.conflict
    half = np.sqrt(SEPARATION_XY**2 - 4_000.0**2) / 100.0
    assert p.t_in == pytest.approx(150.0 - half)
    away = cpa(a, va, np.array([-15_000.0, 4_000.0, 400.0]), np.array([100.0, 0.0, 5.0]))
    assert not away.conflict and np.isinf(away.t_in)
    assert away.dz_cpa == pytest.approx(400.0 + 5.0 * 150.0)


def test_already_in_loss_and_parallel_and_nan():
    now = cpa(
        np.zeros(3), np.array([100.0, 0, 0]), np.array([2_000.0, 0, 100.0]), np.array([100.0, 0, 0])
    )
    assert now.conflict and now.t_in == 0.0 and np.isinf(now.t_out)  # in trail, same speed: forever
    apart = cpa(
        np.zeros(3), np.array([100.0, 0, 0]), np.array([0.0, 8_000.0, 0.0]), np.array([100.0, 0, 0])
    )
    assert not apart.conflict and apart.d_cpa == pytest.approx(8_000.0)
    gone = cpa(np.zeros(3), np.zeros(3), np.full(3, np.nan), np.zeros(3))
    assert not gone.conflict


def test_matches_a_sampled_minimum_over_random_cases():
    rng = np.random.default_rng(7)
    n, lookahead = 4000, 300.0
    pa = rng.uniform(-15_000, 15_000, (n, 3)) * [1, 1, 0.05]
    pb = rng.uniform(-15_000, 15_000, (n, 3)) * [1, 1, 0.05]
    va = rng.normal(0, 120, (n, 3)) * [1, 1, 0.04]
    vb = rng.normal(0, 120, (n, 3)) * [1, 1, 0.04]
    pred = cpa(pa, va, pb, vb, lookahead)
    t = np.linspace(0.0, lookahead, 6001)  # 0.05 s steps
    rel = (pb - pa)[:, None, :] + (vb - va)[:, None, :] * t[None, :, None]  # (n, S, 3)
    dxy = np.hypot(rel[..., 0], rel[..., 1])
    lost = (dxy < SEPARATION_XY) & (np.abs(rel[..., 2]) < SEPARATION_Z)
    # time and distance of the closest horizontal approach within the look-ahead
    k = np.argmin(dxy, axis=1)
    assert np.allclose(pred.d_cpa, dxy[np.arange(n), k], atol=1.0)
    rel_speed = np.hypot(*(vb - va)[:, :2].T)
    assert np.all(np.abs(pred.t_cpa - t[k]) * rel_speed < 50.0)  # flat minima: compare in metres
    # conflict flag and time to loss against the sampled loss of separation
    sampled = lost.any(axis=1)
    # skip grazing cases the sampling cannot resolve (within 5 m of the cylinder's edge)
    depth = np.maximum(
        dxy - SEPARATION_XY, (np.abs(rel[..., 2]) - SEPARATION_Z) * SEPARATION_XY / SEPARATION_Z
    )
    margin = np.abs(depth.min(axis=1)) > 5.0
    assert np.array_equal(pred.conflict[margin], sampled[margin])
    assert sampled.sum() > 200 and (~sampled).sum() > 200  # both outcomes are exercised
    first = np.where(sampled, t[np.argmax(lost, axis=1)], np.inf)
    both = sampled & pred.conflict
    assert np.all(np.abs(pred.t_in[both] - first[both]) < 1.0)


def test_segments_agree_with_loss_at_ticks(lfpg_arrivals):
    # Two real recorded arrivals on a 30 s clock: a loss at a tick is a conflict of the segments.
    f, g = lfpg_arrivals[0], lfpg_arrivals[1]
    lo, hi = max(f.t0, g.t0), min(f.t1, g.t1)
    assert hi > lo + 60
    clock = np.arange(lo, hi, 30.0)
    a, b = f.state_at(clock)[:, :3], g.state_at(clock)[:, :3]
    conflict, t_first, closest = segment_conflicts(a, b, 30.0)
    at_ticks = separation_lost(a, b)
    if at_ticks.any():
        assert conflict and t_first <= 30.0 * np.argmax(at_ticks)
    shifted = b + [0.0, 0.0, 10_000.0]  # 10 km above: never within 1,000 ft
    assert segment_conflicts(a, shifted, 30.0)[0] is False
    met = a + [1_000.0, 0.0, 0.0]  # 1 km beside a the whole time: a conflict from the first tick
    assert segment_conflicts(a, met, 30.0)[:2] == (True, 0.0)
    assert closest >= 0.0


def test_pairs_equal_the_broadcast_form():
    from atc_env.separation import cpa_pairs

    rng = np.random.default_rng(3)
    pa, va = rng.normal(0, 8_000, (7, 3)), rng.normal(0, 100, (7, 3))
    pb, vb = rng.normal(0, 8_000, (5, 3)), rng.normal(0, 100, (5, 3))
    pb[2] = np.nan  # not airborne
    grid, broad = cpa_pairs(pa, va, pb, vb), cpa(pa[:, None], va[:, None], pb[None], vb[None])
    for a, b in zip(grid, broad):
        np.testing.assert_array_equal(a, b)
    assert not grid.conflict[:, 2].any()


def test_tracker_counts_a_pair_that_closes_in_and_separates_again():
    """The tracker against a brute-force count on a synthetic pair (agent and replayed aircraft)."""
    tracker = SeparationTracker(5556.0, 304.8)
    for k, gap in enumerate([9000.0, 5000.0, 3000.0, 7000.0]):
        states = np.array([[0.0, 0.0, 3000.0, 0.0], [gap, 0.0, 3100.0, np.pi]])
        tracker.add(float(k), ["a", "b"], states, np.array([True, False]))
    summary = tracker.summary()
    (loss,) = summary["losses"]
    assert (
        loss["ticks"] == 2
        and loss["first_time"] == 1.0
        and loss["min_xy_m"] == 3000.0
        and loss["kind"] == "agent-replay"
    )
    assert (
        loss["seconds"] == 2.0
        and summary["separation"]["agent-replay"]["closest_approach_m"] == 3000.0
    )
    assert summary["loss_counts"] == {"agent-agent": 0, "agent-replay": 1, "replay-replay": 0}
