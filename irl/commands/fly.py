"""`atc-irl fly`: planner agents fly a window of recorded arrivals among the replayed rest
(`planners.agents.rollout.fly`); this command prints the report and writes it
(OUT/separation.json) with an animation of the frames (OUT/fly.gif). Its values are checked
first (`check`), the env's settings by the env's own rules.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from atc_env.atomic import atomic_write, atomic_write_text
from atc_env.data.airports import get_airport
from atc_env.envs.limits import check_seed, check_settings
from atc_env.envs.arrivals import ArrivalsParallelEnv
from atc_env.errors import InputError, output_folder
from atc_env.units import FT, NM
from irl.commands.options import FlyCommand
from irl.metrics import average_min_path_difference
from irl.model_folder import load_cost
from planners.agents.rollout import SPEED_CONTROL, fly
from planners.search.config import PlannerConfig


# The env settings the command sets, by the flags that set them (for the messages).
FLAGS = {
    "airport": "--airport",
    "path": "--data",
    "start": "--start",
    "duration": "--duration",
    "separation_xy": "--separation-nm (in m)",
    "separation_z": "--separation-ft (in m)",
    "slow_speeds": "--slow-speeds",
}


def check(command: FlyCommand) -> tuple[float, ...]:
    """The command's values checked before anything is read or flown: the env settings by the env's
    own rules (`atc_env.envs.limits.check_settings`), the plan budget by the planner's
    (`PlannerConfig`). -> the agents' slow speeds; a bad value is a ValueError or TypeError
    naming its flag."""
    slow = slow_speeds(command)
    check_settings(
        {
            "airport": command.airport,
            "path": command.data,
            "start": command.start,
            "duration": command.duration,
            "separation_xy": command.separation_nm * NM,
            "separation_z": command.separation_ft * FT,
            "slow_speeds": slow,
        },
        names=FLAGS,
    )
    check_seed(command.seed)
    try:
        PlannerConfig(time_limit=command.time_limit, max_expansions=command.max_expansions)
    except ValueError as err:
        raise ValueError(f"--time-limit / --max-expansions: {err}") from None
    # --agents and --frame-every: `planners.agents.rollout.fly` checks them before it loads anything
    return slow


def run(command: FlyCommand) -> dict:
    """Fly the command's window, print the report, write separation.json and fly.gif into OUT."""
    slow = check(command)
    airport = get_airport(command.airport)
    cost = None
    if command.model is not None:  # a model of another airport only when asked for (--any-airport)
        cost = load_cost(command.model, airport=airport, allow_other_airport=command.any_airport)
    out = output_folder(command.out)
    frames: list[np.ndarray] = []
    report = fly(
        airport,
        path=command.data,
        cost=cost,
        start=command.start,
        duration=command.duration,
        n_agents=None if command.agents == "all" else command.agents,
        time_limit=command.time_limit,
        seed=command.seed,
        max_expansions=command.max_expansions,
        on_frame=frames.append,
        frame_every=command.frame_every,
        separation_xy=command.separation_nm * NM,
        separation_z=command.separation_ft * FT,
        hard=not command.soft_only,
        soft_cylinders=command.soft_cylinders,
        slow_speeds=slow,
        baseline=command.baseline,
        path_difference=average_min_path_difference,
        allow_other_airport=command.any_airport,
        progress=lambda label, total: tqdm(total=total, desc=f"fly {label}", unit="aircraft"),
    )
    print_report(report)
    atomic_write_text(out / "separation.json", json.dumps(report, indent=2))
    save_gif(frames, out / "fly.gif", fps=ArrivalsParallelEnv.metadata["render_fps"])
    report["files"] = [str(out / "separation.json"), str(out / "fly.gif")]
    return report


def slow_speeds(command: FlyCommand) -> tuple[float, ...]:
    """The agents' slow speeds: none with --constant-speed, else --slow-speeds or speed control's
    default."""
    if command.constant_speed:
        if command.slow_speeds:
            raise InputError("--constant-speed and --slow-speeds exclude each other")
        return ()
    return tuple(command.slow_speeds) if command.slow_speeds else SPEED_CONTROL


def print_report(report: dict) -> None:
    print(
        f"{report['airport']}: {len(report['agents'])} planner agents, "
        f"{report['replayed']} replayed, {report['steps']} steps, {report['seconds']:.0f} s "
        f"({report['seconds_per_aircraft']:.1f} s per aircraft)"
    )
    print(
        f"{'agent':<14}{'callsign':<10}{'goal':<6}{'path km':>9}{'recorded':>10}{'diff km':>9}"
        f"{'plans':>7}{'timeouts':>10}{'delay s':>9}"
    )
    for a in report["agents"]:
        diff = a.get("path_difference_km")
        print(
            f"{a['agent']:<14}{a['callsign']:<10}{'yes' if a['reached_goal'] else 'no':<6}"
            f"{a['planned_path_km']:>9.1f}{a['recorded_path_km']:>10.1f}"
            f"{'' if diff is None else f'{diff:.2f}':>9}"
            f"{a['plans']:>7}{a['planner_timeouts']:>10}{30 * a['delay_units']:>9}"
        )
    rows = [("planner agents", report)]
    if "routing_only" in report:
        rows.append(("routing-only agents", report["routing_only"]))
    rows.append(("recordings", report["recordings"]))
    for label, part in rows:
        sep = part["separation"]
        cells = ", ".join(
            f"{k} {v['pairs_in_loss']} ({v['seconds_in_loss']:.0f} s)"
            for k, v in sep.items()
            if v["pairs_in_loss"] or k != "replay-replay" or label == "recordings"
        )
        pd = part.get("path_difference", {})
        extra = f"; path difference {pd['mean_km']:.2f} km" if pd else ""
        print(f"{label}: pairs in loss of separation: {cells or 'none'}{extra}")
    if "path_difference_ratio_to_routing_only" in report:
        print(
            f"path difference / routing-only: {report['path_difference_ratio_to_routing_only']:.3f}"
        )


def save_gif(frames: list[np.ndarray], path: Path, fps: int = 10) -> None:
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(f).quantize(colors=64) for f in frames]
    atomic_write(
        path,
        lambda fh: images[0].save(
            fh,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=int(1000 / fps),
            loop=0,
            optimize=True,
        ),
    )
