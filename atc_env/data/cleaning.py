"""Cleaning state vectors: the options of the whole pipeline, the checks that drop rows, and
what loading kept and dropped (`LoadReport`).

`clean_states` drops on-ground rows, stale repeated positions (the receiver repeats the last
position, ~19% of the sample), NaN and impossible values, and copies of an aircraft's time (the
copy nearest its track kept where they conflict, `time_copies`); it is `row_checks` (one row at
a time) followed by `sequence_checks` (a row against the aircraft's other ones).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.ndimage import median_filter

from atc_env.data.readers import MAX_TIME_S, MIN_TIME_S
from atc_env.errors import InputError


MIN_SAMPLE_DT, MAX_SAMPLE_DT = (
    0.1,
    600.0,
)  # s, the spacing of a Flight's arrays (ADS-B reports twice a second)


@dataclass(frozen=True)
class ArrivalOptions:
    """Every threshold of the pipeline; distances relative to the airport, never to one airport."""

    max_gap_s: float = 600.0  # s, a silence longer than this splits one icao24 into two flights
    min_points: int = 60  # cleaned positions a flight needs to be considered
    min_altitude_m: float = -1000.0  # m, absolute altitude below which a vector is corrupt
    max_altitude_m: float = 20_000.0  # m, absolute altitude above which a vector is corrupt
    filter_window: int = 31  # samples in the rolling median of the outlier filter
    # m, max vertical deviation from the rolling median (outlier filter)
    altitude_tolerance_m: float = 150.0
    # m, max horizontal deviation from the rolling median (outlier filter)
    position_tolerance_m: float = 1_000.0
    # m, a complete arrival's first point is this far from the airport
    start_min_distance_m: float = 100_000.0
    start_min_height_m: float = 3_000.0  # m, ... and this high above it
    end_max_distance_m: float = 12_000.0  # m, its last point at most this far before a threshold
    end_max_height_m: float = 800.0  # m, ... and this low above the airport
    final_window_s: float = 90.0  # s, the last seconds of track used to pick the runway
    # deg, largest angle of the final track to the landing direction
    runway_max_angle_deg: float = 20.0
    # m, largest median distance of the final track to the centreline
    runway_max_offset_m: float = 600.0
    smoothing_xy_m: float = 25.0  # m, spline residual scale (s = N * sigma^2), horizontal
    smoothing_z_m: float = 15.0  # m, spline residual scale (s = N * sigma^2), vertical
    sample_dt: float = 1.0  # s, spacing of the Flight arrays (splines resample anywhere)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
                raise InputError(f"arrival option {f.name} must be a number, got {value!r}")
            try:
                finite = math.isfinite(value)
            except OverflowError:  # an int no float holds
                finite = False
            if not finite:
                raise InputError(f"arrival option {f.name}={value!r} is not finite")
        if (
            not MIN_SAMPLE_DT <= self.sample_dt <= MAX_SAMPLE_DT
        ):  # a flight of an hour at 1e-6 s would be 3.6e9 samples
            raise InputError(
                f"arrival option sample_dt must lie in [{MIN_SAMPLE_DT}, {MAX_SAMPLE_DT:g}] s, "
                f"got {self.sample_dt!r}"
            )
        for name in (
            "max_gap_s",
            "filter_window",
            "sample_dt",
            "final_window_s",
            "smoothing_xy_m",
            "smoothing_z_m",
        ):
            if getattr(self, name) <= 0:
                raise InputError(
                    f"arrival option {name} must be positive, got {getattr(self, name)!r}"
                )
        if self.min_points < 4:
            raise InputError(
                f"arrival option min_points must be >= 4 (cubic splines), got {self.min_points}"
            )
        if self.min_altitude_m >= self.max_altitude_m:
            raise InputError("arrival options: min_altitude_m must be below max_altitude_m")


# Why `clean_states` drops a row, in the order the checks run (each row counts once).
DROP_REASONS = {
    "truncated_last_row": "cut off mid-row at the end of the file",
    "on_ground": "on the ground",
    "missing_value": "without time, position, altitude or icao24",
    "bad_coordinates": "with latitude outside [-90, 90] or longitude outside [-180, 180]",
    "bad_time": "with a time before 1990 or after 2100",
    "duplicate_time": "repeating an aircraft's time",
    "conflicting_time": (
        "conflicting with another copy of an aircraft's time (the copy nearest its track kept)"
    ),
    "stale": "repeating the previous position (stale vectors)",
    "bad_altitude": "with an altitude outside the options' bounds",
}
# corrupt input, not routine filtering
IMPOSSIBLE = ("truncated_last_row", "bad_coordinates", "bad_time", "conflicting_time")


def clean_states_counted(
    states: pd.DataFrame, options: ArrivalOptions = ArrivalOptions()
) -> tuple[pd.DataFrame, dict[str, int]]:
    """`clean_states`, plus how many rows each check dropped ({reason: rows}, `DROP_REASONS`).

    Impossible coordinates and times go before anything is projected: pyproj turns them into
    infinities, and the outlier filter would then throw away the good points around them.
    """
    rows, drops = row_checks(states)
    return sequence_checks(rows, options, drops)


def row_checks(states: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, int]]:
    """The checks of `clean_states` that look at one row alone (on the ground, missing and
    impossible values), rows sorted by aircraft and time: they commute with splitting a table
    into files (`atc_env.data.multifile`)."""
    drops: dict[str, int] = {}
    s = _keep(states, ~states["onground"].to_numpy(dtype=bool), "on_ground", drops)
    finite = np.isfinite(s[["t", "lat", "lon", "alt_m"]].to_numpy(dtype=np.float64)).all(axis=1)
    s = _keep(s, finite & (s["icao24"].to_numpy() != ""), "missing_value", drops)
    lat, lon = s["lat"].to_numpy(), s["lon"].to_numpy()
    s = _keep(s, (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0), "bad_coordinates", drops)
    t = s["t"].to_numpy()
    s = _keep(s, (t >= MIN_TIME_S) & (t < MAX_TIME_S), "bad_time", drops)
    return s.sort_values(["icao24", "t"], kind="stable"), drops


def sequence_checks(
    s: pd.DataFrame, options: ArrivalOptions, drops: dict[str, int]
) -> tuple[pd.DataFrame, dict[str, int]]:
    """The checks that compare a row with the aircraft's previous one, on `row_checks`' output;
    `drops` gains their counts. A row's predecessor counts only within `max_gap_s` (the same
    flight), so rows more than that apart never affect each other."""
    drops = dict(drops)
    s = s[time_copies(s, options, drops)]
    # A stale vector repeats the previous position of the same aircraft: it carries no fix.
    icao = s["icao24"].to_numpy()
    same_flight = (icao[1:] == icao[:-1]) & (np.diff(s["t"].to_numpy()) <= options.max_gap_s)
    same_place = (np.diff(s["lat"].to_numpy()) == 0) & (np.diff(s["lon"].to_numpy()) == 0)
    stale = np.concatenate([np.zeros(min(len(s), 1), dtype=bool), same_flight & same_place])
    s = _keep(s, ~stale, "stale", drops)
    alt = s["alt_m"].to_numpy()
    s = _keep(
        s, (alt >= options.min_altitude_m) & (alt <= options.max_altitude_m), "bad_altitude", drops
    )
    return s.reset_index(drop=True), drops


# Copies of one aircraft's time whose positions span more than this disagree: two receivers of
# one report agree to metres, and within one whole second an aircraft moves at most ~250 m.
COPIES_XY_M = 300.0
COPIES_Z_M = (
    60.0  # m, ... or whose altitudes span more than this (25 ft steps, 1 s of a steep climb)
)
M_PER_DEG = 111_195.0  # m per degree of latitude (mean Earth radius)


def time_copies(s: pd.DataFrame, options: ArrivalOptions, drops: dict[str, int]) -> np.ndarray:
    """Which rows to keep of the copies of an aircraft's time, rows sorted by aircraft and time.

    Copies that agree (within COPIES_XY_M and COPIES_Z_M) are duplicates: the first is kept, the
    others are counted as `duplicate_time` in `drops`. Copies that disagree are resolved by the
    aircraft's track: the rolling median (the outlier filter's, over `filter_window`) of the
    undisputed rows of its flight (its rows without a silence over `max_gap_s`), interpolated to
    the disputed time; the copy nearest it, distances in units of the filter's tolerances, is
    kept (the first copy on a tie). Without an undisputed row within `max_gap_s`, no copy is
    kept. Dropped disputed copies count as `conflicting_time`. A flight is settled by its own
    rows alone, so splitting a table into files (`atc_env.data.multifile`) changes nothing.
    -> (N,) bool
    """
    icao, t = s["icao24"].to_numpy(), s["t"].to_numpy()
    keep = np.ones(len(s), dtype=bool)
    repeat = np.zeros(len(s), dtype=bool)
    repeat[1:] = (icao[1:] == icao[:-1]) & (t[1:] == t[:-1])
    drops["duplicate_time"] = drops["conflicting_time"] = 0
    if not repeat.any():
        return keep
    lat, lon, alt = (s[c].to_numpy(dtype=np.float64) for c in ("lat", "lon", "alt_m"))
    starts = np.flatnonzero(~repeat)  # each group of copies (a row alone is a group of one)
    group = np.cumsum(~repeat) - 1

    def span(v: np.ndarray) -> np.ndarray:
        return (np.maximum.reduceat(v, starts) - np.minimum.reduceat(v, starts))[group]

    lon_span = span(lon)
    xy = (
        np.hypot(span(lat), np.minimum(lon_span, 360.0 - lon_span) * np.cos(np.radians(lat)))
        * M_PER_DEG
    )
    disputed = (xy > COPIES_XY_M) | (span(alt) > COPIES_Z_M)
    keep[repeat & ~disputed] = False
    drops["duplicate_time"] = int((repeat & ~disputed).sum())
    if not disputed.any():
        return keep
    score = np.full(len(s), np.nan)
    undisputed = keep & ~disputed
    # Runs of an aircraft's rows without a silence over max_gap_s (a flight): each is settled alone.
    run = np.concatenate([[True], (icao[1:] != icao[:-1]) | (np.diff(t) > options.max_gap_s)])
    bounds = np.append(np.flatnonzero(run), len(s))
    for a, b in zip(bounds[:-1], bounds[1:]):
        if not disputed[a:b].any():
            continue
        rows = np.arange(a, b)
        ref, hit = rows[undisputed[a:b]], rows[disputed[a:b]]
        if ref.size == 0:
            continue
        w = int(min(options.filter_window, ref.size if ref.size % 2 else ref.size - 1))
        track = [median_filter(v[ref], size=max(w, 1), mode="nearest") for v in (lat, lon, alt)]
        at = [np.interp(t[hit], t[ref], v) for v in track]
        after = np.clip(np.searchsorted(t[ref], t[hit]), 0, ref.size - 1)
        near = np.minimum(
            np.abs(t[ref][after] - t[hit]), np.abs(t[ref][np.maximum(after - 1, 0)] - t[hit])
        )
        east = (lon[hit] - at[1] + 180.0) % 360.0 - 180.0
        dxy = np.hypot(lat[hit] - at[0], east * np.cos(np.radians(lat[hit]))) * M_PER_DEG
        value = (
            dxy / options.position_tolerance_m
            + np.abs(alt[hit] - at[2]) / options.altitude_tolerance_m
        )
        score[hit] = np.where(near <= options.max_gap_s, value, np.nan)
    keep[disputed] = False
    rows = np.flatnonzero(disputed & np.isfinite(score))
    order = rows[
        np.lexsort((score[rows], group[rows]))
    ]  # by group, nearest first (ties: the first copy)
    _, first = np.unique(group[order], return_index=True)
    keep[order[first]] = True
    drops["conflicting_time"] = int((disputed & ~keep).sum())
    return keep


def _keep(
    frame: pd.DataFrame, mask: np.ndarray, reason: str, drops: dict[str, int]
) -> pd.DataFrame:
    drops[reason] = int((~mask).sum())
    return frame[mask]


def clean_states(states: pd.DataFrame, options: ArrivalOptions = ArrivalOptions()) -> pd.DataFrame:
    """Drop on-ground rows, missing and impossible values, duplicates and stale repeated
    positions."""
    return clean_states_counted(states, options)[0]


def describe_drops(rows: int, drops: dict[str, int]) -> str:
    """'of 1,000 rows, 300 dropped: 200 on the ground, 100 ...' (reasons with no rows left out)."""
    parts = [f"{n:,} {DROP_REASONS[r]}" for r, n in drops.items() if n]
    total = sum(drops.values())
    return f"of {rows:,} rows, {total:,} dropped" + (f": {'; '.join(parts)}" if parts else "")


@dataclass(frozen=True)
class LoadReport:
    """What loading a table kept and dropped: the `data` summary prints it, the log says it."""

    source: str
    rows: int  # rows read (a row cut off at the end of the file included)
    drops: dict[str, int]  # rows dropped by `clean_states`, by reason (`DROP_REASONS`)
    examined: int  # flights (icao24 and time gaps) examined
    arrivals: int

    def line(self) -> str:
        return (
            f"{self.source}: {describe_drops(self.rows, self.drops)}; "
            f"{self.examined} flight(s) examined, "
            f"{self.arrivals} complete arrival(s)"
        )
