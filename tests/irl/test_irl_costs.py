"""Learned costs: features, autograd gradients against hand-counted features, snapshots,
save/load."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from atc_env.costs import Cost
from atc_env.routing import RoutingGrid
from atc_env.dynamics import DubinsAirplane
from atc_env.errors import InputError
from atc_env.grid import unpack_keys
from irl import load_cost
from irl.costs import LearnedCost, RoutingCost, SeparationCost, with_traffic
from irl.features import (
    ROUTING_RESOLUTION,
    features,
    obstacle_tracks,
    resample_by_arc_length,
    separation_distances,
)
from irl.features import expert_trajectory
from irl.metrics import feature_cost
from irl.model_folder import load_learned_cost, load_metadata, save_cost


def _rollout(start, actions, model=DubinsAirplane()):
    """A flown primitive sequence sampled as the planner samples it (start + 10 per primitive)."""
    states = [np.asarray(start, dtype=float)]
    s = states[0]
    for a in actions:
        states.extend(model.sample(s, a)[0])
        s = model.propagate(s, a)
    times = np.arange(len(states)) * model.dt / model.samples
    return np.asarray(states), times


def _hand_counts(states, times, spacing=300.0):
    """Feature counts per cell computed independently: explicit arc-length walk, tuple cells."""
    pts, _, lengths = resample_by_arc_length(states, times, spacing)
    rho = np.asarray(ROUTING_RESOLUTION)
    counts = {}
    for p, length in zip(pts, lengths):
        q = p.copy()
        q[3] = (q[3] + np.pi) % (2 * np.pi) - np.pi
        cell = tuple(int(v) for v in np.floor(q / rho))
        counts[cell] = counts.get(cell, 0.0) + length / spacing
    return counts


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3), st.floats(-300, 300)),
        min_size=2,
        max_size=12,
    ),
    st.floats(50, 700),
)
def test_resampling_on_the_path_at_the_spacing(steps, spacing):
    # aircraft always move horizontally (constant ground speed): vertical-only steps are out of
    # scope
    assume(all(np.hypot(dx, dy) >= 1.0 for dx, dy, _ in steps))
    xyz = np.cumsum(np.vstack([[0, 0, 1000], np.asarray(steps)]), axis=0)
    seg3 = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    ground = np.hypot(*np.diff(xyz[:, :2], axis=0).T).sum()
    if ground < 1.0:
        return
    states = np.column_stack([xyz, np.zeros(len(xyz))])
    pts, times, lengths = resample_by_arc_length(states, np.arange(len(xyz), dtype=float), spacing)
    assert len(pts) == int(np.ceil(ground / spacing - 1e-6))
    assert np.allclose(pts[-1, :3], xyz[-1])
    assert lengths.sum() <= seg3.sum() * (1 + 1e-9)  # chords never exceed the path
    assert np.all(np.diff(times) >= 0)
    # every sample lies on the polyline: its distance to the nearest segment is ~0
    a, b = xyz[:-1], xyz[1:]
    ab = b - a
    f = np.clip(
        np.einsum("mkd,kd->mk", pts[:, None, :3] - a, ab) / np.maximum((ab**2).sum(1), 1e-12), 0, 1
    )
    nearest = np.min(np.linalg.norm(pts[:, None, :3] - (a + f[..., None] * ab), axis=2), axis=1)
    assert np.all(nearest < 1e-6)


def test_resampling_a_straight_line_is_exact():
    xyz = np.array([[0.0, 0, 0], [1000, 1000, 300], [2500, 2500, 750]])
    states = np.column_stack([xyz, np.full(3, np.pi / 4)])
    pts, _, lengths = resample_by_arc_length(states, np.array([0.0, 1, 2]), 300.0)
    assert lengths.sum() == pytest.approx(np.linalg.norm(xyz[-1]))
    np.testing.assert_allclose(np.hypot(pts[:-1, 0], pts[:-1, 1]), 300.0 * np.arange(1, len(pts)))


def test_features_charge_what_the_planner_charges():
    """Level, climbing and turning primitives: the feature samples are the planner's samples, and
    the feature cost equals `Cost.path_cost` over the dense plan (atc_env.costs, independent)."""
    model = DubinsAirplane()
    rng = np.random.default_rng(1)
    actions = rng.integers(0, model.n_actions, 12)
    states, times = _rollout([-40_000.0, 10_000.0, 3000.0, 0.3], actions)
    feats = features(states, times, spacing=300.0)
    # a sharp turn's samples are chords 0.07 m short of their 300 m arc: ~4 m drift over 360 samples
    np.testing.assert_allclose(feats.states[:, :3], states[1:, :3], atol=10.0)
    routing = RoutingCost()
    routing.register(np.unique(feats.keys))
    with torch.no_grad():
        routing.weight.copy_(torch.from_numpy(rng.uniform(0, 50, len(routing))))
    cost = Cost(routing=routing.snapshot())
    straight, climb = model.action_index(0.0, 0.0), model.action_index(0.0, -6.0)
    exact_states, exact_times = _rollout(
        [-40_000.0, 10_000.0, 3000.0, 0.3], [straight, climb, climb, straight]
    )
    exact = features(exact_states, exact_times)
    np.testing.assert_allclose(exact.states, exact_states[1:], atol=1e-6)
    assert feature_cost(cost, exact) == pytest.approx(
        cost.path_cost(exact_states, exact_times), rel=1e-12
    )


def test_features_identical_for_recorded_and_planned_sources(lfpg_arrivals):
    """A recorded flight and the same states handed over as a 'plan' give the same features."""
    flight = lfpg_arrivals[0]
    recorded = features(*expert_trajectory(flight))
    planned = features(flight.states.copy(), flight.t.copy())
    np.testing.assert_array_equal(recorded.keys, planned.keys)
    np.testing.assert_array_equal(recorded.weights, planned.weights)
    # and seeded noise is reproducible
    a = features(flight.states, flight.t, noise_std=(250, 250, 125), rng=np.random.default_rng(3))
    b = features(flight.states, flight.t, noise_std=(250, 250, 125), rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a.keys, b.keys)


def test_routing_gradient_is_learner_minus_expert_counts(lfpg_arrivals):
    """Autograd of loss = J_a(expert) - J_a(learner): -grad equals hand-counted learner - expert."""
    flight = lfpg_arrivals[3]
    model = DubinsAirplane()
    rng = np.random.default_rng(0)
    learner_states, learner_times = _rollout(flight.states[0], rng.integers(0, model.n_actions, 25))
    expert_states, expert_times = flight.states[:400], flight.t[:400]  # a small real extract
    expert = features(expert_states, expert_times)
    learner = features(learner_states, learner_times)
    routing = RoutingCost()
    routing.register(expert.keys)
    routing.register(learner.keys)
    with torch.no_grad():  # some weights at exactly 0: their gradient must still flow
        w = torch.from_numpy(rng.uniform(0, 100, len(routing)))
        w[::3] = 0.0
        routing.weight.copy_(w)
    loss = routing(expert) - routing(learner)
    loss.backward()
    ascent = -routing.weight.grad.numpy()

    hand_e = _hand_counts(expert_states, expert_times)
    hand_l = _hand_counts(learner_states, learner_times)
    cells = [tuple(c) for c in unpack_keys(routing.index.keys)]
    expected = np.array([hand_l.get(c, 0.0) - hand_e.get(c, 0.0) for c in cells])
    np.testing.assert_allclose(ascent, expected, atol=1e-12)
    assert set(hand_e) | set(hand_l) == set(cells)


def test_projected_step_lowers_expert_cost_relative_to_learner(lfpg_arrivals):
    flight = lfpg_arrivals[5]
    rng = np.random.default_rng(2)
    learner_states, learner_times = _rollout(flight.states[0], rng.integers(0, 15, 30))
    expert, learner = features(flight.states, flight.t), features(learner_states, learner_times)
    routing = RoutingCost()
    routing.register(expert.keys)
    routing.register(learner.keys)
    before = float((routing(expert) - routing(learner)).detach())
    (routing(expert) - routing(learner)).backward()
    with torch.no_grad():
        routing.weight -= 30.0 * routing.weight.grad.clamp(-100, 100)
    routing.project_()
    after = float((routing(expert) - routing(learner)).detach())
    assert after < before
    assert routing.weight.min() >= 0.0
    # a weight at 0 rises again when the learner visits its cell (0 is not absorbing)
    only_learner = np.setdiff1d(
        routing.rows(learner.keys).numpy(), routing.rows(expert.keys).numpy()
    )
    assert only_learner.size > 0
    with torch.no_grad():
        routing.weight[only_learner] = 0.0
    routing.weight.grad = None
    (routing(expert) - routing(learner)).backward()
    with torch.no_grad():
        routing.weight -= 30.0 * routing.weight.grad.clamp(-100, 100)
    routing.project_()
    assert torch.all(routing.weight[only_learner] > 0)


def test_separation_cost_matches_cylinders_and_hand_gradient(lfpg_arrivals):
    """J_o in torch equals atc_env.costs.SeparationCylinders summed along the flight, and its
    gradient equals the cylinder's derivative counted by hand, on real overlapping flights."""
    me = lfpg_arrivals[16]  # comes within 4.6 km of another arrival at a similar height
    others = [f for f in lfpg_arrivals if f is not me and f.t0 < me.t1 and f.t1 > me.t0]
    assert others, "the sample has overlapping arrivals"
    clock, positions = obstacle_tracks([(f.states, f.t) for f in others], dt=10.0)
    feats = features(me.states, me.t)
    d_xy, d_z = separation_distances(feats, clock, positions)
    sep = SeparationCost(v_xy_m=9000.0, v_z_m=2500.0, u=1.0)
    total = sep(feats.weights, d_xy, d_z)
    cylinders = sep.snapshot(clock, positions)
    independent = float(np.sum(feats.weights * cylinders.values(feats.states, feats.times)))
    assert independent > 0
    assert float(total) == pytest.approx(independent, rel=1e-9)
    total.backward()
    gz = np.maximum(2500.0 / 50 - d_z / 50, 0)
    gxy = np.maximum(9000.0 / 125 - d_xy / 125, 0)
    np.testing.assert_allclose(
        float(sep.v_xy.grad), np.sum(feats.weights[:, None] * gz * (gxy > 0)), rtol=1e-9
    )
    np.testing.assert_allclose(
        float(sep.v_z.grad), np.sum(feats.weights[:, None] * gxy * (gz > 0)), rtol=1e-9
    )


