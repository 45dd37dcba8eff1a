"""How close a planned trajectory is to the recorded one, and how safe a set of plans is.

Paper section Results: the cost margin, the fraction of time-outs and the average minimum path
difference (for each planned state, the distance to the nearest recorded state, averaged). Also
the final-state error, the path-length ratio to the recording and losses of separation (3 NM
horizontally and 1,000 ft vertically at the same time).

Time-outs are failures, never dropped: a timed-out flight's path is the straight line from start
to goal (what the paper assumes a timed-out learner did), and summaries report the mean over all
flights with that rule next to the solved-only mean and the time-out fraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.spatial import cKDTree

from atc_env.costs import Cost
from atc_env.separation import SEPARATION_XY, SEPARATION_Z, closest_approach, separation_lost
from atc_env.units import wrap_angle
from irl.features import TrajectoryFeatures, resample_by_arc_length

SEPARATION_XY_M = SEPARATION_XY  # 3 NM, m (atc_env.separation)
SEPARATION_Z_M = SEPARATION_Z  # 1,000 ft, m
TIMEOUT_POLICY = (
    "a time-out counts as a failure: its path is the straight line from the recorded start to the "
    "recorded goal (the paper's assumption for a timed-out learner), included in mean/std; "
    "solved_* fields exclude time-outs"
)


def min_path_differences(planned_xyz: np.ndarray, recorded_xyz: np.ndarray) -> np.ndarray:
    """For each planned position, the distance to the nearest recorded position.
    (M, 3), (N, 3) -> (M,) m"""
    p, r = np.asarray(planned_xyz, dtype=np.float64), np.asarray(recorded_xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or r.ndim != 2 or r.shape[1] != 3 or len(r) == 0:
        raise ValueError(
            f"need (M, 3) planned and non-empty (N, 3) recorded positions, got {p.shape}, {r.shape}"
        )
    distances, _ = cKDTree(r).query(p)
    return distances


def average_min_path_difference(
    planned_states: np.ndarray,
    recorded_states: np.ndarray,
    recorded_times: np.ndarray | None = None,
    spacing: float = 50.0,
) -> float:
    """Paper Fig. 3: mean over planned states of the distance to the nearest recorded state (m).

    The recording is densified to `spacing` metres of arc so its sampling does not bias the
    nearest distance (a 1 s recording at 70-250 m/s would otherwise add up to ~100 m).
    """
    rec = np.asarray(recorded_states, dtype=np.float64)
    if recorded_times is None:
        recorded_times = np.arange(len(rec), dtype=np.float64)
    dense, _, _ = resample_by_arc_length(rec, recorded_times, spacing)
    dense = np.vstack([rec, dense])  # the recorded points themselves and the points between
    return float(np.mean(min_path_differences(np.asarray(planned_states)[:, :3], dense[:, :3])))


def symmetric_path_difference(
    planned_states: np.ndarray,
    recorded_states: np.ndarray,
    recorded_times: np.ndarray | None = None,
    spacing: float = 50.0,
) -> float:
    """The average minimum path difference in both directions, averaged (m): plan to recording
    (the paper's figure) and recording to plan, so a plan that skips part of the recorded path
    (a shortcut across a downwind leg) is charged for it. Both sides densified to `spacing`."""
    forward = average_min_path_difference(planned_states, recorded_states, recorded_times, spacing)
    planned = np.asarray(planned_states, dtype=np.float64)
    backward = average_min_path_difference(
        recorded_states, planned, np.arange(len(planned), dtype=np.float64), spacing
    )
    return 0.5 * (forward + backward)


def frechet_distance(
    planned_states: np.ndarray,
    recorded_states: np.ndarray,
    recorded_times: np.ndarray | None = None,
    spacing: float = 300.0,
) -> float:
    """Discrete Frechet distance (m, 3-D) between the plan and the recording, both resampled
    every `spacing` metres of arc (Eiter and Mannila 1994): the leash two walkers need who go
    along the two paths in order, never backwards; it sees an omitted loop or a wrong order."""
    rec = np.asarray(recorded_states, dtype=np.float64)
    plan = np.asarray(planned_states, dtype=np.float64)
    if recorded_times is None:
        recorded_times = np.arange(len(rec), dtype=np.float64)
    a, _, _ = resample_by_arc_length(plan, np.arange(len(plan), dtype=np.float64), spacing)
    b, _, _ = resample_by_arc_length(rec, recorded_times, spacing)
    return float(_frechet(np.vstack([plan[:1, :3], a[:, :3]]), np.vstack([rec[:1, :3], b[:, :3]])))


@numba.njit(cache=True, nogil=True)
def _frechet(p, q):
    """The dynamic programme of the discrete Frechet distance, one row at a time.  (n, 3), (m, 3)"""
    n, m = p.shape[0], q.shape[0]
    prev = np.empty(m)
    row = np.empty(m)
    for i in range(n):
        for j in range(m):
            d = math.sqrt(
                (p[i, 0] - q[j, 0]) ** 2 + (p[i, 1] - q[j, 1]) ** 2 + (p[i, 2] - q[j, 2]) ** 2
            )
            if i == 0 and j == 0:
                row[j] = d
            elif i == 0:
                row[j] = max(row[j - 1], d)
            elif j == 0:
                row[j] = max(prev[j], d)
            else:
                row[j] = max(min(prev[j], prev[j - 1], row[j - 1]), d)
        prev, row = row, prev
    return prev[m - 1]


def final_state_error(planned_final: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """3-D distance (m) and absolute bearing difference (rad) between a plan's end and the goal."""
    a, b = np.asarray(planned_final, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    dphi = wrap_angle(a[3] - b[3])
    return float(np.linalg.norm(a[:3] - b[:3])), float(abs(dphi))


def path_length(states: np.ndarray) -> float:
    """3-D polyline length, m.  (N, >=3) -> float"""
    s = np.asarray(states, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(s[:, :3], axis=0), axis=1)))


