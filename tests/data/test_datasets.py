"""The data wing (atc_env/data/) on the real OpenSky sample (the traffic package's quickstart file).

Independent references: the raw JSON records read here with the json module, positions
converted with atc_env.data.geo (itself checked against a closed form in test_geo), the recorded
track column for the bearing, runway geometry from atc_env.data.airports. Small real extracts are
written to tmp_path in the traffic and OpenSky namings for the format and error cases.
"""

from __future__ import annotations

import gzip
import json
from datetime import datetime, timezone

import numpy as np
import pandas as pd
import pytest

from atc_env.data import readers
from atc_env.data.airports import get_airport
from atc_env.data.cleaning import ArrivalOptions, clean_states
from atc_env.data.detect import segment_flights
from atc_env.data.flight import Flight, synchronize
from atc_env.data.load import load_arrivals
from atc_env.data.readers import read_states, sample_path
from atc_env.errors import InputError

FT = 0.3048
KT = 1852.0 / 3600.0
# Three LFPG arrivals: an all-digit icao24 (would become an integer if read as a number),
# a leading zero, and a 27L landing.
EXTRACT_ICAO = ("398564", "0101de", "44039e")


def utc(hhmm: str) -> float:
    h, m = map(int, hhmm.split(":"))
    return datetime(2021, 10, 7, h, m, tzinfo=timezone.utc).timestamp()


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def raw() -> pd.DataFrame:
    """The sample's records as recorded (traffic column names), read without the pipeline."""
    with gzip.open(sample_path(), "rt") as f:
        table = pd.DataFrame.from_records(json.load(f))
    table["icao24"] = table["icao24"].astype(str)
    return table


@pytest.fixture(scope="module")
def states() -> pd.DataFrame:
    """The sample through the pipeline's reader (internal schema)."""
    return read_states()


@pytest.fixture(scope="module")
def extract(raw) -> pd.DataFrame:
    return raw[raw["icao24"].isin(EXTRACT_ICAO)].reset_index(drop=True)


@pytest.fixture()
def cache_dir(tmp_path, monkeypatch):
    path = tmp_path / "cache"
    monkeypatch.setenv("ATC_IRL_CACHE_DIR", str(path))
    return path


def to_opensky(table: pd.DataFrame) -> pd.DataFrame:
    """The traffic naming -> OpenSky's historical state-vector naming and units (SI)."""
    return pd.DataFrame(
        {
            "time": table["timestamp"] // 1000,
            "icao24": table["icao24"],
            "lat": table["latitude"],
            "lon": table["longitude"],
            "velocity": table["groundspeed"] * KT,
            "heading": table["track"],
            "vertrate": table["vertical_rate"] * FT / 60.0,
            "callsign": table["callsign"],
            "onground": table["onground"],
            "baroaltitude": table["altitude"] * FT,
            "geoaltitude": np.nan,
        }
    )


def assert_same_flights(got: list[Flight], expected: list[Flight], atol: float = 1e-3) -> None:
    assert [(f.icao24, f.callsign, f.runway) for f in got] == [
        (f.icao24, f.callsign, f.runway) for f in expected
    ]
    for g, e in zip(got, expected):
        np.testing.assert_allclose(g.t, e.t, atol=1e-6)
        np.testing.assert_allclose(g.states, e.states, atol=atol)


# ------------------------------------------------------------------ the arrivals themselves


