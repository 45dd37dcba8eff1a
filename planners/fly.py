"""`atc-irl fly`: planner agents fly a window of recorded arrivals among the replayed rest.

The first `n_agents` arrivals of the window (every one with `n_agents=None`, `--agents all`)
are flown by `PlannerAgent`s, planned in arrival order with the replayed aircraft and the other
agents' plans as moving obstacles (hard separation minima plus the soft J_o,
planners/agents/agent.py); every other arrival is replayed from the recording. Writes an animated GIF of the frames and a
separation report (`separation.json`): per pair class (agent-agent, agent-replay, replay-replay)
the pairs in loss of separation (3 NM / 1,000 ft at the 30 s ticks), seconds in loss, the closest
approach within 1,000 ft, and the pairs and ticks with a conflict predicted within the look-ahead
(closest point of approach, atc_env/separation.py); the same for the recordings of the same
flights over the same ticks; and, with `baseline`, the same rollout with routing-only planning
(no separation at all), whose path difference to the recordings is the yardstick.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm import tqdm

from atc_env.atomic import atomic_write, atomic_write_text
from atc_env.envs import arrivals
from atc_env.separation import LOOKAHEAD, SEPARATION_XY, SEPARATION_Z, closest_approach, cpa, separation_lost
from planners.agents.agent import PlannerAgent, act_all

KINDS = ("agent-agent", "agent-replay", "replay-replay")
# (planned states (M, 4), recorded states (N, 4), recorded times (N,)) -> m; irl.metrics'
# average_min_path_difference is the one the CLI passes (planners does not import irl).
PathDifference = Callable[[np.ndarray, np.ndarray, np.ndarray], float]


SOFT_CYLINDERS = ("learned", "minima")  # fly(soft_cylinders=...)
# fly(slow_speeds=...) by default: speed control, delay units of one primitive flown as two at
# half speed (planners/agents/delays.py; README, "Separation")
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
    airport: str = "LFPG",
    path: str | None = None,
    cost=None,
    start: float | str | None = None,
    duration: float = 3600.0,
    n_agents: int | None = 4,
    time_limit: float | None = 2.0,
    seed: int = 0,
    out: str | Path | None = "runs/fly",
    *,
    max_expansions: int | None = None,
    max_cycles: int | None = None,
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
    progress: bool = False,
) -> dict:
    """Fly the window and return the report dict (also written to out/separation.json).

    `n_agents` None flies every arrival of the window by planner; `out` None writes nothing.
    `max_cycles` defaults to the window plus one hour, so the last arrivals can land.
    `separation_xy`/`separation_z` are the minima counted and (with `hard`) kept as a hard
    constraint by the agents (e.g. 5 NM en route: 9260 m). `baseline` flies the window again
    with routing-only agents (the same cost without any separation part) for comparison.
    `soft_cylinders` "learned" keeps the model's J_o as the soft cost around traffic, "minima"
    replaces it by cylinders of the separation minima themselves (README, "Separation").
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
        raise ValueError(f"separation minima must be positive metres, got {separation_xy}, {separation_z}")
    if soft_cylinders not in SOFT_CYLINDERS:
        raise ValueError(f"soft_cylinders must be one of {SOFT_CYLINDERS}, got {soft_cylinders!r}")
    cost, traffic = pilot_cost(cost, soft_cylinders, separation_xy, separation_z)
    probe = arrivals.parallel_env(airport=airport, path=path, start=start, duration=duration, agents=0, fixed_agents=False)
    n_window = len(probe.members)
    n = n_window if n_agents is None else int(n_agents)
    if not 0 <= n <= n_window:
        raise ValueError(f"n_agents must lie in 0..{n_window} (arrivals in the window), got {n_agents}")
    dt = probe.config.dt
    settings = dict(
        airport=airport, path=path, start=probe.start, duration=duration, agents=n, cost=cost,
        max_cycles=max_cycles or int(math.ceil(duration / dt)) + 120, render_size=render_size,
        separation_xy=separation_xy, separation_z=separation_z, slow_speeds=tuple(slow_speeds),
        fixed_agents=False,  # the window's first n arrivals, each appearing when its flight begins
    )
    pilot = dict(time_limit=time_limit, max_expansions=max_expansions, lookahead=lookahead,
                 hard_xy=separation_xy if hard else None, hard_z=separation_z if hard else None, **traffic)
    run = _rollout(settings, cost, pilot, seed, frames=out is not None, frame_every=frame_every,
                   lookahead=lookahead, path_difference=path_difference, progress=progress, label="separated")
    report = {
        "airport": probe.config.airport, "start": probe.start, "duration_s": duration, "seed": seed,
        "time_limit_s": time_limit, "max_expansions": max_expansions, "hard_minima": hard, "soft_cylinders": soft_cylinders,
        "lookahead_s": lookahead, "slow_speeds_m_s": list(slow_speeds), **run["report"],
        "recordings": recorded_separation(probe, run["clock"], separation_xy, separation_z, lookahead),
    }
    if baseline:
        routing_only = _rollout(settings, cost, {**pilot, "avoid_traffic": False}, seed, frames=False, frame_every=1,
                                lookahead=lookahead, path_difference=path_difference, progress=progress,
                                label="routing only")["report"]
        report["routing_only"] = {k: routing_only[k] for k in ("seconds", "seconds_per_aircraft", "path_difference",
                                                              "loss_counts", "separation", "losses", "agents")}
        mine, theirs = report["path_difference"].get("mean_km"), routing_only["path_difference"].get("mean_km")
        if mine is not None and theirs:
            report["path_difference_ratio_to_routing_only"] = round(mine / theirs, 3)
    print_report(report)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "separation.json", json.dumps(report, indent=2))
        save_gif(run["frames"], out / "fly.gif", fps=probe.metadata["render_fps"])
        report["files"] = [str(out / "separation.json"), str(out / "fly.gif")]
    return report


