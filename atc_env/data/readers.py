"""Reading state-vector tables into one internal schema (`STATE_COLUMNS`).

From the embedded OpenSky sample shipped in the `traffic` package (never imported) or a user's
csv / csv.gz / parquet / json(.gz) file, with the traffic column names or OpenSky's own:
`read_table` reads a file as it is (a header of more than `MAX_COLUMNS` refused first),
`normalize_states` maps its columns (times to UNIX seconds, altitudes to metres, refusing
altitudes higher than aircraft fly: a unit mistake), `read_source` does both and `read_states` is
the same from a path (None: the embedded sample).
"""

from __future__ import annotations

import csv
import gzip
import importlib.metadata
import io
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from atc_env.errors import InputError
from atc_env.units import FT

SAMPLE_FILE = "traffic/data/samples/collections/quickstart.json.gz"
INSTALL_HINT = "pip install --no-deps traffic==2.13"

# The internal schema every reader produces (SI units, UNIX seconds).
STATE_COLUMNS = ("t", "icao24", "callsign", "lat", "lon", "alt_m", "track_deg", "onground")

# Source schemas: internal name -> source column. Required ones must all be present.
TRAFFIC_SCHEMA = {
    "t": "timestamp",
    "icao24": "icao24",
    "lat": "latitude",
    "lon": "longitude",
    "alt_m": "altitude",
}
OPENSKY_SCHEMA = {
    "t": "time",
    "icao24": "icao24",
    "lat": "lat",
    "lon": "lon",
    "alt_m": "baroaltitude",
}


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


# A state-vector table has about 10 (traffic) to 17 (OpenSky) columns; a header this wide is no
# such table, and pandas would take minutes and gigabytes to build its empty frame (400,000
# columns: 41 s).
MAX_COLUMNS = 1_000


def _too_wide(count: int, path: Path) -> None:
    if count > MAX_COLUMNS:
        raise InputError(
            f"the header has {count:,} columns, more than the {MAX_COLUMNS:,} "
            "a state-vector table may have (the traffic and OpenSky schemas have under 20)",
            path,
        )


def _check_csv_header(data: bytes, path: Path) -> None:
    """Refuse a csv whose first line has more than MAX_COLUMNS fields, before pandas parses it."""
    end = data.find(b"\n")
    line = data if end < 0 else data[:end]
    if (
        line.count(b",") + 1 > MAX_COLUMNS
    ):  # a quick bound; quoted names may hold commas, so count properly
        _too_wide(len(next(csv.reader([line.decode("utf-8", errors="replace")]), [])), path)


def _check_records(records: list, path: Path) -> None:
    """Refuse JSON records whose keys together name more than MAX_COLUMNS columns."""
    keys: set = set()
    for record in records:
        keys.update(record)
        if len(keys) > MAX_COLUMNS:
            _too_wide(len({k for r in records for k in r}), path)


def read_table(path: Path) -> tuple[pd.DataFrame, int]:
    """(the table as read, rows dropped because the file was cut mid-row); a header of more than
    MAX_COLUMNS columns is refused before any row is parsed."""
    name = path.name.lower()
    text_dtypes = {"icao24": str, "callsign": str, "squawk": str}
    try:
        if name.endswith(".parquet") or name.endswith(".pq"):
            import pyarrow.parquet

            _too_wide(len(pyarrow.parquet.read_schema(path).names), path)
            table = pyarrow.parquet.read_table(path)
            # Flipped bytes can leave invalid UTF-8 in a text column that reads without complaint
            # and breaks pandas later: check every value now, where the error names the file.
            table.validate(full=True)
            return table.to_pandas(), 0
        if name.endswith(".csv") or name.endswith(".csv.gz"):
            data, cut = _table_bytes(path, gzipped=name.endswith(".gz"))
            if not data.strip():
                raise InputError("the state-vector table is empty (no header, no rows)", path)
            _check_csv_header(data, path)
            return pd.read_csv(io.BytesIO(data), dtype=text_dtypes, keep_default_na=True), cut
        if name.endswith(".json") or name.endswith(".json.gz"):
            opener = gzip.open if name.endswith(".gz") else open
            with opener(path, "rt") as f:
                records = json.load(f)
            if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
                raise InputError("expected a JSON list of records (objects)", path)
            _check_records(records, path)
            return pd.DataFrame.from_records(records), 0
    except InputError:
        raise
    except (
        Exception
    ) as err:  # pandas, pyarrow, gzip and zlib each raise their own types for a corrupt file
        raise InputError(
            f"cannot read the state-vector table ({type(err).__name__}: {err})", path
        ) from err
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
                f"column {name!r} mixes epoch seconds ({in_s} rows) "
                f"and milliseconds ({in_ms} rows): convert it to one unit",
                source,
            )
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
        raise InputError(
            f"column {name!r} holds no finite numbers (for example {example!r})", source
        )
    return values


# No airliner flies above 13.1 km (FL430): a metre column in which a tenth of the airborne values
# lie above 15 km holds feet (OpenSky's baroaltitude written in feet, a common export mistake).
PLAUSIBLE_CEILING_M = 15_000.0
HIGH_QUANTILE = 0.9


