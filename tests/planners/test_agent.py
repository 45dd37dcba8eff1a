"""Planner agents in the arrivals env: plans replay exactly, and agents reach their goals."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.envs import arrivals
from planners import plan
from planners.agents.agent import PlannerAgent, act_all, greedy_action



@pytest.fixture(scope="module")
def busy_two(lfpg_arrivals):
    """Two arrivals airborne together (the second appears later), others replayed."""
    f0 = lfpg_arrivals[1]
    overlap = [i for i, f in enumerate(lfpg_arrivals) if f0.t0 < f.t0 < f0.t1 - 300]
    return {"start": f0.t0, "agents": (1, overlap[0]), "duration": 1800.0, "max_cycles": 200, "fixed_agents": False}


def test_primitive_sequences_end_where_the_model_says():
    env = arrivals.parallel_env(agents=1, max_cycles=40)
    env.reset(seed=0)
    (name,) = env.agents
    actions = np.random.default_rng(3).integers(0, 15, size=30)
    expected = env.model.rollout(env.agent_state(name), actions)
    for k, a in enumerate(actions, start=1):
        env.step({name: int(a)})
        np.testing.assert_allclose(env.agent_state(name), expected[k], atol=1e-6)
        if name not in env.agents:
            break


def test_a_plans_primitives_end_where_the_planner_said():
    env = arrivals.parallel_env(agents=1, max_cycles=200)
    env.reset(seed=0)
    (name,) = env.agents
    result = plan(
        env.agent_state(name), env.goal(name), None, time_limit=None, max_expansions=20_000,
        t0=env.time, model=env.model, goal_tolerance=env.config.goal_tolerance,
    )
    assert not result.timed_out and len(result.actions) > 10
    for k, a in enumerate(result.actions, start=1):
        assert name in env.agents
        _, _, term, trunc, infos = env.step({name: int(a)})
        np.testing.assert_allclose(env.agent_state(name), result.states[k], atol=1e-6)
        assert env.time >= result.times[k] - 1e-6
        # The plan reaches the goal only with its last primitive.
        assert term[name] == (k == len(result.actions)) and not trunc[name]
    assert infos[name]["goal_reached"] and env.agents == []


def test_planner_agents_fly_to_their_goals_in_arrival_order(busy_two):
    env = arrivals.parallel_env(**busy_two)
    env.reset(seed=0)
    agents = [PlannerAgent(name, time_limit=None, max_expansions=20_000) for name in env.possible_agents]
    first, second = sorted(agents, key=lambda p: env.appear_time(p.agent))
    reached = {}
    steps = 0
    while env.agents:
        actions = act_all(env, agents)
        if steps == 0:
            # The later arrival planned with the earlier one's plan as an extra moving obstacle.
            n_replay = env.replay_states.shape[0]
            assert second.planning_cost(env, [first]).separation.positions.shape[0] == n_replay + 1
            assert first.planning_cost(env, []).separation.positions.shape[0] == n_replay
            on = first.positions_on(env.clock)
            dense, times = first.plan.dense()
            k = np.searchsorted(env.clock, times[3])
            assert np.isfinite(on[k]).all()
        _, _, term, trunc, infos = env.step(actions)
        for a in term:
            if term[a] or trunc[a]:
                reached[a] = bool(term[a])
        steps += 1
    assert reached == {p.agent: True for p in agents}
    assert all(p.plans >= 1 and p.timeouts == 0 for p in agents)


def test_greedy_action_heads_for_the_goal():
    env = arrivals.parallel_env(agents=1, max_cycles=400)
    env.reset(seed=0)
    (name,) = env.agents
    start = np.linalg.norm(env.goal(name)[:2] - env.agent_state(name)[:2])
    for _ in range(20):
        env.step({name: greedy_action(env, name)})
    assert np.linalg.norm(env.goal(name)[:2] - env.agent_state(name)[:2]) < start - 20 * 2500.0


def test_fly_writes_an_animation_and_a_separation_report(tmp_path, busy_two):
    import json

    from PIL import Image

    from planners.fly import SeparationTracker, fly

    report = fly(
        start=busy_two["start"], duration=600.0, n_agents=2, time_limit=None, max_expansions=20_000,
        out=tmp_path, frame_every=4, render_size=300,
    )
    saved = json.loads((tmp_path / "separation.json").read_text())
    assert saved["loss_counts"] == report["loss_counts"] and len(saved["agents"]) == 2
    assert all(a["reached_goal"] for a in report["agents"])
    with Image.open(tmp_path / "fly.gif") as gif:
        assert gif.n_frames == report["steps"] // 4 + 2 - (report["steps"] % 4 == 0) and gif.size == (300, 300)
    # The tracker against a brute-force count on a synthetic pair that closes in and separates again.
    tracker = SeparationTracker(5556.0, 304.8)
    for k, gap in enumerate([9000.0, 5000.0, 3000.0, 7000.0]):
        states = np.array([[0.0, 0.0, 3000.0, 0.0], [gap, 0.0, 3100.0, np.pi]])
        tracker.add(float(k), ["a", "b"], states, np.array([True, False]))
    (loss,) = tracker.summary()["losses"]
    assert loss["ticks"] == 2 and loss["first_time"] == 1.0 and loss["min_xy_m"] == 3000.0 and loss["kind"] == "agent-replay"
    with pytest.raises(ValueError, match="n_agents"):
        fly(start=busy_two["start"], duration=600.0, n_agents=99, out=None)


@pytest.mark.parametrize("cost_kind", ["length", "corridor"])
def test_every_plan_is_flyable_to_its_goal_in_the_env(lfpg_arrivals, cost_kind):
    """One airspace for planner and env: every embedded LFPG arrival, planned from where the env
    places it, flies the plan's primitives to its goal without the env truncating it (no exit,
    no dip below the floor), under path length and under a learned-like routing cost."""
    from planners.report import corridor_cost

    cost = corridor_cost(lfpg_arrivals, seed=0) if cost_kind == "corridor" else None
    for f in lfpg_arrivals:
        env = arrivals.parallel_env(agents=f.icao24, start=f.t0, duration=60.0, max_cycles=400, cost=cost,
                                    replay_others=False)
        env.reset(seed=0)
        (name,) = env.agents
        result = plan(env.agent_state(name), env.goal(name), cost, time_limit=None, max_expansions=200_000, max_passes=1,
                      t0=env.time, model=env.model, goal_tolerance=tuple(env.config.goal_tolerance),
                      airspace=env.config.airspace)
        assert not result.timed_out, f.callsign
        assert env.config.airspace.contains(result.dense()[0]).all(), f.callsign
        for a in result.actions:
            _, _, term, trunc, infos = env.step({name: int(a)})
            assert not trunc[name], (f.callsign, infos[name].get("outcome"))
        assert term[name] and infos[name]["goal_reached"], f.callsign


def test_a_plan_never_enters_a_hard_minimum(lfpg_arrivals):
    """An aircraft flying the free plan's own path backwards (head-on, same heights) loses
    separation with the free plan; with its minimum hard, the plan found never comes within it."""
    from atc_env.costs import Cost, SeparationCylinders
    from atc_env.separation import SEPARATION_XY, SEPARATION_Z, separation_lost

    f = lfpg_arrivals[3]
    t0 = float(f.t0)
    budget = dict(max_expansions=40_000, time_limit=None, t0=t0)
    free = plan(f.states[0], f.states[-1], None, **budget)
    s, t = free.dense()
    clock = np.arange(t0, t[-1] + 600.0, 10.0)
    back = np.stack([np.interp(t[-1] - (clock - t0), t, s[:, j]) for j in range(3)], axis=-1)
    back[clock > t[-1]] = np.nan
    cyl = SeparationCylinders(clock, back[None].copy(), u=0.0, hard_xy=SEPARATION_XY, hard_z=SEPARATION_Z)
    cost = Cost(separation=cyl)

    def losses(states, times):
        other = np.stack([np.interp(times, clock, back[:, j]) for j in range(3)], axis=-1)
        return int(separation_lost(states[:, :3], other).sum())

    assert losses(s, t) > 0
    hard = plan(f.states[0], f.states[-1], cost, **budget)
    assert not hard.timed_out
    s2, t2 = hard.dense()
    assert losses(s2, t2) == 0
    assert np.isfinite(hard.cost) and hard.cost == pytest.approx(cost.path_cost(s2, t2))


@pytest.mark.parametrize("slow_speeds", [(), (50.0,)], ids=["one speed", "speed control"])
def test_agents_keep_the_minima_that_routing_only_agents_lose(lfpg_arrivals, slow_speeds):
    """The README's 15-minute window from 12:10 UTC with two agents: flown by path length alone
    an agent loses separation with a replayed aircraft; with the hard minima nobody does, and
    the report counts the recordings' own pairs over the same ticks (with a slower speed too)."""
    from planners.fly import fly

    report = fly(start="2021-10-07T12:10:00", duration=900.0, n_agents=2, time_limit=None, max_expansions=30_000,
                 out=None, baseline=True, slow_speeds=slow_speeds)
    assert report["slow_speeds_m_s"] == list(slow_speeds)
    for a in report["agents"]:  # every slow step is half of a delay unit (k = 1 at 50 m/s)
        assert a["slow_steps"] <= 2 * a["delay_units"] and (slow_speeds or a["delayed_plans"] == a["slow_steps"] == 0)
    if slow_speeds:  # here the agent that meets the replayed aircraft waits for it instead
        assert any(a["delay_units"] >= 1 and a["slow_steps"] >= 2 for a in report["agents"])
    assert report["routing_only"]["loss_counts"]["agent-replay"] >= 1  # routing-only agents never slow down
    assert report["loss_counts"]["agent-agent"] == report["loss_counts"]["agent-replay"] == 0
    assert all(a["reached_goal"] for a in report["agents"])
    rec = report["recordings"]
    assert set(rec["separation"]) == {"agent-agent", "agent-replay", "replay-replay"}
    assert rec["loss_counts"]["agent-agent"] == rec["loss_counts"]["agent-replay"] == 0
    assert report["separation"]["agent-replay"]["closest_approach_m"] is None or \
        report["separation"]["agent-replay"]["closest_approach_m"] >= 3 * 1852.0


