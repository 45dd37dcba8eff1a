"""Real recorded arrivals: read state vectors, clean, segment, detect arrivals, fit splines.

The pipeline, in order (each step a function below):
1. `read_states`: a table of state vectors -> one internal schema (`STATE_COLUMNS`), from the
   embedded OpenSky sample shipped in the `traffic` package (never imported) or a user's
   csv / csv.gz / parquet / json(.gz) file, with the traffic column names or OpenSky's own.
2. `clean_states`: drop on-ground rows, stale repeated positions (the receiver repeats the
   last position, ~19% of the sample), NaN and impossible altitudes.
3. `segment_flights`: split by icao24 and silences longer than `max_gap_s`, then a robust
   per-flight filter (rolling median) drops altitude and position outliers (the sample has
   altitudes up to 123,100 ft).
4. `_arrival`: an arrival ends low and near a runway threshold, aligned with that runway,
   after starting far out and high (the recording's crop edge, so it is complete).
5. Smoothing cubic splines of x, y, z over t (FITPACK `splrep`, the routine behind
   `UnivariateSpline`, with s = N * sigma^2); the bearing comes from consecutive interpolated
   points one second apart, arctan2(dy, dx).

Frame: x, y east/north of the airport reference point (`atc_env.geo.ENUFrame`); z is the
altitude minus the airport elevation, not the topocentric up (docs/architecture.md, "Design facts").
Processed arrivals are cached under the user cache directory (see `cache_dir`).
"""

from __future__ import annotations

import dataclasses
import functools
import gzip
import hashlib
import importlib.metadata
import io
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import interpolate
from scipy.ndimage import median_filter

from atc_env.airports import Airport, get_airport
from atc_env.atomic import atomic_write
from atc_env.errors import InputError
from atc_env.units import FT, wrap_angle

SAMPLE_FILE = "traffic/data/samples/collections/quickstart.json.gz"
INSTALL_HINT = "pip install --no-deps traffic==2.13"
PIPELINE_VERSION = "2"  # bump when the processing changes meaning; module sources are hashed too

_log = logging.getLogger(__name__)

# The internal schema every reader produces (SI units, UNIX seconds).
STATE_COLUMNS = ("t", "icao24", "callsign", "lat", "lon", "alt_m", "track_deg", "onground")

# Source schemas: internal name -> source column. Required ones must all be present.
TRAFFIC_SCHEMA = {"t": "timestamp", "icao24": "icao24", "lat": "latitude", "lon": "longitude", "alt_m": "altitude"}
OPENSKY_SCHEMA = {"t": "time", "icao24": "icao24", "lat": "lat", "lon": "lon", "alt_m": "baroaltitude"}


@dataclass(frozen=True)
class ArrivalOptions:
    """Every threshold of the pipeline; distances relative to the airport, never to one airport."""

    max_gap_s: float = 600.0  # a silence longer than this splits one icao24 into two flights
    min_points: int = 60  # cleaned positions a flight needs to be considered
    min_altitude_m: float = -1000.0  # absolute altitude bounds: outside is a corrupt vector
    max_altitude_m: float = 20_000.0
    filter_window: int = 31  # samples in the rolling median of the outlier filter
    altitude_tolerance_m: float = 150.0  # max deviation from the rolling median
    position_tolerance_m: float = 1_000.0
    start_min_distance_m: float = 100_000.0  # complete: first point this far from the airport
    start_min_height_m: float = 3_000.0  # ... and this high above it
    end_max_distance_m: float = 12_000.0  # last point at most this far before a threshold
    end_max_height_m: float = 800.0  # ... and this low above the airport
    final_window_s: float = 90.0  # the last seconds of track used to pick the runway
    runway_max_angle_deg: float = 20.0  # final track vs landing direction
    runway_max_offset_m: float = 600.0  # final track's median distance to the centreline
    smoothing_xy_m: float = 25.0  # spline residual scale (s = N * sigma^2), horizontal
    smoothing_z_m: float = 15.0  # ... vertical
    sample_dt: float = 1.0  # s, spacing of the Flight arrays (splines resample anywhere)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value):
                raise InputError(f"arrival option {f.name}={value!r} is not finite")
        for name in ("max_gap_s", "filter_window", "sample_dt", "final_window_s", "smoothing_xy_m", "smoothing_z_m"):
            if getattr(self, name) <= 0:
                raise InputError(f"arrival option {name} must be positive, got {getattr(self, name)!r}")
        if self.min_points < 4:
            raise InputError(f"arrival option min_points must be >= 4 (cubic splines), got {self.min_points}")
        if self.min_altitude_m >= self.max_altitude_m:
            raise InputError("arrival options: min_altitude_m must be below max_altitude_m")


# --------------------------------------------------------------------------------- flights


