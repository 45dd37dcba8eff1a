"""Impossible rows are dropped before projecting and counted; bad tables get an accurate error
(issue cases 3 and 4). Real rows: three LFPG arrivals of the embedded OpenSky sample."""

from __future__ import annotations

import gzip
import json
import logging

import numpy as np
import pandas as pd
import pytest

from atc_env.data.load import load_arrivals, load_arrivals_report
from atc_env.data.readers import sample_path
from atc_env.errors import InputError

ICAO = ("398564", "0101de", "44039e")


@pytest.fixture(scope="module")
def extract() -> pd.DataFrame:
    with gzip.open(sample_path(), "rt") as f:
        table = pd.DataFrame.from_records(json.load(f))
    table["icao24"] = table["icao24"].astype(str)
    return table[table["icao24"].isin(ICAO)].reset_index(drop=True)


@pytest.fixture()
def write(tmp_path):
    def write(table: pd.DataFrame, name: str = "states.csv"):
        path = tmp_path / name
        table.to_parquet(path) if name.endswith(".parquet") else table.to_csv(path, index=False)
        return path

    return write


def same(a, b) -> None:
    assert [f.icao24 for f in a] == [f.icao24 for f in b]
    for f, g in zip(a, b):
        np.testing.assert_array_equal(f.states, g.states)


def test_out_of_range_latitudes_are_dropped_before_projecting(extract, write, caplog):
    every50 = np.arange(len(extract)) % 50 == 7
    clean = load_arrivals("LFPG", write(extract, "clean.csv"), cache=False)
    assert len(clean) == 3
    with caplog.at_level(logging.INFO, logger="atc_env.data.load"):
        flights, report = load_arrivals_report("LFPG", write(extract.assign(
            latitude=np.where(every50, 95.0, extract["latitude"])), "lat95.csv"), cache=False)
    as_nan, nan_report = load_arrivals_report("LFPG", write(extract.assign(
        latitude=np.where(every50, np.nan, extract["latitude"])), "nan.csv"), cache=False)
    # the same rows as impossible values or as missing ones: the same three arrivals, to the bit
    assert len(flights) == 3
    same(flights, as_nan)
    dropped = nan_report.drops["missing_value"] - report.drops["missing_value"]
    assert report.drops["bad_coordinates"] == dropped > 0
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert warnings and "latitude outside [-90, 90]" in warnings[0].getMessage()


def test_impossible_times_and_longitudes_are_counted(extract, write):
    table = extract.copy()
    table.loc[3::40, "longitude"] = 181.0
    table.loc[5::40, "timestamp"] = 1000  # 1970
    flights, report = load_arrivals_report("LFPG", write(table), cache=False)
    assert len(flights) == 3
    assert report.drops["bad_coordinates"] > 0 and report.drops["bad_time"] > 0
    assert "time before 1990" in report.line()


def test_half_the_timestamps_in_seconds_is_refused(extract, write):
    table = extract.copy()
    table.loc[::2, "timestamp"] = table.loc[::2, "timestamp"] // 1000
    with pytest.raises(InputError, match="mixes epoch seconds .* and milliseconds .*convert it to one unit"):
        load_arrivals("LFPG", write(table), cache=False)


def test_csv_cut_mid_row_drops_the_partial_row(extract, write, tmp_path):
    path = write(extract)
    data = path.read_bytes()
    cut = tmp_path / "cut.csv"
    last_line_start = data.rstrip(b"\n").rfind(b"\n") + 1
    # cut inside the last row's altitude: "1234.5" would parse as "12"
    cut.write_bytes(data[: last_line_start + data[last_line_start:].index(b",") + 8])
    flights, report = load_arrivals_report("LFPG", cut, cache=False)
    assert report.drops["truncated_last_row"] == 1
    assert report.rows == len(extract)
    without_last = load_arrivals("LFPG", write(extract.iloc[:-1], "minus_last.csv"), cache=False)
    same(flights, without_last)


@pytest.mark.parametrize("name", ["states.csv.gz", "states.parquet"])
def test_cut_compressed_files_are_refused(extract, write, name):
    path = write(extract, name)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(InputError, match="cannot read the state-vector table"):
        load_arrivals("LFPG", path, cache=False)


def test_no_row_survives_cleaning(extract, write):
    with pytest.raises(InputError, match=r"no usable state vectors: of 4,514 rows, 4,514 dropped: 4,514 on the ground"):
        load_arrivals("LFPG", write(extract.assign(onground=True)), cache=False)
    with pytest.raises(InputError, match="column 'latitude' holds no finite numbers"):
        load_arrivals("LFPG", write(extract.assign(latitude="north")), cache=False)
    on_ground = extract["onground"].sum()
    with pytest.raises(InputError, match=f"{len(extract) - on_ground:,} with latitude outside"):
        load_arrivals("LFPG", write(extract.assign(latitude=extract["latitude"] + 90.0)), cache=False)


def test_directory_without_tables_as_data(tmp_path):
    # a directory of tables is many files (tests/data/test_multifile.py); one without any says so
    with pytest.raises(InputError, match="holds no state-vector files"):
        load_arrivals("LFPG", tmp_path, cache=False)
