"""`atc-irl data`: a summary of the recorded arrivals at an airport and a picture of them.

The PNG has two panels: the tracks seen from above, coloured by landing runway, over the
runway layout (km); and height above the airport against the distance still to fly (km).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from atc_env.data.airports import Airport, get_airport
from atc_env.data.cleaning import describe_drops
from atc_env.data.flight import Flight
from atc_env.data.load import load_arrivals_report
from atc_env.errors import output_folder
from atc_env.plots import pyplot, save_png
from irl.commands.options import DataCommand


def max_airborne(flights: list[Flight]) -> tuple[int, float]:
    """(most flights airborne at once, first UNIX time it happens) from their [t0, t1] spans."""
    if not flights:
        return 0, float("nan")
    # Sweep over span ends; at equal times starts come first so touching spans overlap.
    events = sorted([(f.t0, 0, +1) for f in flights] + [(f.t1, 1, -1) for f in flights])
    best, best_t, now = 0, events[0][0], 0
    for t, _, step in events:
        now += step
        if now > best:
            best, best_t = now, t
    return best, float(best_t)


def distance_to_go(flight: Flight, airport: Airport) -> np.ndarray:
    """(N,) m: path length still to fly to the last fix, plus last fix to the threshold."""
    step = np.hypot(np.diff(flight.x), np.diff(flight.y))
    remaining = np.concatenate([np.cumsum(step[::-1])[::-1], [0.0]])
    if flight.runway is not None:
        end = airport.runway(flight.runway)
        remaining = remaining + np.hypot(flight.x[-1] - end.x, flight.y[-1] - end.y)
    return remaining


def _utc(t: float) -> str:
    return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


def summarize(flights: list[Flight], airport: Airport) -> dict:
    runways = Counter(f.runway or "unknown" for f in flights)
    most, when = max_airborne(flights)
    durations = np.array([f.duration for f in flights])
    return {
        "airport": airport.icao,
        "name": airport.name,
        "arrivals": len(flights),
        "runways": dict(sorted(runways.items())),
        "start": _utc(min(f.t0 for f in flights)),
        "end": _utc(max(f.t1 for f in flights)),
        "max_airborne": most,
        "max_airborne_at": _utc(when),
        "median_duration_s": float(np.median(durations)),
    }


def plot_arrivals(flights: list[Flight], airport: Airport, path: Path) -> None:
    plt = pyplot()

    counts = Counter(f.runway or "unknown" for f in flights)
    idents = sorted(counts)
    colours = {r: plt.get_cmap("tab10")(i % 10) for i, r in enumerate(idents)}
    fig, (top, side) = plt.subplots(1, 2, figsize=(14, 6.5))
    for f in flights:
        c = colours[f.runway or "unknown"]
        top.plot(f.x / 1000, f.y / 1000, color=c, lw=0.8, alpha=0.8)
        top.plot(f.x[0] / 1000, f.y[0] / 1000, "o", color=c, ms=3)
        side.plot(distance_to_go(f, airport) / 1000, f.z, color=c, lw=0.8, alpha=0.8)
    # An inset zooms on the runway layout, where the finals converge.
    zoom = top.inset_axes([0.02, 0.02, 0.34, 0.34])
    for f in flights:
        zoom.plot(f.x / 1000, f.y / 1000, color=colours[f.runway or "unknown"], lw=0.6, alpha=0.6)
    for end in airport.runways:  # each runway drawn from both ends: the line overlaps itself
        ux, uy = np.cos(end.phi), np.sin(end.phi)
        xs = np.array([end.x, end.x + end.length_m * ux]) / 1000
        ys = np.array([end.y, end.y + end.length_m * uy]) / 1000
        for ax in (top, zoom):
            ax.plot(xs, ys, color="black", lw=2.0, solid_capstyle="butt")
        # Label at the threshold, pushed back along the approach so parallel runways stay legible.
        zoom.annotate(
            end.ident,
            (end.x / 1000, end.y / 1000),
            fontsize=6,
            ha="center",
            va="center",
            xytext=(-14 * ux, -14 * uy),
            textcoords="offset points",
        )
    corners = [
        abs(v)
        for e in airport.runways
        for v in (e.x, e.y, e.x + e.length_m * np.cos(e.phi), e.y + e.length_m * np.sin(e.phi))
    ]
    extent = max(corners, default=3000.0) / 1000 + 1.5
    zoom.set_xlim(-extent, extent)
    zoom.set_ylim(-extent, extent)
    zoom.set_aspect("equal")
    zoom.tick_params(labelsize=6)
    zoom.set_facecolor("white")
    for r in idents:
        top.plot([], [], color=colours[r], label=f"{r} ({counts[r]})")
    top.plot(0, 0, "k+", ms=10)
    top.set_aspect("equal")
    top.set_xlabel("east (km)")
    top.set_ylabel("north (km)")
    top.set_title(f"{airport.icao}: {len(flights)} recorded arrivals, by landing runway")
    top.legend(loc="upper right", fontsize=8)
    top.grid(alpha=0.3)
    side.set_xlabel("distance to go (km)")
    side.set_ylabel("height above the airport (m)")
    side.set_title("descent profiles")
    side.set_xlim(left=0)
    side.grid(alpha=0.3)
    fig.text(0.01, 0.01, "Data: OpenSky Network (via the traffic package)", fontsize=7, alpha=0.7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    save_png(fig, path)


def run(command: DataCommand) -> dict:
    """Print a summary of the arrivals at the command's airport and write
    OUT/<airport>_arrivals.png."""
    info = get_airport(command.airport)
    output_folder(command.out)
    flights, report = load_arrivals_report(
        info, command.data, **dataclasses.asdict(command.data_options)
    )
    summary = summarize(flights, info)
    summary["rows"], summary["dropped"] = report.rows, report.drops
    png = Path(command.out) / f"{info.icao}_arrivals.png"
    plot_arrivals(flights, info, png)
    summary["png"] = str(png)
    runways = ", ".join(f"{r} {n}" for r, n in summary["runways"].items())
    print(f"{info.icao} ({info.name}): {summary['arrivals']} complete arrivals")
    print(f"  runways: {runways}")
    print(f"  state vectors: {describe_drops(report.rows, report.drops)}")
    print(f"  time span: {summary['start']} to {summary['end']}")
    print(f"  most airborne at once: {summary['max_airborne']} (at {summary['max_airborne_at']})")
    print(f"  median flight time in the area: {summary['median_duration_s'] / 60:.1f} min")
    print(f"  figure: {png}")
    return summary