def test_lfpg_complete_arrivals(lfpg_arrivals):
    airport = get_airport("LFPG")
    assert 38 <= len(lfpg_arrivals) <= 52
    assert [f.t0 for f in lfpg_arrivals] == sorted(f.t0 for f in lfpg_arrivals)
    near_threshold = 0
    for f in lfpg_arrivals:
        assert f.airport == "LFPG" and f.callsign and len(f.icao24) == 6
        # Starts at the crop edge (60 NM, ~111 km) high up...
        assert 100e3 <= np.hypot(f.x[0], f.y[0]) <= 125e3
        assert f.z[0] >= 3000.0
        # ...and ends low on the extended centreline of its runway, flying along it.
        end = airport.runway(f.runway)
        ux, uy = np.cos(end.phi), np.sin(end.phi)
        along = (f.x[-1] - end.x) * ux + (f.y[-1] - end.y) * uy
        lateral = -(f.x[-1] - end.x) * uy + (f.y[-1] - end.y) * ux
        assert -12e3 <= along <= end.length_m
        assert abs(lateral) < 100.0
        assert f.z[-1] < 800.0
        assert abs(wrap(f.phi[-1] - end.phi)) < np.radians(5.0)
        near_threshold += bool(along > -3000.0 and f.z[-1] < 200.0)
    # Only flights cut by the end of the recording stop short of the threshold.
    assert near_threshold >= len(lfpg_arrivals) - 3


def assert_flow_change(flights, airport):
    """West flow (landing bearing ~pi) until ~13:18 UTC, east flow after ~13:33."""
    east = [np.cos(airport.runway(f.runway).phi) > 0 for f in flights]
    landed = np.array([f.t1 for f in flights])
    assert not any(e for e, t in zip(east, landed) if t < utc("13:18"))
    assert all(e for e, t in zip(east, landed) if t > utc("13:33"))
    assert sum(east) >= 5 and len(east) - sum(east) >= 5


def test_lfpg_runways_follow_the_flow_change(lfpg_arrivals):
    airport = get_airport("LFPG")
    assert_flow_change(lfpg_arrivals, airport)
    west = {f.runway for f in lfpg_arrivals if f.t1 < utc("13:18")}
    east = {f.runway for f in lfpg_arrivals if f.t1 > utc("13:33")}
    assert west <= {"26L", "27L"} and "26L" in west
    assert east <= {"08R", "09R", "08L"} and "08R" in east


def test_same_call_works_for_orly(lfpo_arrivals, lfpg_arrivals):
    airport = get_airport("LFPO")
    assert 18 <= len(lfpo_arrivals) <= 28
    assert {f.runway for f in lfpo_arrivals} <= {e.ident for e in airport.runways}
    assert all(f.airport == "LFPO" and np.hypot(f.x[0], f.y[0]) >= 100e3 for f in lfpo_arrivals)
    assert_flow_change(lfpo_arrivals, airport)
    # No movement lands at both airports.
    assert not (
        {(f.icao24, f.t1) for f in lfpo_arrivals} & {(f.icao24, f.t1) for f in lfpg_arrivals}
    )


def test_bearing_agrees_with_recorded_track(lfpg_arrivals, raw):
    """phi comes from the positions only; the recorded track is an independent measurement."""
    medians = []
    for f in lfpg_arrivals:
        r = raw[(raw["icao24"] == f.icao24) & ~raw["onground"]]
        r = r[
            (r["timestamp"] / 1000 >= f.t0) & (r["timestamp"] / 1000 <= f.t1) & r["track"].notna()
        ]
        phi = f.state_at(r["timestamp"].to_numpy() / 1000)[:, 3]
        recorded = np.pi / 2 - np.radians(
            r["track"].to_numpy()
        )  # clockwise from north -> CCW from east
        medians.append(np.degrees(np.median(np.abs(wrap(phi - recorded)))))
    assert max(medians) < 3.0
    assert np.median(medians) < 1.5


