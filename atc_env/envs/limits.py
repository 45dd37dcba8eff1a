"""The allowed values of the arrivals env's settings, and the one function that checks them.

`check_settings` checks any of `ArrivalsConfig`'s fields against the rules below; the config
calls it on all of them, the `fly` command on the values it passes (irl/commands/fly.py), and the
envs' `reset` checks its `start` option with `unix_start`, and the env wrappers their own number
arguments with `check_number` (planners/agents/rl_env.py). A wrong type is a TypeError, a value
out of range a ValueError; every message names the setting and what it may be.

The ranges keep every array an episode allocates small and every number finite: at most
`MAX_CYCLES` steps, a window of at most `MAX_DURATION`, one step of `DT_RANGE` seconds, so the
replay table (replayed flights x (window + their recordings) / dt ticks, atc_env/envs/world.py)
has at most a few million ticks in all, and `World.configure` refuses one over `MAX_REPLAY_BYTES`.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from datetime import datetime, timezone
from typing import Any, Callable

import numpy as np

from atc_env.airspace import Airspace

# Epoch times of ADS-B state vectors (atc_env.data.readers drops rows outside): 1990 to 2100.
START_RANGE = (631_152_000.0, 4_102_444_800.0)
DT_RANGE = (1.0, 600.0)  # s per step: a primitive of 1 s to 10 min
MAX_CYCLES = 100_000  # steps per episode (100,000 x 30 s: 35 days)
MAX_DURATION = 30 * 86_400.0  # s, the longest window (30 days)
MAX_K_NEAREST = 64  # neighbours per observation (an observation has 14 + 6 k floats)
MAX_SLOW_SPEEDS = 16  # each adds 15 actions
SEPARATION_XY_MAX = 200_000.0  # m, horizontal separation minimum at most (3 NM is 5,556 m)
SEPARATION_Z_MAX = 15_000.0  # m, vertical separation minimum at most (1,000 ft is 305 m)
MAX_LOOKAHEAD = 86_400.0  # s, conflict look-ahead at most (a day)
MAX_REWARD_SCALE = 1e6  # reward per metre at most (rewards stay far from float overflow)
# m, m, m, rad: std of the start states at most
START_NOISE_MAX = (100_000.0, 100_000.0, 10_000.0, math.pi)
RENDER_SIZE_RANGE = (16, 4096)  # px, square frame
RENDER_RADIUS_RANGE = (1_000.0, 1_000_000.0)  # m from the airport to the frame's edge
TRAIL_LENGTH_RANGE = (1, 10_000)  # positions drawn per aircraft
MAX_REPLAY_BYTES = 1 << 30  # the replay table's states and velocities at most (1 GiB)


def _repr(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _shown(value: Any) -> str:
    return f"{_repr(value)} ({type(value).__name__})"


def _float(value: Any) -> float:
    try:
        return float(value)
    except OverflowError:  # an int no float holds
        return math.inf


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _figure(x: float) -> str:
    return f"{int(x):,}" if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def check_number(
    name: str, value: Any, low: float, high: float, *, open_low: bool = False, unit: str = ""
) -> float:
    """A finite real number in [low, high] ((low, high] with `open_low`; high may be inf); bools
    are no numbers."""
    if math.isinf(high):
        where = f"a finite number {'>' if open_low else '>='} {_figure(low)}"
    else:
        where = f"a finite number in {'(' if open_low else '['}{_figure(low)}, {_figure(high)}]"
    where += f" {unit}" if unit else ""
    if not _is_number(value):
        raise TypeError(f"{name} must be {where}, got {_shown(value)}")
    v = _float(value)
    if not (math.isfinite(v) and (low < v if open_low else low <= v) and v <= high):
        raise ValueError(f"{name} must be {where}, got {_repr(value)}")
    return v


def _whole(name: str, value: Any, low: int, high: int, floats: bool = False) -> int:
    """A whole number in [low, high]: an int or a numpy integer (with `floats`, an integral float
    too)."""
    where = f"a whole number in [{low:,}, {high:,}]"
    if not _is_number(value) or not (floats or isinstance(value, (int, np.integer))):
        raise TypeError(f"{name} must be {where}, got {_shown(value)}")
    if isinstance(value, (int, np.integer)):
        v = int(value)
    elif math.isfinite(_float(value)) and _float(value).is_integer():
        v = int(_float(value))
    else:
        raise ValueError(f"{name} must be {where}, got {_repr(value)}")
    if not low <= v <= high:
        raise ValueError(f"{name} must be {where}, got {_repr(value)}")
    return v


def _numbers(
    name: str,
    value: Any,
    check: Callable[[str, Any], Any],
    length: int | None = None,
    most: int | None = None,
) -> None:
    """A tuple or list (or 1-D array) of numbers, each passing `check`, of `length` or at most
    `most` entries."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, (tuple, list)):
        size = f"{length} numbers" if length is not None else f"at most {most} numbers"
        raise TypeError(f"{name} must be a tuple of {size}, got {_shown(value)}")
    if length is not None and len(value) != length:
        raise ValueError(f"{name} must hold {length} numbers, got {len(value)}: {_repr(value)}")
    if most is not None and len(value) > most:
        raise ValueError(f"{name} may hold at most {most} numbers, got {len(value)}")
    for k, v in enumerate(value):
        check(f"{name}[{k}]", v)


