"""`atc-irl fly`: planner agents fly a window of recorded arrivals among the replayed rest.

The first `n_agents` arrivals of the window are flown by `PlannerAgent`s (planned in arrival
order, earlier plans being obstacles for later ones), every other arrival is replayed from the
recording. Writes an animated GIF of the rendered frames and a separation report: for every
pair of aircraft that came within 3 NM and 1,000 ft, how long and how close, split by agent or
replayed, with the recorded traffic's own losses for comparison.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from atc_env import arrivals
from atc_env.atomic import atomic_write, atomic_write_text
from atc_env.units import separation_lost
from planners.agent import PlannerAgent, act_all


def fly(
    airport: str = "LFPG",
    path: str | None = None,
    cost=None,
    start: float | str | None = None,
    duration: float = 3600.0,
    n_agents: int | None = 4,
    time_limit: float = 2.0,
    seed: int = 0,
    out: str | Path | None = "runs/fly",
    *,
    max_expansions: int | None = None,
    max_cycles: int | None = None,
    frame_every: int = 1,
    render_size: int = 500,
) -> dict:
    """Fly the window and return the report dict (also written to out/separation.json).

    `n_agents` None flies every arrival of the window by planner; `out` None writes nothing.
    `max_cycles` defaults to the window plus one hour, so the last arrivals can land.
    """
    if time_limit is not None and time_limit <= 0:
        raise ValueError(f"time_limit must be positive seconds, got {time_limit}")
    if frame_every < 1:
        raise ValueError(f"frame_every must be >= 1, got {frame_every}")
    probe = arrivals.parallel_env(airport=airport, path=path, start=start, duration=duration, agents=0, fixed_agents=False)
    n_window = len(probe.members)
    n = n_window if n_agents is None else int(n_agents)
    if not 0 <= n <= n_window:
        raise ValueError(f"n_agents must lie in 0..{n_window} (arrivals in the window), got {n_agents}")
    dt = probe.config.dt
    cycles = max_cycles or int(math.ceil(duration / dt)) + 120
    env = arrivals.parallel_env(
        airport=airport, path=path, start=probe.start, duration=duration, agents=n, cost=cost,
        max_cycles=cycles, render_mode="rgb_array" if out is not None else None, render_size=render_size,
        fixed_agents=False,  # the window's first n arrivals, each appearing when its flight begins
    )
    env.reset(seed=seed)
    pilots = [
        PlannerAgent(name, cost, time_limit=time_limit, max_expansions=max_expansions)
        for name in env.possible_agents
    ]
    frames = []
    tracker = SeparationTracker(env.config.separation_xy, env.config.separation_z)
    outcome: dict[str, dict] = {}
    path_m = {name: 0.0 for name in env.possible_agents}
    step = 0
    while env.agents or step == 0:
        if out is not None and step % frame_every == 0:
            frames.append(env.render())
        names, states, is_agent = env.airborne()
        tracker.add(env.time, names, states, is_agent)
        if not env.agents:
            break
        actions = act_all(env, pilots)
        before = {a: env.agent_state(a) for a in actions}
        _, _, term, trunc, infos = env.step(actions)
        for a in actions:
            path_m[a] += float(np.linalg.norm(env.agent_state(a)[:3] - before[a][:3]))
            if term[a] or trunc[a]:
                outcome[a] = {
                    "callsign": infos[a]["callsign"], "reached_goal": bool(term[a]),
                    "landed_at": env.time if term[a] else None,
                    "distance_to_goal_m": infos[a]["distance_to_goal"],
                }
        step += 1
    if out is not None:
        frames.append(env.render())
    env.close()

    by_name = {p.agent: p for p in pilots}
    agents_report = []
    for name in env.possible_agents:
        flight, p = env.flight(name), by_name[name]
        info = outcome.get(name, {"callsign": flight.callsign, "reached_goal": False, "landed_at": None, "distance_to_goal_m": None})
        agents_report.append({
            "agent": name, **info, "icao24": flight.icao24, "planned_path_km": round(path_m[name] / 1000, 3),
            "recorded_path_km": round(float(np.sum(np.linalg.norm(np.diff(flight.states[:, :3], axis=0), axis=1))) / 1000, 3),
            "plans": p.plans, "planner_timeouts": p.timeouts,
        })
    report = {
        "airport": env.config.airport, "start": env.start, "duration_s": duration, "seed": seed,
        "time_limit_s": time_limit, "steps": step, "agents": agents_report,
        "replayed": len(env.replay_names), **tracker.summary(),
    }
    print_report(report)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "separation.json", json.dumps(report, indent=2))
        save_gif(frames, out / "fly.gif", fps=env.metadata["render_fps"])
        report["files"] = [str(out / "separation.json"), str(out / "fly.gif")]
    return report


class SeparationTracker:
    """Pairs of aircraft within the separation minima, accumulated over ticks."""

    def __init__(self, min_xy: float, min_z: float) -> None:
        self.min_xy, self.min_z = min_xy, min_z
        self.pairs: dict[tuple[str, str], dict] = {}

    def add(self, time: float, names: list[str], states: np.ndarray, is_agent: np.ndarray) -> None:
        """One tick: states (M, 4) of everything airborne."""
        if len(names) < 2:
            return
        dxy = np.hypot(states[:, None, 0] - states[None, :, 0], states[:, None, 1] - states[None, :, 1])
        dz = np.abs(states[:, None, 2] - states[None, :, 2])
        lost = separation_lost(states[:, None, :3], states[None, :, :3], self.min_xy, self.min_z)
        i, j = np.nonzero(np.triu(lost, k=1))
        for a, b in zip(i, j):
            key = tuple(sorted((names[a], names[b])))
            kind = ["replay-replay", "agent-replay", "agent-agent"][int(is_agent[a]) + int(is_agent[b])]
            rec = self.pairs.setdefault(
                key, {"pair": list(key), "kind": kind, "first_time": time, "ticks": 0, "min_xy_m": math.inf, "min_z_m": math.inf}
            )
            rec["ticks"] += 1
            rec["min_xy_m"] = round(min(rec["min_xy_m"], float(dxy[a, b])), 1)
            rec["min_z_m"] = round(min(rec["min_z_m"], float(dz[a, b])), 1)

    def summary(self) -> dict:
        losses = sorted(self.pairs.values(), key=lambda r: r["first_time"])
        counts = {kind: sum(r["kind"] == kind for r in losses) for kind in ("agent-agent", "agent-replay", "replay-replay")}
        return {"separation_minima": {"xy_m": self.min_xy, "z_m": self.min_z}, "loss_counts": counts, "losses": losses}


def print_report(report: dict) -> None:
    print(f"{report['airport']}: {len(report['agents'])} planner agents, {report['replayed']} replayed, {report['steps']} steps")
    print(f"{'agent':<14}{'callsign':<10}{'goal':<6}{'path km':>9}{'recorded':>10}{'plans':>7}{'timeouts':>10}")
    for a in report["agents"]:
        print(
            f"{a['agent']:<14}{a['callsign']:<10}{'yes' if a['reached_goal'] else 'no':<6}"
            f"{a['planned_path_km']:>9.1f}{a['recorded_path_km']:>10.1f}{a['plans']:>7}{a['planner_timeouts']:>10}"
        )
    c = report["loss_counts"]
    print(f"losses of separation (pairs): agent-agent {c['agent-agent']}, agent-replay {c['agent-replay']}, "
          f"replay-replay {c['replay-replay']} (the recording's own)")


def save_gif(frames: list[np.ndarray], path: Path, fps: int = 10) -> None:
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(f).quantize(colors=64) for f in frames]
    atomic_write(path, lambda fh: images[0].save(fh, format="GIF", save_all=True, append_images=images[1:],
                                                 duration=int(1000 / fps), loop=0, optimize=True))