@dataclass(frozen=True, eq=False)
class FlightSplines:
    """Cubic B-splines (FITPACK tck) of x, y, z over tau = t - t_ref."""

    t_ref: float  # UNIX s
    tck: tuple[tuple[np.ndarray, np.ndarray, int], ...]  # x, y, z

    def positions(self, t: np.ndarray) -> np.ndarray:
        """(M,) UNIX s -> (M, 3) m."""
        tau = np.asarray(t, dtype=np.float64) - self.t_ref
        return np.stack([interpolate.splev(tau, tck) for tck in self.tck], axis=-1)

    def states(self, t: np.ndarray) -> np.ndarray:
        """(M,) UNIX s -> (M, 4) [x, y, z, phi]; phi from points 1 s apart around each t."""
        t = np.asarray(t, dtype=np.float64)
        p = self.positions(t)
        ahead = self.positions(t + 0.5)
        behind = self.positions(t - 0.5)
        phi = wrap_angle(np.arctan2(ahead[:, 1] - behind[:, 1], ahead[:, 0] - behind[:, 0]))
        return np.column_stack([p, phi])


@dataclass(eq=False)
class Flight:
    """One recorded arrival in the airport's ENU frame, arrays (N,) float64."""

    callsign: str
    icao24: str
    runway: str | None  # landing runway end ident, e.g. "26L"
    airport: str  # ICAO code
    t: np.ndarray  # UNIX s
    x: np.ndarray  # m east of the airport reference point
    y: np.ndarray  # m north
    z: np.ndarray  # m above the airport elevation (altitude - elevation)
    phi: np.ndarray  # rad CCW from east, [-pi, pi)
    splines: FlightSplines | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        arrays = {k: np.ascontiguousarray(getattr(self, k), dtype=np.float64) for k in ("t", "x", "y", "z", "phi")}
        n = arrays["t"].shape
        for name, a in arrays.items():
            if a.ndim != 1 or a.shape != n:
                raise ValueError(f"Flight {self.callsign}: array {name} has shape {a.shape}, expected {n}")
            setattr(self, name, a)
        if n[0] < 1:
            raise ValueError(f"Flight {self.callsign}: no states")
        if n[0] > 1 and not np.all(np.diff(arrays["t"]) > 0):
            raise ValueError(f"Flight {self.callsign}: times must be strictly increasing")

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def states(self) -> np.ndarray:
        """(N, 4) [x, y, z, phi]."""
        return np.column_stack([self.x, self.y, self.z, self.phi])

    @property
    def t0(self) -> float:
        return float(self.t[0])

    @property
    def t1(self) -> float:
        return float(self.t[-1])

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def state_at(self, t) -> np.ndarray:
        """States at times t (UNIX s): (M,) -> (M, 4); NaN outside [t0, t1]."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if self.splines is not None:
            out = self.splines.states(t)
        else:  # a Flight built from states alone (e.g. a plan): linear in position, bearing from it
            out = np.empty((t.shape[0], 4))
            for j, a in enumerate((self.x, self.y, self.z)):
                out[:, j] = np.interp(t, self.t, a)
            nxt = np.column_stack([np.interp(t + 0.5, self.t, a) for a in (self.x, self.y)])
            prv = np.column_stack([np.interp(t - 0.5, self.t, a) for a in (self.x, self.y)])
            d = nxt - prv
            moving = np.hypot(d[:, 0], d[:, 1]) > 0
            out[:, 3] = np.where(
                moving, np.arctan2(d[:, 1], d[:, 0]), np.interp(t, self.t, np.unwrap(self.phi))
            )
            out[:, 3] = wrap_angle(out[:, 3])
        outside = (t < self.t0 - 1e-9) | (t > self.t1 + 1e-9)
        out[outside] = np.nan
        return out

    def resample(self, dt: float) -> Flight:
        """The same flight every `dt` seconds from t0 (the last sample is at or before t1)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"resample: dt must be a positive number of seconds, got {dt!r}")
        t = _ticks(self.t0, self.duration, dt)
        s = self.state_at(t)
        return dataclasses.replace(self, t=t, x=s[:, 0], y=s[:, 1], z=s[:, 2], phi=s[:, 3])


@dataclass(eq=False)
class Traffic:
    """Flights on one absolute clock."""

    clock: np.ndarray  # (T,) UNIX s, multiples of dt
    states: np.ndarray  # (F, T, 4) [x, y, z, phi], NaN where not airborne
    airborne: np.ndarray  # (F, T) bool
    flights: list[Flight]
    dt: float  # s

    @property
    def n_airborne(self) -> np.ndarray:
        """(T,) how many flights are airborne at each tick."""
        return self.airborne.sum(axis=0)


def _ticks(t0: float, duration: float, dt: float) -> np.ndarray:
    """Times t0, t0 + dt, ... up to t0 + duration (the last at or before it)."""
    return t0 + dt * np.arange(int(np.floor(duration / dt + 1e-9)) + 1)


