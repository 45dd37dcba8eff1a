"""The entry points of the data wing: `load_arrivals` and `load_arrivals_report`.

A table goes through `atc_env.data.readers` (read, normalise), `atc_env.data.cleaning` (drop
impossible and routine rows) and `atc_env.data.detect` (segment, find the arrivals, fit
splines); the result is cached per table (`atc_env.data.cache`). A directory or glob of many
tables goes to `atc_env.data.multifile`. Both entry points take an `Airport` or an ICAO code and
resolve it once; everything below them takes the `Airport`.
"""

from __future__ import annotations

import dataclasses
import logging
import os

from atc_env.data import multifile, readers
from atc_env.data.airports import Airport, get_airport
from atc_env.data.cache import cache_file, cached, load_saved_arrivals, save_arrivals
from atc_env.data.cleaning import (
    IMPOSSIBLE,
    ArrivalOptions,
    LoadReport,
    clean_states_counted,
    describe_drops,
)
from atc_env.data.detect import arrivals_of
from atc_env.data.flight import Flight
from atc_env.errors import InputError
from atc_env.units import FT

_log = logging.getLogger(__name__)


def _checked(
    flights: list[Flight], report: LoadReport, source, info: Airport, opts: ArrivalOptions
) -> list[Flight]:
    """Log what loading dropped (a warning for impossible rows); no arrival at all is an error."""
    if report.rows == sum(report.drops.values()):
        raise InputError(
            f"no usable state vectors: {describe_drops(report.rows, report.drops)}", source
        )
    impossible = sum(report.drops.get(r, 0) for r in IMPOSSIBLE)
    _log.log(logging.WARNING if impossible else logging.INFO, "%s", report.line())
    if not flights:
        raise InputError(
            f"no complete arrivals at {info.icao}: {report.examined} flight(s) examined, none "
            f"started >= {opts.start_min_distance_m / 1000:.0f} km out "
            f"above {opts.start_min_height_m:.0f} m "
            "and ended on a final to one of its runways "
            f"({describe_drops(report.rows, report.drops)})",
            source,
        )
    return flights


def _metres_in_feet(states, cleaned, info: Airport, opts: ArrivalOptions, source) -> None:
    """A feet column (the traffic schema's `altitude`) that finds no arrival but would as metres
    holds metres: an InputError naming it and the unit (only where loading fails anyway)."""
    column, unit = states.attrs.get("altitude", (None, None))
    if unit != "ft":
        return
    as_metres, _ = arrivals_of(cleaned.assign(alt_m=cleaned["alt_m"].to_numpy() / FT), info, opts)
    if as_metres:
        raise InputError(
            f"no complete arrivals at {info.icao} with column {column!r} read as feet "
            "(the traffic schema's unit), but "
            f"{len(as_metres)} with it read as metres: it holds metres; "
            f"convert it to feet (metres / {FT}), or name "
            "it baroaltitude (OpenSky's schema, metres)",
            source,
        )


def load_arrivals(
    airport: str | Airport = "LFPG",
    path: str | os.PathLike | None = None,
    *,
    cache: bool = True,
    mapper=None,
    **options,
) -> list[Flight]:
    """Complete recorded arrivals at `airport` (an ICAO code or an `Airport`), sorted by start time.

    `path`: a state-vector table (csv, csv.gz, parquet, json(.gz)), or a directory or glob of
    many (`atc_env.data.multifile`: read per file, through `mapper(fn, items)` if given, e.g.
    `irl.parallel.Workers.map`; flights crossing files joined); None reads the embedded
    OpenSky sample. `options`: fields of `ArrivalOptions`. `cache`: reuse processed arrivals
    stored under `cache_dir()` (keyed by the file, the options and the code). Bad input raises
    `atc_env.errors.InputError` naming the file and the problem.
    """
    return load_arrivals_report(airport, path, cache=cache, mapper=mapper, **options)[0]


def load_arrivals_report(
    airport: str | Airport = "LFPG",
    path: str | os.PathLike | None = None,
    *,
    cache: bool = True,
    mapper=None,
    **options,
) -> tuple[list[Flight], LoadReport]:
    """`load_arrivals` and what cleaning dropped (logged: a warning when rows were impossible)."""
    valid = {f.name for f in dataclasses.fields(ArrivalOptions)}
    unknown = sorted(set(options) - valid)
    if unknown:
        raise InputError(
            f"load_arrivals: unknown option(s) {', '.join(unknown)}; "
            f"known: {', '.join(sorted(valid))}"
        )
    opts = ArrivalOptions(**options)
    info = airport if isinstance(airport, Airport) else get_airport(airport)
    if multifile.is_many(path):
        flights, report = multifile.load_many(path, info, opts, cache=cache, mapper=mapper)
        return _checked(flights, report, path, info, opts), report
    source = readers.table_source(path)

    def build() -> tuple[list[Flight], LoadReport]:
        states, cut = readers.read_source(source)
        cleaned, drops = clean_states_counted(states, opts)
        drops = {"truncated_last_row": cut, **drops}
        rows = len(states) + cut
        if len(cleaned) == 0:
            raise InputError(f"no usable state vectors: {describe_drops(rows, drops)}", source)
        flights, examined = arrivals_of(cleaned, info, opts)
        if not flights:
            _metres_in_feet(states, cleaned, info, opts, source)
        report = LoadReport(str(source), rows, drops, examined, len(flights))
        _checked(flights, report, source, info, opts)
        return flights, report

    return cached(
        cache_file(source, info, opts) if cache else None, load_saved_arrivals, build, save_arrivals
    )
