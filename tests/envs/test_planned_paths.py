"""Planned paths in frames: `set_planned_path` on a real LFPG arrival, drawn where the map puts
them (the projection recomputed here from the frame's size and radius), from the clock on."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.envs import arrivals
from atc_env.envs.paths import path_from
from atc_env.envs.render import PLAN, PLAN_WIDTH, Scene


def projected(env, xy: np.ndarray) -> np.ndarray:
    """(N, 2) pixel (column, row) of world x, y (m): the map is `render_size` px across
    2 `render_radius` m, centred on the airport, y up."""
    size, radius = env.config.render_size, env.config.render_radius
    px_per_m = size / (2.0 * radius)
    return np.stack([size / 2 + xy[:, 0] * px_per_m, size / 2 - xy[:, 1] * px_per_m], axis=1)


def distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(P,) px from each point to the nearest segment of a polyline."""
    best = np.full(len(points), np.inf)
    for a, b in zip(line[:-1], line[1:]):
        ab = b - a
        t = np.clip(((points - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    return best


def is_plan(frame: np.ndarray) -> np.ndarray:
    return np.all(frame == np.array(PLAN, dtype=np.uint8), axis=2)


@pytest.fixture()
def lone():
    """One real arrival (the embedded sample's first window), nothing replayed, frames 500 px."""
    env = arrivals.parallel_env(
        agents=1, replay_others=False, max_cycles=6, render_mode="rgb_array", render_size=500
    )
    env.reset(seed=0)
    yield env
    env.close()


def test_a_planned_path_changes_the_frame_exactly_along_its_projection(lone):
    env = lone
    (name,) = env.agents
    start, goal = env.agent_state(name)[:2], env.goal(name)[:2]
    # A bent path from the aircraft to its goal: off the straight line by a fifth of its length.
    along = goal - start
    bend = start + 0.5 * along + 0.2 * np.array([-along[1], along[0]])
    path = np.array([start, bend, goal])
    without = env.render()
    env.set_planned_path(name, np.c_[path, np.zeros((3, 2))])  # (N, 4) states are fine
    with_path = env.render()
    line = projected(env, path)

    changed = np.any(with_path != without, axis=2)
    rows, cols = np.nonzero(changed)
    # Every changed pixel is path coloured and lies on the projected polyline (its width).
    assert changed.sum() > 0 and is_plan(with_path)[changed].all()
    assert distance_to_polyline(np.c_[cols, rows] + 0.0, line).max() <= PLAN_WIDTH
    # ... and the path is drawn all along: at points sampled on each segment, away from the
    # aircraft and the goal (drawn on top of it), the path colour is within a pixel.
    fractions = np.linspace(0.1, 0.9, 25)
    samples = np.vstack([a + fractions[:, None] * (b - a) for a, b in zip(line[:-1], line[1:])])
    ends = projected(env, np.array([start, goal]))
    clear = np.min(np.linalg.norm(samples[:, None] - ends[None], axis=2), axis=1) > 25
    assert clear.sum() >= 30
    plan_px = is_plan(with_path)
    for col, row in np.round(samples[clear]).astype(int):
        assert plan_px[row - 1 : row + 2, col - 1 : col + 2].any(), (col, row)
    # The pixel count is about the path's length in px times its width, not a stray blob.
    length = np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1))
    assert 0.8 * length < changed.sum() < (PLAN_WIDTH + 1.5) * length

    env.set_planned_path(name, None)  # cleared: the frame is the one without it again
    assert np.array_equal(env.render(), without)


def test_a_timed_path_is_drawn_from_the_clock_on_and_goes_when_its_agent_finishes(lone):
    env = lone
    (name,) = env.agents
    dt = env.config.dt
    # The straight-and-level primitive's positions at the next 4 steps, as a planner would plan.
    states = env.model.rollout(env.agent_state(name), np.full(4, 7))
    times = env.time + dt * np.arange(5)
    env.set_planned_path(name, states, times)
    (drawn,) = env.scene().paths
    np.testing.assert_allclose(drawn, states[:, :2])
    env.step({name: 7})
    env.step({name: 7})  # the clock is now at times[2]
    (drawn,) = env.scene().paths
    np.testing.assert_allclose(drawn, states[2:, :2], atol=1e-6)
    # Halfway between two ticks: the path starts at its position interpolated then.
    half = env.scene().time + dt / 2
    cut = path_from(env.plans[name], half)
    np.testing.assert_allclose(cut[0], (states[2, :2] + states[3, :2]) / 2)
    np.testing.assert_allclose(cut[1:], states[3:, :2])
    while env.agents:
        env.step({name: 7})
    assert env.plans == {} and env.scene().paths == ()
    with pytest.raises(ValueError, match="not a live agent"):
        env.set_planned_path(name, states)


def test_bad_paths_are_named(lone):
    env = lone
    (name,) = env.agents
    with pytest.raises(ValueError, match="x, y first"):
        env.set_planned_path(name, np.zeros(4))
    with pytest.raises(ValueError, match="times must be"):
        env.set_planned_path(name, np.zeros((3, 4)), [0.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="finite"):
        env.set_planned_path(name, np.full((2, 2), np.nan))
    env.set_planned_path(name, np.zeros((0, 4)))  # nothing to draw: no path
    assert env.plans == {}


def test_a_scene_has_no_paths_unless_given():
    empty = np.zeros(0, dtype=bool)
    assert Scene(None, (), (), np.zeros((0, 4)), empty, empty, ()).paths == ()
