"""Whole-window rollout: every arrival flown by planner agents, seconds per aircraft.

Runs standalone: `python benchmarks/bench_rollout.py [--model DIR] [--duration S] [--airport ICAO]
[--constant-speed]` (speed control is on by default, as in `atc-irl fly`; the last turns it off).
The baseline is the same window flown in the same process by routing-only agents (the same cost
without any separation: no obstacles, no hard minima, no look-ahead), so the ratio is what keeping
separation costs. The default is the whole 3-hour LFPG sample (48 arrivals, several minutes);
`--duration 1800` times a shorter window. Plans are bounded by expansions (deterministic), the
budget of training (150,000).
"""

from __future__ import annotations

import argparse

from atc_env.data.airports import get_airport
from planners.agents.rollout import SPEED_CONTROL, fly


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--airport", default="LFPG")
    parser.add_argument(
        "--model", default=None, help="trained model folder (default: path length only)"
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=10_800.0,
        help="window length, s (default: the 3-hour sample)",
    )
    parser.add_argument("--max-expansions", type=int, default=150_000)
    parser.add_argument(
        "--constant-speed", action="store_true", help="no slow speeds (no speed control)"
    )
    args = parser.parse_args()
    from irl.metrics import average_min_path_difference  # benchmarks sit above every package

    slow = () if args.constant_speed else SPEED_CONTROL
    cost = None
    if args.model:
        from irl import load_cost  # benchmarks sit above every package

        cost = load_cost(args.model)
    from tqdm import tqdm

    report = fly(
        get_airport(args.airport),
        cost=cost,
        duration=args.duration,
        n_agents=None,
        time_limit=120.0,
        max_expansions=args.max_expansions,
        baseline=True,
        slow_speeds=slow,
        path_difference=average_min_path_difference,
        progress=lambda label, total: tqdm(total=total, desc=f"fly {label}", unit="aircraft"),
    )
    mine, base = report, report["routing_only"]
    n = len(mine["agents"])
    speeds = ", ".join(f"{v:g}" for v in (100.0, *slow))
    print(
        f"\n{args.airport}, {n} arrivals, every one a planner agent "
        f"({args.max_expansions:,} expansions a plan, "
        f"speeds {speeds} m/s)"
    )
    print(
        f"separated (minima, J_o, look-ahead{', speeds' if slow else ''}): "
        f"{mine['seconds']:8.1f} s, {mine['seconds_per_aircraft']:6.2f} s/aircraft,"
        f" {sum(a['plans'] for a in mine['agents'])} plans"
    )
    print(
        "routing only (baseline, same run)         : "
        f"{base['seconds']:8.1f} s, {base['seconds_per_aircraft']:6.2f} s/aircraft,"
        f" {sum(a['plans'] for a in base['agents'])} plans"
    )
    print(
        "ratio                                     : "
        f"{mine['seconds'] / max(base['seconds'], 1e-9):8.2f}x"
    )
    print(
        f"pairs in loss of separation: separated {sum(mine['loss_counts'].values())}, routing only "
        f"{sum(base['loss_counts'].values())}, "
        f"recordings {sum(mine['recordings']['loss_counts'].values())}"
    )
    print(
        "path difference to the recordings: separated / routing only = "
        f"{mine['path_difference_ratio_to_routing_only']:.3f}"
    )


if __name__ == "__main__":
    main()
