"""Impossible rows are dropped before projecting and counted; bad tables get an accurate error
(issue cases 3 and 4). Real rows: three LFPG arrivals of the embedded OpenSky sample."""

from __future__ import annotations

import gzip
import json
import logging
import time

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
        flights, report = load_arrivals_report(
            "LFPG",
            write(
                extract.assign(latitude=np.where(every50, 95.0, extract["latitude"])), "lat95.csv"
            ),
            cache=False,
        )
    as_nan, nan_report = load_arrivals_report(
        "LFPG",
        write(extract.assign(latitude=np.where(every50, np.nan, extract["latitude"])), "nan.csv"),
        cache=False,
    )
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
    with pytest.raises(
        InputError, match="mixes epoch seconds .* and milliseconds .*convert it to one unit"
    ):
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
    with pytest.raises(
        InputError,
        match=r"no usable state vectors: of 4,514 rows, 4,514 dropped: 4,514 on the ground",
    ):
        load_arrivals("LFPG", write(extract.assign(onground=True)), cache=False)
    with pytest.raises(InputError, match="column 'latitude' holds no finite numbers"):
        load_arrivals("LFPG", write(extract.assign(latitude="north")), cache=False)
    on_ground = extract["onground"].sum()
    with pytest.raises(InputError, match=f"{len(extract) - on_ground:,} with latitude outside"):
        load_arrivals(
            "LFPG", write(extract.assign(latitude=extract["latitude"] + 90.0)), cache=False
        )


def test_directory_without_tables_as_data(tmp_path):
    # a directory of tables is many files (tests/data/test_multifile.py); one without any says so
    with pytest.raises(InputError, match="holds no state-vector files"):
        load_arrivals("LFPG", tmp_path, cache=False)


# ------------------------------------------------------------------ plausibility (issue 25)

FT = 0.3048


def to_opensky_feet(table: pd.DataFrame) -> pd.DataFrame:
    """OpenSky's schema with the common export mistake: baroaltitude holding feet."""
    return pd.DataFrame(
        {
            "time": table["timestamp"] // 1000,
            "icao24": table["icao24"],
            "lat": table["latitude"],
            "lon": table["longitude"],
            "heading": table["track"],
            "callsign": table["callsign"],
            "onground": table["onground"],
            "baroaltitude": table["altitude"],
        }
    )


def test_feet_in_opensky_baroaltitude_is_refused(extract, write):
    with gzip.open(sample_path(), "rt") as f:
        sample = pd.DataFrame.from_records(json.load(f))
    # the whole embedded sample so (it loaded 47 of 48 arrivals, starting at a median 16.2 km), and
    # 3 of its arrivals
    for table, name in (
        (to_opensky_feet(sample), "sample.parquet"),
        (to_opensky_feet(extract), "three.csv"),
    ):
        with pytest.raises(
            InputError,
            match=r"column 'baroaltitude' \(metres, OpenSky's schema\) puts a tenth of the "
            r"airborne rows above 15,000 m .* it seems to hold feet; "
            r"convert it to metres \(feet x 0.3048\)",
        ):
            load_arrivals("LFPG", write(table, name), cache=False)
    metres = to_opensky_feet(extract).assign(baroaltitude=extract["altitude"] * FT)
    assert len(load_arrivals("LFPG", write(metres, "metres.csv"), cache=False)) == 3


def test_metres_in_the_traffic_feet_column_is_named(extract, write):
    with pytest.raises(
        InputError,
        match=r"no complete arrivals at LFPG with column 'altitude' read as feet \(the traffic "
        r"schema's unit\), but 3 with it read as metres: it holds metres; convert it to feet",
    ):
        load_arrivals("LFPG", write(extract.assign(altitude=extract["altitude"] * FT)), cache=False)


def copies(table: pd.DataFrame, icao: str, share: float, seed: int = 0, **shift) -> pd.DataFrame:
    """`share` of one aircraft's rows again, shifted (column -> added value), ahead of the table."""
    rows = table[table["icao24"] == icao]
    picked = rows[np.random.default_rng(seed).random(len(rows)) < share].copy()
    for column, delta in shift.items():
        picked[column] = picked[column] + delta
    return pd.concat([picked, table], ignore_index=True), len(picked)


