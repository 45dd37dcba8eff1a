"""planners.agents.rollout: planner agents fly a window of real LFPG arrivals among the replayed
rest."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from atc_env.costs import SeparationCylinders
from atc_env.data.airports import get_airport
from atc_env.envs import arrivals
from atc_env.envs.render import PLAN
from atc_env.separation import SEPARATION_XY
from planners.agents.agent import PlannerAgent
from planners.agents.rollout import fly, pilot_cost
from planners.corridor import corridor_cost

LFPG = get_airport("LFPG")


def test_fly_renders_every_nth_frame_and_checks_its_window(busy_two):
    frames = []
    report = fly(
        LFPG,
        start=busy_two["start"],
        duration=600.0,
        n_agents=2,
        time_limit=None,
        max_expansions=20_000,
        on_frame=frames.append,
        frame_every=4,
        render_size=300,
    )
    assert len(report["agents"]) == 2 and all(a["reached_goal"] for a in report["agents"])
    assert len(frames) == report["steps"] // 4 + 2 - (report["steps"] % 4 == 0) and frames[
        0
    ].shape == (300, 300, 3)
    # The agents' planned paths are drawn while they fly: past the first frame (before any plan)
    # frames hold more of the path colour than the last (every agent done; the legend's only).
    plan_px = [int(np.all(f == np.array(PLAN, dtype=np.uint8), axis=2).sum()) for f in frames]
    assert plan_px[0] == plan_px[-1] and plan_px[1] > plan_px[-1] + 50
    with pytest.raises(ValueError, match="n_agents"):
        fly(LFPG, start=busy_two["start"], duration=600.0, n_agents=99)


@pytest.mark.parametrize("slow_speeds", [(), (50.0,)], ids=["one speed", "speed control"])
def test_agents_keep_the_minima_that_routing_only_agents_lose(lfpg_arrivals, slow_speeds):
    """The 15-minute LFPG window from 12:10 UTC on 2021-10-07 with two agents: flown by path
    length alone an agent loses separation with a replayed aircraft; with the hard minima nobody
    does, and the report counts the recordings' own pairs over the same ticks (with a slower
    speed too)."""
    report = fly(
        LFPG,
        start="2021-10-07T12:10:00",
        duration=900.0,
        n_agents=2,
        time_limit=None,
        max_expansions=30_000,
        baseline=True,
        slow_speeds=slow_speeds,
    )
    assert report["slow_speeds_m_s"] == list(slow_speeds)
    for a in report["agents"]:  # every slow step is half of a delay unit (k = 1 at 50 m/s)
        assert a["slow_steps"] <= 2 * a["delay_units"] and (
            slow_speeds or a["delayed_plans"] == a["slow_steps"] == 0
        )
    if slow_speeds:  # here the agent that meets the replayed aircraft waits for it instead
        assert any(a["delay_units"] >= 1 and a["slow_steps"] >= 2 for a in report["agents"])
    assert (
        report["routing_only"]["loss_counts"]["agent-replay"] >= 1
    )  # routing-only agents never slow down
    assert report["loss_counts"]["agent-agent"] == report["loss_counts"]["agent-replay"] == 0
    assert all(a["reached_goal"] for a in report["agents"])
    rec = report["recordings"]
    assert set(rec["separation"]) == {"agent-agent", "agent-replay", "replay-replay"}
    assert rec["loss_counts"]["agent-agent"] == rec["loss_counts"]["agent-replay"] == 0
    assert (
        report["separation"]["agent-replay"]["closest_approach_m"] is None
        or report["separation"]["agent-replay"]["closest_approach_m"] >= 3 * 1852.0
    )


def test_soft_cylinders_at_the_minima_replace_the_learned_ones(busy_two, lfpg_arrivals):
    """fly(soft_cylinders="minima"): the agents plan under the model's J_a with cylinders of the
    separation minima around the traffic they know, not the model's J_o."""
    learned_like = dataclasses.replace(
        corridor_cost(lfpg_arrivals[:6], seed=0),
        separation=SeparationCylinders(
            clock=np.zeros(1), positions=np.zeros((0, 1, 3)), v_xy=6750.0, v_z=2810.0
        ),
    )
    env = arrivals.parallel_env(**busy_two)
    env.reset(seed=0)
    name = env.agents[0]
    for choice, v_xy, v_z in (("learned", 6750.0, 2810.0), ("minima", 9260.0, 600.0)):
        cost, fields = pilot_cost(learned_like, choice, 9260.0, 600.0)
        cyl = PlannerAgent(name, cost=cost, **fields).planning_cost(env).separation
        assert (cyl.v_xy, cyl.v_z) == pytest.approx((v_xy, v_z))
        assert cyl.positions.shape[0] >= 1 and cyl.hard_xy == pytest.approx(SEPARATION_XY)
        assert cost.routing is learned_like.routing
    assert pilot_cost(None, "minima", 9260.0, 600.0)[0] is None
    with pytest.raises(ValueError, match="soft_cylinders"):
        fly(LFPG, start=busy_two["start"], duration=600.0, n_agents=1, soft_cylinders="none")
