r"""Benchmark the ARA* planner: compiled speed against plain Python, and every LFPG arrival.

    python benchmarks/bench_planner.py            # all parts (~10-20 min on 2 shared cores)
    python benchmarks/bench_planner.py --part speed
    python benchmarks/bench_planner.py --part arrivals --budgets 1 5 30
    python benchmarks/bench_planner.py --part anytime --full-budget 5
    python benchmarks/bench_planner.py --part heldout --model runs/lfpg --budgets 1 5 15
    python benchmarks/bench_planner.py --part share --model runs/lfpg \
        --expansions 150000 600000 --shares 0.3 1
    python benchmarks/bench_planner.py --part arrivals --budgets 1 5 --stride 4   # quick subset

Parts:
- speed: one fixed problem (LFPG arrival 0, path length only, one weighted-A* pass at eps 2)
  run by the compiled search and by tests/reference_search.python_astar (the same algorithm in
  plain Python) for the same number of expansions, in this process; prints expansions/s of
  both and the ratio, then the compiled search's steady rate over a long run, under path length
  and (with a model at --model) under its learned cost.
- arrivals: every embedded LFPG arrival planned from its first to its last recorded state.
  The time-out fraction at a budget B is the fraction whose first solution took longer than
  B; the first pass does not depend on the budget, so one run per arrival, stopped at its
  first solution (or the largest budget), gives every budget's figure. Configurations: path
  length only (eps 5), and a routing cost shaped like a learned one
  (planners.corridor.corridor_cost: weights U(0, 1) in the 4-D cells the recorded arrivals
  pass, 100 elsewhere): the previous default (one ARA* pass at eps 151.5, no greedy pass)
  as the baseline, then the greedy first pass (the default) with the cost-aware heuristic
  on and off (max_passes=1). `--stride k` keeps every k-th arrival.
- anytime: a full anytime run at `--full-budget` s per arrival reports the final costs.
- heldout: a trained model's held-out flights through the plain call at wall-clock budgets.
- share: the same flights at fixed expansion budgets with the guided pass given each share
  (not part of "all": a comparison of settings, not of speed).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from atc_env.data.load import load_arrivals  # noqa: E402
from planners import plan, planner_config  # noqa: E402
from planners.corridor import corridor_cost  # noqa: E402


def _reference():
    spec = importlib.util.spec_from_file_location(
        "reference_search", ROOT / "tests" / "reference_search.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench_speed(flights, n_python: int, n_long: int, learned=None) -> None:
    """Compiled against plain Python on the fixed problem, then the compiled search's steady
    rate there under path length and, with `learned` (a trained model's cost), under it."""
    f = flights[0]
    start, goal = f.states[0], f.states[-1]
    plan(start, goal, time_limit=None, max_expansions=10)  # compile / load the cache
    ref = _reference()

    t = time.perf_counter()
    c = time.process_time()
    py_cost, py_exp = ref.python_astar(start, goal, 2.0, n_python)
    py_wall, py_cpu = time.perf_counter() - t, time.process_time() - c

    t = time.perf_counter()
    c = time.process_time()
    r = plan(start, goal, time_limit=None, max_expansions=py_exp, eps_initial=2.0, eps_final=2.0)
    nb_wall, nb_cpu = time.perf_counter() - t, time.process_time() - c
    print(f"fixed problem: LFPG arrival 0 ({f.callsign}), path length only, one pass at eps 2")
    print(
        f"  plain Python : {py_exp:>9,} expansions in {py_wall:6.2f} s wall "
        f"({py_exp / py_wall:>10,.0f}/s, "
        f"{py_exp / py_cpu:>10,.0f}/s CPU)  cost {py_cost:,.1f}"
    )
    print(
        f"  compiled     : {r.expansions:>9,} expansions in {nb_wall:6.2f} s wall "
        f"({r.expansions / nb_wall:>10,.0f}/s, "
        f"{r.expansions / nb_cpu:>10,.0f}/s CPU)  cost {r.cost:,.1f}"
    )
    print(
        f"  ratio        : {(r.expansions / nb_wall) / (py_exp / py_wall):.1f}x wall, "
        f"{(r.expansions / nb_cpu) / (py_exp / py_cpu):.1f}x CPU"
    )
    _long_runs(start, goal, n_long, None, "path length")
    if learned is not None:
        plan(start, goal, learned, time_limit=None, max_expansions=10)  # its tables, once
        _long_runs(start, goal, n_long, learned, "learned cost")


def _long_runs(start, goal, n_long: int, cost, label: str) -> None:
    """The steady rate: `n_long` expansions at eps 1 on the fixed problem, twice.

    1M expansions: eps 1 on this problem runs that far (about 8 records an expansion, so
    max_records above the default). The first run maps fresh pages, the second reuses the
    thread's search memory (planners.search.memory._Buffers), as every plan after the first
    does. Under a learned cost the heuristic's tables are cached by the call before."""
    for run in ("first", "second"):
        t = time.perf_counter()
        c = time.process_time()
        r = plan(
            start,
            goal,
            cost,
            time_limit=None,
            max_expansions=n_long,
            eps_initial=1.0,
            eps_final=1.0,
            max_records=1 << 24,
        )
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        print(
            f"  long run eps 1, {label} ({run}): {r.expansions:,} expansions in {wall:.2f} s: "
            f"{r.expansions / wall:,.0f}/s wall, "
            f"{r.expansions / cpu:,.0f}/s CPU ({r.status})"
        )


def _first_solutions(flights, cost, budget, **options):
    """Per arrival: seconds to the first solution (inf if none within budget), expansions, s."""
    first, expansions, seconds = [], [], []
    for f in flights:
        r = plan(f.states[0], f.states[-1], cost, time_limit=budget, t0=f.t0, **options)
        first.append(r.time_to_first if not r.timed_out else math.inf)
        expansions.append(r.expansions)
        seconds.append(r.seconds)
    return np.array(first), np.array(expansions), np.array(seconds)


def _report(name, first, expansions, seconds, budgets):
    fractions = ", ".join(f"{np.mean(first > b):.1%} at {b:g} s" for b in budgets)
    solved = first[np.isfinite(first)]
    median = f"{np.median(solved):.3f} s" if solved.size else "n/a"
    print(
        f"  {name}: time-outs {fractions}; median time to first solution {median}; "
        f"{expansions.sum() / seconds.sum():,.0f} expansions/s"
    )


def bench_arrivals(flights, budgets) -> None:
    top = max(budgets)
    print(f"{len(flights)} LFPG arrivals, first solutions (budgets {budgets} s)")
    first = _first_solutions(flights, None, top, eps_initial=5.0, eps_final=5.0)
    _report("path length only, eps 5", *first, budgets)
    cost = corridor_cost(flights, seed=0)
    eps0 = 1.5 * (1.0 + cost.routing.default)
    rows = {}
    for name, options in (
        # baseline: the previous default, one ARA* pass at eps 1.5 (1 + default), no greedy pass
        (
            "corridor cost, ARA* eps 151.5 (before), heuristic ON ",
            dict(greedy_first_pass=False, eps_initial=eps0, eps_final=eps0),
        ),
        ("corridor cost, greedy first pass, heuristic ON       ", dict(max_passes=1)),
        (
            "corridor cost, greedy first pass, heuristic OFF      ",
            dict(max_passes=1, heuristic="geometric"),
        ),
    ):
        rows[name] = res = _first_solutions(flights, cost, top, **options)
        _report(name, *res, budgets)
    (before, *_), (after, *_) = list(rows.values())[:2]
    for b in budgets:
        print(
            f"  time-outs at {b:g} s: {np.mean(before > b):.1%} before, "
            f"{np.mean(after > b):.1%} with the greedy pass"
        )
    both = np.isfinite(before) & np.isfinite(after)
    if both.any():
        print(
            "  median time to first solution on arrivals both solve: "
            f"{np.median(before[both]):.3f} s before, {np.median(after[both]):.3f} s after "
            f"({np.median(before[both]) / np.median(after[both]):.1f}x)"
        )


def bench_anytime(flights, full_budget: float) -> None:
    cost = corridor_cost(flights, seed=0)
    print(
        f"anytime runs at {full_budget:g} s per arrival "
        "(default config; greedy first pass under the corridor cost)"
    )
    for name, c, options in (
        ("path length only", None, dict()),
        ("corridor cost   ", cost, dict()),
    ):
        rows = []
        for f in flights:
            r = plan(f.states[0], f.states[-1], c, time_limit=full_budget, t0=f.t0, **options)
            recorded = (
                c.path_cost(f.states)
                if c is not None
                else np.sum(np.linalg.norm(np.diff(f.states[:, :3], axis=0), axis=1))
            )
            rows.append(
                (r.timed_out, r.cost / recorded, r.epsilon, r.expansions / r.seconds, len(r.passes))
            )
        rows = np.array(rows, dtype=float)
        ok = rows[:, 0] == 0
        print(
            f"  {name}: time-outs {np.mean(~ok):.1%}; "
            f"cost / recording median {np.median(rows[ok, 1]):.2f} "
            f"(range {rows[ok, 1].min():.2f}-{rows[ok, 1].max():.2f}); "
            f"proven eps median {np.median(rows[ok, 2]):.2f}; "
            f"{np.median(rows[:, 3]):,.0f} expansions/s median; "
            f"{np.median(rows[:, 4]):.0f} passes median"
        )


def bench_heldout(model: str, budgets) -> None:
    """The held-out flights of a trained model under its learned cost, through the plain call
    `plan(start, goal, load_cost(DIR), time_limit=B)`, with the previous search (3-D cost-to-go,
    no guided pass) and the model's own, the latter twice (a wall-clock budget does not repeat:
    the second run shows how far one run's figures move), at each wall-clock budget, next to path
    length only:
    path differences, proven bounds, margins (learned cost of the plan minus that of the
    recording) and the heuristic's build time."""
    from irl.features import expert_trajectory, features, learner_trajectory
    from irl.metrics import cost_margin

    held, learned, routing = _heldout(model)
    print(
        f"{len(held)} held-out flights of {model} under its learned cost "
        "(plain plan(..., load_cost(DIR), time_limit=B))"
    )
    _learned_speed(held, learned)
    for budget in budgets:
        base = np.mean(
            [_difference(f, plan(f.states[0], f.states[-1], None, time_limit=budget)) for f in held]
        )
        print(f"  path length only {budget:>4g} s: path difference mean {base / 1e3:.2f} km")
        for name, settings in (
            ("previous", dict(heuristic="cost3d", guided_pass=False)),
            ("default ", {}),
            ("again   ", {}),
        ):
            rows = []
            for f in held:
                r = plan(f.states[0], f.states[-1], learned, t0=f.t0, time_limit=budget, **settings)
                margin = (
                    np.nan
                    if r.timed_out
                    else cost_margin(
                        routing, features(*learner_trajectory(r)), features(*expert_trajectory(f))
                    )
                )
                rows.append(
                    (
                        _difference(f, r),
                        r.epsilon,
                        margin,
                        r.heuristic_seconds,
                        r.expansions / r.seconds,
                    )
                )
            d, e, m, hs, rate = (np.array(c, dtype=float) for c in zip(*rows))
            print(
                f"  {name} {budget:>4g} s: path difference mean {d.mean() / 1e3:.2f} km "
                f"(ratio {d.mean() / base:.2f}, max {d.max() / 1e3:.2f}); "
                f"bound <= 2 on {(e <= 2).sum()}/{len(e)} (median {np.median(e):.2f}); "
                f"no dearer than the recording on {(m <= 0).sum()}/{len(m)}; "
                f"heuristic build {np.median(hs):.2f} s, "
                f"{np.median(rate):,.0f} expansions/s median"
            )


def _heldout(model: str):
    """A trained model's held-out flights, its learned cost and that cost's routing part alone."""
    import json

    from atc_env.costs import Cost
    from irl.model_folder import load_cost
    from irl.split import read_split

    meta = json.loads((Path(model) / "config.json").read_text())
    flights = load_arrivals(meta["airport"], meta["data"])
    learned = load_cost(model)
    return (
        [flights[i] for i in read_split(model, flights).heldout],
        learned,
        Cost(routing=learned.routing),
    )


def _difference(flight, result) -> float:
    """Average minimum path difference of a plan to the recording (a time-out: the straight
    line)."""
    from irl.features import learner_trajectory, straight_line
    from irl.metrics import average_min_path_difference

    states = (
        learner_trajectory(result)[0]
        if not result.timed_out
        else straight_line(flight.states[0], flight.states[-1])
    )
    return average_min_path_difference(states, flight.states, flight.t)


def bench_guided_share(model: str, expansions, shares) -> None:
    """The held-out flights at fixed expansion budgets (deterministic) with the guided pass given
    each share of the budget: mean and median path difference, plans no dearer than the
    recording."""
    from irl.features import expert_trajectory, features, learner_trajectory
    from irl.metrics import cost_margin

    held, learned, routing = _heldout(model)
    print(f"{len(held)} held-out flights of {model}: guided pass share at fixed expansion budgets")
    for budget in expansions:
        for share in shares:
            d, m = [], []
            for f in held:
                r = plan(
                    f.states[0],
                    f.states[-1],
                    learned,
                    t0=f.t0,
                    time_limit=None,
                    max_expansions=int(budget),
                    guided_share=share,
                )
                d.append(_difference(f, r))
                m.append(
                    np.nan
                    if r.timed_out
                    else cost_margin(
                        routing, features(*learner_trajectory(r)), features(*expert_trajectory(f))
                    )
                )
            d, m = np.array(d), np.array(m)
            print(
                f"  {int(budget):>9,} expansions, share {share:.2f}: "
                f"path difference mean {d.mean() / 1e3:.2f} km, "
                f"median {np.median(d) / 1e3:.2f} km; "
                f"no dearer than the recording on {(m <= 0).sum()}/{len(m)}"
            )


def _learned_speed(held, learned, expansions: int = 100_000) -> None:
    """Expansions/s (CPU) at a fixed expansion budget, and the heuristic tables' build time and
    memory, for the previous heuristic (3-D cost-to-go) and the default (3-D + heading tables)."""
    from planners.heuristics.kernels import heuristic_params
    from planners.heuristics.tables import clear_table_caches

    for name, settings in (
        ("previous", dict(heuristic="cost3d", guided_pass=False)),
        ("default ", {}),
    ):
        config = planner_config(learned, None, **settings)
        sizes, builds, rates = [], [], []
        for f in held:
            clear_table_caches()  # cold: time the build, not a cache hit
            t = time.perf_counter()
            tables = heuristic_params(f.states[0], f.states[-1], learned, config)
            builds.append(time.perf_counter() - t)
            sizes.append(sum(a.nbytes for a in tables))
            c = time.process_time()
            r = plan(
                f.states[0],
                f.states[-1],
                learned,
                t0=f.t0,
                time_limit=None,
                max_expansions=expansions,
                **settings,
            )
            rates.append(r.expansions / (time.process_time() - c))
        print(
            f"  {name} search at {expansions:,} expansions: "
            f"{np.median(rates):,.0f} expansions/s CPU median; "
            f"heuristic tables built cold in {np.median(builds):.2f} s median, "
            f"{np.median(sizes) / 1e6:.1f} MB"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--part", choices=("speed", "arrivals", "anytime", "heldout", "share", "all"), default="all"
    )
    parser.add_argument(
        "--model", default="runs/lfpg", help="a trained model folder (parts speed, heldout)"
    )
    parser.add_argument("--budgets", type=float, nargs="+", default=[1.0, 5.0, 30.0])
    parser.add_argument("--full-budget", type=float, default=5.0)
    parser.add_argument("--python-expansions", type=int, default=20_000)
    parser.add_argument("--long-expansions", type=int, default=1_000_000)
    parser.add_argument(
        "--stride", type=int, default=1, help="every k-th arrival only (a quicker subset)"
    )
    parser.add_argument(
        "--expansions", type=int, nargs="+", default=[150_000, 600_000], help="part share"
    )
    parser.add_argument("--shares", type=float, nargs="+", default=[0.3, 1.0], help="part share")
    args = parser.parse_args()
    flights = load_arrivals("LFPG")[:: args.stride]
    if args.part in ("speed", "all"):
        learned = None
        if (Path(args.model) / "cost.json").exists():
            from irl import load_cost

            learned = load_cost(args.model)
        bench_speed(flights, args.python_expansions, args.long_expansions, learned)
    if args.part in ("arrivals", "all"):
        bench_arrivals(flights, sorted(args.budgets))
    if args.part in ("anytime", "all"):
        bench_anytime(flights, args.full_budget)
    if args.part in ("heldout", "all") and (Path(args.model) / "cost.json").exists():
        bench_heldout(args.model, sorted(args.budgets))
    if args.part == "share":
        bench_guided_share(args.model, args.expansions, args.shares)


if __name__ == "__main__":
    main()