def _rollout(settings: dict, cost, pilot: dict, seed: int, *, frames: bool, frame_every: int, lookahead: float,
             path_difference: PathDifference | None, progress: bool, label: str) -> dict:
    """One rollout of the window with planner agents. -> report part, frames, tick clock."""
    env = arrivals.parallel_env(**settings, render_mode="rgb_array" if frames else None)
    env.reset(seed=seed)
    pilots = [PlannerAgent(name, cost, **pilot) for name in env.possible_agents]
    shots = []
    tracker = SeparationTracker(env.config.separation_xy, env.config.separation_z, lookahead)
    outcome: dict[str, dict] = {}
    flown = {name: [] for name in env.possible_agents}
    slow_steps = {name: 0 for name in env.possible_agents}  # steps flown below the model's speed
    ticks = []
    step = 0
    clock0 = time.perf_counter()
    bar = tqdm(total=len(pilots), desc=f"fly {label}", unit="aircraft", disable=not progress)
    while env.agents or step == 0:
        if frames and step % frame_every == 0:
            shots.append(env.render())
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
            slow_steps[a] += int(u >= env.model.per_speed)  # primitives past the first speed's are slower
            if term[a] or trunc[a]:
                bar.update(1)
                outcome[a] = {
                    "callsign": infos[a]["callsign"], "reached_goal": bool(term[a]),
                    "landed_at": env.time if term[a] else None,
                    "distance_to_goal_m": infos[a]["distance_to_goal"],
                }
        step += 1
    bar.close()
    seconds = time.perf_counter() - clock0
    if frames:
        shots.append(env.render())
    env.close()

    agents_report = []
    diffs = []
    for p in pilots:
        name = p.agent
        flight = env.flight(name)
        info = outcome.get(name, {"callsign": flight.callsign, "reached_goal": False, "landed_at": None, "distance_to_goal_m": None})
        states = np.vstack(flown[name]) if flown[name] else np.zeros((0, 4))
        length = float(np.sum(np.linalg.norm(np.diff(states[:, :3], axis=0), axis=1))) if len(states) > 1 else 0.0
        entry = {
            "agent": name, **info, "icao24": flight.icao24, "planned_path_km": round(length / 1000, 3),
            "recorded_path_km": round(float(np.sum(np.linalg.norm(np.diff(flight.states[:, :3], axis=0), axis=1))) / 1000, 3),
            "plans": p.plans, "planner_timeouts": p.timeouts, "unconstrained_plans": p.unconstrained,
            "lookahead_replans": p.lookahead_replans, "slow_steps": slow_steps[name],
            "delayed_plans": p.delayed, "delay_units": p.delay_units,
        }
        if path_difference is not None and len(states) > 1:
            entry["path_difference_km"] = round(path_difference(states, flight.states, flight.t) / 1000, 3)
            diffs.append(entry["path_difference_km"])
        agents_report.append(entry)
    summary = tracker.summary()
    return {
        "report": {
            "steps": step, "seconds": round(seconds, 1),
            "seconds_per_aircraft": round(seconds / max(len(pilots), 1), 2),
            "agents": agents_report, "replayed": len(env.replay_names),
            "reached_goal": sum(a["reached_goal"] for a in agents_report),
            "path_difference": {"mean_km": round(float(np.mean(diffs)), 3), "std_km": round(float(np.std(diffs)), 3),
                                "flights": len(diffs)} if diffs else {},
            **summary,
        },
        "frames": shots, "clock": np.array(ticks),
    }