def unix_start(start: Any, name: str = "start") -> float | None:
    """A window start as UNIX seconds (None stays None): a number, ISO 8601 text or a datetime
    (UTC if it names no zone), between 1990 and 2100 (the times state vectors may have)."""
    low, high = START_RANGE
    where = "UNIX seconds or ISO 8601 UTC between 1990-01-01 and 2100-01-01"
    if start is None:
        return None
    if isinstance(start, (str, datetime, np.datetime64)):
        try:
            moment = start if isinstance(start, datetime) else datetime.fromisoformat(str(start))
        except ValueError as err:
            raise ValueError(
                f"{name} {start!r} is neither UNIX seconds nor an ISO 8601 time"
            ) from err
        if moment.tzinfo is None:
            moment = moment.replace(tzinfo=timezone.utc)
        seconds = moment.timestamp()
    elif _is_number(start):
        seconds = _float(start)
    else:
        raise TypeError(f"{name} must be {where}, or None, got {_shown(start)}")
    if not (math.isfinite(seconds) and low <= seconds < high):
        raise ValueError(f"{name} must be {where}, got {_repr(start)}")
    return seconds


def _airspace(name: str, value: Any) -> None:
    if isinstance(value, Mapping):
        known = ("radius", "floor", "ceiling")
        unknown = sorted(str(k) for k in value if k not in known)
        if unknown:
            raise ValueError(f"{name}: unknown field(s) {unknown}; an Airspace has {list(known)}")
        value = Airspace(**value)  # its errors name the field and its rule
    if not isinstance(value, Airspace):
        raise TypeError(
            f"{name} must be an atc_env.airspace.Airspace or a dict of its fields, "
            f"got {_shown(value)}"
        )
    if not value.ceiling > 0:
        raise ValueError(
            f"{name}.ceiling must be positive (it scales the observed heights), got {value.ceiling}"
        )


def _flag(name: str, value: Any) -> None:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {_shown(value)}")


def _text(name: str, value: Any) -> None:
    if not isinstance(value, str):
        raise TypeError(f"{name} must be an ICAO code (text), got {_shown(value)}")


def _path(name: str, value: Any) -> None:
    if value is not None and not isinstance(value, (str, os.PathLike)):
        raise TypeError(
            f"{name} must be a path to state vectors (text) or None (the embedded sample), "
            f"got {_shown(value)}"
        )


def _start(name: str, value: Any) -> None:
    unix_start(value, name)


def _agents(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, str, tuple, list)):
        raise TypeError(
            f"{name} must be an int, a callsign or a tuple of callsigns/icao24/indices, "
            f"got {value!r}"
        )
    if isinstance(value, (tuple, list)):
        if len(value) == 0:
            raise ValueError(
                f"{name} names no flight (an empty tuple); "
                "pass an int (0 for none) or callsigns/icao24/indices"
            )
        if not all(
            isinstance(a, (str, int, np.integer)) and not isinstance(a, bool) for a in value
        ):
            raise TypeError(
                f"{name} tuple entries must be callsigns, icao24 codes or flight indices, "
                f"got {value!r}"
            )
    elif not isinstance(value, str) and value < 0:
        raise ValueError(f"{name} must be >= 0, got {value}")


def _slow_speeds(name: str, value: Any) -> None:
    _numbers(
        name,
        value,
        lambda n, v: check_number(n, v, 0.0, math.inf, open_low=True, unit="m/s"),
        most=MAX_SLOW_SPEEDS,
    )


def _start_noise(name: str, value: Any) -> None:
    bounds = iter(START_NOISE_MAX)
    _numbers(name, value, lambda n, v: check_number(n, v, 0.0, next(bounds)), length=4)


