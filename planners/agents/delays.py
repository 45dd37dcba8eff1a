"""Speed control: the same plan flown later, by slowing down on the way.

Why: an aircraft that must fall in behind another cannot slow down in a constant-speed plan, so
the separated search flies a detour (docs/design.md, "Keeping separation"); controllers slow it
down instead. Searching with slow primitives as well doubles the branching and loses the learned
corridors (held-out plans 3.9-5.4 km off their recordings instead of 2.0). So the search keeps
the constant-speed primitives, and delays are put into its plan afterwards.

A slow primitive flies the same arc as its constant-speed one, at `v / speed` of the way
(`atc_env/dynamics.py`). When v = speed k / (k + 1), k + 1 slow primitives of one control cover
exactly the arc of k constant-speed ones of that control: a *delay unit* replaces a run of k
equal primitives of the plan by k + 1 slow ones, same path, 30 s later from there on. With
v = speed / 2 (k = 1) every primitive is such a run; the plans of the lattice search rarely hold
longer runs (they weave between gentle turns). Units go into the earliest runs first
(controllers slow arrivals down early, where there is room), `spacing` primitives apart, so the
slowed stretch averages speed x spacing / (spacing + 1) (80 m/s with the defaults); the plan
keeps its geometry exactly, only its timing changes.
"""

from __future__ import annotations

import math

import numpy as np

from atc_env.costs import Cost
from atc_env.dynamics import DubinsAirplane
from planners.search.result import PlanResult

SPACING = 4  # primitives between delay units: a slowed stretch averages speed x 4/5 at half speed


def delay_speed(model: DubinsAirplane) -> tuple[int, int] | None:
    """(k, index offset of its primitives) of the slow speed that delays: the fastest slow
    speed equal to speed k / (k + 1) for a whole k; None when the model has none."""
    best = None
    for i, v in enumerate(model.speeds[1:], start=1):
        k = v / (model.speed - v)
        if abs(k - round(k)) < 1e-9 and (best is None or round(k) > best[0]):
            best = (int(round(k)), i * model.per_speed)
    return best


def delayed_actions(
    actions: np.ndarray, model: DubinsAirplane, units: int, spacing: int = SPACING
) -> np.ndarray | None:
    """`actions` with `units` delay units in the earliest runs of k equal constant-speed
    primitives at least `spacing` primitives apart (the last primitive, which may stop early in
    the goal region, excluded); None when the plan has too few runs.  (K,) -> (K + units,)"""
    found = delay_speed(model)
    if found is None:
        raise ValueError(
            f"the model has no slow speed of speed x k / (k + 1) to delay with, got {model.speeds}"
        )
    return _with_units(actions, *found, model.per_speed, units, spacing)


def _with_units(
    actions: np.ndarray, k: int, offset: int, per_speed: int, units: int, spacing: int
) -> np.ndarray | None:
    """`delayed_actions` for a known delaying speed (k, offset of its primitives)."""
    out, i, done, free_from = [], 0, 0, 0
    body = len(actions) - 1
    while i < len(actions):
        a = int(actions[i])
        if (
            done < units
            and i >= free_from
            and i + k <= body
            and a < per_speed
            and np.all(actions[i : i + k] == a)
        ):
            out.extend([a + offset] * (k + 1))
            free_from = i + max(spacing, k)
            i += k
            done += 1
        else:
            out.append(a)
            i += 1
    return np.array(out, dtype=np.int64) if done == units else None


def slow_down(
    result: PlanResult, model: DubinsAirplane, cost: Cost, t0: float, max_units: int = 10
) -> tuple[PlanResult, int] | None:
    """The cheapest of `result` flown with 0..max_units delay units under `cost` (with its hard
    minima, +inf inside them) and its units, or None when none has a finite cost. Its `epsilon`
    is inf: no bound is proven for it. `model` is the env's (with the slow speed); `result` a
    plan made with its constant-speed primitives, starting at `t0`."""
    found = delay_speed(model)
    if result.timed_out or len(result.actions) == 0 or found is None:
        return None
    best, best_cost, best_units = None, math.inf, 0
    for units in range(0, max_units + 1):
        actions = _with_units(result.actions, *found, model.per_speed, units, SPACING)
        if actions is None:
            break
        candidate = _rolled_out(result, actions, model, t0)
        states, times = candidate.dense()  # start included: what the planner charges
        charged = cost.path_cost(states, times)
        if charged < best_cost:
            best, best_cost, best_units = candidate, charged, units
    if best is None:
        return None
    best.cost = best_cost
    return best, best_units


def _rolled_out(
    result: PlanResult, actions: np.ndarray, model: DubinsAirplane, t0: float
) -> PlanResult:
    """A plan of `actions` from `result`'s start, its last primitive stopping where `result`'s
    did."""
    states = model.rollout(result.states[0], actions)
    n = model.samples
    if (
        result.final_samples < n
    ):  # the last primitive stops early: at its final sample inside the region
        states[-1] = model.propagate(states[-2], actions[-1], model.dt * result.final_samples / n)
    times = t0 + model.dt * np.arange(len(actions) + 1, dtype=np.float64)
    times[-1] = t0 + model.dt * (len(actions) - 1 + result.final_samples / n)
    return PlanResult(
        states,
        actions,
        times,
        math.inf,
        math.inf,
        result.expansions,
        result.seconds,
        False,
        [],
        result.time_to_first,
        result.final_samples,
        result.status,
        model,
        result.heuristic_seconds,
    )