def test_spline_stays_near_the_cleaned_positions(lfpg_arrivals, raw):
    airport = get_airport("LFPG")
    everywhere = []
    for f in lfpg_arrivals:
        r = raw[(raw["icao24"] == f.icao24) & ~raw["onground"] & raw["altitude"].notna()]
        r = r[(r["timestamp"] / 1000 >= f.t0) & (r["timestamp"] / 1000 <= f.t1)]
        x, y, _ = airport.frame.forward(r["latitude"].to_numpy(), r["longitude"].to_numpy(), 0.0)
        z = r["altitude"].to_numpy() * FT - airport.elevation_m
        s = f.state_at(r["timestamp"].to_numpy() / 1000)
        dxy = np.hypot(s[:, 0] - x, s[:, 1] - y)
        dz = np.abs(s[:, 2] - z)
        # Medians: the raw rows still hold the outliers the pipeline removes.
        assert np.median(dxy) < 40.0 and np.median(dz) < 25.0
        everywhere.append(dxy)
    assert np.percentile(np.concatenate(everywhere), 95) < 100.0


def test_altitude_outliers_removed(lfpg_arrivals, raw):
    assert raw["altitude"].max() * FT > 30_000  # the sample holds them (123,100 ft)...
    for f in lfpg_arrivals:  # ...the arrivals do not: no jumps, no impossible heights
        assert f.z.max() < 13_000
        assert np.max(np.abs(np.diff(f.z) / np.diff(f.t))) < 60.0


def test_clean_states_properties(raw, states):
    cleaned = clean_states(states)
    assert not cleaned["onground"].any()
    assert np.isfinite(cleaned[["t", "lat", "lon", "alt_m"]].to_numpy()).all()
    same = cleaned["icao24"].to_numpy()[1:] == cleaned["icao24"].to_numpy()[:-1]
    assert np.all(np.diff(cleaned["t"].to_numpy())[same] > 0)
    repeated = (
        same & (np.diff(cleaned["lat"].to_numpy()) == 0) & (np.diff(cleaned["lon"].to_numpy()) == 0)
    )
    assert not repeated.any()
    # Stale rows were a real share of the airborne rows (not a no-op).
    airborne = int((~raw["onground"]).sum())
    assert len(cleaned) < 0.95 * airborne


def test_phi_wrapped_and_arrays_consistent(lfpg_arrivals):
    for f in lfpg_arrivals:
        assert np.all(f.phi >= -np.pi) and np.all(f.phi < np.pi)
        assert f.states.shape == (len(f), 4)
        assert np.all(np.diff(f.t) > 0)
        assert f.t0 == f.t[0] and f.t1 == f.t[-1]


# ------------------------------------------------------------------ resampling and the clock


def test_resample_round_trip(lfpg_arrivals):
    for f in lfpg_arrivals[::5]:
        # The stored arrays are the splines at 1 s: resampling at 1 s gives them back.
        again = f.resample(1.0)
        np.testing.assert_allclose(again.t, f.t)
        np.testing.assert_allclose(again.states, f.states, atol=1e-9)
        coarse = f.resample(30.0)
        assert coarse.t[0] == f.t0 and np.allclose(np.diff(coarse.t), 30.0)
        assert coarse.t[-1] <= f.t1 < coarse.t[-1] + 30.0
        np.testing.assert_allclose(coarse.states, f.state_at(coarse.t), atol=1e-9)
        # Resampling a resampled flight still reads the splines.
        np.testing.assert_allclose(f.resample(7.5).resample(30.0).states, coarse.states, atol=1e-9)
        assert (coarse.callsign, coarse.icao24, coarse.runway) == (f.callsign, f.icao24, f.runway)


def test_flight_without_splines_resamples_linearly(lfpg_arrivals):
    f = lfpg_arrivals[0].resample(10.0)
    bare = Flight(f.callsign, f.icao24, f.runway, f.airport, f.t, f.x, f.y, f.z, f.phi)
    half = bare.resample(20.0)
    np.testing.assert_allclose(half.states[:, :3], f.states[::2, :3], atol=1e-9)
    mid = bare.state_at(f.t[:-1] + 5.0)[:, :3]
    np.testing.assert_allclose(mid, 0.5 * (f.states[:-1, :3] + f.states[1:, :3]), atol=1e-9)


