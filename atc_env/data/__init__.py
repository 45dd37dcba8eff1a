"""The data wing: real recorded arrivals, read from state vectors, cleaned, found and fitted.

The pipeline, in order (each step a module):
1. `readers`: a table of state vectors -> one internal schema (`STATE_COLUMNS`), from the
   embedded OpenSky sample shipped in the `traffic` package (never imported) or a user's
   csv / csv.gz / parquet / json(.gz) file, with the traffic column names or OpenSky's own.
2. `cleaning`: drop on-ground rows, stale repeated positions (the receiver repeats the
   last position, ~19% of the sample), NaN and impossible altitudes (`ArrivalOptions` holds every
   threshold of the pipeline).
3. `detect`: split by icao24 and silences, drop outliers, keep the complete arrivals (far out
   and high at the start, low on a final at the end) and fit their splines.
4. `flight`: what comes out, a `Flight` per arrival (and `synchronize` to one clock).
`load` holds the entry points (`load_arrivals`, `load_arrivals_report`), `multifile` many tables
read as one, `cache` the processed arrivals under the user cache directory (`cache_dir`);
`airports` and `geo` the airport tables and the local frame.

Frame: x, y east/north of the airport reference point (`atc_env.data.geo.ENUFrame`); z is the
altitude minus the airport elevation, not the topocentric up (docs/architecture.md, "Design facts").
Names are imported on first use (`atc_env.data.load_arrivals`), so importing the package is light.
"""

from __future__ import annotations

from atc_env import lazy_exports

_NAMES = {
    "flight": ("Flight", "FlightSplines", "Traffic", "synchronize", "ticks"),
    "readers": (
        "SAMPLE_FILE",
        "INSTALL_HINT",
        "STATE_COLUMNS",
        "sample_path",
        "read_table",
        "read_states",
        "normalize_states",
    ),
    "cleaning": (
        "ArrivalOptions",
        "DROP_REASONS",
        "IMPOSSIBLE",
        "clean_states",
        "clean_states_counted",
        "describe_drops",
        "LoadReport",
    ),
    "detect": ("Segment", "segment_flights", "assign_runway", "find_arrivals"),
    "cache": ("cache_dir",),
    "load": ("load_arrivals", "load_arrivals_report"),
    "multifile": ("load_many",),
    "airports": ("Airport", "RunwayEnd", "get_airport"),
    "geo": ("ENUFrame",),
}
_OWNERS = {name: f"{__name__}.{module}" for module, names in _NAMES.items() for name in names}
__getattr__, __dir__ = lazy_exports(__name__, _OWNERS)
__all__ = sorted(_OWNERS)
