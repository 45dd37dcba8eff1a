"""Planner agents fly a window of recorded arrivals among the replayed rest (`fly`): the rollout
behind `atc-irl fly` (irl/commands/fly.py prints its report and writes the animation).

The first `n_agents` arrivals of the window (every one with `n_agents=None`, `--agents all`)
are flown by `PlannerAgent`s, planned in arrival order with the replayed aircraft and the other
agents' plans as moving obstacles (hard separation minima plus the soft J_o,
planners/agents/agent.py); every other arrival is replayed from the recording. The report
(`separation.json`): per pair class (agent-agent, agent-replay, replay-replay) the pairs in loss
of separation (3 NM / 1,000 ft at the 30 s ticks), seconds in loss, the closest approach within
1,000 ft, and the pairs and ticks with a conflict predicted within the look-ahead (closest point
of approach, `atc_env.separation.SeparationTracker`); the same for the recordings of the same
flights over the same ticks; and, with `baseline`, the same rollout with routing-only planning
(no separation at all), whose path difference to the recordings is the yardstick.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

import numpy as np

from atc_env.data.airports import Airport
from atc_env.envs import arrivals
from atc_env.separation import (
    LOOKAHEAD,
    SEPARATION_XY,
    SEPARATION_Z,
    SeparationTracker,
    recorded_separation,
)
from planners.agents.agent import PlannerAgent, act_all

# (planned states (M, 4), recorded states (N, 4), recorded times (N,)) -> m; irl.metrics'
# average_min_path_difference is the one the fly command passes (planners does not import irl).
PathDifference = Callable[[np.ndarray, np.ndarray, np.ndarray], float]
# (label, aircraft to fly) -> a bar with update(n) and close() (tqdm's signature): the caller's
# progress display; planners print nothing.
Progress = Callable[[str, int], Any]


SOFT_CYLINDERS = ("learned", "minima")  # fly(soft_cylinders=...)
# fly(slow_speeds=...) by default: speed control, delay units of one primitive flown as two at
# half speed (planners/agents/delays.py; docs/design.md, "Keeping separation")
SPEED_CONTROL = (50.0,)


def pilot_cost(cost, soft_cylinders: str, separation_xy: float, separation_z: float):
    """The cost planner agents start from and their cylinder settings -> (cost, PlannerAgent
    fields). "minima": the model's J_o dropped, so each agent charges cylinders of the minima
    around the traffic it knows (`PlannerAgent.traffic_xy`, `traffic_z`)."""
    if soft_cylinders == "learned":
        return cost, {}
    cost = None if cost is None else dataclasses.replace(cost, separation=None)
    return cost, {"traffic_xy": separation_xy, "traffic_z": separation_z}


def fly(
    airport: Airport,
    path: str | None = None,
    cost=None,
    start: float | str | None = None,
    duration: float = 3600.0,
    n_agents: int | None = 4,
    time_limit: float | None = 2.0,
    seed: int = 0,
    *,
    max_expansions: int | None = None,
    max_cycles: int | None = None,
    on_frame: Callable[[np.ndarray], Any] | None = None,
    frame_every: int = 1,
    render_size: int = 500,
    separation_xy: float = SEPARATION_XY,
    separation_z: float = SEPARATION_Z,
    hard: bool = True,
    soft_cylinders: str = "learned",
    lookahead: float = LOOKAHEAD,
    baseline: bool = False,
    slow_speeds: tuple[float, ...] = SPEED_CONTROL,
    path_difference: PathDifference | None = None,
    progress: Progress | None = None,
    allow_other_airport: bool = False,
) -> dict:
    """Fly the window at `airport` and return the report dict (what separation.json holds).

    `allow_other_airport`: fly a cost learned at another airport (`ArrivalsConfig`'s check).

    `n_agents` None flies every arrival of the window by planner. `on_frame` receives every
    `frame_every`-th rendered frame (and the last) of the separated run, (H, W, 3) uint8, each
    agent's planned path drawn from the clock on (`PlannerAgent.act` sets it in the env).
    `max_cycles` defaults to the window plus one hour, so the last arrivals can land.
    `separation_xy`/`separation_z` are the minima counted and (with `hard`) kept as a hard
    constraint by the agents (e.g. 5 NM en route: 9260 m). `baseline` flies the window again
    with routing-only agents (the same cost without any separation part) for comparison.
    `soft_cylinders` "learned" keeps the model's J_o as the soft cost around traffic, "minima"
    replaces it by cylinders of the separation minima themselves
    (docs/design.md, "Keeping separation").
    `slow_speeds` (m/s) gives every agent, of both runs, primitives at those speeds as well
    (`atc_env.dynamics.DubinsAirplane`); with half the speed (the default) the separated agents
    slow down to fall in behind another (`planners.agents.delays`), () flies at constant speed.
    """
    if time_limit is not None and time_limit <= 0:
        raise ValueError(f"time_limit must be positive seconds, got {time_limit}")
    if time_limit is None and max_expansions is None:
        raise ValueError("give a time_limit or max_expansions: a plan needs a budget")
    if frame_every < 1:
        raise ValueError(f"frame_every must be >= 1, got {frame_every}")
    if not (separation_xy > 0 and separation_z > 0):
        raise ValueError(
            f"separation minima must be positive metres, got {separation_xy}, {separation_z}"
        )
    if soft_cylinders not in SOFT_CYLINDERS:
        raise ValueError(f"soft_cylinders must be one of {SOFT_CYLINDERS}, got {soft_cylinders!r}")
    cost, traffic = pilot_cost(cost, soft_cylinders, separation_xy, separation_z)
    probe = arrivals.parallel_env(
        airport=airport.icao,
        path=path,
        start=start,
        duration=duration,
        agents=0,
        fixed_agents=False,
    )
    n_window = len(probe.members)
    n = n_window if n_agents is None else int(n_agents)
    if not 0 <= n <= n_window:
        raise ValueError(
            f"n_agents must lie in 0..{n_window} (arrivals in the window), got {n_agents}"
        )
    dt = probe.config.dt
    settings = dict(
        airport=airport.icao,
        path=path,
        start=probe.start,
        duration=duration,
        agents=n,
        cost=cost,
        max_cycles=max_cycles or int(math.ceil(duration / dt)) + 120,
        render_size=render_size,
        separation_xy=separation_xy,
        separation_z=separation_z,
        slow_speeds=tuple(slow_speeds),
        fixed_agents=False,  # the window's first n arrivals, each appearing when its flight begins
        allow_other_airport=allow_other_airport,
    )
    pilot = dict(
        time_limit=time_limit,
        max_expansions=max_expansions,
        lookahead=lookahead,
        hard_xy=separation_xy if hard else None,
        hard_z=separation_z if hard else None,
        **traffic,
    )
    run = _rollout(
        settings,
        cost,
        pilot,
        seed,
        on_frame=on_frame,
        frame_every=frame_every,
        lookahead=lookahead,
        path_difference=path_difference,
        progress=progress,
        label="separated",
    )
    report = {
        "airport": probe.config.airport,
        "start": probe.start,
        "duration_s": duration,
        "seed": seed,
        "time_limit_s": time_limit,
        "max_expansions": max_expansions,
        "hard_minima": hard,
        "soft_cylinders": soft_cylinders,
        "lookahead_s": lookahead,
        "slow_speeds_m_s": list(slow_speeds),
        **run["report"],
        "recordings": recorded_separation(
            probe, run["clock"], separation_xy, separation_z, lookahead
        ),
    }
    if baseline:
        routing_only = _rollout(
            settings,
            cost,
            {**pilot, "avoid_traffic": False},
            seed,
            on_frame=None,
            frame_every=1,
            lookahead=lookahead,
            path_difference=path_difference,
            progress=progress,
            label="routing only",
        )["report"]
        report["routing_only"] = {
            k: routing_only[k]
            for k in (
                "seconds",
                "seconds_per_aircraft",
                "path_difference",
                "loss_counts",
                "separation",
                "losses",
                "agents",
            )
        }
        mine, theirs = (
            report["path_difference"].get("mean_km"),
            routing_only["path_difference"].get("mean_km"),
        )
        if mine is not None and theirs:
            report["path_difference_ratio_to_routing_only"] = round(mine / theirs, 3)
    return report


def _rollout(
    settings: dict,
    cost,
    pilot: dict,
    seed: int,
    *,
    on_frame: Callable[[np.ndarray], Any] | None,
    frame_every: int,
    lookahead: float,
    path_difference: PathDifference | None,
    progress: Progress | None,
    label: str,
) -> dict:
    """One rollout of the window with planner agents. -> report part, tick clock; frames go to
    `on_frame`."""
    frames = on_frame is not None
    env = arrivals.parallel_env(**settings, render_mode="rgb_array" if frames else None)
    env.reset(seed=seed)
    pilots = [PlannerAgent(name, cost, **pilot) for name in env.possible_agents]
    tracker = SeparationTracker(env.config.separation_xy, env.config.separation_z, lookahead)
    outcome: dict[str, dict] = {}
    flown = {name: [] for name in env.possible_agents}
    slow_steps = {name: 0 for name in env.possible_agents}  # steps flown below the model's speed
    ticks = []
    step = 0
    clock0 = time.perf_counter()
    bar = progress(label, len(pilots)) if progress is not None else None
    while env.agents or step == 0:
        if frames and step % frame_every == 0:
            on_frame(env.render())
        names, states, is_agent = env.airborne()
        tracker.add(env.time, names, states, is_agent)
        ticks.append(env.time)
        if not env.agents:
            break
        actions = act_all(env, pilots)
        before = {a: env.agent_state(a) for a in actions}
        _, _, term, trunc, infos = env.step(actions)
        for a, u in actions.items():
            if not flown[a]:
                flown[a].append(before[a][None])
            samples = env.model.sample(before[a][None], np.array([u]))[0]
            end = env.agent_state(a)
            # a primitive that reached the goal stops at its first sample inside (the env's state)
            k = int(np.argmin(np.linalg.norm(samples[:, :3] - end[:3], axis=1)))
            flown[a].append(samples[: k + 1])
            slow_steps[a] += int(
                u >= env.model.per_speed
            )  # primitives past the first speed's are slower
            if term[a] or trunc[a]:
                if bar is not None:
                    bar.update(1)
                outcome[a] = {
                    "callsign": infos[a]["callsign"],
                    "reached_goal": bool(term[a]),
                    "landed_at": env.time if term[a] else None,
                    "distance_to_goal_m": infos[a]["distance_to_goal"],
                }
        step += 1
    if bar is not None:
        bar.close()
    seconds = time.perf_counter() - clock0
    if frames:
        on_frame(env.render())
    env.close()

    agents_report = []
    diffs = []
    for p in pilots:
        name = p.agent
        flight = env.flight(name)
        info = outcome.get(
            name,
            {
                "callsign": flight.callsign,
                "reached_goal": False,
                "landed_at": None,
                "distance_to_goal_m": None,
            },
        )
        states = np.vstack(flown[name]) if flown[name] else np.zeros((0, 4))
        length = (
            float(np.sum(np.linalg.norm(np.diff(states[:, :3], axis=0), axis=1)))
            if len(states) > 1
            else 0.0
        )
        entry = {
            "agent": name,
            **info,
            "icao24": flight.icao24,
            "planned_path_km": round(length / 1000, 3),
            "recorded_path_km": round(
                float(np.sum(np.linalg.norm(np.diff(flight.states[:, :3], axis=0), axis=1))) / 1000,
                3,
            ),
            "plans": p.plans,
            "planner_timeouts": p.timeouts,
            "unconstrained_plans": p.unconstrained,
            "lookahead_replans": p.lookahead_replans,
            "slow_steps": slow_steps[name],
            "delayed_plans": p.delayed,
            "delay_units": p.delay_units,
        }
        if path_difference is not None and len(states) > 1:
            entry["path_difference_km"] = round(
                path_difference(states, flight.states, flight.t) / 1000, 3
            )
            diffs.append(entry["path_difference_km"])
        agents_report.append(entry)
    summary = tracker.summary()
    return {
        "report": {
            "steps": step,
            "seconds": round(seconds, 1),
            "seconds_per_aircraft": round(seconds / max(len(pilots), 1), 2),
            "agents": agents_report,
            "replayed": len(env.replay_names),
            "reached_goal": sum(a["reached_goal"] for a in agents_report),
            "path_difference": {
                "mean_km": round(float(np.mean(diffs)), 3),
                "std_km": round(float(np.std(diffs)), 3),
                "flights": len(diffs),
            }
            if diffs
            else {},
            **summary,
        },
        "clock": np.array(ticks),
    }
