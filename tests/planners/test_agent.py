"""Planner agents in the arrivals env: plans replay exactly, and agents reach their goals."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.envs import arrivals
from planners import plan
from planners.agents.agent import PlannerAgent, act_all, greedy_action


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
        env.agent_state(name),
        env.goal(name),
        None,
        time_limit=None,
        max_expansions=20_000,
        t0=env.time,
        model=env.model,
        goal_tolerance=env.config.goal_tolerance,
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
    agents = [
        PlannerAgent(name, time_limit=None, max_expansions=20_000) for name in env.possible_agents
    ]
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


@pytest.mark.parametrize("cost_kind", ["length", "corridor"])
def test_every_plan_is_flyable_to_its_goal_in_the_env(lfpg_arrivals, cost_kind):
    """One airspace for planner and env: every embedded LFPG arrival, planned from where the env
    places it, flies the plan's primitives to its goal without the env truncating it (no exit,
    no dip below the floor), under path length and under a learned-like routing cost."""
    from planners.corridor import corridor_cost

    cost = corridor_cost(lfpg_arrivals, seed=0) if cost_kind == "corridor" else None
    for f in lfpg_arrivals:
        env = arrivals.parallel_env(
            agents=f.icao24,
            start=f.t0,
            duration=60.0,
            max_cycles=400,
            cost=cost,
            replay_others=False,
        )
        env.reset(seed=0)
        (name,) = env.agents
        result = plan(
            env.agent_state(name),
            env.goal(name),
            cost,
            time_limit=None,
            max_expansions=200_000,
            max_passes=1,
            t0=env.time,
            model=env.model,
            goal_tolerance=tuple(env.config.goal_tolerance),
            airspace=env.config.airspace,
        )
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
    cyl = SeparationCylinders(
        clock, back[None].copy(), u=0.0, hard_xy=SEPARATION_XY, hard_z=SEPARATION_Z
    )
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


def test_plans_are_obstacles_past_the_last_recording(busy_two):
    """Agents can fly on after the window's recordings end (longer paths than recorded): the
    obstacle clock runs to the episode's last cycle, so their plans still count there."""
    from planners.agents.agent import obstacle_clock

    env = arrivals.parallel_env(**busy_two)
    env.reset(seed=0)
    clock = obstacle_clock(env)
    assert clock[-1] >= env.start + env.config.max_cycles * env.config.dt > env.clock[-1]
    np.testing.assert_array_equal(clock[: env.clock.size], env.clock)
    first, second = (
        PlannerAgent(name, time_limit=None, max_expansions=20_000) for name in env.possible_agents
    )
    first.replan(env, [])
    cost = second.planning_cost(env, [first])
    assert cost.separation.positions.shape == (env.replay_states.shape[0] + 1, clock.size, 3)
    end = first.plan.times[-1]
    assert np.isfinite(first.positions_on(clock)[clock <= end]).all() or end > clock[-1]
    assert cost.separation.hard_xy == second.hard_xy and np.all(
        np.isneginf(cost.separation.hard_from) | (cost.separation.hard_from > env.time)
    )


@pytest.mark.parametrize("lookahead", [300.0, 0.0])
def test_the_look_ahead_replans_around_a_plan_it_did_not_know(lfpg_arrivals, lookahead):
    """EZY32GF and AFR96EU, recorded in trail to 26L: the later one flies by path length alone,
    ignoring the earlier one, whose plan did not know it. With the look-ahead the earlier one
    replans around it and nobody loses separation; without it (lookahead 0) they do."""
    from atc_env.separation import SeparationTracker

    pair = (16, 17)
    assert [lfpg_arrivals[i].callsign for i in pair] == ["EZY32GF", "AFR96EU"]
    env = arrivals.parallel_env(
        start=min(lfpg_arrivals[i].t0 for i in pair),
        duration=600.0,
        agents=pair,
        fixed_agents=False,
        replay_others=False,
        max_cycles=150,
    )
    env.reset(seed=0)
    first = PlannerAgent(
        env.possible_agents[0], time_limit=None, max_expansions=30_000, lookahead=lookahead
    )
    blind = PlannerAgent(
        env.possible_agents[1], time_limit=None, max_expansions=30_000, avoid_traffic=False
    )
    tracker = SeparationTracker(env.config.separation_xy, env.config.separation_z)
    while env.agents:
        tracker.add(env.time, *env.airborne())
        env.step(act_all(env, [first, blind]))
    losses = tracker.summary()["loss_counts"]["agent-agent"]
    if lookahead:
        assert first.lookahead_replans >= 1 and losses == 0
    else:
        assert first.lookahead_replans == 0 and losses == 1


def test_planner_agent_shows_its_plan_from_now_on_and_clears_it():
    env = arrivals.parallel_env(
        agents=1, replay_others=False, max_cycles=200, render_mode="rgb_array", render_size=400
    )
    env.reset(seed=0)
    (name,) = env.agents
    pilot = PlannerAgent(name, time_limit=None, max_expansions=20_000)
    action = pilot.act(env)
    assert pilot.plan is not None
    # The env keeps the plan's sample points and their times ...
    states, times = pilot.plan.dense()
    xy, kept = env.plans[name]
    np.testing.assert_allclose(xy, states[:, :2])
    np.testing.assert_allclose(kept, times)
    env.step({name: action})
    # ... and a frame draws it from the aircraft's position now, the first primitive flown.
    (drawn,) = env.scene().paths
    np.testing.assert_allclose(drawn[0], env.agent_state(name)[:2], atol=1e-6)
    np.testing.assert_allclose(drawn[1:], states[times > env.time + 1e-9, :2], atol=1e-6)
    frame = env.render()
    size, radius = env.config.render_size, env.config.render_radius
    mid = drawn[len(drawn) // 2]  # halfway along, far from the aircraft and its goal
    col = int(round(size / 2 + mid[0] * size / (2 * radius)))
    row = int(round(size / 2 - mid[1] * size / (2 * radius)))
    from atc_env.envs.render import PLAN

    assert np.all(frame[row - 1 : row + 2, col - 1 : col + 2] == PLAN, axis=2).any()
    # An agent that cannot plan (one expansion) flies greedily and shows no plan.
    blind = PlannerAgent(name, time_limit=None, max_expansions=1)
    blind.act(env)
    assert blind.plan is None and name not in env.plans
    # Flown to the end, the agent's path goes with it.
    while env.agents:
        env.step({name: pilot.act(env)})
    assert env.plans == {} and env.scene().paths == ()
