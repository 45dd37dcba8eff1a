"""`atc-irl plan`: plan one recorded arrival and draw the plan against the recording.

The PNG (OUT/plan_<airport>_<flight>.png) shows the plan and the recording from above (km) and
their heights against time. A trained model's cost (`--model`, `irl.load_cost`) carries the
search settings it was trained with.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from atc_env.costs import Cost
from atc_env.data.airports import get_airport
from atc_env.data.load import load_arrivals
from atc_env.errors import output_folder
from atc_env.plots import pyplot, save_png
from irl.commands.options import PlanCommand
from irl.model_folder import load_cost
from planners.search.arastar import plan
from planners.search.result import PlanResult


def run(command: PlanCommand) -> PlanResult:
    """Plan arrival `command.flight` from its first to its last recorded state, print a summary
    and write OUT/plan_<airport>_<flight>.png (top-down in km, altitude against time)."""
    airport = get_airport(command.airport)
    cost = None
    if command.model is not None:  # a model of another airport only when asked for (--any-airport)
        cost = load_cost(command.model, airport=airport, allow_other_airport=command.any_airport)
    output_folder(command.out)
    flights = load_arrivals(airport, command.data, **dataclasses.asdict(command.data_options))
    index = command.flight
    if not 0 <= index < len(flights):
        raise ValueError(
            f"flight {index} out of range: {airport.icao} has {len(flights)} arrivals "
            f"(0..{len(flights) - 1})"
        )
    f = flights[index]
    result = plan(f.states[0], f.states[-1], cost, time_limit=command.time_limit, t0=f.t0)
    print(_summary(airport.icao, index, f, result, cost))
    _draw(f, result, Path(command.out) / f"plan_{airport.icao}_{index}.png", airport.icao, index)
    return result


def _summary(airport, index, f, r: PlanResult, cost) -> str:
    kind = (
        "path length only"
        if cost is None
        else "routing"
        if cost.separation is None
        else "routing + separation"
    )
    if r.timed_out:
        return (
            f"{airport} flight {index} ({f.callsign}): no plan within the budget "
            f"({r.expansions} expansions, {r.seconds:.2f} s, {r.status}) [{kind}]"
        )
    recorded = (cost or Cost()).path_cost(f.states, f.t)
    return (
        f"{airport} flight {index} ({f.callsign}) [{kind}]: {len(r.actions)} primitives, "
        f"cost {r.cost:,.0f} (recording {recorded:,.0f}), bound eps {r.epsilon:.3f}, "
        f"{len(r.passes)} passes, first solution {r.time_to_first:.3f} s, "
        f"{r.expansions} expansions in {r.seconds:.2f} s ({r.status})"
    )


def _draw(f, r: PlanResult, png: Path, airport: str, index: int) -> None:
    plt = pyplot()

    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5.5))
    top.plot(f.x / 1e3, f.y / 1e3, color="0.3", lw=1.5, label=f"recorded {f.callsign}")
    side.plot((f.t - f.t0) / 60.0, f.z, color="0.3", lw=1.5, label="recorded")
    if not r.timed_out:
        dense, times = r.dense()
        top.plot(dense[:, 0] / 1e3, dense[:, 1] / 1e3, color="tab:blue", lw=1.5, label="plan")
        top.plot(r.states[:, 0] / 1e3, r.states[:, 1] / 1e3, ".", color="tab:blue", ms=3)
        side.plot((times - f.t0) / 60.0, dense[:, 2], color="tab:blue", lw=1.5, label="plan")
    top.plot(f.x[0] / 1e3, f.y[0] / 1e3, "o", color="tab:green", label="start")
    top.plot(f.x[-1] / 1e3, f.y[-1] / 1e3, "*", color="tab:red", ms=12, label="goal")
    top.set(
        xlabel="east (km)",
        ylabel="north (km)",
        aspect="equal",
        title=f"{airport} arrival {index}: "
        f"{'timed out' if r.timed_out else f'cost {r.cost / 1e3:,.1f} km-eq'}",
    )
    side.set(xlabel="minutes since start", ylabel="height above airport (m)", title="altitude")
    for ax in (top, side):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    save_png(fig, png)
