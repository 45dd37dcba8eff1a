"""benchmarks/detour_traffic.py: its traffic counts, per-route ranks and detours, against direct
computations on the real LFPG arrivals and on random landing times."""

from __future__ import annotations

import numpy as np
from repo_scripts import load_script  # tests/ is on sys.path

from atc_env.dynamics import DubinsAirplane
from irl.split import MIN_ROUTE_FLIGHTS, route_of

BENCH = load_script("benchmarks/detour_traffic.py")


def test_traffic_counts_match_a_loop_over_pairs():
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = int(rng.integers(2, 40))
        t1 = np.sort(rng.uniform(0, 10_800, n))
        t0 = t1 - rng.uniform(600, 3_000, n)
        landing, airborne = BENCH.traffic_counts(t0, t1)
        for i in range(n):
            others = [j for j in range(n) if j != i]
            assert landing[i] == sum(abs(t1[j] - t1[i]) <= BENCH.LANDING_WINDOW for j in others)
            assert airborne[i] == sum(
                t0[j] <= t1[i] and t1[j] >= t1[i] - BENCH.APPROACH_WINDOW for j in others
            )


def test_within_route_ranks_span_each_route(lfpg_arrivals):
    routes = [route_of(f) for f in lfpg_arrivals]
    values = np.random.default_rng(1).normal(size=len(routes))
    ranks = BENCH.within_routes(values, routes)
    for route in set(routes):
        members = [i for i, r in enumerate(routes) if r == route]
        if len(members) < MIN_ROUTE_FLIGHTS:
            assert np.isnan(ranks[members]).all()
            continue
        r = ranks[members]
        assert r.min() == 0.0 and r.max() == 1.0  # lowest and highest of the route
        assert (np.argsort(r) == np.argsort(values[members])).all()  # order kept


def test_recorded_tracks_are_no_shorter_than_the_dubins_airplane_path(lfpg_arrivals):
    model = DubinsAirplane()
    detours = np.array([BENCH.detour(f.states, model) for f in lfpg_arrivals])
    # every recorded arrival flies farther than the model's shortest path between its ends (the
    # most direct of LFPG's: 1.02), and most detour by more than 5%
    assert (detours >= 1.0).all() and np.median(detours) > 1.05