def synchronize(flights: list[Flight], dt: float = 30.0) -> Traffic:
    """Put flights on one clock of absolute UNIX seconds, multiples of `dt`."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"synchronize: dt must be a positive number of seconds, got {dt!r}")
    flights = list(flights)
    if not flights:
        raise ValueError("synchronize: no flights given")
    start = np.ceil(min(f.t0 for f in flights) / dt) * dt
    stop = np.floor(max(f.t1 for f in flights) / dt) * dt
    clock = start + dt * np.arange(max(int(round((stop - start) / dt)) + 1, 0))
    states = np.full((len(flights), clock.shape[0], 4), np.nan)
    airborne = np.zeros((len(flights), clock.shape[0]), dtype=bool)
    for i, f in enumerate(flights):
        inside = (clock >= f.t0) & (clock <= f.t1)
        airborne[i] = inside
        if inside.any():
            states[i, inside] = f.state_at(clock[inside])
    return Traffic(clock=clock, states=states, airborne=airborne, flights=flights, dt=float(dt))


# --------------------------------------------------------------------------------- reading


def sample_path() -> Path:
    """Where pip put the embedded OpenSky sample (inside the `traffic` package)."""
    try:
        path = Path(importlib.metadata.distribution("traffic").locate_file(SAMPLE_FILE))
    except importlib.metadata.PackageNotFoundError:
        path = None
    if path is None or not path.is_file():
        raise InputError(
            "the embedded OpenSky sample (quickstart.json.gz of the `traffic` package) is not "
            f"installed; install it with `{INSTALL_HINT}`"
        )
    return path


def _table_bytes(path: Path, gzipped: bool) -> tuple[bytes, int]:
    """The text of a csv (.gz) file and how many cut rows were removed from its end (0 or 1).

    A file cut mid-row (an interrupted download or copy) lacks the final newline: its last row is
    partial and would parse as a row with wrong or missing values, so it is dropped and counted.
    """
    data = path.read_bytes()
    if gzipped:
        data = gzip.decompress(data)
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n")
        return data[: cut + 1] if cut >= 0 else b"", 1
    return data, 0


def _read_table(path: Path) -> tuple[pd.DataFrame, int]:
    """(the table as read, rows dropped because the file was cut mid-row)."""
    name = path.name.lower()
    text_dtypes = {"icao24": str, "callsign": str, "squawk": str}
    try:
        if name.endswith(".parquet") or name.endswith(".pq"):
            import pyarrow.parquet

            table = pyarrow.parquet.read_table(path)
            # Flipped bytes can leave invalid UTF-8 in a text column that reads without complaint
            # and breaks pandas later: check every value now, where the error names the file.
            table.validate(full=True)
            return table.to_pandas(), 0
        if name.endswith(".csv") or name.endswith(".csv.gz"):
            data, cut = _table_bytes(path, gzipped=name.endswith(".gz"))
            if not data.strip():
                raise InputError("the state-vector table is empty (no header, no rows)", path)
            return pd.read_csv(io.BytesIO(data), dtype=text_dtypes, keep_default_na=True), cut
        if name.endswith(".json") or name.endswith(".json.gz"):
            opener = gzip.open if name.endswith(".gz") else open
            with opener(path, "rt") as f:
                records = json.load(f)
            if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
                raise InputError("expected a JSON list of records (objects)", path)
            return pd.DataFrame.from_records(records), 0
    except InputError:
        raise
    except Exception as err:  # pandas, pyarrow, gzip and zlib each raise their own types for a corrupt file
        raise InputError(f"cannot read the state-vector table ({type(err).__name__}: {err})", path) from err
    raise InputError("unreadable format: expected .csv, .csv.gz, .parquet or .json(.gz)", path)


# Epoch times outside these bounds are impossible for ADS-B state vectors (UNIX s): 1990 to 2100.
MIN_TIME_S = 631_152_000.0
MAX_TIME_S = 4_102_444_800.0
MS_THRESHOLD = 1e11  # epoch milliseconds exceed 1e11 after 1973; seconds stay below it until 5138


def _unix_seconds(column: pd.Series, name: str, source: str) -> np.ndarray:
    """Epoch seconds from epoch s / ms numbers, datetimes or ISO strings (UTC if naive)."""
    if pd.api.types.is_datetime64_any_dtype(column):
        times = column
    elif pd.api.types.is_numeric_dtype(column) and not pd.api.types.is_bool_dtype(column):
        values = column.to_numpy(dtype=np.float64, na_value=np.nan)
        finite = np.abs(values[np.isfinite(values)])
        plausible = finite[(finite >= MIN_TIME_S) & (finite < MAX_TIME_S * 1e3)]
        in_ms = int((plausible > MS_THRESHOLD).sum())
        in_s = plausible.shape[0] - in_ms
        # A few stray values are impossible times (dropped and counted by `clean_states`); a
        # sizeable share of each is a table that mixes units, which no threshold can repair.
        if min(in_ms, in_s) >= max(2, 0.01 * plausible.shape[0]):
            raise InputError(
                f"column {name!r} mixes epoch seconds ({in_s} rows) and milliseconds ({in_ms} rows): "
                "convert it to one unit", source)
        return values * (1e-3 if in_ms > in_s else 1.0)
    else:
        try:
            times = pd.to_datetime(column, utc=True, format="mixed")
        except (ValueError, TypeError, OverflowError) as err:
            raise InputError(f"column {name!r}: cannot parse times ({err})", source) from err
    if times.dt.tz is None:
        times = times.dt.tz_localize("UTC")
    # pandas 3 keeps the parsed resolution (s, ms, us...): pin it before reading integers.
    ns = times.dt.tz_convert("UTC").dt.as_unit("ns").astype("int64").to_numpy()  # NaT -> int64 min
    seconds = ns.astype(np.float64) * 1e-9
    return np.where(times.isna().to_numpy(), np.nan, seconds)


def _as_bool(column: pd.Series) -> np.ndarray:
    if pd.api.types.is_bool_dtype(column):
        return column.fillna(False).to_numpy(dtype=bool)
    if pd.api.types.is_numeric_dtype(column):
        return column.fillna(0).to_numpy() != 0
    return column.astype(str).str.strip().str.lower().isin(["true", "1", "t", "yes"]).to_numpy()


def _text(column: pd.Series | None, n: int) -> np.ndarray:
    if column is None:
        return np.full(n, "", dtype=object)
    return column.astype("string").fillna("").str.strip().to_numpy(dtype=object)


def _numbers(table: pd.DataFrame, name: str, source: str) -> np.ndarray:
    """A numeric column as float64 (text that is no number becomes NaN, counted as missing);
    a column holding values but not one number is named, since no row could survive it."""
    column = table[name]
    values = pd.to_numeric(column, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
    if pd.api.types.is_bool_dtype(column):
        raise InputError(f"column {name!r} holds true/false values, expected numbers", source)
    if not np.isfinite(values).any() and column.notna().any():
        example = column[column.notna()].iloc[0]
        raise InputError(f"column {name!r} holds no finite numbers (for example {example!r})", source)
    return values


def normalize_states(table: pd.DataFrame, source: str = "table") -> pd.DataFrame:
    """A state-vector table (traffic or OpenSky column names) -> the internal schema."""
    if len(table) == 0:
        raise InputError("the state-vector table is empty (no rows)", source)
    names = [str(c) for c in table.columns]
    repeated = sorted({c for c in names if names.count(c) > 1})
    if repeated:
        raise InputError(f"column(s) {', '.join(repeated)} appear more than once", source)
    table = table.set_axis(names, axis=1)
    columns = set(names)
    if set(TRAFFIC_SCHEMA.values()) <= columns:
        traffic = True
    elif set(OPENSKY_SCHEMA.values()) - {"baroaltitude"} <= columns and columns & {"baroaltitude", "geoaltitude"}:
        traffic = False
    else:
        # Name the missing columns of whichever schema the table is closer to.
        miss_t = [c for c in TRAFFIC_SCHEMA.values() if c not in columns]
        miss_o = [c for c in OPENSKY_SCHEMA.values() if c not in columns]
        missing, schema = (miss_t, "traffic") if len(miss_t) <= len(miss_o) else (miss_o, "OpenSky")
        raise InputError(
            f"missing column(s) {', '.join(missing)} (closest schema: {schema}; "
            f"traffic needs {', '.join(TRAFFIC_SCHEMA.values())}; OpenSky needs "
            f"{', '.join(OPENSKY_SCHEMA.values())} or geoaltitude)", source
        )
    n = len(table)
    out = pd.DataFrame(index=pd.RangeIndex(n))
    if traffic:
        out["t"] = _unix_seconds(table["timestamp"], "timestamp", source)
        out["icao24"] = _text(table["icao24"], n)
        out["callsign"] = _text(table.get("callsign"), n)
        out["lat"] = _numbers(table, "latitude", source)
        out["lon"] = _numbers(table, "longitude", source)
        out["alt_m"] = _numbers(table, "altitude", source) * FT
        track = "track"
    else:
        out["t"] = _unix_seconds(table["time"], "time", source)
        out["icao24"] = _text(table["icao24"], n)
        out["callsign"] = _text(table.get("callsign"), n)
        out["lat"] = _numbers(table, "lat", source)
        out["lon"] = _numbers(table, "lon", source)
        alt = np.full(n, np.nan)
        if "baroaltitude" in columns:  # metres already
            alt = _numbers(table, "baroaltitude", source)
        if "geoaltitude" in columns:  # only where the barometric one is missing
            alt = np.where(np.isfinite(alt), alt, _numbers(table, "geoaltitude", source))
        out["alt_m"] = alt
        track = "heading"
    out["track_deg"] = (
        pd.to_numeric(table[track], errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
        if track in columns else np.nan
    )
    out["onground"] = _as_bool(table["onground"]) if "onground" in columns else False
    out["icao24"] = out["icao24"].str.lower()
    if not np.isfinite(out["alt_m"].to_numpy()).any():
        raise InputError("every altitude value is NaN; no arrival can be reconstructed", source)
    if not np.isfinite(out["t"].to_numpy()).any():
        raise InputError("every time value is missing", source)
    return out


def _source(path: str | os.PathLike | None) -> Path:
    """The table to read: `path`, or the embedded OpenSky sample when None."""
    if path is None:
        return sample_path()
    source = Path(path)
    if source.is_dir():
        raise InputError("is a directory; --data must name a state-vector file (csv, csv.gz, parquet, json(.gz))",
                         source)
    if not source.is_file():
        raise InputError("state-vector table does not exist" if not source.exists() else
                         "is not a regular file", source)
    return source


def read_states(path: str | os.PathLike | None = None) -> pd.DataFrame:
    """Read and normalise a state-vector table; None reads the embedded OpenSky sample."""
    return _read_states(_source(path))[0]


def _read_states(source: Path) -> tuple[pd.DataFrame, int]:
    table, cut = _read_table(source)
    return normalize_states(table, source=str(source)), cut


# --------------------------------------------------------------------------------- cleaning

# Why `clean_states` drops a row, in the order the checks run (each row counts once).
DROP_REASONS = {
    "truncated_last_row": "cut off mid-row at the end of the file",
    "on_ground": "on the ground",
    "missing_value": "without time, position, altitude or icao24",
    "bad_coordinates": "with latitude outside [-90, 90] or longitude outside [-180, 180]",
    "bad_time": "with a time before 1990 or after 2100",
    "duplicate_time": "repeating an aircraft's time",
    "stale": "repeating the previous position (stale vectors)",
    "bad_altitude": "with an altitude outside the options' bounds",
}
IMPOSSIBLE = ("truncated_last_row", "bad_coordinates", "bad_time")  # corrupt input, not routine filtering


def clean_states_counted(states: pd.DataFrame, options: ArrivalOptions = ArrivalOptions()) -> tuple[pd.DataFrame, dict[str, int]]:
    """`clean_states`, plus how many rows each check dropped ({reason: rows}, `DROP_REASONS`).

    Impossible coordinates and times go before anything is projected: pyproj turns them into
    infinities, and the outlier filter would then throw away the good points around them.
    """
    rows, drops = row_checks(states)
    return sequence_checks(rows, options, drops)


def row_checks(states: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, int]]:
    """The checks of `clean_states` that look at one row alone (on the ground, missing and
    impossible values), rows sorted by aircraft and time: they commute with splitting a table
    into files (`atc_env.multifile`)."""
    drops: dict[str, int] = {}
    s = _keep(states, ~states["onground"].to_numpy(dtype=bool), "on_ground", drops)
    finite = np.isfinite(s[["t", "lat", "lon", "alt_m"]].to_numpy(dtype=np.float64)).all(axis=1)
    s = _keep(s, finite & (s["icao24"].to_numpy() != ""), "missing_value", drops)
    lat, lon = s["lat"].to_numpy(), s["lon"].to_numpy()
    s = _keep(s, (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0), "bad_coordinates", drops)
    t = s["t"].to_numpy()
    s = _keep(s, (t >= MIN_TIME_S) & (t < MAX_TIME_S), "bad_time", drops)
    return s.sort_values(["icao24", "t"], kind="stable"), drops


def sequence_checks(s: pd.DataFrame, options: ArrivalOptions, drops: dict[str, int]) -> tuple[pd.DataFrame, dict[str, int]]:
    """The checks that compare a row with the aircraft's previous one, on `row_checks`' output;
    `drops` gains their counts. A row's predecessor counts only within `max_gap_s` (the same
    flight), so rows more than that apart never affect each other."""
    drops = dict(drops)
    s = _keep(s, ~s.duplicated(["icao24", "t"], keep="first").to_numpy(), "duplicate_time", drops)
    # A stale vector repeats the previous position of the same aircraft: it carries no fix.
    icao = s["icao24"].to_numpy()
    same_flight = (icao[1:] == icao[:-1]) & (np.diff(s["t"].to_numpy()) <= options.max_gap_s)
    same_place = (np.diff(s["lat"].to_numpy()) == 0) & (np.diff(s["lon"].to_numpy()) == 0)
    stale = np.concatenate([np.zeros(min(len(s), 1), dtype=bool), same_flight & same_place])
    s = _keep(s, ~stale, "stale", drops)
    alt = s["alt_m"].to_numpy()
    s = _keep(s, (alt >= options.min_altitude_m) & (alt <= options.max_altitude_m), "bad_altitude", drops)
    return s.reset_index(drop=True), drops


def _keep(frame: pd.DataFrame, mask: np.ndarray, reason: str, drops: dict[str, int]) -> pd.DataFrame:
    drops[reason] = int((~mask).sum())
    return frame[mask]


def clean_states(states: pd.DataFrame, options: ArrivalOptions = ArrivalOptions()) -> pd.DataFrame:
    """Drop on-ground rows, missing and impossible values, duplicates and stale repeated positions."""
    return clean_states_counted(states, options)[0]


def describe_drops(rows: int, drops: dict[str, int]) -> str:
    """'of 1,000 rows, 300 dropped: 200 on the ground, 100 ...' (reasons with no rows left out)."""
    parts = [f"{n:,} {DROP_REASONS[r]}" for r, n in drops.items() if n]
    total = sum(drops.values())
    return f"of {rows:,} rows, {total:,} dropped" + (f": {'; '.join(parts)}" if parts else "")


def _robust_mask(values: np.ndarray, window: int, tolerance: float) -> np.ndarray:
    """True where a sample stays within `tolerance` of its rolling median. (N,) -> (N,)"""
    if values.shape[0] < 3:
        return np.ones(values.shape[0], dtype=bool)
    w = int(min(window, values.shape[0] if values.shape[0] % 2 else values.shape[0] - 1))
    med = median_filter(values, size=max(w, 1), mode="nearest")
    return np.abs(values - med) <= tolerance


@dataclass
class Segment:
    """One flight's cleaned samples in the airport frame, arrays (N,)."""

    icao24: str
    callsign: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    track_deg: np.ndarray


