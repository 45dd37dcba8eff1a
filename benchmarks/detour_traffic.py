"""Do the recorded arrivals detour more when the traffic is heavier? A check of the hypothesis in
docs/design.md ("The routing cost", what stays hard) that the traffic of the moment tells a
direct routing from a vectored one of the same route.

For every arrival of the embedded sample: its detour, the recorded track's length over the
Dubins airplane path from its first state to its last (paper Algorithm 1: 1.0 is the shortest
flyable path), and two counts of traffic: the other arrivals landing within 10 minutes of it,
and the other arrivals airborne during its last 20 minutes. Spearman rank correlations over all
flights, and within routes (landing flow x entry sector, `irl.split.route_of`: ranks taken per
route of at least three flights, so that the geometry of a route, which sets most of its
detour, does not count).

    python benchmarks/detour_traffic.py                  # LFPG, the embedded sample
    python benchmarks/detour_traffic.py --airport LFPO
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.stats import rankdata, spearmanr

from atc_env import load_arrivals
from atc_env.dynamics import DubinsAirplane
from irl.split import MIN_ROUTE_FLIGHTS, route_of
from planners.heuristics.dubins import dubins_airplane_heuristic_nb

LANDING_WINDOW = 600.0  # s either side of a landing: "landing within 10 minutes"
APPROACH_WINDOW = 1200.0  # s before a landing: "airborne during its last 20 minutes"


def detour(states: np.ndarray, model: DubinsAirplane) -> float:
    """Recorded 3-D track length over the Dubins airplane path from its first to last state."""
    flown = float(np.sum(np.linalg.norm(np.diff(states[:, :3], axis=0), axis=1)))
    a, b = states[0], states[-1]
    shortest = dubins_airplane_heuristic_nb(
        *a, *b, model.speed, model.max_turn_rate, model.max_climb_rate
    )
    return flown / shortest


def traffic_counts(t0: np.ndarray, t1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per arrival: others landing within LANDING_WINDOW, others airborne in its approach."""
    landing = np.abs(t1[:, None] - t1[None, :]) <= LANDING_WINDOW
    airborne = (t0[None, :] <= t1[:, None]) & (t1[None, :] >= t1[:, None] - APPROACH_WINDOW)
    return landing.sum(axis=1) - 1, airborne.sum(axis=1) - 1  # minus the arrival itself


def within_routes(values: np.ndarray, routes: list) -> np.ndarray:
    """Ranks scaled to [0, 1] within each route of >= MIN_ROUTE_FLIGHTS flights; NaN elsewhere."""
    out = np.full(len(values), np.nan)
    for route in set(routes):
        members = [i for i, r in enumerate(routes) if r == route]
        if len(members) >= MIN_ROUTE_FLIGHTS:
            ranks = rankdata(values[members])
            out[members] = (ranks - 1) / (len(members) - 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--airport", default="LFPG")
    args = ap.parse_args()
    flights = load_arrivals(args.airport)
    model = DubinsAirplane()
    detours = np.array([detour(f.states, model) for f in flights])
    t0 = np.array([f.t[0] for f in flights])
    t1 = np.array([f.t[-1] for f in flights])
    landing, airborne = traffic_counts(t0, t1)
    routes = [route_of(f) for f in flights]
    print(f"{len(flights)} {args.airport} arrivals; detour median {np.median(detours):.3f}")
    for name, counts in (("landing within 10 min", landing), ("airborne in approach", airborne)):
        rho, p = spearmanr(detours, counts)
        d, c = within_routes(detours, routes), within_routes(counts.astype(float), routes)
        keep = np.isfinite(d) & np.isfinite(c)
        rho_r, p_r = spearmanr(d[keep], c[keep])
        print(
            f"detour vs {name}: all flights rho {rho:+.2f} (p {p:.2f}); "
            f"within routes rho {rho_r:+.2f} (p {p_r:.2f}, {int(keep.sum())} flights)"
        )


if __name__ == "__main__":
    main()