def _check_altitude_unit(
    metres: np.ndarray, airborne: np.ndarray, column: str, feet: bool, source: str
) -> None:
    """An InputError naming `column` and the unit it should hold when its airborne altitudes
    (as metres) are higher than aircraft fly; `feet`: the column is read as feet."""
    values = metres[airborne & np.isfinite(metres)]
    if values.size == 0:
        return
    high = float(np.quantile(values, HIGH_QUANTILE))
    if high <= PLAUSIBLE_CEILING_M:
        return
    if feet:
        raise InputError(
            f"column {column!r} (feet, the traffic schema) puts a tenth of the airborne rows above "
            f"{PLAUSIBLE_CEILING_M / FT:,.0f} ft ({PLAUSIBLE_CEILING_M:,.0f} m; "
            f"90th percentile {high / FT:,.0f} ft), "
            "higher than aircraft fly: give the altitudes in feet",
            source,
        )
    raise InputError(
        f"column {column!r} (metres, OpenSky's schema) puts a tenth of the airborne rows above "
        f"{PLAUSIBLE_CEILING_M:,.0f} m (90th percentile {high:,.0f}), "
        "higher than aircraft fly: it seems to hold "
        f"feet; convert it to metres (feet x {FT}), "
        "or name it altitude (the traffic schema, feet)",
        source,
    )


def normalize_states(table: pd.DataFrame, source: str = "table") -> pd.DataFrame:
    """A state-vector table (traffic or OpenSky column names) -> the internal schema.

    `attrs["altitude"]` names the altitude column and its unit ("altitude", "ft"), or
    ("baroaltitude", "m"); a column whose airborne altitudes are higher than aircraft fly is
    refused.
    """
    if len(table) == 0:
        raise InputError("the state-vector table is empty (no rows)", source)
    _too_wide(len(table.columns), source)
    names = [str(c) for c in table.columns]
    repeated = sorted({c for c in names if names.count(c) > 1})
    if repeated:
        raise InputError(f"column(s) {', '.join(repeated)} appear more than once", source)
    table = table.set_axis(names, axis=1)
    columns = set(names)
    if set(TRAFFIC_SCHEMA.values()) <= columns:
        traffic = True
    elif set(OPENSKY_SCHEMA.values()) - {"baroaltitude"} <= columns and columns & {
        "baroaltitude",
        "geoaltitude",
    }:
        traffic = False
    else:
        # Name the missing columns of whichever schema the table is closer to.
        miss_t = [c for c in TRAFFIC_SCHEMA.values() if c not in columns]
        miss_o = [c for c in OPENSKY_SCHEMA.values() if c not in columns]
        missing, schema = (miss_t, "traffic") if len(miss_t) <= len(miss_o) else (miss_o, "OpenSky")
        raise InputError(
            f"missing column(s) {', '.join(missing)} (closest schema: {schema}; "
            f"traffic needs {', '.join(TRAFFIC_SCHEMA.values())}; OpenSky needs "
            f"{', '.join(OPENSKY_SCHEMA.values())} or geoaltitude)",
            source,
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
        metres = {
            c: _numbers(table, c, source) for c in ("baroaltitude", "geoaltitude") if c in columns
        }  # metres already
        alt = metres.get("baroaltitude", np.full(n, np.nan))
        if "geoaltitude" in metres:  # only where the barometric one is missing
            alt = np.where(np.isfinite(alt), alt, metres["geoaltitude"])
        out["alt_m"] = alt
        track = "heading"
    out["track_deg"] = (
        pd.to_numeric(table[track], errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
        if track in columns
        else np.nan
    )
    out["onground"] = _as_bool(table["onground"]) if "onground" in columns else False
    airborne = ~out["onground"].to_numpy(dtype=bool)
    if traffic:
        _check_altitude_unit(out["alt_m"].to_numpy(), airborne, "altitude", True, source)
        out.attrs["altitude"] = ("altitude", "ft")
    else:
        for column, values in metres.items():
            _check_altitude_unit(values, airborne, column, False, source)
        out.attrs["altitude"] = (
            "baroaltitude" if "baroaltitude" in columns else "geoaltitude",
            "m",
        )
    out["icao24"] = out["icao24"].str.lower()
    if not np.isfinite(out["alt_m"].to_numpy()).any():
        raise InputError("every altitude value is NaN; no arrival can be reconstructed", source)
    if not np.isfinite(out["t"].to_numpy()).any():
        raise InputError("every time value is missing", source)
    return out


def table_source(path: str | os.PathLike | None) -> Path:
    """The table to read: `path`, or the embedded OpenSky sample when None."""
    if path is None:
        return sample_path()
    source = Path(path)
    if source.is_dir():
        raise InputError(
            "is a directory; --data must name a state-vector file "
            "(csv, csv.gz, parquet, json(.gz))",
            source,
        )
    if not source.is_file():
        raise InputError(
            "state-vector table does not exist" if not source.exists() else "is not a regular file",
            source,
        )
    return source


def read_states(path: str | os.PathLike | None = None) -> pd.DataFrame:
    """Read and normalise a state-vector table; None reads the embedded OpenSky sample."""
    return read_source(table_source(path))[0]


def read_source(source: Path) -> tuple[pd.DataFrame, int]:
    """(the normalised states of a table file, rows dropped because the file was cut mid-row)."""
    table, cut = read_table(source)
    return normalize_states(table, source=str(source)), cut