def test_save_load_round_trip(tmp_path, lfpg_arrivals):
    model = LearnedCost(RoutingCost(), SeparationCost(v_xy_m=6100.0, v_z_m=900.0))
    rng = np.random.default_rng(4)
    for flight in lfpg_arrivals[:3]:
        model.routing.register(
            features(flight.states, flight.t, noise_std=(250, 250, 125), rng=rng).keys
        )
    with torch.no_grad():
        model.routing.weight.copy_(torch.from_numpy(rng.uniform(0, 100, len(model.routing))))
    save_cost(model, tmp_path, extra={"airport": "LFPG"})
    cost = load_cost(tmp_path)
    probe = np.vstack([f.states[::7] for f in lfpg_arrivals[:5]])
    keys = model.routing.grid.key(probe)
    np.testing.assert_array_equal(cost.routing.values(probe), model.routing.values(keys))
    assert cost.separation.v_xy == pytest.approx(6100.0) and cost.separation.v_z == pytest.approx(
        900.0
    )
    meta = load_metadata(tmp_path)
    assert meta["airport"] == "LFPG" and meta["separation"]["v_z_m"] == pytest.approx(900.0)
    assert meta["routing"]["grid_resolution"] == list(ROUTING_RESOLUTION)
    json.dumps(meta)  # strict JSON
    # the loaded thresholds act once traffic is put in
    other = lfpg_arrivals[4]
    clock, positions = obstacle_tracks([(other.states, other.t)])
    traffic_cost = with_traffic(cost, clock, positions)
    assert (
        traffic_cost.rate(other.states[::50], other.t[::50]).min()
        > cost.routing.values(other.states[::50]).min()
    )
    reloaded = load_learned_cost(tmp_path)
    np.testing.assert_array_equal(reloaded.routing.index.keys, model.routing.index.keys)


