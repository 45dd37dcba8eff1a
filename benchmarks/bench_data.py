"""Benchmark of the data pipeline on all LFPG arrivals of the embedded sample (cache off).

Stages: read (gzip JSON -> internal schema), clean, segment + ENU + outlier filter, arrival
detection + splines, and the whole `load_arrivals` (cache off) versus a cached load.
Baselines in the same process: the pyproj ENU against the closed-form numpy route (WGS-84 ->
ECEF -> rotation) on 1e6 points, and the smoothing splines against the raw read.

    python benchmarks/bench_data.py
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from atc_env.data.airports import get_airport  # noqa: E402
from atc_env.data.cleaning import ArrivalOptions, clean_states  # noqa: E402
from atc_env.data.detect import assign_runway, fit_flight, is_arrival, segment_flights  # noqa: E402
from atc_env.data.load import load_arrivals  # noqa: E402
from atc_env.data.readers import read_states  # noqa: E402


def best_of(fn, repeat=3):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def enu_numpy(lat0, lon0, h0, lat, lon, h):
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)

    def ecef(la, lo, hh):
        la, lo = np.radians(la), np.radians(lo)
        n = a / np.sqrt(1 - e2 * np.sin(la) ** 2)
        return np.stack(
            [
                (n + hh) * np.cos(la) * np.cos(lo),
                (n + hh) * np.cos(la) * np.sin(lo),
                (n * (1 - e2) + hh) * np.sin(la),
            ],
            -1,
        )

    p, l = np.radians(lat0), np.radians(lon0)
    rot = np.array(
        [
            [-np.sin(l), np.cos(l), 0],
            [-np.sin(p) * np.cos(l), -np.sin(p) * np.sin(l), np.cos(p)],
            [np.cos(p) * np.cos(l), np.cos(p) * np.sin(l), np.sin(p)],
        ]
    )
    return (ecef(lat, lon, h) - ecef(np.array(lat0), np.array(lon0), np.array(h0))) @ rot.T


def main() -> None:
    airport = get_airport("LFPG")
    opts = ArrivalOptions()
    t_read, states = best_of(read_states, 2)
    t_clean, cleaned = best_of(lambda: clean_states(states, opts))
    t_seg, segments = best_of(lambda: segment_flights(cleaned, airport, opts))

    def detect():
        return [(s, assign_runway(s, airport, opts)) for s in segments if is_arrival(s, opts)]

    t_detect, found = best_of(detect)
    found = [(s, r) for s, r in found if r is not None]
    t_fit, flights = best_of(lambda: [fit_flight(s, r, airport, opts) for s, r in found])
    points = sum(len(s.t) for s, _ in found)

    with tempfile.TemporaryDirectory() as cache:
        os.environ["ATC_IRL_CACHE_DIR"] = cache
        t_total, _ = best_of(lambda: load_arrivals("LFPG", cache=False), 2)
        load_arrivals("LFPG")  # fills the cache
        t_cached, _ = best_of(lambda: load_arrivals("LFPG"), 5)

    rng = np.random.default_rng(0)
    n = 1_000_000
    lat = 49.0 + rng.uniform(-1, 1, n)
    lon = 2.5 + rng.uniform(-1.5, 1.5, n)
    h = rng.uniform(0, 12000, n)
    t_pyproj, enu = best_of(lambda: np.column_stack(airport.frame.forward(lat, lon, h)))
    t_numpy, ref = best_of(
        lambda: enu_numpy(airport.lat_deg, airport.lon_deg, airport.elevation_m, lat, lon, h)
    )

    print(
        f"LFPG, embedded sample: {len(states):,} rows -> {len(cleaned):,} cleaned "
        f"-> {len(segments)} flights -> {len(flights)} arrivals"
    )
    print(f"  read (gzip JSON -> schema)   {t_read:7.3f} s")
    print(f"  clean                        {t_clean:7.3f} s")
    print(f"  segment + ENU + filter       {t_seg:7.3f} s")
    print(f"  detect + runway              {t_detect:7.3f} s")
    print(
        f"  splines ({points:,} points)    {t_fit:7.3f} s   "
        f"({1e6 * t_fit / points:.2f} us/point; ratio to read {t_fit / t_read:.2f})"
    )
    print(f"  load_arrivals, cache off     {t_total:7.3f} s")
    print(
        f"  load_arrivals, cached        {t_cached:7.3f} s   (speed-up x{t_total / t_cached:.0f})"
    )
    print(
        f"ENU of 1e6 points: pyproj {t_pyproj:.3f} s, closed-form numpy {t_numpy:.3f} s "
        f"(ratio numpy/pyproj {t_numpy / t_pyproj:.2f}), "
        f"max difference {np.abs(enu - ref).max() * 1000:.2e} mm"
    )


if __name__ == "__main__":
    main()
