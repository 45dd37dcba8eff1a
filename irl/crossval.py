"""Cross-validation over every arrival: folds, pooled figures and their bootstrap intervals.

`atc-irl crossval` (irl/commands/crossval.py) trains one model per fold, each holding out a
different fold, so every arrival is held out exactly once, evaluates each model on its fold,
and pools the per-flight results here.

Folds are stratified by route (`irl.split.route_of`: landing flow x entry octant): the flights
of each route are shuffled with the seed and dealt to the folds in turn, the count running on
from one route to the next, so every fold holds its share of each route and the folds differ
in size by one at most. Unlike the single split (irl/split.py), a route flown once or twice is
held out too: cross-validation asks how the cost does on flights it never saw, routes it never
saw included.

Pooled figures are means over flights with 95% percentile-bootstrap intervals (flights
resampled with replacement, `BOOTSTRAP` times, seeded), so a figure says how much it rests on
which flights happened to be recorded. A ratio of two means (learned over path length only) is
bootstrapped over the same resampled flights.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_write_json
from atc_env.data.flight import Flight
from atc_env.errors import InputError, read_json, require_mapping
from atc_env.plots import pyplot, save_png
from irl.split import Split, flight_id, route_of

FOLDS_FILE = "folds.json"
BOOTSTRAP = 10_000  # resamples of the pooled flights
CONFIDENCE = 0.95


def assign_folds(flights: list[Flight], k: int, seed: int = 0) -> np.ndarray:
    """The fold (0..k-1) of each flight, stratified by route.  -> (F,) int64"""
    if isinstance(k, bool) or not isinstance(k, int) or k < 2:
        raise InputError(f"--folds must be a whole number >= 2, got {k!r}")
    if len(flights) < k:
        raise InputError(f"{k} folds need at least {k} arrivals, the data holds {len(flights)}")
    rng = np.random.default_rng(seed)
    routes = [route_of(f) for f in flights]
    folds = np.zeros(len(flights), dtype=np.int64)
    dealt = 0
    for route in sorted(set(routes)):
        members = [i for i, r in enumerate(routes) if r == route]
        for i in rng.permutation(members):
            folds[int(i)] = dealt % k
            dealt += 1
    return folds


def fold_split(folds: np.ndarray, fold: int) -> Split:
    """Fold `fold` held out, every other fold trained on."""
    held = tuple(int(i) for i in np.flatnonzero(folds == fold))
    return Split(train=tuple(int(i) for i in np.flatnonzero(folds != fold)), heldout=held)


def write_folds(
    out: Path, flights: list[Flight], folds: np.ndarray, seed: int, airport: str, data: str | None
) -> None:
    """DIR/folds.json: which flight is held out in which fold (by icao24 and start time)."""
    atomic_write_json(
        Path(out) / FOLDS_FILE,
        {
            "airport": airport,
            "data": data,
            "seed": int(seed),
            "folds": int(folds.max()) + 1,
            "flights": [{**flight_id(f), "fold": int(k)} for f, k in zip(flights, folds)],
        },
    )


def read_folds(
    out: Path, flights: list[Flight], k: int, seed: int, airport: str, data: str | None
) -> np.ndarray | None:
    """The folds an earlier run of the same cross-validation drew, or None if there is none;
    a folder drawn for another airport, data, seed, number of folds or set of flights is refused."""
    path = Path(out) / FOLDS_FILE
    if not path.exists():
        return None
    saved = require_mapping(read_json(path, FOLDS_FILE), path, FOLDS_FILE)
    asked = {"airport": airport, "data": data, "seed": int(seed), "folds": int(k)}
    for key, value in asked.items():
        if saved.get(key) != value:
            raise InputError(
                f"was drawn with {key} {saved.get(key)!r}, this run asks for {value!r}: resume "
                "with the same settings or choose a new --out",
                path,
            )
    entries = saved.get("flights")
    mine = [(f.icao24, round(float(f.t0), 1)) for f in flights]
    if not isinstance(entries, list) or len(entries) != len(flights):
        raise InputError(
            f"lists {len(entries) if isinstance(entries, list) else 'no'} flights, the data holds "
            f"{len(flights)}: was it drawn on other data?",
            path,
        )
    theirs = []
    for e in entries:
        if not (
            isinstance(e, dict)
            and isinstance(e.get("icao24"), str)
            and isinstance(e.get("fold"), int)
        ):
            raise InputError(f"a flight entry needs icao24 and fold, found {e!r}", path)
        theirs.append((e["icao24"], round(float(e.get("t0", np.nan)), 1)))
    if theirs != mine:
        raise InputError(
            "names other flights than the data holds: was it drawn on other data?", path
        )
    return np.array([e["fold"] for e in entries], dtype=np.int64)


# --------------------------------------------------------------------------------- pooled figures


def bootstrap_interval(
    values: np.ndarray,
    statistic,
    rng: np.random.Generator,
    n: int = BOOTSTRAP,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """Percentile bootstrap interval of `statistic(sample)` over resamples of the rows of
    `values` ((N,) or (N, m): rows resampled together).  -> (low, high)"""
    values = np.asarray(values, dtype=np.float64)
    picks = rng.integers(0, values.shape[0], size=(n, values.shape[0]))
    stats = np.array([statistic(values[p]) for p in picks])
    tail = 100.0 * (1.0 - confidence) / 2.0
    return float(np.percentile(stats, tail)), float(np.percentile(stats, 100.0 - tail))


def _mean_with_interval(values: list, rng: np.random.Generator) -> dict:
    v = np.array([np.nan if x is None else x for x in values], dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "median": None, "ci95": None, "n": 0}
    lo, hi = bootstrap_interval(v, np.mean, rng)
    return {
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "ci95": [lo, hi],
        "n": int(v.size),
    }


PER_FLIGHT_FIGURES = {  # pooled name -> field of irl.metrics.FlightResult
    "min_path_diff_m": "min_path_diff_m",
    "symmetric_diff_m": "symmetric_diff_m",
    "frechet_m": "frechet_m",
    "final_error_m": "final_error_m",
    "length_ratio": "length_ratio",
}


def pool_sides(baseline: list[dict], learned: list[dict], seed: int = 0) -> dict:
    """Pooled figures of per-flight results (`FlightResult.as_dict()`, the same flights in the
    same order on both sides): each figure's mean, median and interval per side, the ratio of
    the mean path differences (learned over baseline) with its interval, proven bounds, and the
    flights on which the learned plan is farther from its recording than the baseline's."""
    if len(baseline) != len(learned) or not learned:
        raise ValueError(
            "pool_sides needs the same flights on both sides, "
            f"got {len(baseline)} and {len(learned)}"
        )
    rng = np.random.default_rng(seed)
    out: dict = {"n_flights": len(learned)}
    for side, rows in (("baseline", baseline), ("learned", learned)):
        out[side] = {
            name: _mean_with_interval([r.get(key) for r in rows], rng)
            for name, key in PER_FLIGHT_FIGURES.items()
        }
        bounds = np.array([np.nan if r.get("bound") is None else r["bound"] for r in rows])
        out[side]["n_bound_at_most_2"] = int(np.sum(bounds <= 2.0))
        out[side]["median_bound"] = (
            float(np.nanmedian(bounds)) if np.isfinite(bounds).any() else None
        )
        out[side]["n_timeouts"] = int(sum(bool(r.get("timed_out")) for r in rows))
    pairs = np.array(
        [[r["min_path_diff_m"], b["min_path_diff_m"]] for r, b in zip(learned, baseline)]
    )
    lo, hi = bootstrap_interval(pairs, lambda p: p[:, 0].mean() / p[:, 1].mean(), rng)
    out["ratio_learned_to_baseline"] = {
        "value": float(pairs[:, 0].mean() / pairs[:, 1].mean()),
        "ci95": [lo, hi],
    }
    farther = [
        r["callsign"]
        for r, b in zip(learned, baseline)
        if r["min_path_diff_m"] > b["min_path_diff_m"]
    ]
    out["n_learned_farther_than_baseline"] = len(farther)
    out["learned_farther_than_baseline"] = farther
    return out