def test_snapshot_is_frozen():
    routing = RoutingCost()
    keys = np.array([1, 2, 3], dtype=np.int64) << 20
    routing.register(keys)
    snap = routing.snapshot()
    with torch.no_grad():
        routing.weight.fill_(5.0)
    assert np.all(snap.weights == 100.0)


def test_snapshot_stays_frozen_while_cells_are_added_and_rows_stepped(lfpg_arrivals):
    """The snapshot copies the index's table instead of rebuilding it: cells registered and rows
    written afterwards (in place in the index and the parameter's buffer) do not reach it, and it
    reads as a grid rebuilt from the keys and weights of its moment."""
    routing = RoutingCost()
    first = features(lfpg_arrivals[0].states, lfpg_arrivals[0].t)
    rows, (local,) = routing.touch([first])
    snap = routing.snapshot()
    keys, weights = routing.index.keys.copy(), routing.weight.detach().numpy().copy()
    table = [a.copy() for a in (snap.table_keys, snap.table_rows, snap.cell_table)]
    for flight in lfpg_arrivals[
        1:6
    ]:  # new cells: within the buffer and past it, the table rehashed
        routing.register(
            features(
                flight.states, flight.t, noise_std=(250, 250, 125), rng=np.random.default_rng(0)
            ).keys
        )
    routing.write_rows_(rows, torch.zeros(rows.shape[0], dtype=torch.float64))
    assert len(routing) > 2 * len(keys)
    for a, b in zip(table, (snap.table_keys, snap.table_rows, snap.cell_table)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(snap.weights, weights)
    rebuilt = RoutingGrid.from_weights(keys, weights, grid=routing.grid, default=routing.default)
    probe = np.vstack([f.states for f in lfpg_arrivals[:6]])
    np.testing.assert_array_equal(snap.values(probe), rebuilt.values(probe))
    assert snap.content_digest() != routing.snapshot().content_digest()


def test_register_grows_by_doubling_and_touch_gathers_the_rows_a_loss_reads(lfpg_arrivals):
    """Registering keeps the rows already there and their values, new rows at the default, in a
    buffer that doubles (few reallocations); `touch` returns the distinct rows the trajectories
    read, and `cost_on` over a copy of them equals the cost over the whole parameter."""
    routing = RoutingCost(default=40.0)
    moves, last = 0, None
    feats = [features(f.states, f.t) for f in lfpg_arrivals[:12]]
    for k, f in enumerate(feats):
        before = routing.weight.detach().numpy().copy()
        routing.register(f.keys)
        w = routing.weight.detach().numpy()
        np.testing.assert_array_equal(w[: before.size], before)
        assert np.all(w[before.size :] == 40.0)
        with torch.no_grad():
            routing.weight[: before.size // 2] = float(k)  # rows written in place survive growth
        moves, last = moves + (routing._buffer.data_ptr() != last), routing._buffer.data_ptr()
    assert moves <= 6 < len(feats)
    rows, local = routing.touch(feats[2:4])
    expected = np.unique(np.concatenate([routing.index.find(f.keys) for f in feats[2:4]]))
    np.testing.assert_array_equal(np.sort(rows), expected)
    assert rows.size == expected.size  # distinct
    touched = routing.weight.detach()[torch.from_numpy(rows)].clone()
    for f, loc in zip(feats[2:4], local):
        np.testing.assert_array_equal(rows[loc], routing.index.find(f.keys))
        assert float(routing.cost_on(f, touched, loc)) == float(routing(f))


def test_bad_input_raises():
    with pytest.raises(ValueError, match="shape"):
        features(np.zeros((5, 3)), np.arange(5.0))
    with pytest.raises(ValueError, match="rng"):
        features(np.array([[0, 0, 0, 0], [300.0, 0, 0, 0]]), np.arange(2.0), noise_std=(1, 1, 1))
    with pytest.raises(ValueError, match="not registered"):
        RoutingCost().rows(np.array([7], dtype=np.int64))
    with pytest.raises(InputError, match="atc-irl train"):
        load_cost("/nonexistent/model")
