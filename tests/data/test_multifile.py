"""atc_env.data.multifile: the real OpenSky sample split into many files gives the flights of the
one table.

The reference is the single-table loader on the sample itself (`lfpg_arrivals`) and on the
same rows written as one file; the splits are by the hour (flights cross the boundaries), by
half-hours in csv.gz, and by aircraft (files overlapping in time).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pandas as pd
import pytest

from atc_env.data import multifile, readers
from atc_env.data.cleaning import ArrivalOptions, clean_states_counted
from atc_env.data.load import load_arrivals, load_arrivals_report
from atc_env.errors import InputError

HOUR_MS = 3_600_000


@pytest.fixture(scope="module")
def raw():
    """The sample's records as read (traffic column names, epoch-ms timestamps)."""
    return readers.read_table(readers.sample_path())[0]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ATC_IRL_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _write(parts, folder, suffix=".parquet"):
    folder.mkdir(exist_ok=True)
    for name, part in parts:
        path = folder / f"states_{name}{suffix}"
        part.to_parquet(path) if suffix == ".parquet" else part.to_csv(path, index=False)
    return folder


def _same(a, b):
    assert [(f.icao24, f.callsign, f.runway, f.t0) for f in a] == [
        (f.icao24, f.callsign, f.runway, f.t0) for f in b
    ]
    for f, g in zip(a, b):
        np.testing.assert_array_equal(f.t, g.t)
        np.testing.assert_array_equal(f.states, g.states)


def test_hourly_files_give_the_flights_and_counts_of_one_table(raw, lfpg_arrivals, tmp_path, cache):
    hours = _write(raw.groupby(raw["timestamp"] // HOUR_MS), tmp_path / "hours")
    flights, report = load_arrivals_report("LFPG", hours)
    _same(flights, lfpg_arrivals)
    crossing = [f for f in flights if int(f.t0 * 1000) // HOUR_MS != int(f.t1 * 1000) // HOUR_MS]
    assert len(crossing) >= 3  # joined across file boundaries
    raw.to_parquet(tmp_path / "all.parquet")
    _, whole = load_arrivals_report("LFPG", tmp_path / "all.parquet", cache=False)
    assert (report.rows, report.drops, report.examined, report.arrivals) == (
        whole.rows,
        whole.drops,
        whole.examined,
        whole.arrivals,
    )
    assert "3 files" in report.source
    # a glob names the same files
    _same(load_arrivals("LFPG", str(hours / "states_*.parquet")), lfpg_arrivals)


def test_half_hour_csv_files_and_orly(raw, lfpo_arrivals, tmp_path, cache):
    halves = _write(raw.groupby(raw["timestamp"] // (HOUR_MS // 2)), tmp_path / "halves", ".csv.gz")
    assert len(list(halves.iterdir())) == 6
    _same(load_arrivals("LFPO", halves), lfpo_arrivals)


def test_files_overlapping_in_time_fall_back_to_joining_every_row(
    raw, lfpg_arrivals, tmp_path, cache
):
    parity = raw["icao24"].map(lambda s: int(s, 16) % 2)
    folder = _write(raw.groupby(parity), tmp_path / "by_aircraft")
    parts = [
        multifile.file_part((str(p), "LFPG", dataclasses.asdict(ArrivalOptions()), False, False))
        for p in sorted(folder.iterdir())
    ]
    assert multifile._overlapping([p.t_range for p in parts])
    _same(load_arrivals("LFPG", folder), lfpg_arrivals)


def test_the_cache_rereads_only_new_and_changed_files(raw, tmp_path, cache, monkeypatch):
    hours = _write(raw.groupby(raw["timestamp"] // HOUR_MS), tmp_path / "hours")
    first = load_arrivals("LFPG", hours)
    read = []
    real = readers.read_source
    monkeypatch.setattr(
        readers, "read_source", lambda source: (read.append(source.name), real(source))[1]
    )
    _same(load_arrivals("LFPG", hours), first)
    assert read == []  # every part came from the cache
    # a synthetic next day (timestamps shifted by a whole day): only that file is read
    day = raw[raw["timestamp"] // HOUR_MS == raw["timestamp"].min() // HOUR_MS].copy()
    day["timestamp"] += 24 * HOUR_MS
    day.to_parquet(hours / "states_next_day.parquet")
    two_days = load_arrivals("LFPG", hours)
    assert read == ["states_next_day.parquet"]
    assert len(two_days) > len(first) and all(f.t0 > first[-1].t0 for f in two_days[len(first) :])
    # a file whose content changes is read again (its size and time differ)
    changed = sorted(hours.glob("states_4*.parquet"))[0]
    table = pd.read_parquet(changed)
    table.iloc[: len(table) // 2].to_parquet(changed)
    os.utime(changed, ns=(1, 1))
    load_arrivals("LFPG", hours)
    assert read[1:] == [changed.name]


def test_a_repeat_after_a_silence_is_not_stale():
    # the same aircraft at the same place twice, 20 minutes apart: a new flight's fix, not a
    # receiver repeat
    t = np.array([0.0, 1.0, 1201.0, 1202.0]) + 1.6e9
    states = pd.DataFrame(
        {
            "t": t,
            "icao24": "abc123",
            "callsign": "X",
            "lat": [48.0, 48.1, 48.1, 48.1],
            "lon": [2.0, 2.1, 2.1, 2.1],
            "alt_m": 3000.0,
            "track_deg": 0.0,
            "onground": False,
        }
    )
    cleaned, drops = clean_states_counted(states)
    assert (
        cleaned["t"].tolist() == [t[0], t[1], t[2]] and drops["stale"] == 1
    )  # only the 1 s repeat goes


def test_bad_paths_name_the_fix(tmp_path):
    with pytest.raises(InputError, match="matches no files"):
        load_arrivals("LFPG", str(tmp_path / "nothing_*.parquet"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no state-vector files"):
        load_arrivals("LFPG", tmp_path / "empty")


def test_conflicting_copies_are_settled_the_same_in_hourly_files(raw, tmp_path, cache):
    """Copies of times 5 km apart (issue 25) are settled by each flight's own rows, so split by the
    hour (flights crossing the files) they give the flights and counts of the one table."""
    rng = np.random.default_rng(3)
    picked = raw[
        raw["icao24"].isin(raw["icao24"].drop_duplicates().iloc[:40]) & (rng.random(len(raw)) < 0.3)
    ].copy()
    picked["latitude"] += 0.045
    table = pd.concat([picked, raw], ignore_index=True)
    hours = _write(table.groupby(table["timestamp"] // HOUR_MS), tmp_path / "hours")
    flights, report = load_arrivals_report("LFPG", hours)
    table.to_parquet(tmp_path / "all.parquet")
    one, whole = load_arrivals_report("LFPG", tmp_path / "all.parquet", cache=False)
    _same(flights, one)
    assert report.drops == whole.drops and report.drops["conflicting_time"] > 0