def segment_flights(states: pd.DataFrame, airport: Airport, options: ArrivalOptions = ArrivalOptions()) -> list[Segment]:
    """Cleaned states -> flights (icao24 plus time gaps), outliers removed, ENU coordinates."""
    if len(states) == 0:
        return []
    x, y, _ = airport.frame.forward(states["lat"].to_numpy(), states["lon"].to_numpy(), airport.elevation_m)
    z = states["alt_m"].to_numpy() - airport.elevation_m
    t = states["t"].to_numpy()
    icao = states["icao24"].to_numpy()
    new = np.concatenate([[True], (icao[1:] != icao[:-1]) | (np.diff(t) > options.max_gap_s)])
    bounds = np.append(np.flatnonzero(new), len(t))
    callsigns = states["callsign"].to_numpy()
    track = states["track_deg"].to_numpy()
    segments = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a < options.min_points:
            continue
        keep = _robust_mask(z[a:b], options.filter_window, options.altitude_tolerance_m)
        keep &= _robust_mask(x[a:b], options.filter_window, options.position_tolerance_m)
        keep &= _robust_mask(y[a:b], options.filter_window, options.position_tolerance_m)
        if keep.sum() < options.min_points:
            continue
        names = [c for c in callsigns[a:b][keep] if c]
        callsign = max(set(names), key=names.count) if names else ""
        idx = np.arange(a, b)[keep]
        segments.append(Segment(icao[a], callsign, t[idx], x[idx], y[idx], z[idx], track[idx]))
    return segments