def pooled_rows(fold_metrics: list[dict]) -> tuple[list[dict], list[dict]]:
    """Every fold's per-flight results, concatenated: (baseline rows, learned rows), each row
    with the fold it came from."""
    baseline, learned = [], []
    for k, metrics in enumerate(fold_metrics):
        per = metrics["per_flight"]
        baseline += [{**r, "fold": k} for r in per["baseline"]]
        learned += [{**r, "fold": k} for r in per["learned"]]
    return baseline, learned


def plot_pooled(baseline: list[dict], learned: list[dict], title: str, path: Path) -> None:
    """Per-flight bars, learned beside path length only, flights by their learned difference."""
    plt = pyplot()

    order = np.argsort([r["min_path_diff_m"] for r in learned])
    x = np.arange(len(order))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.22 * len(order) + 2), 3.8))
    ax.bar(
        x - 0.2,
        [baseline[i]["min_path_diff_m"] / 1e3 for i in order],
        0.4,
        color="0.7",
        label="path length only",
    )
    ax.bar(
        x + 0.2,
        [learned[i]["min_path_diff_m"] / 1e3 for i in order],
        0.4,
        color="tab:green",
        label="learned J_a",
    )
    ax.set_xticks(x)
    ax.set_xticklabels([learned[i]["callsign"] for i in order], rotation=90, fontsize=6)
    ax.set_ylabel("avg. min path difference, km")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path)
