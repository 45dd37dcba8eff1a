"""Frames of the arrivals env: PettingZoo's render test, array contract, motion between frames."""

from __future__ import annotations

import functools

import numpy as np
import pygame
from pettingzoo.test import render_test

from atc_env.costs import Cost
from atc_env.routing import RoutingGrid
from atc_env.envs import arrivals
from atc_env.envs.render import AGENT, GOAL, REPLAY, RING_LABEL, TEXT, Renderer, routing_shade


def test_pettingzoo_render_test():
    render_test(functools.partial(arrivals.env, max_cycles=30))
    render_test(arrivals.env)  # the defaults


def colour_pixels(frame: np.ndarray, colour) -> np.ndarray:
    """(H, W) bool of pixels of exactly this colour."""
    return np.all(frame == np.array(colour, dtype=np.uint8), axis=2)


def test_frames_are_fresh_arrays_and_aircraft_move():
    env = arrivals.parallel_env(
        start="2021-10-07T12:10:00",
        agents=4,
        max_cycles=40,
        render_mode="rgb_array",
        render_size=400,
        fixed_agents=False,
    )
    env.reset(seed=0)
    first = env.render()
    again = env.render()
    assert first.shape == (400, 400, 3) and first.dtype == np.uint8 and first.flags.c_contiguous
    assert first is not again and np.array_equal(first, again)
    for _ in range(4):
        env.step({a: 7 for a in env.agents})
    later = env.render()
    assert later.flags.c_contiguous and not np.shares_memory(later, first)
    # Agents (orange) and replayed traffic (blue) are both drawn, and they moved.
    for colour in (AGENT, REPLAY):
        assert colour_pixels(first, colour).sum() > 10 and colour_pixels(later, colour).sum() > 10
    moved = np.any(first != later, axis=2).mean()
    assert 0.001 < moved < 0.5
    env.close()


def test_aircraft_are_drawn_where_they_are():
    env = arrivals.parallel_env(
        agents=1, replay_others=False, max_cycles=10, render_mode="rgb_array", render_size=500
    )
    env.reset(seed=0)
    (name,) = env.agents
    for _ in range(3):
        frame = env.render()
        ys, xs = np.nonzero(colour_pixels(frame, AGENT))
        px = Renderer(**env.static_scene()).to_px(env.agent_state(name)[:2])
        # The heading triangle is a few px around the aircraft; labels are text of the same colour
        # to its right, so look at the nearest orange pixel.
        assert np.min(np.hypot(xs - px[0], ys - px[1])) < 3.0
        env.step({name: 7})
    env.close()


def test_routing_shade_marks_cheap_cells():
    # A corridor of free cells along the x axis at every altitude and heading; everything else
    # default.
    grid_res = (250.0, 250.0, 125.0, 0.125)
    ix = np.arange(-200, 200)
    cells = np.stack(np.meshgrid(ix, [0], [10], [0], indexing="ij"), -1).reshape(-1, 4)
    from atc_env.grid import pack_cells

    routing = RoutingGrid.from_weights(pack_cells(cells), np.zeros(len(cells)))
    assert routing.grid.resolution == grid_res
    shade = routing_shade(routing, 200, 40_000.0)
    row_of_y = lambda y: int((40_000.0 - y) / 80_000.0 * 200)  # noqa: E731
    on, off = shade[row_of_y(125.0)], shade[row_of_y(10_000.0)]
    assert np.all(on[5:-5] != off[5:-5])  # the corridor row is tinted, a row 10 km north is not
    renderer = Renderer(size=200, radius=40_000.0, routing=routing)
    frame = np.ascontiguousarray(pygame.surfarray.array3d(renderer.static).transpose(1, 0, 2))
    assert np.any(frame[row_of_y(125.0)] != frame[row_of_y(10_000.0)])
    # The env uses it as the background when a cost with routing is supplied.
    env = arrivals.parallel_env(
        agents=1,
        replay_others=False,
        cost=Cost(routing=routing),
        render_mode="rgb_array",
        render_size=200,
        render_radius=40_000.0,
    )
    env.reset(seed=0)
    img = env.render()
    row = row_of_y(125.0)
    assert (
        np.mean(np.all(img[row] == shade[row], axis=1)) > 0.8
    )  # rings and runways cover a few pixels
    env.close()


def test_goals_legend_scale_and_ring_labels_are_drawn():
    env = arrivals.parallel_env(agents=3, max_cycles=10, render_mode="rgb_array", render_size=500)
    env.reset(seed=0)
    frame = env.render()
    renderer = Renderer(**env.static_scene())
    # Each agent's goal is a diamond outline in GOAL colour around its pixel.
    ys, xs = np.nonzero(colour_pixels(frame, GOAL))
    for a in env.agents:
        gx, gy = renderer.to_px(env.goal(a)[:2])
        assert np.min(np.hypot(xs - gx, ys - gy)) < 8.0
    # Legend (top right) and range ring distances are text: TEXT and RING_LABEL pixels there.
    near = lambda img, colour: np.all(np.abs(img.astype(int) - colour) < 40, axis=2)  # noqa: E731  (anti-aliased text)
    assert near(frame[:120, -260:], TEXT).sum() > 50
    assert near(frame, RING_LABEL).sum() > 100
    # The scene is what the env says is airborne; the renderer reads nothing else from it.
    scene = env.scene()
    names, states, _ = env.airborne()
    assert scene.names == tuple(names) and np.array_equal(scene.states, states)
    assert scene.goal_owners == tuple(env.agents) and scene.goals.shape == (3, 4)
    env.close()


def test_cost_shading_has_a_scale():
    rng = np.random.default_rng(0)
    from atc_env.grid import pack_cells

    cells = np.column_stack([rng.integers(-100, 100, (500, 2)), np.full((500, 2), 5)])
    routing = RoutingGrid.from_weights(
        np.unique(pack_cells(cells)), np.zeros(len(np.unique(pack_cells(cells))))
    )
    plain = Renderer(size=400, radius=60_000.0)
    shaded = Renderer(size=400, radius=60_000.0, routing=routing)
    a = np.ascontiguousarray(pygame.surfarray.array3d(plain.static).transpose(1, 0, 2))
    b = np.ascontiguousarray(pygame.surfarray.array3d(shaded.static).transpose(1, 0, 2))
    # The scale bar sits bottom right: a horizontal gradient from the corridor tint to the
    # background.
    bar = b[-400 // 60 - 3 * shaded.font.get_height() + 2, -100 - 10 : -10]
    assert np.any(bar != a[-400 // 60 - 3 * shaded.font.get_height() + 2, -110:-10])
    assert len({tuple(p) for p in bar}) > 10  # a gradient, not one colour


def test_the_renderer_does_not_import_the_env():
    import subprocess
    import sys

    code = (
        "import sys, atc_env.envs.render; "
        "print('atc_env.envs.arrivals' in sys.modules, 'atc_env.envs.single' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["False", "False"]
