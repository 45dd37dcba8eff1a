"""The cache of processed arrivals: where it lives, what keys an entry, how an entry is read,
built and stored.

An entry is keyed by its source file (path, size, modification time), the airport, the options
and `code_version()`, a hash of the data wing's sources: a change to any module of atc_env/data/
makes every older entry unreadable (and pruned). `cached` is the one rule for using an entry:
read it if it is there and valid, else build it and store it (a read-only cache location only
costs speed). `load_arrivals` and `atc_env.data.multifile.file_part` both go through it.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
from pathlib import Path
from typing import Callable, TypeVar

import numpy as np

from atc_env.atomic import atomic_write
from atc_env.data.airports import Airport
from atc_env.data.cleaning import ArrivalOptions, LoadReport
from atc_env.data.flight import Flight, FlightSplines

PIPELINE_VERSION = "2"  # bump when the processing changes meaning; module sources are hashed too

T = TypeVar("T")


def cache_dir() -> Path:
    """$ATC_IRL_CACHE_DIR, else $XDG_CACHE_HOME/atc-irl, else ~/.cache/atc-irl."""
    if os.environ.get("ATC_IRL_CACHE_DIR"):
        return Path(os.environ["ATC_IRL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "atc-irl"


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of the data wing's processing sources (every module of atc_env/data/ but its
    `__init__`, which only names them); the files are read once per process."""
    h = hashlib.sha256(PIPELINE_VERSION.encode())
    for module in sorted(Path(__file__).parent.glob("*.py")):
        if module.name != "__init__.py":
            h.update(module.read_bytes())
    return h.hexdigest()[:16]


def cached(
    entry: Path | None,
    read: Callable[[Path], T],
    build: Callable[[], T],
    store: Callable[[Path, T], None],
) -> T:
    """`read(entry)` if the entry is there and valid, else `build()`, then `store(entry, value)`.

    An entry that does not read (corrupt, or from an incompatible writer) is removed and rebuilt;
    an entry that cannot be stored (a read-only cache location) only costs speed. None: no cache.
    """
    if entry is not None and entry.is_file():
        try:
            return read(entry)
        except Exception:  # corrupt or from an incompatible writer: rebuild below
            entry.unlink(missing_ok=True)
    value = build()
    if entry is not None:
        try:
            store(entry, value)
        except OSError:
            pass  # a read-only cache location only costs speed
    return value


def cache_file(source: Path, airport: Airport, options: ArrivalOptions) -> Path:
    """The entry of one table's arrivals at `airport` under `options`."""
    stat = source.stat()
    version = code_version()
    key = json.dumps(
        {
            "source": str(source.resolve()),
            "size": stat.st_size,
            "mtime_ns": stat.st_mtime_ns,
            "airport": airport.icao,
            "options": dataclasses.asdict(options),
            "code": version,
        },
        sort_keys=True,
    )
    return (
        cache_dir()
        / f"arrivals-{airport.icao}-{version}-{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz"
    )


def _prune_cache(keep: Path) -> None:
    """Remove entries written by other versions of the code: they can never be read again."""
    version = code_version()
    for old in keep.parent.glob("arrivals-*.npz"):
        parts = old.stem.split("-")
        if len(parts) != 4 or parts[2] != version:
            old.unlink(missing_ok=True)


def flight_arrays(flights: list[Flight]) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Flights as plain arrays and JSON metadata (a cache entry; `flights_from_arrays` reads
    them)."""
    arrays: dict[str, np.ndarray] = {}
    meta = []
    for i, f in enumerate(flights):
        meta.append(
            {
                "callsign": f.callsign,
                "icao24": f.icao24,
                "runway": f.runway,
                "airport": f.airport,
                "t_ref": f.splines.t_ref,
                "k": [tck[2] for tck in f.splines.tck],
            }
        )
        arrays[f"{i}_states"] = np.column_stack([f.t, f.x, f.y, f.z, f.phi])
        for j, (knots, coeffs, _) in enumerate(f.splines.tck):
            arrays[f"{i}_knots{j}"] = knots
            arrays[f"{i}_coeffs{j}"] = coeffs
    return arrays, meta


def flights_from_arrays(data, meta: list[dict]) -> list[Flight]:
    flights = []
    for i, m in enumerate(meta):
        s = data[f"{i}_states"]
        tck = tuple(
            (data[f"{i}_knots{j}"], data[f"{i}_coeffs{j}"], int(m["k"][j])) for j in range(3)
        )
        flights.append(
            Flight(
                m["callsign"],
                m["icao24"],
                m["runway"],
                m["airport"],
                s[:, 0],
                s[:, 1],
                s[:, 2],
                s[:, 3],
                s[:, 4],
                splines=FlightSplines(t_ref=float(m["t_ref"]), tck=tck),
            )
        )
    return flights


def save_arrivals(path: Path, found: tuple[list[Flight], LoadReport]) -> None:
    """Store a table's arrivals and report as the entry `path`; entries of other code versions
    go."""
    flights, report = found
    arrays, meta = flight_arrays(flights)
    arrays["meta"] = np.array(json.dumps(meta))
    arrays["report"] = np.array(json.dumps(dataclasses.asdict(report)))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(
        path, lambda fh: np.savez(fh, **arrays)
    )  # readers see the old file or the whole new one
    _prune_cache(path)


def load_saved_arrivals(path: Path) -> tuple[list[Flight], LoadReport]:
    """The arrivals and report of the entry `path` (`save_arrivals`)."""
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        report = LoadReport(**json.loads(str(data["report"])))
        flights = flights_from_arrays(data, meta)
    return flights, report