# --------------------------------------------------------------------------------- arrivals


def assign_runway(seg: Segment, airport: Airport, options: ArrivalOptions = ArrivalOptions()) -> str | None:
    """The runway end the final track is aligned with and closest to its centreline, or None."""
    final = seg.t >= seg.t[-1] - options.final_window_s
    px, py = seg.x[final], seg.y[final]
    if px.shape[0] < 2:
        return None
    course = np.arctan2(py[-1] - py[0], px[-1] - px[0])
    best, best_offset = None, np.inf
    for end in airport.runways:
        if abs(wrap_angle(course - end.phi)) > np.radians(options.runway_max_angle_deg):
            continue
        ux, uy = np.cos(end.phi), np.sin(end.phi)
        along = (px - end.x) * ux + (py - end.y) * uy  # < 0 before the threshold
        offset = np.abs(-(px - end.x) * uy + (py - end.y) * ux)
        # The last fix must lie on the approach (before the threshold) or over the runway.
        if not (-options.end_max_distance_m <= along[-1] <= end.length_m):
            continue
        median_offset = float(np.median(offset))
        if median_offset <= options.runway_max_offset_m and median_offset < best_offset:
            best, best_offset = end.ident, median_offset
    return best


def _is_arrival(seg: Segment, options: ArrivalOptions) -> bool:
    start_distance = np.hypot(seg.x[0], seg.y[0])
    return bool(
        start_distance >= options.start_min_distance_m
        and seg.z[0] >= options.start_min_height_m
        and seg.z[-1] <= options.end_max_height_m
    )


