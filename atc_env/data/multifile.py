"""Many state-vector files read as one table: a directory or a glob (a month of hourly OpenSky
tables).

Each file is read, normalised and checked on its own (in parallel when the caller passes a
`mapper`; `atc_env` itself starts no processes), and its arrivals are found there too, except for
aircraft that may continue into another file: an aircraft's rows within `max_gap_s` of the
file's first or last time ("edge" runs) stay as checked rows, and the edge rows of all files are
joined and go through the same checks, segmentation and fit as one table's rows would. So the
arrivals equal those of the files concatenated into one table (tested on the real sample split
by the hour), provided no two files overlap in time; if two do, every row is an edge row (the
same result, without the per-file saving).

A file's part (its interior arrivals, its edge rows and its counts) is cached under
`atc_env.data.cache.cache_dir()`, keyed by the file's path, size and modification time, the
airport, the options and the code: adding a day reads and fits only that day's files, and a file
that changes is read again.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from atc_env.atomic import atomic_write
from atc_env.data import readers
from atc_env.data.airports import Airport, get_airport
from atc_env.data.cache import cache_dir, cached, code_version, flight_arrays, flights_from_arrays
from atc_env.data.cleaning import (
    DROP_REASONS,
    ArrivalOptions,
    LoadReport,
    row_checks,
    sequence_checks,
)
from atc_env.data.detect import arrivals_of
from atc_env.errors import InputError

TABLE_SUFFIXES = (".csv", ".csv.gz", ".parquet", ".pq", ".json", ".json.gz")
Mapper = Callable[[Callable, list], list]  # (fn(item, shared), items) -> [results in input order]


def is_many(path) -> bool:
    """Whether `--data` names many files: a directory or a glob pattern."""
    return path is not None and (Path(path).is_dir() or glob.has_magic(str(path)))


def table_files(path) -> list[Path]:
    """The state-vector files of a directory (its tables, not recursive) or a glob, sorted by
    name."""
    text = str(path)
    if Path(path).is_dir():
        files = [
            p
            for p in Path(path).iterdir()
            if p.is_file() and p.name.lower().endswith(TABLE_SUFFIXES)
        ]
        if not files:
            raise InputError(f"holds no state-vector files ({', '.join(TABLE_SUFFIXES)})", path)
    else:
        files = [Path(p) for p in glob.glob(text, recursive=True) if Path(p).is_file()]
        if not files:
            raise InputError(
                f"the pattern matches no files; check it (quote it so the shell does not expand "
                f"it) or name a directory of {', '.join(TABLE_SUFFIXES)} files",
                path,
            )
    return sorted(files, key=lambda p: str(p))


@dataclass
class FilePart:
    """What one file contributes: arrivals found inside it, rows that may join another file's."""

    source: str
    rows: int  # rows read, a row cut off at the end included
    drops: dict[str, int]  # rows dropped by reason, interior rows' sequence checks included
    examined: int  # interior flights examined
    flights: list  # interior arrivals (atc_env.data.flight.Flight)
    edge: pd.DataFrame  # checked rows of the edge runs (atc_env.data.cleaning.row_checks' output)
    t_range: tuple[float, float] | None  # first and last time after the row checks


def split_edges(rows: pd.DataFrame, gap: float, everything: bool) -> np.ndarray:
    """True for rows of runs (an aircraft's rows with no silence over `gap`) that reach within
    `gap` of the table's first or last time. Rows sorted by aircraft and time."""
    if everything or len(rows) == 0:
        return np.ones(len(rows), dtype=bool)
    t = rows["t"].to_numpy()
    icao = rows["icao24"].to_numpy()
    new = np.concatenate([[True], (icao[1:] != icao[:-1]) | (np.diff(t) > gap)])
    run = np.cumsum(new) - 1
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], len(t)) - 1
    edge_run = (t[starts] - t.min() <= gap) | (t.max() - t[ends] <= gap)
    return edge_run[run]