def test_plans_are_obstacles_past_the_last_recording(busy_two):
    """Agents can fly on after the window's recordings end (longer paths than recorded): the
    obstacle clock runs to the episode's last cycle, so their plans still count there."""
    from planners.agents.agent import obstacle_clock

    env = arrivals.parallel_env(**busy_two)
    env.reset(seed=0)
    clock = obstacle_clock(env)
    assert clock[-1] >= env.start + env.config.max_cycles * env.config.dt > env.clock[-1]
    np.testing.assert_array_equal(clock[: env.clock.size], env.clock)
    first, second = (PlannerAgent(name, time_limit=None, max_expansions=20_000) for name in env.possible_agents)
    first.replan(env, [])
    cost = second.planning_cost(env, [first])
    assert cost.separation.positions.shape == (env.replay_states.shape[0] + 1, clock.size, 3)
    end = first.plan.times[-1]
    assert np.isfinite(first.positions_on(clock)[clock <= end]).all() or end > clock[-1]
    assert cost.separation.hard_xy == second.hard_xy and np.all(np.isneginf(cost.separation.hard_from)
                                                                   | (cost.separation.hard_from > env.time))


@pytest.mark.parametrize("lookahead", [300.0, 0.0])
def test_the_look_ahead_replans_around_a_plan_it_did_not_know(lfpg_arrivals, lookahead):
    """EZY32GF and AFR96EU, recorded in trail to 26L: the later one flies by path length alone,
    ignoring the earlier one, whose plan did not know it. With the look-ahead the earlier one
    replans around it and nobody loses separation; without it (lookahead 0) they do."""
    from planners.fly import SeparationTracker

    pair = (16, 17)
    assert [lfpg_arrivals[i].callsign for i in pair] == ["EZY32GF", "AFR96EU"]
    env = arrivals.parallel_env(start=min(lfpg_arrivals[i].t0 for i in pair), duration=600.0, agents=pair,
                                fixed_agents=False, replay_others=False, max_cycles=150)
    env.reset(seed=0)
    first = PlannerAgent(env.possible_agents[0], time_limit=None, max_expansions=30_000, lookahead=lookahead)
    blind = PlannerAgent(env.possible_agents[1], time_limit=None, max_expansions=30_000, avoid_traffic=False)
    tracker = SeparationTracker(env.config.separation_xy, env.config.separation_z)
    while env.agents:
        tracker.add(env.time, *env.airborne())
        env.step(act_all(env, [first, blind]))
    losses = tracker.summary()["loss_counts"]["agent-agent"]
    if lookahead:
        assert first.lookahead_replans >= 1 and losses == 0
    else:
        assert first.lookahead_replans == 0 and losses == 1