def path_length_ratio(planned_states: np.ndarray, recorded_states: np.ndarray) -> float:
    """Planned path length over recorded path length (below 1: the plan cuts corners)."""
    return path_length(planned_states) / path_length(recorded_states)


def feature_cost(cost: Cost, feats: TrajectoryFeatures) -> float:
    """Path cost in metres, charged as the planner does: sum of segment length * (1 + J(sample)).

    Routing part only when `cost` has no separation (the paper's margin is under J_a).
    """
    rate = cost.rate(feats.states, feats.times if cost.time_dependent else None)
    return float(np.sum(feats.weights * feats.spacing * (1.0 + rate)))


def cost_margin(cost: Cost, learner: TrajectoryFeatures, expert: TrajectoryFeatures) -> float:
    """Learner cost minus expert cost under `cost` (m); it falls as the planner learns to follow."""
    return feature_cost(cost, learner) - feature_cost(cost, expert)


def separation_losses(
    tracks: list[tuple[np.ndarray, np.ndarray]],
    dt: float = 10.0,
    xy_m: float = SEPARATION_XY_M,
    z_m: float = SEPARATION_Z_M,
) -> dict:
    """Losses of separation among aircraft flying `tracks` [(states (N, >=3), times (N,)), ...].

    Two aircraft lose separation at a clock tick (every `dt` s over their common span) when they
    are closer than `xy_m` horizontally and `z_m` vertically at once. Returns the number of pairs
    that ever do, the seconds of loss summed over pairs, and the smallest horizontal distance seen
    while vertically closer than `z_m` (inf if never).
    """
    pairs, seconds, closest = 0, 0.0, np.inf
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            (si, ti), (sj, tj) = tracks[i], tracks[j]
            lo, hi = max(ti[0], tj[0]), min(ti[-1], tj[-1])
            if hi < lo:
                continue
            clock = np.arange(lo, hi + 1e-9, dt)
            a = np.stack([np.interp(clock, ti, np.asarray(si)[:, k]) for k in range(3)], axis=1)
            b = np.stack([np.interp(clock, tj, np.asarray(sj)[:, k]) for k in range(3)], axis=1)
            closest = min(closest, closest_approach(a, b, z_m)[0])
            lost = separation_lost(a, b, xy_m, z_m)
            if np.any(lost):
                pairs += 1
                seconds += float(np.count_nonzero(lost) * dt)
    return {
        "pairs_losing_separation": pairs,
        "loss_seconds": seconds,
        "closest_xy_m_within_1000ft": closest,
    }


@dataclass(frozen=True)
class FlightResult:
    """One planned flight against its recording."""

    icao24: str
    callsign: str
    t0: float  # UNIX s
    flow: str
    timed_out: bool
    min_path_diff_m: float  # with the straight line for a time-out
    final_error_m: float  # nan for a time-out
    final_bearing_error_rad: float
    length_ratio: float  # nan for a time-out
    margin_m: float  # under J_a; nan for a time-out
    seconds: float  # planner wall time
    expansions: int
    bound: float = float("nan")  # the plan's proven bound (PlanResult.epsilon); nan for a time-out
    symmetric_diff_m: float = float("nan")  # both directions averaged (`symmetric_path_difference`)
    frechet_m: float = float("nan")  # discrete Frechet distance to the recording

    def as_dict(self) -> dict:
        return {
            k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in self.__dict__.items()
        }


def summarize(results: list[FlightResult]) -> dict:
    """Mean/std over flights, time-outs counted as failures, plus solved-only figures."""
    if not results:
        raise ValueError("no flight results to summarise")
    diff = np.array([r.min_path_diff_m for r in results])
    out = np.array([r.timed_out for r in results])
    solved = diff[~out]

    def stat(values: np.ndarray, f) -> float | None:
        values = values[np.isfinite(values)]
        return float(f(values)) if values.size else None

    return {
        "n_flights": len(results),
        "mean_min_path_diff_m": float(np.mean(diff)),
        "std_min_path_diff_m": float(np.std(diff)),
        "timeout_fraction": float(np.mean(out)),
        "n_timeouts": int(np.sum(out)),
        "solved_mean_min_path_diff_m": stat(solved, np.mean),
        "solved_std_min_path_diff_m": stat(solved, np.std),
        "mean_final_error_m": stat(np.array([r.final_error_m for r in results]), np.mean),
        "mean_length_ratio": stat(np.array([r.length_ratio for r in results]), np.mean),
        "mean_margin_m": stat(np.array([r.margin_m for r in results]), np.mean),
        "median_planner_seconds": float(np.median([r.seconds for r in results])),
        "median_bound": stat(np.array([r.bound for r in results]), np.median),
        "n_bound_at_most_2": int(np.sum(np.array([r.bound for r in results]) <= 2.0)),
        "mean_symmetric_diff_m": stat(np.array([r.symmetric_diff_m for r in results]), np.mean),
        "mean_frechet_m": stat(np.array([r.frechet_m for r in results]), np.mean),
        "timeout_policy": TIMEOUT_POLICY,
    }