def test_conflicting_copies_are_resolved_by_the_track_not_by_file_order(extract, write, caplog):
    clean = load_arrivals("LFPG", write(extract, "clean.csv"), cache=False)
    # 60% of an arrival's times again, 5 km north, first in the file: keeping the first copy lost
    # the arrival
    table, n = copies(extract, "44039e", 0.6, latitude=0.045)
    with caplog.at_level(logging.INFO, logger="atc_env.data.load"):
        flights, report = load_arrivals_report("LFPG", write(table, "north.csv"), cache=False)
    same(flights, clean)
    assert report.drops["conflicting_time"] == n and report.drops["duplicate_time"] == 0
    assert (
        f"{n:,} conflicting with another copy of an aircraft's time "
        "(the copy nearest its track kept)" in report.line()
    )
    assert any(
        r.levelno == logging.WARNING and "conflicting" in r.getMessage() for r in caplog.records
    )
    # altitudes 300 m apart are conflicting too; the same rule keeps the recorded ones
    table, n = copies(extract, "0101de", 0.5, seed=1, altitude=1000.0)
    flights, report = load_arrivals_report("LFPG", write(table, "up.csv"), cache=False)
    same(flights, clean)
    assert report.drops["conflicting_time"] == n


def test_copies_no_track_can_settle_are_dropped_and_exact_copies_kept_once(extract, write):
    clean = load_arrivals("LFPG", write(extract, "clean.csv"), cache=False)
    # every time of one arrival twice, 5 km apart: nothing tells the copies apart, so neither is
    # kept
    table, n = copies(extract, "44039e", 1.0, latitude=0.045)
    flights, report = load_arrivals_report("LFPG", write(table, "all.csv"), cache=False)
    same(flights, [f for f in clean if f.icao24 != "44039e"])
    assert report.drops["conflicting_time"] == 2 * n
    # exact copies (and copies a few metres apart) are duplicates, as before: the first is kept
    table, n = copies(extract, "44039e", 0.5, latitude=1e-5)
    flights, report = load_arrivals_report("LFPG", write(table, "exact.csv"), cache=False)
    assert report.drops["duplicate_time"] == n and report.drops["conflicting_time"] == 0
    exact, report = load_arrivals_report(
        "LFPG", write(pd.concat([extract, extract.iloc[::7]]), "twice.csv"), cache=False
    )
    same(exact, clean)
    assert (
        report.drops["duplicate_time"] > 0.8 * len(extract.iloc[::7])
        and report.drops["conflicting_time"] == 0
    )


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz", ".json", ".parquet"])
def test_a_header_of_too_many_columns_is_refused_before_the_rows(tmp_path, suffix):
    # a 3 MB csv header (41 s and 1.9 GB before this check)
    columns = 5_000 if suffix == ".parquet" else 400_000
    names = [f"c{i}" for i in range(columns)]
    path = tmp_path / f"wide{suffix}"
    if suffix == ".parquet":
        pd.DataFrame({n: [1] for n in names}).to_parquet(path)
    elif suffix == ".json":
        path.write_text(json.dumps([{n: 1 for n in names}]))
    else:
        header = (",".join(names) + "\n").encode()
        path.write_bytes(gzip.compress(header) if suffix.endswith(".gz") else header)
    clock = time.perf_counter()
    with pytest.raises(
        InputError,
        match=f"the header has {columns:,} columns, "
        "more than the 1,000 a state-vector table may have",
    ):
        load_arrivals("LFPG", path, cache=False)
    assert (
        time.perf_counter() - clock < 5.0
    )  # measured 0.1 to 0.6 s; a safety margin for busy machines, not a benchmark
    at_limit = tmp_path / "limit.csv"
    at_limit.write_text(
        ",".join(f"c{i}" for i in range(1_000)) + "\n" + ",".join("1" * 1_000) + "\n"
    )
    with pytest.raises(
        InputError, match="missing column"
    ):  # 1,000 columns are read, and then found wanting
        load_arrivals("LFPG", at_limit, cache=False)


@pytest.mark.parametrize(
    "option, value, message",
    [
        (
            "filter_window",
            10**30,
            None,
        ),  # a huge int is a number: the window is the flight's length
        (
            "smoothing_xy_m",
            10**400,
            "smoothing_xy_m=.* is not finite",
        ),  # was a numpy TypeError (found by the CLI fuzz)
        ("max_gap_s", "600", "max_gap_s must be a number, got '600'"),
        (
            "sample_dt",
            1e-6,
            r"sample_dt must lie in \[0.1, 600\] s",
        ),  # a flight of an hour would be 3.6e9 samples
    ],
)
def test_arrival_options_of_any_type(extract, write, option, value, message):
    path = write(extract)
    if message is None:
        assert len(load_arrivals("LFPG", path, cache=False, **{option: value})) == 3
    else:
        with pytest.raises(InputError, match=message):
            load_arrivals("LFPG", path, cache=False, **{option: value})
