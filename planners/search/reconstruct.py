"""The plan read back from the search's records (a `planners.search.memory.SearchArrays`): the
actions, states and times of the best path found, its proven bound, and the record of a pass
(`planners.search.anytime` assembles the `PlanResult`); and the plan of a start that is
inside the goal region already."""

from __future__ import annotations

import numpy as np

from atc_env.dynamics import DubinsAirplane
from planners.primitives import rotate_offsets
from planners.search.open_list import lower_bound
from planners.search.result import PassRecord, PlanResult
from planners.search.slots import EXPANSIONS, F_INCUMBENT, GOAL_ACTION, GOAL_K, GOAL_PARENT


def plan_actions(s) -> np.ndarray:
    """The primitives of the best path: the records' actions, then the one into the region."""
    _, actions = s.path(int(s.ctr[GOAL_PARENT]))
    return np.array(actions + [int(s.ctr[GOAL_ACTION])], dtype=np.int64)


def pass_record(s, eps: float, seconds: float) -> PassRecord:
    """The best solution so far as the record of a pass that proved `eps`."""
    return PassRecord(
        float(eps),
        float(s.fctr[F_INCUMBENT]),
        seconds,
        int(s.ctr[EXPANSIONS]),
        plan_actions(s),
        int(s.ctr[GOAL_K]),
    )


def proven_bound(s, status: str, finished_eps: float) -> float:
    """The plan's bound: min(eps of the last finished pass, cost / min over OPEN and INCONS of
    g + h), that eps alone when the search ended "optimal" or "exhausted"; at least 1."""
    bound = finished_eps
    if status not in ("optimal", "exhausted"):
        lower = lower_bound(s)
        bound = min(finished_eps, s.fctr[F_INCUMBENT] / lower) if lower > 0 else finished_eps
    return max(bound, 1.0)


def rollout(
    s, offsets: np.ndarray, model: DubinsAirplane, t0: float
) -> tuple[np.ndarray, np.ndarray]:
    """States of the best path (records, then the truncated last primitive) and their times."""
    records, _ = s.path(int(s.ctr[GOAL_PARENT]))
    states = [s.rs[r].copy() for r in records]
    k = int(s.ctr[GOAL_K])
    states.append(rotate_offsets(states[-1], offsets[int(s.ctr[GOAL_ACTION])])[k - 1])
    n = len(states) - 1
    times = t0 + model.dt * np.arange(n + 1, dtype=np.float64)
    times[-1] = t0 + model.dt * (n - 1 + k / model.samples)
    return np.stack(states), times


def start_in_region(
    start: np.ndarray, t0: float, seconds: float, model: DubinsAirplane
) -> PlanResult:
    """The plan of a start inside the goal region: the start alone, no action, cost 0, optimal."""
    return PlanResult(
        start[None].copy(),
        np.empty(0, dtype=np.int64),
        np.array([t0]),
        0.0,
        1.0,
        0,
        seconds,
        False,
        [],
        0.0,
        model.samples,
        "optimal",
        model,
    )