def test_state_at_outside_is_nan(lfpg_arrivals):
    f = lfpg_arrivals[0]
    s = f.state_at([f.t0 - 1.0, f.t0, f.t1, f.t1 + 1.0])
    assert np.isnan(s[0]).all() and np.isnan(s[3]).all() and np.isfinite(s[1:3]).all()


@pytest.mark.parametrize("dt", [0.0, -5.0, float("nan")])
def test_bad_dt(lfpg_arrivals, dt):
    with pytest.raises(ValueError, match="dt"):
        lfpg_arrivals[0].resample(dt)
    with pytest.raises(ValueError, match="dt"):
        synchronize(lfpg_arrivals, dt=dt)


def test_synchronize(lfpg_arrivals):
    traffic = synchronize(lfpg_arrivals, dt=30.0)
    F, T = len(lfpg_arrivals), traffic.clock.shape[0]
    assert traffic.states.shape == (F, T, 4) and traffic.airborne.shape == (F, T)
    assert np.all(traffic.clock % 30.0 == 0) and np.allclose(np.diff(traffic.clock), 30.0)
    for i, f in enumerate(lfpg_arrivals):
        expected = (traffic.clock >= f.t0) & (traffic.clock <= f.t1)
        np.testing.assert_array_equal(traffic.airborne[i], expected)
        assert np.isnan(traffic.states[i, ~expected]).all()
        np.testing.assert_allclose(traffic.states[i, expected], f.state_at(traffic.clock[expected]))
    assert traffic.airborne.any(axis=0).all()  # the clock spans the flights, no empty ends
    with pytest.raises(ValueError, match="no flights"):
        synchronize([])


def test_most_airborne_at_once(lfpg_arrivals):
    # At 1 s the clock hits every sample (the recording is on whole seconds): exact count.
    traffic = synchronize(lfpg_arrivals, dt=1.0)
    seconds = np.arange(min(f.t0 for f in lfpg_arrivals), max(f.t1 for f in lfpg_arrivals) + 1)
    t0 = np.array([f.t0 for f in lfpg_arrivals])[:, None]
    t1 = np.array([f.t1 for f in lfpg_arrivals])[:, None]
    counts = ((seconds >= t0) & (seconds <= t1)).sum(axis=0)
    assert traffic.n_airborne.max() == counts.max()
    assert 7 <= counts.max() <= 12


# ------------------------------------------------------------------ formats and the cache


@pytest.fixture(scope="module")
def extract_expected(lfpg_arrivals):
    return [f for f in lfpg_arrivals if f.icao24 in EXTRACT_ICAO]


@pytest.mark.parametrize(
    "naming, suffix, timestamps",
    [
        ("traffic", ".csv", "iso"),
        ("traffic", ".csv.gz", "ms"),
        ("traffic", ".parquet", "datetime"),
        ("opensky", ".csv.gz", "s"),
        ("opensky", ".parquet", "s"),
    ],
)
def test_user_tables_give_the_same_flights(
    extract, extract_expected, tmp_path, naming, suffix, timestamps, cache_dir
):
    table = extract.copy()
    if timestamps == "iso":
        table["timestamp"] = pd.to_datetime(table["timestamp"], unit="ms", utc=True).astype(str)
    elif timestamps == "datetime":
        table["timestamp"] = pd.to_datetime(table["timestamp"], unit="ms", utc=True)
    if naming == "opensky":
        table = to_opensky(extract)
    path = tmp_path / f"states{suffix}"
    if suffix == ".parquet":
        table.to_parquet(path)
    else:
        table.to_csv(path, index=False)
    flights = load_arrivals("LFPG", path, cache=False)
    assert len(extract_expected) == 3
    # Same rows, same flights; OpenSky's metres differ from feet x 0.3048 only by rounding.
    assert_same_flights(flights, extract_expected, atol=1e-3)