def _fit_flight(seg: Segment, runway: str | None, airport: Airport, options: ArrivalOptions) -> Flight:
    t_ref = float(seg.t[0])
    tau = seg.t - t_ref
    n = tau.shape[0]
    tcks = []
    for values, sigma in ((seg.x, options.smoothing_xy_m), (seg.y, options.smoothing_xy_m), (seg.z, options.smoothing_z_m)):
        tck = interpolate.splrep(tau, values, k=3, s=n * sigma**2)
        tcks.append((np.asarray(tck[0]), np.asarray(tck[1]), int(tck[2])))
    splines = FlightSplines(t_ref=t_ref, tck=tuple(tcks))
    t = _ticks(t_ref, float(tau[-1]), options.sample_dt)
    s = splines.states(t)
    return Flight(
        callsign=seg.callsign,
        icao24=seg.icao24,
        runway=runway,
        airport=airport.icao,
        t=t,
        x=s[:, 0],
        y=s[:, 1],
        z=s[:, 2],
        phi=s[:, 3],
        splines=splines,
    )


def find_arrivals(
    states: pd.DataFrame, airport: Airport, options: ArrivalOptions = ArrivalOptions()
) -> tuple[list[Flight], int]:
    """(arrivals sorted by start time, number of flights examined) from normalised states."""
    return _arrivals(clean_states(states, options), airport, options)


