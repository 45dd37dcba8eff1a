"""What each `atc-irl` command takes: one frozen dataclass per command, from which
irl/commands/cli.py generates the command line (tyro), and `read_config_file`, which reads the
same fields from a JSON or TOML file (`--config FILE`; flags override it).

Each field's comment is its help text (with its unit): the comment on the field's line or, with
none there, the comment lines right above it (a field line without a comment of its own right
below one with such a comment shares it); nested configurations (`TrainConfig`
and its `PlannerConfig`, `ArrivalOptions`) are nested flags: `--train.planner.max-expansions`,
`--data-options.max-gap-s`. Flags and files cannot drift apart: both fill these dataclasses.
This module imports no torch, so `atc-irl --help` stays fast; each command's module
(irl/commands/data.py, ...) runs it.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from atc_env.data.cleaning import ArrivalOptions
from atc_env.errors import InputError
from irl.config import TrainConfig


@dataclass(frozen=True, kw_only=True)
class Command:
    # A JSON or TOML file of this command's settings, nested settings as nested objects
    # ({"train": {"planner": {"max_expansions": 200000}}}); flags given as well override it.
    config: Path | None = None


@dataclass(frozen=True, kw_only=True)
class Recordings(Command):
    airport: str = "LFPG"  # ICAO code of the arrival airport
    # State-vector table (csv, csv.gz, parquet), or a directory or quoted glob of many (read per
    # file, flights crossing files joined); None: the embedded OpenSky sample.
    data: Path | None = None


@dataclass(frozen=True, kw_only=True)
class Source(Recordings):
    # How recorded state vectors become arrivals (atc_env.data.cleaning.ArrivalOptions).
    data_options: ArrivalOptions = field(default_factory=ArrivalOptions)


@dataclass(frozen=True, kw_only=True)
class DataCommand(Source):
    """Summarise the recorded arrivals at an airport and plot them."""

    out: Path = Path("runs/data")  # folder for the PNG (created if need be)


@dataclass(frozen=True, kw_only=True)
class PlanCommand(Source):
    """Plan one recorded arrival and plot plan versus recording."""

    flight: int = 0  # index of the arrival (sorted by start time)
    model: Path | None = None  # trained model folder (None: path length only)
    # plan with a --model trained at another airport than --airport (refused otherwise)
    any_airport: bool = False
    time_limit: float = 5.0  # s, the planner's wall-clock budget
    out: Path = Path("runs/plan")  # folder for the PNG


@dataclass(frozen=True, kw_only=True)
class FlyCommand(Recordings):
    """Fly a window of arrivals with planner agents among replayed traffic: fly.gif and
    separation.json."""

    model: Path | None = None  # trained model folder (None: path length only)
    # fly a --model trained at another airport than --airport (refused otherwise)
    any_airport: bool = False
    # window start, UNIX s or ISO 8601 UTC (None: the first arrival)
    start: float | str | None = None
    duration: float = 3600.0  # s, window length
    # how many arrivals of the window planner agents fly, or all of them
    agents: int | Literal["all"] = 4
    time_limit: float | None = 2.0  # s, planner budget per plan (wall clock)
    max_expansions: int | None = None  # planner budget per plan, expansions (deterministic)
    separation_nm: float = 3.0  # NM, horizontal separation minimum (e.g. 5 en route)
    separation_ft: float = 1000.0  # ft, vertical separation minimum
    soft_only: bool = False  # no hard separation minima (the learned J_o alone)
    # Soft cost around traffic: the model's learned J_o, or cylinders of the separation minima.
    soft_cylinders: Literal["learned", "minima"] = "learned"
    # also fly the window with routing-only agents (no separation) and compare path differences
    baseline: bool = False
    # m/s, speeds the agents may also fly below 100 m/s (None: 50, speed control: they slow down
    # along their traffic-free plan instead of flying a detour, planners/agents/delays.py;
    # 100 k/(k+1) works too).
    slow_speeds: tuple[float, ...] | None = None
    constant_speed: bool = False  # no slow speeds: separation by detours and height alone
    frame_every: int = 1  # render every n-th step into fly.gif
    seed: int = 0  # seed of the env's reset
    out: Path = Path("runs/fly")  # folder for fly.gif and separation.json


@dataclass(frozen=True, kw_only=True)
class TrainCommand(Source):
    """Learn the routing and separation costs by MaxEnt IRL, into a model folder."""

    out: Path  # model folder: the cost, split, config, log, checkpoint and figures
    seed: int = 0  # seed of the held-out split and of every epoch's order and noise
    resume: bool = False  # continue the run in --out from its last checkpoint (keeps its config)
    overwrite: bool = False  # replace the model or run already in --out
    # Plans at once (1: one after the other; more: on threads of this process); results do not
    # change.
    workers: int = 1
    # Plan on Ray instead: a running cluster (`ray start --head`; HOST:6379 or auto), or "local"
    # for a Ray instance of --workers CPUs started here.
    ray_address: str | None = None
    # the training hyperparameters (irl.config)
    train: TrainConfig = field(default_factory=TrainConfig)


@dataclass(frozen=True, kw_only=True)
class EvaluateCommand(Command):
    """Baseline (path length only) versus learned cost on the held-out flights: metrics.json and
    figures."""

    model: Path  # model folder written by `atc-irl train`
    out: Path  # folder for metrics.json and the figures
    time_limit: float | None = None  # s, planner wall-clock limit (None: 4x training's)
    # planner budget of the comparison, expansions (None: 4x training's)
    max_expansions: int | None = None
    # evaluate only the first N held-out flights by start time (None: all)
    max_flights: int | None = None
    # also plan the held-out flights in sequence and count losses of separation
    separation: bool = True
    # Plans at once (1: one after the other; more: on threads of this process); results do not
    # change.
    workers: int = 1
    # Plan on Ray instead: a running cluster (`ray start --head`; HOST:6379 or auto), or "local"
    # for a Ray instance of --workers CPUs started here.
    ray_address: str | None = None


@dataclass(frozen=True, kw_only=True)
class SpacingCommand(Source):
    """The spacing recorded pairs kept within 1,000 ft, per flow phase: spacing.json and
    spacing.png."""

    # trained model folder whose learned thresholds are drawn beside it (None: none)
    model: Path | None = None
    out: Path = Path("runs/spacing")  # folder for spacing.json and spacing.png


@dataclass(frozen=True, kw_only=True)
class FiguresCommand(Command):
    """Draw a trained model's figures (evaluation, routing-cost map, training curves, an env
    frame) into a folder."""

    model: Path  # model folder written by `atc-irl train`
    # folder written by `atc-irl evaluate` for this model (None: MODEL/eval)
    eval: Path | None = None
    out: Path  # folder for the figures
    # UNIX s or ISO 8601 UTC of the env frame (None: when most arrivals are airborne)
    frame_start: float | str | None = None


@dataclass(frozen=True, kw_only=True)
class CrossvalCommand(Source):
    """Cross-validation: K trainings, each holding out a different route-stratified fold, so every
    arrival is held out once; each fold evaluated, the figures pooled with bootstrap intervals."""

    out: Path  # folder: folds.json, fold-K/model, fold-K/eval, the pooled metrics.json and figures
    folds: int = 4  # folds (K >= 2); each training holds one out
    seed: int = 0  # seed of the folds and of every training
    # Evaluation budget of each fold's comparison, expansions (None: 4x training's, as `evaluate`).
    max_expansions: int | None = None
    # s, planner wall-clock safety net of that comparison (None: 4x training's)
    time_limit: float | None = None
    # also evaluate each fold at the training budget (fold-K/eval-training-budget)
    training_budget: bool = True
    # s, wall-clock budgets of the plain call `plan(s, g, irl.load_cost(fold model), time_limit=T)`
    # on every held-out flight, next to `plan(s, g, time_limit=T)`; run one plan at a time after
    # the trainings, so the clock measures one search ((): none).
    plain_call: tuple[float, ...] = (1.0, 5.0)
    # also plan each fold's held-out flights in sequence and count losses of separation
    separation: bool = False
    # Folds trained at once (1: one after the other; more: on threads of this process, one fold
    # a worker); results do not change.
    workers: int = 1
    # Train the folds on Ray instead: a running cluster (`ray start --head`; HOST:6379 or auto),
    # or "local" for a Ray instance of --workers CPUs started here.
    ray_address: str | None = None
    # the training hyperparameters of every fold (irl.config)
    train: TrainConfig = field(default_factory=TrainConfig)


COMMANDS: dict[str, type[Command]] = {
    "data": DataCommand,
    "plan": PlanCommand,
    "fly": FlyCommand,
    "train": TrainCommand,
    "evaluate": EvaluateCommand,
    "crossval": CrossvalCommand,
    "spacing": SpacingCommand,
    "figures": FiguresCommand,
}


# --------------------------------------------------------------------------------- config files


def read_config_file(cls: type[Command], path: Path, missing: Any = None) -> Command:
    """A command's settings from a JSON or TOML file (by its suffix: .toml is TOML, anything else
    JSON): fields absent from the file keep their defaults, fields without a default are
    `missing` (the command line must give them); unknown or mistyped settings are an InputError."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as err:
        raise InputError(f"cannot read the config file ({err.strerror or err})", path) from err
    try:
        data = (
            tomllib.loads(text.decode("utf-8"))
            if path.suffix.lower() == ".toml"
            else json.loads(text)
        )
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise InputError(
            f"is not valid {'TOML' if path.suffix.lower() == '.toml' else 'JSON'} ({err})", path
        ) from err
    if not isinstance(data, dict):
        raise InputError("must hold an object of the command's settings", path)
    base = {
        f.name: (
            f.default_factory()
            if f.default_factory is not dataclasses.MISSING
            else missing
            if f.default is dataclasses.MISSING
            else f.default
        )
        for f in dataclasses.fields(cls)
    }
    return cls(**{**base, **_settings(cls, data, base, path, "")})