def recorded_separation(env, ticks: np.ndarray, min_xy: float, min_z: float, lookahead: float) -> dict:
    """The tracker's summary for the recordings of the window's flights over the same ticks."""
    tracker = SeparationTracker(min_xy, min_z, lookahead)
    flights = [env.flights[i] for i in env.members]
    names = [f"aircraft_{i}" for i in env.members]
    for t in ticks:
        on = [m for m, f in enumerate(flights) if f.t0 <= t <= f.t1]
        if not on:
            continue
        states = np.vstack([flights[m].state_at(np.array([t])) for m in on])
        tracker.add(float(t), [names[m] for m in on], states, np.zeros(len(on), dtype=bool))
    out = tracker.summary()
    for rec in out["losses"]:
        rec["callsigns"] = [env.flight(n).callsign for n in rec["pair"]]
    return out


class SeparationTracker:
    """Pairs of aircraft within the separation minima, and predicted conflicts, over ticks.

    A pair is in loss at a tick when `separation_lost` says so; a conflict is predicted at a tick
    when `atc_env.separation.cpa` on the current positions and velocities (the displacement since
    the previous tick, BlueSky's state-based rule) finds one within `lookahead`.
    """

    def __init__(self, min_xy: float, min_z: float, lookahead: float = LOOKAHEAD) -> None:
        self.min_xy, self.min_z, self.lookahead = min_xy, min_z, lookahead
        self.pairs: dict[tuple[str, str], dict] = {}
        self.predicted: dict[tuple[str, str], dict] = {}
        self.closest = dict.fromkeys(KINDS, math.inf)  # m, horizontal, among pairs within min_z
        self._times: list[float] = []
        self._last: dict[str, tuple[float, np.ndarray]] = {}

    def add(self, time: float, names: list[str], states: np.ndarray, is_agent: np.ndarray) -> None:
        """One tick: states (M, 4) of everything airborne."""
        last, self._last = self._last, {n: (time, s[:3].copy()) for n, s in zip(names, states)}
        self._times.append(time)
        if len(names) < 2:
            return
        pos = states[:, :3]
        dxy = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
        dz = np.abs(pos[:, None, 2] - pos[None, :, 2])
        lost = separation_lost(pos[:, None, :], pos[None, :, :], self.min_xy, self.min_z)
        kind_of = np.add.outer(is_agent.astype(int), is_agent.astype(int))  # 0 replay-replay .. 2 agent-agent
        iu, ju = np.triu_indices(len(names), k=1)
        for kind in range(3):
            name = KINDS[2 - kind]
            closest, _ = closest_approach(pos[iu], pos[ju], self.min_z, among=kind_of[iu, ju] == kind)
            self.closest[name] = min(self.closest[name], closest)
        vel = np.full(pos.shape, np.nan)
        for m, n in enumerate(names):
            if n in last and time > last[n][0]:
                vel[m] = (pos[m] - last[n][1]) / (time - last[n][0])
        pred = cpa(pos[:, None, :], vel[:, None, :], pos[None, :, :], vel[None, :, :], self.lookahead, self.min_xy, self.min_z)
        for a, b in zip(*np.nonzero(np.triu(pred.conflict, k=1))):
            key = tuple(sorted((names[a], names[b])))
            rec = self.predicted.setdefault(key, {"kind": KINDS[2 - kind_of[a, b]], "ticks": 0, "first_time": time,
                                                  "lead_s": float(pred.t_in[a, b])})
            rec["ticks"] += 1
        for a, b in zip(*np.nonzero(np.triu(lost, k=1))):
            key = tuple(sorted((names[a], names[b])))
            kind = KINDS[2 - kind_of[a, b]]
            rec = self.pairs.setdefault(
                key, {"pair": list(key), "kind": kind, "first_time": time, "ticks": 0, "min_xy_m": math.inf, "min_z_m": math.inf}
            )
            rec["ticks"] += 1
            rec["min_xy_m"] = round(min(rec["min_xy_m"], float(dxy[a, b])), 1)
            rec["min_z_m"] = round(min(rec["min_z_m"], float(dz[a, b])), 1)

    def summary(self) -> dict:
        losses = sorted(self.pairs.values(), key=lambda r: r["first_time"])
        ticks = np.diff(self._times)
        dt = float(np.median(ticks)) if ticks.size else 0.0
        for rec in losses:
            rec["seconds"] = rec["ticks"] * dt
            rec["predicted"] = tuple(rec["pair"]) in self.predicted
        counts = {kind: sum(r["kind"] == kind for r in losses) for kind in KINDS}
        table = {}
        for kind in KINDS:
            mine = [r for r in losses if r["kind"] == kind]
            pred = [r for r in self.predicted.values() if r["kind"] == kind]
            closest = self.closest[kind]
            table[kind] = {
                "pairs_in_loss": len(mine), "seconds_in_loss": sum(r["seconds"] for r in mine),
                "closest_approach_m": round(closest, 1) if math.isfinite(closest) else None,
                "pairs_with_predicted_conflict": len(pred), "predicted_conflict_ticks": sum(r["ticks"] for r in pred),
            }
        return {"separation_minima": {"xy_m": self.min_xy, "z_m": self.min_z}, "tick_s": dt,
                "loss_counts": counts, "separation": table, "losses": losses}


