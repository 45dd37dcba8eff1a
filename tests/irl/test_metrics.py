"""Metrics against independent computations on real recorded arrivals."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.costs import Cost
from atc_env.routing import RoutingGrid
from irl.features import ROUTING_GRID, features, straight_line
from irl.metrics import (
    SEPARATION_XY_M,
    SEPARATION_Z_M,
    FlightResult,
    average_min_path_difference,
    cost_margin,
    feature_cost,
    final_state_error,
    min_path_differences,
    path_length_ratio,
    separation_losses,
    summarize,
)


def test_min_path_differences_match_brute_force(lfpg_arrivals):
    a, b = lfpg_arrivals[0], lfpg_arrivals[4]
    p, r = a.states[::13, :3], b.states[::5, :3]
    brute = np.sqrt(((p[:, None, :] - r[None, :, :]) ** 2).sum(-1)).min(axis=1)
    np.testing.assert_allclose(min_path_differences(p, r), brute, rtol=1e-12)


def test_average_min_path_difference_of_shifted_recording(lfpg_arrivals):
    flight = lfpg_arrivals[2]
    assert average_min_path_difference(flight.states, flight.states, flight.t) == pytest.approx(
        0.0, abs=1e-9
    )
    shifted = flight.states.copy()
    shifted[:, 2] += 400.0
    d = average_min_path_difference(shifted, flight.states, flight.t)
    # never farther than the shift, and the nearest point is close to straight below
    assert 300.0 < d <= 400.0 + 1e-9


def test_straight_line_timeout_is_far_from_a_downwind_arrival(lfpg_arrivals):
    flight = lfpg_arrivals[0]  # starts south-west, lands west: a long downwind leg
    line = straight_line(flight.states[0], flight.states[-1])
    assert np.linalg.norm(np.diff(line[:, :3], axis=0), axis=1).max() <= 300.0 + 1e-6
    np.testing.assert_allclose(line[[0, -1], :3], flight.states[[0, -1], :3])
    assert average_min_path_difference(line, flight.states, flight.t) > 1000.0


def test_final_error_and_length_ratio(lfpg_arrivals):
    flight = lfpg_arrivals[1]
    end = flight.states[-1].copy()
    end[:2] += [300.0, -400.0]
    end[3] += 0.1
    dist, dphi = final_state_error(end, flight.states[-1])
    assert dist == pytest.approx(500.0) and dphi == pytest.approx(0.1)
    assert path_length_ratio(flight.states, flight.states) == pytest.approx(1.0)
    line = straight_line(flight.states[0], flight.states[-1])
    assert path_length_ratio(line, flight.states) < 1.0


def test_separation_losses_match_brute_force(lfpg_arrivals):
    tracks = [(f.states, f.t) for f in lfpg_arrivals[:8]]
    got = separation_losses(tracks, dt=10.0)
    pairs, seconds = 0, 0.0
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            lost = 0
            for t in np.arange(
                max(tracks[i][1][0], tracks[j][1][0]),
                min(tracks[i][1][-1], tracks[j][1][-1]) + 1e-9,
                10.0,
            ):
                a = [np.interp(t, tracks[i][1], tracks[i][0][:, k]) for k in range(3)]
                b = [np.interp(t, tracks[j][1], tracks[j][0][:, k]) for k in range(3)]
                if (
                    np.hypot(a[0] - b[0], a[1] - b[1]) < SEPARATION_XY_M
                    and abs(a[2] - b[2]) < SEPARATION_Z_M
                ):
                    lost += 1
            pairs += lost > 0
            seconds += lost * 10.0
    assert got["pairs_losing_separation"] == pairs
    assert got["loss_seconds"] == seconds
    # the same aircraft flown twice at once loses separation for its whole flight
    twice = separation_losses([tracks[0], tracks[0]], dt=10.0)
    assert twice["pairs_losing_separation"] == 1 and twice["closest_xy_m_within_1000ft"] == 0.0


def test_cost_margin_against_path_cost(lfpg_arrivals):
    """The margin equals the difference of atc_env's path costs over the same charged samples."""
    expert_f, learner_f = lfpg_arrivals[6], lfpg_arrivals[7]
    expert, learner = features(expert_f.states, expert_f.t), features(learner_f.states, learner_f.t)
    keys = np.unique(expert.keys)
    routing = RoutingGrid.from_weights(keys, np.linspace(0.0, 50.0, keys.size), grid=ROUTING_GRID)
    cost = Cost(routing=routing)

    def path_cost(feats, start):
        pts = np.vstack([start, feats.states])
        return cost.path_cost(pts)

    margin = cost_margin(cost, learner, expert)
    expected = path_cost(learner, learner_f.states[0]) - path_cost(expert, expert_f.states[0])
    assert margin == pytest.approx(expected, rel=1e-9)
    assert feature_cost(Cost(), expert) == pytest.approx(expert.length)


def test_summary_counts_timeouts_as_failures():
    def result(diff, out):
        return FlightResult(
            "abc", "X", 0.0, "west", out, diff, np.nan, np.nan, np.nan, np.nan, 1.0, 10
        )

    results = [result(1000.0, False), result(3000.0, False), result(9000.0, True)]
    s = summarize(results)
    assert s["mean_min_path_diff_m"] == pytest.approx(13000.0 / 3)
    assert s["std_min_path_diff_m"] == pytest.approx(np.std([1000.0, 3000.0, 9000.0]))
    assert s["solved_mean_min_path_diff_m"] == pytest.approx(2000.0)
    assert s["timeout_fraction"] == pytest.approx(1 / 3) and s["n_flights"] == 3
    assert s["n_bound_at_most_2"] == 0 and s["median_bound"] is None  # no bounds given
    bounded = [
        FlightResult(
            "abc", "X", 0.0, "west", out, 1.0, np.nan, np.nan, np.nan, np.nan, 1.0, 10, bound
        )
        for out, bound in ((False, 1.5), (False, 2.0), (False, 3.25), (True, np.nan))
    ]
    s = summarize(bounded)
    assert s["n_bound_at_most_2"] == 2 and s["median_bound"] == pytest.approx(
        2.0
    )  # time-outs prove nothing
    with pytest.raises(ValueError):
        summarize([])
    with pytest.raises(ValueError, match="recorded"):
        min_path_differences(np.zeros((3, 3)), np.zeros((0, 3)))
