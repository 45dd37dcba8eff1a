"""The held-out split: flights never trained on, used for every reported figure.

Seeded and stratified over runway flows, so that a window with a flow change (LFPG switches
from west to east mid-sample) does not leave one flow untested. A flight's flow is the compass
sector of its final bearing, i.e. its landing direction. The split is written into the model
folder so `evaluate` uses exactly the flights training never saw.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atc_env.datasets import Flight

SPLIT_FILE = "split.json"
_SECTORS = ("east", "north", "west", "south")  # landing direction, CCW from east


def flow_of(flight: Flight) -> str:
    """Landing direction of a flight: the 90-degree sector of its final bearing."""
    phi = float(flight.phi[-1])
    return _SECTORS[int(np.floor((phi + np.pi / 4) / (np.pi / 2))) % 4]


def flight_id(flight: Flight) -> dict:
    """What identifies a recorded flight across runs: icao24 and start time (plus the callsign)."""
    return {"icao24": flight.icao24, "callsign": flight.callsign, "t0": float(flight.t0), "flow": flow_of(flight)}


@dataclass(frozen=True)
class Split:
    train: tuple[int, ...]  # indices into the flight list, sorted
    heldout: tuple[int, ...]


def split_flights(flights: list[Flight], heldout_fraction: float = 0.25, seed: int = 0) -> Split:
    """Hold out `heldout_fraction` of each flow (rounded, at least one of any flow with two or more)."""
    if not 0.0 < heldout_fraction < 1.0:
        raise ValueError(f"heldout_fraction must be in (0, 1), got {heldout_fraction}")
    if len(flights) < 2:
        raise ValueError(f"need at least two flights to hold some out, got {len(flights)}")
    rng = np.random.default_rng(seed)
    flows = [flow_of(f) for f in flights]
    heldout: list[int] = []
    for flow in sorted(set(flows)):
        members = [i for i, f in enumerate(flows) if f == flow]
        if len(members) < 2:
            continue
        n = min(max(int(round(heldout_fraction * len(members))), 1), len(members) - 1)
        heldout.extend(int(i) for i in rng.choice(members, size=n, replace=False))
    held = tuple(sorted(heldout))
    train = tuple(i for i in range(len(flights)) if i not in set(held))
    return Split(train=train, heldout=held)


def write_split(folder: Path, flights: list[Flight], split: Split) -> None:
    data = {
        "train": [flight_id(flights[i]) for i in split.train],
        "heldout": [flight_id(flights[i]) for i in split.heldout],
    }
    (Path(folder) / SPLIT_FILE).write_text(json.dumps(data, indent=2))


def read_split(folder: Path, flights: list[Flight]) -> Split:
    """The split saved in a model folder, matched to `flights` by icao24 and start time."""
    path = Path(folder) / SPLIT_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: is {folder} a folder written by `atc-irl train`?")
    data = json.loads(path.read_text())

    def find(entry: dict) -> int:
        for i, f in enumerate(flights):
            if f.icao24 == entry["icao24"] and abs(float(f.t0) - entry["t0"]) < 1.0:
                return i
        raise ValueError(f"flight {entry['icao24']} at t0={entry['t0']} of {path} is not in the loaded data")

    return Split(train=tuple(sorted(find(e) for e in data["train"])), heldout=tuple(sorted(find(e) for e in data["heldout"])))