def print_report(report: dict) -> None:
    print(f"{report['airport']}: {len(report['agents'])} planner agents, {report['replayed']} replayed, "
          f"{report['steps']} steps, {report['seconds']:.0f} s ({report['seconds_per_aircraft']:.1f} s per aircraft)")
    print(f"{'agent':<14}{'callsign':<10}{'goal':<6}{'path km':>9}{'recorded':>10}{'diff km':>9}{'plans':>7}{'timeouts':>10}"
          f"{'delay s':>9}")
    for a in report["agents"]:
        diff = a.get("path_difference_km")
        print(
            f"{a['agent']:<14}{a['callsign']:<10}{'yes' if a['reached_goal'] else 'no':<6}"
            f"{a['planned_path_km']:>9.1f}{a['recorded_path_km']:>10.1f}{'' if diff is None else f'{diff:.2f}':>9}"
            f"{a['plans']:>7}{a['planner_timeouts']:>10}{30 * a['delay_units']:>9}"
        )
    rows = [("planner agents", report)]
    if "routing_only" in report:
        rows.append(("routing-only agents", report["routing_only"]))
    rows.append(("recordings", report["recordings"]))
    for label, part in rows:
        sep = part["separation"]
        cells = ", ".join(f"{k} {v['pairs_in_loss']} ({v['seconds_in_loss']:.0f} s)" for k, v in sep.items() if v["pairs_in_loss"]
                          or k != "replay-replay" or label == "recordings")
        pd = part.get("path_difference", {})
        extra = f"; path difference {pd['mean_km']:.2f} km" if pd else ""
        print(f"{label}: pairs in loss of separation: {cells or 'none'}{extra}")
    if "path_difference_ratio_to_routing_only" in report:
        print(f"path difference / routing-only: {report['path_difference_ratio_to_routing_only']:.3f}")


def save_gif(frames: list[np.ndarray], path: Path, fps: int = 10) -> None:
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(f).quantize(colors=64) for f in frames]
    atomic_write(path, lambda fh: images[0].save(fh, format="GIF", save_all=True, append_images=images[1:],
                                                 duration=int(1000 / fps), loop=0, optimize=True))
