"""`atc-irl`: the project's command line.

Subcommands import their module only when run, so `atc-irl --help` stays fast and a
subcommand's heavy imports (torch, numba) are paid only where needed.

    atc-irl data      summary and PNG of the recorded arrivals at an airport
    atc-irl plan      plan one recorded arrival, PNG of plan versus recording
    atc-irl fly       fly a time window with planner agents in the env, animation + report
    atc-irl train     MaxEnt IRL: learn the routing and separation costs
    atc-irl evaluate  baseline versus learned cost on held-out flights, metrics.json + figures
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _add_data_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--airport", default="LFPG", help="ICAO code of the arrival airport (default LFPG)")
    p.add_argument(
        "--data",
        type=Path,
        default=None,
        help="state-vector table (csv, csv.gz, parquet), or a directory or quoted glob of many (read per file, "
             "flights crossing files joined); default: the embedded OpenSky sample",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="atc-irl",
        description="Inverse optimal planning for air traffic control (Tolstaya et al., IROS 2019).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("data", help="summarise the recorded arrivals and plot them")
    _add_data_args(p)
    p.add_argument("--out", type=Path, default=Path("runs/data"), help="folder for the PNG")

    p = sub.add_parser("plan", help="plan one recorded arrival and plot plan versus recording")
    _add_data_args(p)
    p.add_argument("--flight", type=int, default=0, help="index of the arrival (sorted by start time)")
    p.add_argument("--model", type=Path, default=None, help="trained model folder (default: path length only)")
    p.add_argument("--time-limit", type=float, default=5.0, help="planner budget, seconds")
    p.add_argument("--out", type=Path, default=Path("runs/plan"), help="folder for the PNG")

    p = sub.add_parser("fly", help="fly a window of arrivals with planner agents among replayed traffic")
    _add_data_args(p)
    p.add_argument("--model", type=Path, default=None, help="trained model folder (default: path length only)")
    p.add_argument("--start", type=float, default=None, help="window start, UNIX seconds (default: first arrival)")
    p.add_argument("--duration", type=float, default=3600.0, help="window length, seconds")
    p.add_argument("--agents", type=_agents, default=4,
                   help="how many arrivals planner agents fly, or 'all' (every arrival of the window)")
    p.add_argument("--time-limit", type=float, default=2.0, help="planner budget per plan, seconds")
    p.add_argument("--max-expansions", type=int, default=None, help="planner budget per plan, expansions (deterministic)")
    p.add_argument("--separation-nm", type=float, default=3.0, help="horizontal separation minimum, NM (e.g. 5 en route)")
    p.add_argument("--separation-ft", type=float, default=1000.0, help="vertical separation minimum, ft")
    p.add_argument("--soft-only", action="store_true", help="no hard separation minima (the learned J_o alone)")
    p.add_argument("--soft-cylinders", choices=("learned", "minima"), default="learned",
                   help="soft cost around traffic: the model's learned J_o, or cylinders of the separation minima")
    p.add_argument("--baseline", action="store_true",
                   help="also fly the window with routing-only agents (no separation) and compare path differences")
    p.add_argument("--slow-speeds", type=float, nargs="+", default=None, metavar="M_PER_S",
                   help="speeds the agents may also fly below 100 m/s (default 50: speed control, they slow down along "
                        "their traffic-free plan instead of flying a detour, planners/agents/delays.py; 100 k/(k+1) works too)")
    p.add_argument("--constant-speed", action="store_true", help="no slow speeds: separation by detours and height alone")
    p.add_argument("--frame-every", type=int, default=1, help="render every n-th step into fly.gif")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/fly"), help="folder for the animation and report")

    p = sub.add_parser("train", help="learn the routing and separation costs by MaxEnt IRL")
    _add_data_args(p)
    p.add_argument("--out", type=Path, required=True, help="folder for the cost, log and checkpoints")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=None, help="training epochs (default: the config's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--overwrite", action="store_true", help="replace the model or run already in --out")
    p.add_argument("--batch-size", type=int, default=None,
                   help="flights planned against one cost snapshot (default 1: per-flight SGD, the paper's)")
    p.add_argument("--stage-two-batch-size", type=int, default=None,
                   help="stage two's batch (default: --batch-size); spanning quiet hours lets its plans run side by side")
    _add_worker_args(p)

    p = sub.add_parser("evaluate", help="baseline versus learned cost on the held-out flights")
    p.add_argument("--model", type=Path, required=True, help="folder written by `atc-irl train`")
    p.add_argument("--out", type=Path, required=True, help="folder for metrics.json and the figures")
    p.add_argument("--time-limit", type=float, default=None, help="planner wall-clock limit, seconds (default: 4x training's)")
    p.add_argument("--max-expansions", type=int, default=None, help="planner budget, expansions (default: 4x training's)")
    _add_worker_args(p)
    return parser


def _agents(text: str) -> int | None:
    """--agents: a count, or 'all' (None: every arrival of the window)."""
    if text.strip().lower() == "all":
        return None
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of agents or 'all', got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"the number of agents must be >= 0, got {n}")
    return n


def _add_worker_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=1,
                   help="plans at once (default 1: in this process; more start a local Ray instance); results do not change")
    p.add_argument("--ray-address", default=None,
                   help="join a running Ray cluster (`ray start --head`; HOST:6379 or auto) instead of a local instance")


def _load_cost(model: Path | None):
    """The trained cost of a model folder, or None for path length only.

    Loaded here, at the top of the dependency chain, so that `planners` never imports `irl`.
    """
    if model is None:
        return None
    from irl import load_cost

    return load_cost(model)


def _out_folder(out: Path) -> None:
    """--out names a folder (created if need be), never an existing file."""
    from atc_env.errors import output_folder

    output_folder(out)


def _run(args: argparse.Namespace) -> None:
    if args.command == "data":
        from atc_env.report import data_report

        _out_folder(args.out)
        data_report(airport=args.airport, path=args.data, out=args.out)
    elif args.command == "plan":
        from planners.report import plan_report

        _out_folder(args.out)
        plan_report(
            airport=args.airport, path=args.data, flight=args.flight,
            cost=_load_cost(args.model), time_limit=args.time_limit, out=args.out,
        )
    elif args.command == "fly":
        from atc_env.units import FT, NM
        from irl.metrics import average_min_path_difference
        from planners.fly import fly

        _out_folder(args.out)
        fly(
            airport=args.airport, path=args.data, cost=_load_cost(args.model), start=args.start,
            duration=args.duration, n_agents=args.agents, time_limit=args.time_limit,
            seed=args.seed, out=args.out, max_expansions=args.max_expansions,
            separation_xy=args.separation_nm * NM, separation_z=args.separation_ft * FT, hard=not args.soft_only,
            soft_cylinders=args.soft_cylinders, slow_speeds=_slow_speeds(args),
            baseline=args.baseline, path_difference=average_min_path_difference, frame_every=args.frame_every,
            progress=True,
        )
    elif args.command == "train":
        from irl.train import train_command

        train_command(
            airport=args.airport, path=args.data, out=args.out, seed=args.seed,
            iterations=args.iterations, resume=args.resume, overwrite=args.overwrite,
            batch_size=args.batch_size, stage_two_batch_size=args.stage_two_batch_size, workers=args.workers,
            ray_address=args.ray_address,
        )
    elif args.command == "evaluate":
        from irl.evaluate import evaluate_command

        evaluate_command(model=args.model, out=args.out, time_limit=args.time_limit, max_expansions=args.max_expansions,
                         workers=args.workers, ray_address=args.ray_address)


def _slow_speeds(args) -> tuple[float, ...]:
    """`fly`'s slow speeds: none with --constant-speed, else --slow-speeds or speed control's default."""
    from planners.fly import SPEED_CONTROL

    if args.constant_speed:
        if args.slow_speeds:
            raise SystemExit("atc-irl fly: --constant-speed and --slow-speeds exclude each other")
        return ()
    return tuple(args.slow_speeds) if args.slow_speeds else SPEED_CONTROL


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. Bad input (the project's InputError, a ValueError of a config's own
    checks, an OS error on a file the user named) prints one line and exits 2; anything else is a
    bug and keeps its traceback."""
    args = build_parser().parse_args(argv)
    try:
        _run(args)
    except (ValueError, OSError) as error:
        print(f"atc-irl {args.command}: error: {_one_line(error)}", file=sys.stderr)
        return 2
    return 0


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    if isinstance(error, OSError) and error.filename is not None and str(error.filename) not in text:
        text = f"{error.filename}: {text}"
    return text


if __name__ == "__main__":
    sys.exit(main())
