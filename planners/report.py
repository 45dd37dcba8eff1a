"""`atc-irl plan`: plan one recorded arrival and draw the plan against the recording.

Also `corridor_cost`, a routing cost shaped like a learned one (low weights in the cells the
recorded arrivals pass, the default 100 elsewhere), used by the planner's tests and benchmark
before a trained cost exists.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write
from atc_env.costs import Cost
from atc_env.routing import DEFAULT_WEIGHT, PAPER_ROUTING_RESOLUTION, RoutingGrid
from atc_env.grid import Grid
from planners.search.arastar import plan
from planners.search.result import PlanResult


def corridor_cost(flights, seed: int = 0, low: tuple[float, float] = (0.0, 1.0), default: float = DEFAULT_WEIGHT) -> Cost:
    """Routing cost with a weight drawn uniformly from `low` in every cell the flights' states
    pass (4-D cells of the routing grid, bearing included) and `default` elsewhere."""
    if not flights:
        raise ValueError("corridor_cost needs at least one flight")
    grid = Grid(PAPER_ROUTING_RESOLUTION)
    keys = np.unique(np.concatenate([grid.key(f.states) for f in flights]))
    weights = np.random.default_rng(seed).uniform(low[0], low[1], size=keys.shape[0])
    return Cost(routing=RoutingGrid.from_weights(keys, weights, grid=grid, default=default))


def plan_report(
    airport: str = "LFPG",
    path: str | None = None,
    flight: int = 0,
    cost: Cost | None = None,
    time_limit: float = 5.0,
    out: str | Path = "out",
) -> PlanResult:
    """Plan arrival `flight` from its first to its last recorded state and write
    out/plan_<airport>_<flight>.png (top-down in km, altitude against time).

    A trained model's cost (`irl.load_cost`) carries the search settings it was trained with."""
    from atc_env.data.load import load_arrivals

    flights = load_arrivals(airport, path)
    if not 0 <= flight < len(flights):
        raise ValueError(f"flight {flight} out of range: {airport} has {len(flights)} arrivals (0..{len(flights) - 1})")
    f = flights[flight]
    result = plan(f.states[0], f.states[-1], cost, time_limit=time_limit, t0=f.t0)
    print(_summary(airport, flight, f, result, cost))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _draw(f, result, out / f"plan_{airport}_{flight}.png", airport, flight)
    return result


def _summary(airport, index, f, r: PlanResult, cost) -> str:
    kind = "path length only" if cost is None else "routing" if cost.separation is None else "routing + separation"
    if r.timed_out:
        return (f"{airport} flight {index} ({f.callsign}): no plan within the budget "
                f"({r.expansions} expansions, {r.seconds:.2f} s, {r.status}) [{kind}]")
    recorded = (cost or Cost()).path_cost(f.states, f.t)
    return (
        f"{airport} flight {index} ({f.callsign}) [{kind}]: {len(r.actions)} primitives, cost {r.cost:,.0f} "
        f"(recording {recorded:,.0f}), bound eps {r.epsilon:.3f}, {len(r.passes)} passes, "
        f"first solution {r.time_to_first:.3f} s, {r.expansions} expansions in {r.seconds:.2f} s ({r.status})"
    )


def _draw(f, r: PlanResult, png: Path, airport: str, index: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    top.set(xlabel="east (km)", ylabel="north (km)", aspect="equal",
            title=f"{airport} arrival {index}: {'timed out' if r.timed_out else f'cost {r.cost / 1e3:,.1f} km-eq'}")
    side.set(xlabel="minutes since start", ylabel="height above airport (m)", title="altitude")
    for ax in (top, side):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    atomic_write(png, lambda fh: fig.savefig(fh, format="png", dpi=110))
    plt.close(fig)
