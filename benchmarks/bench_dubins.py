"""Dubins car lengths and the Dubins airplane heuristic: evaluations per second.

Measures, in one process on the same random cases:
  - OMPL's compiled DubinsStateSpace.distance called from Python (the baseline),
  - our scalar Python API, the batched API, and the numba kernel inside a numba loop (the way
    the planner calls it), for the car length and for the airplane heuristic (Algorithm 1).
Run: python benchmarks/bench_dubins.py [n]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from atc_env.dynamics import DubinsAirplane  # noqa: E402
from planners.heuristics.dubins import (  # noqa: E402
    dubins_airplane_heuristic,
    dubins_airplane_heuristic_nb,
    dubins_airplane_heuristics,
    dubins_car_length,
    dubins_car_length_nb,
    dubins_car_lengths,
)


@numba.njit(cache=True)
def _loop_car(starts, goals, radius):
    total = 0.0
    for i in range(starts.shape[0]):
        total += dubins_car_length_nb(
            starts[i, 0], starts[i, 1], starts[i, 2], goals[i, 0], goals[i, 1], goals[i, 2], radius
        )
    return total


@numba.njit(cache=True)
def _loop_airplane(starts, goals, speed, turn, climb):
    total = 0.0
    for i in range(starts.shape[0]):
        s, g = starts[i], goals[i]
        total += dubins_airplane_heuristic_nb(
            s[0], s[1], s[2], s[3], g[0], g[1], g[2], g[3], speed, turn, climb
        )
    return total


def best_of(fn, repeats: int = 3) -> float:
    """Fastest of a few runs, seconds (the machine is shared: the minimum is the least noisy)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main(n: int = 200_000) -> None:
    model = DubinsAirplane()
    radius = model.min_turn_radius
    rng = np.random.default_rng(0)
    starts = np.column_stack(
        [rng.uniform(-6e4, 6e4, (n, 2)), rng.uniform(0, 9000, n), rng.uniform(-np.pi, np.pi, n)]
    )
    goals = np.column_stack(
        [rng.uniform(-6e4, 6e4, (n, 2)), rng.uniform(0, 9000, n), rng.uniform(-np.pi, np.pi, n)]
    )
    poses_s, poses_g = (
        np.ascontiguousarray(starts[:, [0, 1, 3]]),
        np.ascontiguousarray(goals[:, [0, 1, 3]]),
    )
    n_py = min(n, 20_000)  # the pure-Python loops are slow; time a slice
    speed, turn, climb = model.speed, model.max_turn_rate, model.max_climb_rate

    # warm up (compilation or cache load is not what we measure)
    _loop_car(poses_s[:10], poses_g[:10], radius)
    _loop_airplane(starts[:10], goals[:10], speed, turn, climb)
    dubins_car_lengths(poses_s[:10], poses_g[:10], radius)
    dubins_airplane_heuristics(starts[:10], goals[:10], model)

    rows = []
    try:
        import ompl.base as ob

        space = ob.DubinsStateSpace(radius)
        a, b = space.allocState(), space.allocState()
        ps, pg = poses_s[:n_py].tolist(), poses_g[:n_py].tolist()

        def ompl_loop():
            for s, g in zip(ps, pg):
                a.setX(s[0])
                a.setY(s[1])
                a.setYaw(s[2])
                b.setX(g[0])
                b.setY(g[1])
                b.setYaw(g[2])
                space.distance(a, b)

        def ompl_distance_only():
            for _ in range(n_py):
                space.distance(a, b)

        rows.append(("OMPL distance from Python (set states + distance)", n_py, best_of(ompl_loop)))
        rows.append(
            ("OMPL distance from Python (distance call only)", n_py, best_of(ompl_distance_only))
        )
        baseline = rows[0][2] / n_py
    except ImportError:
        baseline = None

    ps_list, pg_list = list(poses_s[:n_py]), list(poses_g[:n_py])
    st_list, gl_list = list(starts[:n_py]), list(goals[:n_py])
    rows.append(
        (
            "car length, scalar Python API",
            n_py,
            best_of(lambda: [dubins_car_length(s, g, radius) for s, g in zip(ps_list, pg_list)]),
        )
    )
    rows.append(
        (
            "car length, batched API",
            n,
            best_of(lambda: dubins_car_lengths(poses_s, poses_g, radius)),
        )
    )
    rows.append(
        (
            "car length, numba kernel in a numba loop",
            n,
            best_of(lambda: _loop_car(poses_s, poses_g, radius)),
        )
    )
    rows.append(
        (
            "airplane heuristic, scalar Python API",
            n_py,
            best_of(
                lambda: [dubins_airplane_heuristic(s, g, model) for s, g in zip(st_list, gl_list)]
            ),
        )
    )
    rows.append(
        (
            "airplane heuristic, batched API",
            n,
            best_of(lambda: dubins_airplane_heuristics(starts, goals, model)),
        )
    )
    rows.append(
        (
            "airplane heuristic, numba kernel in a numba loop",
            n,
            best_of(lambda: _loop_airplane(starts, goals, speed, turn, climb)),
        )
    )
    small = np.ascontiguousarray(starts[:15]), np.ascontiguousarray(goals[:15])
    rows.append(
        (
            "airplane heuristic, batches of 15 (one expansion)",
            15 * 2000,
            best_of(lambda: [dubins_airplane_heuristics(*small, model) for _ in range(2000)]),
        )
    )

    print(f"{'what':55s} {'evals':>8s} {'us/eval':>9s} {'evals/s':>12s} {'vs OMPL':>8s}")
    for name, count, seconds in rows:
        per = seconds / count
        ratio = f"{baseline / per:7.2f}x" if baseline else "    n/a"
        print(f"{name:55s} {count:8d} {per * 1e6:9.3f} {1 / per:12,.0f} {ratio}")
    print("(vs OMPL: how many times faster than OMPL's distance from Python, states set per call)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