def _settings(cls: type, data: dict, base: dict, path: Path, where: str) -> dict:
    """{field: value} of the entries of `data` (a nested object of `cls`'s fields)."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in data.items():
        name = str(key).replace("-", "_")
        if name not in names or name == "config":
            raise InputError(
                f"unknown setting {where}{key} "
                f"(known: {', '.join(n for n in names if n != 'config')})",
                path,
            )
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                raise InputError(
                    f"{where}{name} must be an object of settings, found {value!r}", path
                )
            nested = base[name]
            changes = _settings(
                hint,
                value,
                {f.name: getattr(nested, f.name) for f in dataclasses.fields(hint)},
                path,
                f"{where}{name}.",
            )
            try:
                values[name] = dataclasses.replace(nested, **changes)
            except ValueError as err:  # the nested configuration's own checks
                raise InputError(f"{where}{name}: {err}", path) from err
        else:
            values[name] = _value(value, hint, path, f"{where}{name}")
    return values


def _value(value: Any, hint: Any, path: Path, where: str) -> Any:
    """`value` (JSON or TOML) as the type `hint`; lists become tuples, strings paths, "None"
    None."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if (value is None or value == "None") and type(None) in args:
            return None
        for option in args:
            if option is not type(None):
                try:
                    return _value(value, option, path, where)
                except InputError:
                    continue
    elif origin is Literal:
        if value in args:
            return value
    elif origin is tuple:
        if isinstance(value, (list, tuple)):
            kinds = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
            if len(kinds) == len(value):
                return tuple(
                    _value(v, k, path, f"{where}[{i}]")
                    for i, (v, k) in enumerate(zip(value, kinds))
                )
    elif hint is bool:
        if isinstance(value, bool):
            return value
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif hint is str:
        if isinstance(value, str):
            return value
    elif hint is Path:
        if isinstance(value, str):
            return Path(value)
    shown = getattr(hint, "__name__", None) if origin is None else None
    raise InputError(
        f"{where} must be {shown or str(hint).replace('typing.', '')}, found {value!r}", path
    )