def test_soft_cylinders_at_the_minima_replace_the_learned_ones(busy_two, lfpg_arrivals):
    """fly(soft_cylinders="minima"): the agents plan under the model's J_a with cylinders of the
    separation minima around the traffic they know, not the model's J_o."""
    import dataclasses

    from atc_env.costs import SeparationCylinders
    from atc_env.separation import SEPARATION_XY
    from planners.fly import fly, pilot_cost
    from planners.report import corridor_cost

    learned_like = dataclasses.replace(corridor_cost(lfpg_arrivals[:6], seed=0), separation=SeparationCylinders(
        clock=np.zeros(1), positions=np.zeros((0, 1, 3)), v_xy=6750.0, v_z=2810.0))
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
        fly(start=busy_two["start"], duration=600.0, n_agents=1, out=None, soft_cylinders="none")


def test_fly_command_flies_with_speed_control_unless_told_otherwise():
    from argparse import Namespace

    from irl.cli import _slow_speeds

    assert _slow_speeds(Namespace(constant_speed=False, slow_speeds=None)) == (50.0,)
    assert _slow_speeds(Namespace(constant_speed=True, slow_speeds=None)) == ()
    assert _slow_speeds(Namespace(constant_speed=False, slow_speeds=[75.0])) == (75.0,)
    with pytest.raises(SystemExit, match="exclude each other"):
        _slow_speeds(Namespace(constant_speed=True, slow_speeds=[50.0]))
