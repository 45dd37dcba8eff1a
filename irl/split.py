"""The held-out split: flights never trained on, used for every reported figure.

Seeded and stratified over routes: a stratum is a runway flow (the compass sector of the final
bearing, i.e. the landing direction) and an entry sector (the 45-degree octant, seen from the
airport, where the flight enters the area). A window with a flow change (LFPG switches from west
to east mid-sample) thus leaves no flow untested, and a route flown only once or twice stays in
training: a procedure never demonstrated cannot be imitated, and holding out both flights of
the LFPG sample's one north-west west-flow route put the whole of their 7-8 km path difference
into the figure without saying anything about learning. Every stratum of three or more keeps at
least two flights in training. The split is written into the model folder so `evaluate` uses
exactly the flights training never saw.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write_json
from atc_env.data.flight import Flight
from atc_env.errors import InputError, read_json_bytes, require_mapping, require_number

SPLIT_FILE = "split.json"
_SECTORS = ("east", "north", "west", "south")  # landing direction, CCW from east


def flow_of(flight: Flight) -> str:
    """Landing direction of a flight: the 90-degree sector of its final bearing."""
    phi = float(flight.phi[-1])
    return _SECTORS[int(np.floor((phi + np.pi / 4) / (np.pi / 2))) % 4]


def flight_id(flight: Flight) -> dict:
    """What identifies a recorded flight across runs: icao24 and start time (plus the callsign)."""
    return {
        "icao24": flight.icao24,
        "callsign": flight.callsign,
        "t0": float(flight.t0),
        "flow": flow_of(flight),
        "entry_sector": entry_sector(flight),
    }


@dataclass(frozen=True)
class Split:
    train: tuple[int, ...]  # indices into the flight list, sorted
    heldout: tuple[int, ...]


def entry_sector(flight: Flight) -> int:
    """Octant 0..7 (0 = east, counter-clockwise) of the first position as seen from the airport."""
    angle = float(np.arctan2(flight.y[0], flight.x[0]))
    return int(np.floor((angle + np.pi / 8) / (np.pi / 4))) % 8


def route_of(flight: Flight) -> tuple[str, int]:
    """The stratum of a flight: (landing flow, entry sector)."""
    return flow_of(flight), entry_sector(flight)


MIN_ROUTE_FLIGHTS = 3  # a route with fewer flights is never held out


def split_flights(flights: list[Flight], heldout_fraction: float = 0.25, seed: int = 0) -> Split:
    """Hold out `heldout_fraction` of each route (rounded, at least one; routes of fewer than
    three flights are training-only, and at least two flights of every route stay in training)."""
    if not 0.0 < heldout_fraction < 1.0:
        raise ValueError(f"heldout_fraction must be in (0, 1), got {heldout_fraction}")
    if len(flights) < 2:
        raise ValueError(f"need at least two flights to hold some out, got {len(flights)}")
    rng = np.random.default_rng(seed)
    routes = [route_of(f) for f in flights]
    heldout: list[int] = []
    for route in sorted(set(routes)):
        members = [i for i, r in enumerate(routes) if r == route]
        if len(members) < MIN_ROUTE_FLIGHTS:
            continue
        n = min(max(int(round(heldout_fraction * len(members))), 1), len(members) - 2)
        heldout.extend(int(i) for i in rng.choice(members, size=n, replace=False))
    held = tuple(sorted(heldout))
    train = tuple(i for i in range(len(flights)) if i not in set(held))
    return Split(train=train, heldout=held)


def require_heldout_split(flights: list[Flight], airport: str) -> None:
    """InputError unless `split_flights` can hold some of `flights` out: a route with at least
    MIN_ROUTE_FLIGHTS flights (the message says how many the data has and how many it needs)."""
    routes = [route_of(f) for f in flights]
    most = max((routes.count(r) for r in set(routes)), default=0)
    if most < MIN_ROUTE_FLIGHTS:
        raise InputError(
            f"{len(flights)} arrival(s) at {airport}, too few for a held-out split: it needs a "
            f"route (landing direction x entry sector) of at least {MIN_ROUTE_FLIGHTS} arrivals, "
            "to hold some out and keep two in training, and "
            f"the most on one route here is {most}: train on more arrivals (--data)"
        )


def write_split(folder: Path, flights: list[Flight], split: Split, config_sha256: str) -> str:
    """split.json, atomically, naming the SHA-256 of the config.json it was drawn for.
    -> the SHA-256 of the bytes written"""
    data = {
        "config_sha256": config_sha256,
        "train": [flight_id(flights[i]) for i in split.train],
        "heldout": [flight_id(flights[i]) for i in split.heldout],
    }
    return hashlib.sha256(atomic_write_json(Path(folder) / SPLIT_FILE, data)).hexdigest()


def read_split(folder: Path, flights: list[Flight], config_sha256: str | None = None) -> Split:
    """The split saved in a model folder, matched to `flights` by icao24 and start time; with
    `config_sha256`, refused unless it was drawn for that config.json."""
    return read_split_sha256(folder, flights, config_sha256)[0]


def read_split_sha256(
    folder: Path, flights: list[Flight], config_sha256: str | None = None
) -> tuple[Split, str]:
    """`read_split`, and the SHA-256 of the bytes it read."""
    path = Path(folder) / SPLIT_FILE
    data, raw = read_json_bytes(path, SPLIT_FILE)
    data = require_mapping(data, path, SPLIT_FILE)
    if config_sha256 is not None and data.get("config_sha256") != config_sha256:
        raise InputError(
            "was drawn for another config.json (its config_sha256 differs): the folder mixes two "
            "training runs; train again into a new --out or with --overwrite",
            path,
        )

    def find(entry, part: str) -> int:
        if not (isinstance(entry, dict) and isinstance(entry.get("icao24"), str)):
            raise InputError(f"{part}: every entry needs an icao24 string, found {entry!r}", path)
        t0 = require_number(entry, "t0", path, where=f"{part}[].")
        for i, f in enumerate(flights):
            if f.icao24 == entry["icao24"] and abs(float(f.t0) - t0) < 1.0:
                return i
        raise InputError(
            f"flight {entry['icao24']} at t0={t0} is not in the loaded data (was the model trained "
            "on another --data?)",
            path,
        )

    parts = {}
    for part in ("train", "heldout"):
        if not isinstance(data.get(part), list):
            raise InputError(
                f"field {part!r} must be a list of flights, found {data.get(part)!r}", path
            )
        parts[part] = [find(e, part) for e in data[part]]
    train, heldout = parts["train"], parts["heldout"]
    if (
        len(set(train)) != len(train)
        or len(set(heldout)) != len(heldout)
        or set(train) & set(heldout)
    ):
        raise InputError(
            "a flight is listed twice (training and held-out flights must be distinct)", path
        )
    if not train:
        raise InputError("lists no training flights", path)
    return Split(train=tuple(sorted(train)), heldout=tuple(sorted(heldout))), hashlib.sha256(
        raw
    ).hexdigest()
