"""Finding arrivals in cleaned state vectors and fitting them.

1. `segment_flights`: split by icao24 and silences longer than `max_gap_s`, then a robust
   per-flight filter (rolling median) drops altitude and position outliers (the sample has
   altitudes up to 123,100 ft).
2. `is_arrival`, `assign_runway`: an arrival ends low and near a runway threshold, aligned with
   that runway, after starting far out and high (the recording's crop edge, so it is complete).
3. `fit_flight`: smoothing cubic splines of x, y, z over t (FITPACK `splrep`, the routine behind
   `UnivariateSpline`, with s = N * sigma^2); the bearing comes from consecutive interpolated
   points one second apart, arctan2(dy, dx).

`arrivals_of` runs the three on cleaned rows, `find_arrivals` on normalised ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import interpolate
from scipy.ndimage import median_filter

from atc_env.data.airports import Airport
from atc_env.data.cleaning import ArrivalOptions, clean_states
from atc_env.data.flight import Flight, FlightSplines, ticks
from atc_env.units import wrap_angle


def _robust_mask(values: np.ndarray, window: int, tolerance: float) -> np.ndarray:
    """True where a sample stays within `tolerance` of its rolling median. (N,) -> (N,)"""
    if values.shape[0] < 3:
        return np.ones(values.shape[0], dtype=bool)
    w = int(min(window, values.shape[0] if values.shape[0] % 2 else values.shape[0] - 1))
    med = median_filter(values, size=max(w, 1), mode="nearest")
    return np.abs(values - med) <= tolerance


@dataclass
class Segment:
    """One flight's cleaned samples in the airport frame, arrays (N,)."""

    icao24: str
    callsign: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    track_deg: np.ndarray


def segment_flights(
    states: pd.DataFrame, airport: Airport, options: ArrivalOptions = ArrivalOptions()
) -> list[Segment]:
    """Cleaned states -> flights (icao24 plus time gaps), outliers removed, ENU coordinates."""
    if len(states) == 0:
        return []
    x, y, _ = airport.frame.forward(
        states["lat"].to_numpy(), states["lon"].to_numpy(), airport.elevation_m
    )
    z = states["alt_m"].to_numpy() - airport.elevation_m
    t = states["t"].to_numpy()
    icao = states["icao24"].to_numpy()
    new = np.concatenate([[True], (icao[1:] != icao[:-1]) | (np.diff(t) > options.max_gap_s)])
    bounds = np.append(np.flatnonzero(new), len(t))
    callsigns = states["callsign"].to_numpy()
    track = states["track_deg"].to_numpy()
    segments = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a < options.min_points:
            continue
        keep = _robust_mask(z[a:b], options.filter_window, options.altitude_tolerance_m)
        keep &= _robust_mask(x[a:b], options.filter_window, options.position_tolerance_m)
        keep &= _robust_mask(y[a:b], options.filter_window, options.position_tolerance_m)
        if keep.sum() < options.min_points:
            continue
        names = [c for c in callsigns[a:b][keep] if c]
        callsign = max(set(names), key=names.count) if names else ""
        idx = np.arange(a, b)[keep]
        segments.append(Segment(icao[a], callsign, t[idx], x[idx], y[idx], z[idx], track[idx]))
    return segments


# --------------------------------------------------------------------------------- arrivals


def assign_runway(
    seg: Segment, airport: Airport, options: ArrivalOptions = ArrivalOptions()
) -> str | None:
    """The runway end the final track is aligned with and closest to its centreline, or None."""
    final = seg.t >= seg.t[-1] - options.final_window_s
    px, py = seg.x[final], seg.y[final]
    if px.shape[0] < 2:
        return None
    course = np.arctan2(py[-1] - py[0], px[-1] - px[0])
    best, best_offset = None, np.inf
    for end in airport.runways:
        if abs(wrap_angle(course - end.phi)) > np.radians(options.runway_max_angle_deg):
            continue
        ux, uy = np.cos(end.phi), np.sin(end.phi)
        along = (px - end.x) * ux + (py - end.y) * uy  # < 0 before the threshold
        offset = np.abs(-(px - end.x) * uy + (py - end.y) * ux)
        # The last fix must lie on the approach (before the threshold) or over the runway.
        if not (-options.end_max_distance_m <= along[-1] <= end.length_m):
            continue
        median_offset = float(np.median(offset))
        if median_offset <= options.runway_max_offset_m and median_offset < best_offset:
            best, best_offset = end.ident, median_offset
    return best


def is_arrival(seg: Segment, options: ArrivalOptions) -> bool:
    start_distance = np.hypot(seg.x[0], seg.y[0])
    return bool(
        start_distance >= options.start_min_distance_m
        and seg.z[0] >= options.start_min_height_m
        and seg.z[-1] <= options.end_max_height_m
    )


def fit_flight(
    seg: Segment, runway: str | None, airport: Airport, options: ArrivalOptions
) -> Flight:
    t_ref = float(seg.t[0])
    tau = seg.t - t_ref
    n = tau.shape[0]
    tcks = []
    for values, sigma in (
        (seg.x, options.smoothing_xy_m),
        (seg.y, options.smoothing_xy_m),
        (seg.z, options.smoothing_z_m),
    ):
        tck = interpolate.splrep(tau, values, k=3, s=n * sigma**2)
        tcks.append((np.asarray(tck[0]), np.asarray(tck[1]), int(tck[2])))
    splines = FlightSplines(t_ref=t_ref, tck=tuple(tcks))
    t = ticks(t_ref, float(tau[-1]), options.sample_dt)
    s = splines.states(t)
    return Flight(
        callsign=seg.callsign,
        icao24=seg.icao24,
        runway=runway,
        airport=airport.icao,
        t=t,
        x=s[:, 0],
        y=s[:, 1],
        z=s[:, 2],
        phi=s[:, 3],
        splines=splines,
    )


def find_arrivals(
    states: pd.DataFrame, airport: Airport, options: ArrivalOptions = ArrivalOptions()
) -> tuple[list[Flight], int]:
    """(arrivals sorted by start time, number of flights examined) from normalised states."""
    return arrivals_of(clean_states(states, options), airport, options)


def arrivals_of(
    cleaned: pd.DataFrame, airport: Airport, options: ArrivalOptions
) -> tuple[list[Flight], int]:
    segments = segment_flights(cleaned, airport, options)
    flights = []
    for seg in segments:
        if not is_arrival(seg, options):
            continue
        runway = assign_runway(seg, airport, options)
        if runway is None and airport.runways:
            continue  # ends low but not on a final to this airport (a neighbour's arrival)
        flights.append(fit_flight(seg, runway, airport, options))
    flights.sort(key=lambda f: (f.t0, f.icao24))
    return flights, len(segments)
