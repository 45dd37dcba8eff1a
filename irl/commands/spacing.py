"""`atc-irl spacing`: the spacing controllers kept, closest horizontal spacing of recorded pairs
within 1,000 ft per flow phase (atc_env/spacing.py), as OUT/spacing.json and a histogram
OUT/spacing.png with the 3 NM minimum and, given a model, its learned J_o radius drawn on it.
`atc-irl train` writes the same two files into the model folder, next to the learned thresholds.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write_text
from atc_env.data.airports import Airport, get_airport
from atc_env.data.flight import Flight
from atc_env.data.load import load_arrivals
from atc_env.errors import output_folder
from atc_env.plots import pyplot, save_png
from atc_env.separation import SEPARATION_XY
from atc_env.spacing import PHASES, recorded_spacing, spacing_table
from atc_env.units import NM
from irl.commands.options import SpacingCommand
from irl.model_folder import load_metadata


def run(command: SpacingCommand) -> dict:
    """Write spacing.json and spacing.png of the command's airport into OUT and print the
    summary."""
    airport = get_airport(command.airport)
    v_xy = v_z = None
    if command.model is not None:
        learned = load_metadata(command.model)["separation"]
        v_xy, v_z = learned["v_xy_m"], learned["v_z_m"]
    out = output_folder(command.out)
    flights = load_arrivals(airport, command.data, **dataclasses.asdict(command.data_options))
    report = spacing_report(flights, airport, v_xy, v_z, out)
    print(summary_line(report))
    return report


def summary_line(report: dict) -> str:
    """One line on the recorded pairs within 1,000 ft (and the share inside a learned v_xy)."""
    every = report["table"]["all"]
    if not every["pairs"]:
        return f"{report['airport']}: no recorded pairs within 1,000 ft (spacing.json, spacing.png)"
    inside = (
        f", {every['inside_learned_v_xy']:.0%} inside v_xy"
        if "inside_learned_v_xy" in every
        else ""
    )
    return (
        f"recorded pairs within 1,000 ft: {every['pairs']}, "
        f"closest spacing median {every['median_km']:.1f} km{inside} (spacing.json, spacing.png)"
    )


def spacing_report(
    flights: list[Flight], airport: Airport, v_xy: float | None, v_z: float | None, out: str | Path
) -> dict:
    """Write spacing.json and spacing.png into `out`; returns the JSON dict."""
    records = recorded_spacing(flights, airport)
    table = spacing_table(records, v_xy)
    report = {
        "airport": airport.icao,
        "rule": "closest horizontal spacing of recorded pairs while within 1,000 ft",
        "learned": {"v_xy_m": v_xy, "v_z_m": v_z},
        "table": table,
        "pairs": records,
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "spacing.json", json.dumps(report, indent=2))
    _plot(records, v_xy, airport.icao, out / "spacing.png")
    return report


def _plot(records: list[dict], v_xy: float | None, airport: str, path: Path) -> None:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 3.8))
    bins = np.arange(0.0, 30.5, 1.0)
    data = [[r["closest_xy_m"] / 1e3 for r in records if r["phase"] == p] for p in PHASES]
    ax.hist(data, bins=bins, stacked=True, label=list(PHASES))
    ax.axvline(
        SEPARATION_XY / 1e3, color="k", ls="--", label=f"3 NM ({SEPARATION_XY / 1e3:.2f} km)"
    )
    if v_xy is not None:
        ax.axvline(v_xy / 1e3, color="r", label=f"learned v_xy ({v_xy / 1e3:.2f} km)")
    ax.set_xlabel("closest horizontal spacing while within 1,000 ft, km")
    ax.set_ylabel("recorded pairs")
    ax.set_title(
        f"{airport}: spacing the recorded traffic kept ({len(records)} pairs, "
        f"{NM / 1e3 * 3:.1f} km = 3 NM)",
        fontsize=10,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path)