def test_cache_round_trip_and_rebuild(extract, extract_expected, tmp_path, cache_dir):
    path = tmp_path / "states.csv.gz"
    extract.to_csv(path, index=False)
    first = load_arrivals("LFPG", path)
    files = list(cache_dir.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npz"
    cached = load_arrivals("LFPG", path)
    assert_same_flights(cached, first, atol=0.0)
    for a, b in zip(cached, first):  # the splines survive the cache: resample still works
        np.testing.assert_allclose(a.resample(30.0).states, b.resample(30.0).states, atol=1e-12)
    # A corrupt cache is rebuilt, not trusted.
    files[0].write_bytes(b"not an npz file")
    rebuilt = load_arrivals("LFPG", path)
    assert_same_flights(rebuilt, first, atol=0.0)
    assert np.load(files[0])["meta"].size == 1
    # Other options, another entry; no temporary files left behind.
    load_arrivals("LFPG", path, smoothing_xy_m=30.0)
    assert len(list(cache_dir.iterdir())) == 2
    assert not list(cache_dir.glob("*.tmp"))
    assert_same_flights(first, extract_expected)


def test_the_cache_key_hashes_the_data_wing(tmp_path, monkeypatch):
    """`code_version` hashes every module of atc_env/data/ (its `__init__` only names them): a
    change to any step of the processing, multifile included, invalidates the entries."""
    import hashlib
    from pathlib import Path

    from atc_env.data import cache

    modules = sorted(p for p in Path(cache.__file__).parent.glob("*.py") if p.name != "__init__.py")
    assert {
        "readers.py",
        "cleaning.py",
        "detect.py",
        "flight.py",
        "cache.py",
        "load.py",
        "multifile.py",
        "airports.py",
        "geo.py",
    } <= {p.name for p in modules}
    h = hashlib.sha256(cache.PIPELINE_VERSION.encode())
    for p in modules:
        h.update(p.read_bytes())
    assert cache.code_version() == h.hexdigest()[:16]
    # One rule for an entry: a valid one is read, a corrupt one rebuilt, an unwritable one only
    # costs speed.
    entry, built = tmp_path / "entry.txt", []
    read, store = (lambda e: e.read_text()), (lambda e, v: e.write_text(v))
    assert (
        cache.cached(entry, read, lambda: built.append(1) or "a", store) == "a"
        and entry.read_text() == "a"
    )
    assert (
        cache.cached(entry, read, lambda: built.append(1) or "b", store) == "a" and len(built) == 1
    )
    entry.write_bytes(b"\xff")  # not UTF-8: reading fails, the entry is rebuilt
    assert cache.cached(entry, read, lambda: "c", store) == "c" and entry.read_text() == "c"

    def unwritable(e, v):
        raise PermissionError(e)

    assert cache.cached(tmp_path / "ro.txt", read, lambda: "d", unwritable) == "d"
    assert cache.cached(None, read, lambda: "e", store) == "e"


def test_same_input_same_output(extract, tmp_path):
    path = tmp_path / "states.parquet"
    extract.to_parquet(path)
    a = load_arrivals("LFPG", path, cache=False)
    b = load_arrivals("LFPG", path, cache=False)
    assert_same_flights(a, b, atol=0.0)


def test_options_change_the_result(extract, tmp_path):
    path = tmp_path / "states.parquet"
    extract.to_parquet(path)
    base = load_arrivals("LFPG", path, cache=False)
    # Requiring a start farther out than the crop edge leaves nothing.
    with pytest.raises(ValueError, match="no complete arrivals"):
        load_arrivals("LFPG", path, cache=False, start_min_distance_m=130e3)
    coarse = load_arrivals("LFPG", path, cache=False, sample_dt=5.0)
    assert np.allclose(np.diff(coarse[0].t), 5.0)
    np.testing.assert_allclose(coarse[0].states, base[0].state_at(coarse[0].t), atol=1e-9)


# ------------------------------------------------------------------ bad input


@pytest.fixture()
def bad(extract, tmp_path, cache_dir):
    """Write a variant of the real extract and return its path."""

    def write(table: pd.DataFrame, name: str = "bad.csv") -> str:
        path = tmp_path / name
        if name.endswith(".parquet"):
            table.to_parquet(path)
        else:
            table.to_csv(path, index=False)
        return path

    yield write
    # Nothing half-written: errors leave no cache entries or temporary files.
    assert not cache_dir.exists() or not list(cache_dir.iterdir())


def test_missing_column(bad, extract):
    with pytest.raises(ValueError, match="missing column.*latitude"):
        load_arrivals("LFPG", bad(extract.drop(columns=["latitude"])))
    with pytest.raises(ValueError, match="missing column.*lon"):
        load_arrivals("LFPG", bad(to_opensky(extract).drop(columns=["lon"]), "bad.parquet"))


def test_empty_table(bad, extract):
    with pytest.raises(ValueError, match="empty"):
        load_arrivals("LFPG", bad(extract.iloc[:0]))


def test_unknown_airport(bad, extract):
    with pytest.raises(ValueError, match="QQQQ"):
        load_arrivals("QQQQ", bad(extract))


def test_file_without_arrivals(bad, extract):
    # The same aircraft, but only the first half of every track: nobody reaches the runway.
    by_aircraft = extract.groupby("icao24")
    first_half = extract[by_aircraft.cumcount() < by_aircraft["icao24"].transform("size") // 3]
    with pytest.raises(ValueError, match="no complete arrivals at LFPG"):
        load_arrivals("LFPG", bad(first_half))


def test_all_nan_altitudes(bad, extract):
    with pytest.raises(ValueError, match="altitude.*NaN"):
        load_arrivals("LFPG", bad(extract.assign(altitude=np.nan)))
    with pytest.raises(ValueError, match="altitude.*NaN"):
        load_arrivals("LFPG", bad(to_opensky(extract).assign(baroaltitude=np.nan), "bad.parquet"))


def test_unreadable_files(bad, extract, tmp_path):
    with pytest.raises(ValueError, match="unreadable format"):
        load_arrivals("LFPG", bad(extract, "states.xlsx"))
    corrupt = tmp_path / "corrupt.parquet"
    corrupt.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(ValueError, match="cannot read"):
        load_arrivals("LFPG", corrupt)
    with pytest.raises(InputError, match="does not exist"):
        load_arrivals("LFPG", tmp_path / "nowhere.csv")


def test_bad_options(bad, extract):
    path = bad(extract)
    with pytest.raises(ValueError, match="unknown option.*smoothing"):
        load_arrivals("LFPG", path, smoothing=3.0)
    with pytest.raises(ValueError, match="sample_dt"):
        load_arrivals("LFPG", path, sample_dt=-1.0)
    with pytest.raises(ValueError, match="min_points"):
        ArrivalOptions(min_points=2)


def test_missing_sample_names_the_install_command(monkeypatch):
    monkeypatch.setattr(readers, "SAMPLE_FILE", "traffic/data/samples/nothing-here.json.gz")
    with pytest.raises(InputError, match=r"pip install --no-deps traffic==2\.13"):
        load_arrivals("LFPG")


def test_segments_split_on_gaps(states):
    """An icao24 silent for longer than max_gap_s becomes two flights."""
    states = states[states["icao24"] == EXTRACT_ICAO[0]]
    airport = get_airport("LFPG")
    whole = segment_flights(clean_states(states), airport)
    t = clean_states(states)["t"].to_numpy()
    gaps = np.diff(t)
    expected = 1 + int((gaps > ArrivalOptions().max_gap_s).sum())
    assert len(whole) <= expected
    # Cutting a 700 s hole in the middle of the arrival splits it.
    mid = 0.5 * (whole[0].t[0] + whole[0].t[-1])
    holed = states[(states["t"] < mid - 350) | (states["t"] > mid + 350)]
    split = segment_flights(clean_states(holed), airport)
    assert len(split) == len(whole) + 1