def _optional_gamma(name: str, value: Any) -> None:
    if value is not None:
        check_number(name, value, 0.0, 1.0, open_low=True)


def _optional_hook(returns: str, without: str) -> Callable[[str, Any], None]:
    """The rule of a hook field: None (meaning `without`) or a callable (states (N, 4), goals
    (N, 4)) -> (N,) `returns`."""

    def rule(name: str, value: Any) -> None:
        if value is not None and not callable(value):
            raise TypeError(
                f"{name} must be a callable (states (N, 4), goals (N, 4)) -> (N,) {returns} "
                f"(m), or None ({without}), got {_shown(value)}"
            )

    return rule


# Field -> its rule (fields without one, `agents` types and `cost`, are checked by ArrivalsConfig).
RULES: dict[str, Callable[[str, Any], Any]] = {
    "airport": _text,
    "path": _path,
    "start": _start,
    "duration": lambda n, v: check_number(n, v, 0.0, MAX_DURATION, open_low=True, unit="s"),
    "agents": _agents,
    "fixed_agents": _flag,
    "replay_others": _flag,
    "dt": lambda n, v: check_number(n, v, *DT_RANGE, unit="s"),
    "slow_speeds": _slow_speeds,
    "max_cycles": lambda n, v: _whole(
        n, v, 1, MAX_CYCLES, floats=True
    ),  # 50.0 steps worked before: still does
    "k_nearest": lambda n, v: _whole(n, v, 0, MAX_K_NEAREST),
    "reward_scale": lambda n, v: check_number(n, v, 0.0, MAX_REWARD_SCALE, open_low=True),
    "shaping_gamma": _optional_gamma,
    "cost_to_go": _optional_hook("upper bounds on the cost to go", "the Dubins bound alone"),
    "potential": _optional_hook("cost-to-go estimates", "the terminal charge"),
    "goal_tolerance": lambda n, v: _numbers(
        n, v, lambda m, x: check_number(m, x, 0.0, math.inf, open_low=True), length=4
    ),
    "airspace": _airspace,
    "start_noise": _start_noise,
    "separation_xy": lambda n, v: check_number(
        n, v, 0.0, SEPARATION_XY_MAX, open_low=True, unit="m"
    ),
    "separation_z": lambda n, v: check_number(n, v, 0.0, SEPARATION_Z_MAX, open_low=True, unit="m"),
    "conflict_lookahead": lambda n, v: check_number(n, v, 0.0, MAX_LOOKAHEAD, unit="s"),
    "render_size": lambda n, v: _whole(n, v, *RENDER_SIZE_RANGE),
    "render_radius": lambda n, v: check_number(n, v, *RENDER_RADIUS_RANGE, unit="m"),
    "trail_length": lambda n, v: _whole(n, v, *TRAIL_LENGTH_RANGE),
}


def check_settings(values: Mapping[str, Any], names: Mapping[str, str] | None = None) -> None:
    """Check each of `values` (ArrivalsConfig field -> value) against its rule; `names` shows a
    field under another name (a command-line flag). -> None, or TypeError / ValueError naming it."""
    names = names or {}
    for field, value in values.items():
        rule = RULES.get(field)
        if rule is not None:
            rule(names.get(field, field), value)


def check_reset_options(options: Any, env: str) -> dict:
    """`reset(options=...)` as a dict (a copy): None or a mapping, else a TypeError naming it."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"{env} reset options must be a dict or None, got {_shown(options)}")
    return dict(options)


def check_seed(seed: Any) -> int | None:
    """`reset(seed=...)`: None or a whole number >= 0 (numpy's seeds), as an int."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be None or an integer >= 0, got {_shown(seed)}")
    if seed < 0:
        raise ValueError(f"seed must be None or an integer >= 0, got {_repr(seed)}")
    return int(seed)


def check_action(agent: str, action: Any, n_actions: int) -> int:
    """A primitive index in 0..n_actions-1 from a Python int of any size, a numpy integer or an
    integer array of one element, checked before any cast to a fixed-width integer."""
    if type(action) is int:
        value = action
    elif (
        isinstance(action, np.ndarray)
        and action.size == 1
        and np.issubdtype(action.dtype, np.integer)
    ):
        value = int(action.reshape(-1)[0])
    elif isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)):
        value = int(action)
    else:
        raise ValueError(
            f"action for {agent} must be an integer primitive index in 0..{n_actions - 1}, "
            f"got {_shown(action)}"
        )
    if not 0 <= value < n_actions:
        raise ValueError(
            f"action {value} for {agent} is out of range: actions must lie in 0..{n_actions - 1}"
        )
    return value