def file_part(item: tuple, _shared=None) -> FilePart:
    """One file's part (cached): item = (path, airport ICAO code, options as a dict, cache, every
    row an edge); plain values, as a worker receives them (`load_many`'s `mapper`)."""
    path, airport, options, cache, everything = item
    source = Path(path)
    opts = ArrivalOptions(**options)
    info = get_airport(airport)

    def build() -> FilePart:
        states, cut = readers.read_source(source)
        rows, drops = row_checks(states)
        t_range = (float(rows["t"].min()), float(rows["t"].max())) if len(rows) else None
        edge = split_edges(rows, opts.max_gap_s, everything)
        interior, drops = sequence_checks(rows[~edge], opts, drops)
        flights, examined = arrivals_of(interior, info, opts)
        return FilePart(
            str(source),
            len(states) + cut,
            {"truncated_last_row": cut, **drops},
            examined,
            flights,
            rows[edge].reset_index(drop=True),
            t_range,
        )

    return cached(
        _part_file(source, info, opts, everything) if cache else None, _load_part, build, _save_part
    )


def load_many(
    path, airport: Airport, opts: ArrivalOptions, cache: bool = True, mapper: Mapper | None = None
) -> tuple[list, LoadReport]:
    """(arrivals sorted by start time, report) of every file of a directory or glob."""
    files = table_files(path)
    run = mapper if mapper is not None else (lambda fn, items: [fn(item, None) for item in items])
    options = dataclasses.asdict(opts)
    parts = run(file_part, [(str(f), airport.icao, options, cache, False) for f in files])
    if _overlapping(
        [p.t_range for p in parts]
    ):  # neighbours' rows could interleave: join every row
        parts = run(file_part, [(str(f), airport.icao, options, cache, True) for f in files])
    edge = pd.concat([p.edge for p in parts], ignore_index=True).sort_values(
        ["icao24", "t"], kind="stable"
    )
    drops = {reason: sum(p.drops.get(reason, 0) for p in parts) for reason in DROP_REASONS}
    joined, seq_drops = sequence_checks(edge, opts, {})
    for reason, n in seq_drops.items():
        drops[reason] += n
    flights, examined = arrivals_of(joined, airport, opts)
    flights = sorted(
        [f for p in parts for f in p.flights] + flights, key=lambda f: (f.t0, f.icao24)
    )
    rows = sum(p.rows for p in parts)
    report = LoadReport(
        f"{path} ({len(files)} files)",
        rows,
        drops,
        examined + sum(p.examined for p in parts),
        len(flights),
    )
    return flights, report


def _overlapping(ranges: list[tuple[float, float] | None]) -> bool:
    spans = sorted(r for r in ranges if r is not None)
    return any(b[0] <= a[1] for a, b in zip(spans, spans[1:]))


# --------------------------------------------------------------------------------- cache

EDGE_TEXT = ("icao24", "callsign")


def _part_file(source: Path, airport: Airport, opts: ArrivalOptions, everything: bool) -> Path:
    stat = source.stat()
    key = json.dumps(
        {
            "source": str(source.resolve()),
            "size": stat.st_size,
            "mtime_ns": stat.st_mtime_ns,
            "airport": airport.icao,
            "options": dataclasses.asdict(opts),
            "everything": everything,
        },
        sort_keys=True,
    )
    return (
        cache_dir()
        / "parts"
        / (
            f"part-{airport.icao}-{code_version()}-"
            f"{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz"
        )
    )


def _save_part(entry: Path, part: FilePart) -> None:
    arrays, meta = flight_arrays(part.flights)
    for name in readers.STATE_COLUMNS:
        column = part.edge[name].to_numpy()
        arrays[f"edge_{name}"] = column.astype(str) if name in EDGE_TEXT else column
    info = {
        "source": part.source,
        "rows": part.rows,
        "drops": part.drops,
        "examined": part.examined,
        "t_range": part.t_range,
        "flights": meta,
    }
    arrays["meta"] = np.array(json.dumps(info))
    entry.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(entry, lambda fh: np.savez(fh, **arrays))
    for old in entry.parent.glob(
        "part-*.npz"
    ):  # entries of other code versions can never be read again
        if old.stem.split("-")[2:3] != [code_version()]:
            old.unlink(missing_ok=True)


def _load_part(entry: Path) -> FilePart:
    with np.load(entry, allow_pickle=False) as data:
        info = json.loads(str(data["meta"]))
        edge = pd.DataFrame(
            {
                name: (
                    data[f"edge_{name}"].astype(object)
                    if name in EDGE_TEXT
                    else data[f"edge_{name}"]
                )
                for name in readers.STATE_COLUMNS
            }
        )
        flights = flights_from_arrays(data, info["flights"])
    t_range = tuple(info["t_range"]) if info["t_range"] is not None else None
    return FilePart(
        info["source"], info["rows"], info["drops"], info["examined"], flights, edge, t_range
    )