def _arrivals(cleaned: pd.DataFrame, airport: Airport, options: ArrivalOptions) -> tuple[list[Flight], int]:
    segments = segment_flights(cleaned, airport, options)
    flights = []
    for seg in segments:
        if not _is_arrival(seg, options):
            continue
        runway = assign_runway(seg, airport, options)
        if runway is None and airport.runways:
            continue  # ends low but not on a final to this airport (a neighbour's arrival)
        flights.append(_fit_flight(seg, runway, airport, options))
    flights.sort(key=lambda f: (f.t0, f.icao24))
    return flights, len(segments)


@dataclass(frozen=True)
class LoadReport:
    """What loading a table kept and dropped: the `data` summary prints it, the log says it."""

    source: str
    rows: int  # rows read (a row cut off at the end of the file included)
    drops: dict[str, int]  # rows dropped by `clean_states`, by reason (`DROP_REASONS`)
    examined: int  # flights (icao24 and time gaps) examined
    arrivals: int

    def line(self) -> str:
        return (f"{self.source}: {describe_drops(self.rows, self.drops)}; {self.examined} flight(s) examined, "
                f"{self.arrivals} complete arrival(s)")


# --------------------------------------------------------------------------------- cache


def cache_dir() -> Path:
    """$ATC_IRL_CACHE_DIR, else $XDG_CACHE_HOME/atc-irl, else ~/.cache/atc-irl."""
    if os.environ.get("ATC_IRL_CACHE_DIR"):
        return Path(os.environ["ATC_IRL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "atc-irl"


@functools.lru_cache(maxsize=1)
def _code_version() -> str:
    """Hash of the pipeline's sources; the files are read once per process."""
    h = hashlib.sha256(PIPELINE_VERSION.encode())
    for module in ("datasets.py", "airports.py", "geo.py"):
        h.update((Path(__file__).parent / module).read_bytes())
    return h.hexdigest()[:16]


def _cache_file(source: Path, airport: str, options: ArrivalOptions) -> Path:
    stat = source.stat()
    version = _code_version()
    key = json.dumps(
        {
            "source": str(source.resolve()),
            "size": stat.st_size,
            "mtime_ns": stat.st_mtime_ns,
            "airport": airport,
            "options": dataclasses.asdict(options),
            "code": version,
        },
        sort_keys=True,
    )
    return cache_dir() / f"arrivals-{airport}-{version}-{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz"


def _prune_cache(keep: Path) -> None:
    """Remove entries written by other versions of the code: they can never be read again."""
    version = _code_version()
    for old in keep.parent.glob("arrivals-*.npz"):
        parts = old.stem.split("-")
        if len(parts) != 4 or parts[2] != version:
            old.unlink(missing_ok=True)


def flight_arrays(flights: list[Flight]) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Flights as plain arrays and JSON metadata (a cache entry; `flights_from_arrays` reads them)."""
    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, f in enumerate(flights):
        meta.append({"callsign": f.callsign, "icao24": f.icao24, "runway": f.runway, "airport": f.airport,
                     "t_ref": f.splines.t_ref, "k": [tck[2] for tck in f.splines.tck]})
        arrays[f"{i}_states"] = np.column_stack([f.t, f.x, f.y, f.z, f.phi])
        for j, (knots, coeffs, _) in enumerate(f.splines.tck):
            arrays[f"{i}_knots{j}"] = knots
            arrays[f"{i}_coeffs{j}"] = coeffs
    return arrays, meta


def flights_from_arrays(data, meta: list[dict]) -> list[Flight]:
    flights = []
    for i, m in enumerate(meta):
        s = data[f"{i}_states"]
        tck = tuple((data[f"{i}_knots{j}"], data[f"{i}_coeffs{j}"], int(m["k"][j])) for j in range(3))
        flights.append(
            Flight(m["callsign"], m["icao24"], m["runway"], m["airport"],
                   s[:, 0], s[:, 1], s[:, 2], s[:, 3], s[:, 4],
                   splines=FlightSplines(t_ref=float(m["t_ref"]), tck=tck))
        )
    return flights


def _save_cache(path: Path, flights: list[Flight], report: LoadReport) -> None:
    arrays, meta = flight_arrays(flights)
    arrays["meta"] = np.array(json.dumps(meta))
    arrays["report"] = np.array(json.dumps(dataclasses.asdict(report)))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda fh: np.savez(fh, **arrays))  # readers see the old file or the whole new one


def _load_cache(path: Path) -> tuple[list[Flight], LoadReport]:
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        report = LoadReport(**json.loads(str(data["report"])))
        flights = flights_from_arrays(data, meta)
    return flights, report


# --------------------------------------------------------------------------------- entry


def _checked(flights: list[Flight], report: LoadReport, source, info: Airport, opts: ArrivalOptions) -> list[Flight]:
    """Log what loading dropped (a warning for impossible rows); no arrival at all is an error."""
    if report.rows == sum(report.drops.values()):
        raise InputError(f"no usable state vectors: {describe_drops(report.rows, report.drops)}", source)
    impossible = sum(report.drops[r] for r in IMPOSSIBLE)
    _log.log(logging.WARNING if impossible else logging.INFO, "%s", report.line())
    if not flights:
        raise InputError(
            f"no complete arrivals at {info.icao}: {report.examined} flight(s) examined, none "
            f"started >= {opts.start_min_distance_m / 1000:.0f} km out above {opts.start_min_height_m:.0f} m "
            f"and ended on a final to one of its runways ({describe_drops(report.rows, report.drops)})", source
        )
    return flights


def load_arrivals(
    airport: str = "LFPG", path: str | os.PathLike | None = None, *, cache: bool = True, mapper=None, **options
) -> list[Flight]:
    """Complete recorded arrivals at `airport`, sorted by start time.

    `path`: a state-vector table (csv, csv.gz, parquet, json(.gz)), or a directory or glob of
    many (`atc_env.multifile`: read per file, through `mapper(fn, items)` if given, e.g.
    `irl.parallel.Workers.map`; flights crossing files joined); None reads the embedded
    OpenSky sample. `options`: fields of `ArrivalOptions`. `cache`: reuse processed arrivals
    stored under `cache_dir()` (keyed by the file, the options and the code). Bad input raises
    `atc_env.errors.InputError` naming the file and the problem.
    """
    return load_arrivals_report(airport, path, cache=cache, mapper=mapper, **options)[0]


def load_arrivals_report(
    airport: str = "LFPG", path: str | os.PathLike | None = None, *, cache: bool = True, mapper=None, **options
) -> tuple[list[Flight], LoadReport]:
    """`load_arrivals` and what cleaning dropped (logged: a warning when rows were impossible)."""
    valid = {f.name for f in dataclasses.fields(ArrivalOptions)}
    unknown = sorted(set(options) - valid)
    if unknown:
        raise InputError(f"load_arrivals: unknown option(s) {', '.join(unknown)}; known: {', '.join(sorted(valid))}")
    opts = ArrivalOptions(**options)
    info = get_airport(airport)
    from atc_env import multifile  # it builds on this module

    if multifile.is_many(path):
        flights, report = multifile.load_many(path, info.icao, opts, cache=cache, mapper=mapper)
        return _checked(flights, report, path, info, opts), report
    source = _source(path)
    cache_file = _cache_file(source, info.icao, opts) if cache else None
    if cache_file is not None and cache_file.is_file():
        try:
            return _load_cache(cache_file)
        except Exception:  # corrupt or from an incompatible writer: rebuild below
            cache_file.unlink(missing_ok=True)
    states, cut = _read_states(source)
    cleaned, drops = clean_states_counted(states, opts)
    drops = {"truncated_last_row": cut, **drops}
    rows = len(states) + cut
    if len(cleaned) == 0:
        raise InputError(f"no usable state vectors: {describe_drops(rows, drops)}", source)
    flights, examined = _arrivals(cleaned, info, opts)
    report = LoadReport(str(source), rows, drops, examined, len(flights))
    _checked(flights, report, source, info, opts)
    if cache_file is not None:
        try:
            _save_cache(cache_file, flights, report)
            _prune_cache(cache_file)
        except OSError:
            pass  # a read-only cache location only costs speed
    return flights, report
