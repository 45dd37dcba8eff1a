"""Feature counts: the one road from a trajectory, recorded or planned, to what the cost charges.

The planner charges `|p_{i+1} - p_i| * (1 + J(s_{i+1}))` at its samples, 300 m apart on the
ground (a 3 km primitive, 10 samples). The authors' code charged the planner once per primitive
but trained on ~100 m samples, so learner and expert were counted differently
(docs/architecture.md, "Design facts"). Here every trajectory, whatever its source, is resampled
at the same horizontal arc-length spacing and each sample carries the 3-D length of the segment
that ends at it, in units of the spacing (so one sample counts about 1, the paper's feature
count, and the routing step of 10 keeps its meaning).

Routing features are the routing-grid cells of the samples (optionally after Gaussian state
noise, paper "Learning"); separation features are the horizontal and vertical distances from
each sample to every other aircraft at the same time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atc_env.routing import PAPER_ROUTING_RESOLUTION, level_keys_of_cells
from atc_env.grid import Grid, pack_cells, wrap_angle

ROUTING_RESOLUTION = PAPER_ROUTING_RESOLUTION  # m, m, m, rad (paper: 0.25 km, 0.125 km, 0.125 rad)
ROUTING_GRID = Grid(ROUTING_RESOLUTION)
DEFAULT_SPACING = 300.0  # m: 3,000 m primitive / 10 samples, what the planner charges
PAPER_NOISE_STD = (250.0, 250.0, 125.0)  # m, x y z (paper Sigma = [0.25, 0.25, 0.125] I, km)


@dataclass(frozen=True)
class TrajectoryFeatures:
    """What the cost sees of one trajectory."""

    states: np.ndarray  # (M, 4) sample points [x, y, z, phi] where the cost is charged
    times: np.ndarray  # (M,) UNIX s at the samples
    weights: np.ndarray  # (M,) length of the segment ending at each sample / spacing
    keys: np.ndarray  # (M * draws,) int64 routing cells charged (noisy copies if noise was asked)
    key_weights: np.ndarray  # (M * draws,) share of `weights` each key carries
    spacing: float  # m

    @property
    def length(self) -> float:
        """Arc length of the trajectory, metres."""
        return float(self.weights.sum() * self.spacing)

    def routing_counts(self) -> dict[int, float]:
        """Feature count per routing cell: the sum of key weights per key (for checks and plots)."""
        counts: dict[int, float] = {}
        for key, w in zip(self.keys.tolist(), self.key_weights.tolist()):
            counts[key] = counts.get(key, 0.0) + w
        return counts


def resample_by_arc_length(
    states: np.ndarray, times: np.ndarray, spacing: float = DEFAULT_SPACING
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every `spacing` metres of horizontal arc length, the last one at the end.

    states (N, 4), times (N,) -> states (M, 4), times (M,), segment lengths (M,) in metres.
    Horizontal, because the planner's samples are equally spaced in time at constant horizontal
    speed (300 m apart on the ground, a little more in 3-D when climbing): resampling a plan's
    dense samples gives them back. Each segment's length is 3-D, as the planner charges it.
    The first state is the start, not a sample: the planner charges the end of each segment.
    """
    s = np.asarray(states, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 4:
        raise ValueError(f"states must be (N, 4) [x, y, z, phi], got shape {s.shape}")
    if t.shape != (s.shape[0],):
        raise ValueError(
            f"times must be (N,) matching states, got {t.shape} for {s.shape[0]} states"
        )
    if s.shape[0] < 2:
        raise ValueError("a trajectory needs at least two states")
    if not np.all(np.isfinite(s)) or not np.all(np.isfinite(t)):
        raise ValueError("states and times must be finite (no NaN)")
    if spacing <= 0:
        raise ValueError(f"spacing must be positive, got {spacing}")
    step = np.hypot(*np.diff(s[:, :2], axis=0).T)  # (N-1,) horizontal
    arc = np.concatenate([[0.0], np.cumsum(step)])  # (N,)
    total = arc[-1]
    if total <= 0:
        raise ValueError("the trajectory does not move horizontally")
    marks = np.arange(1, int(np.floor(total / spacing)) + 1) * spacing
    if marks.size == 0 or total - marks[-1] > 1e-6 * spacing:
        marks = np.append(marks, total)
    else:
        marks[-1] = total
    # np.interp needs increasing x: drop repeated positions (stale vectors) before interpolating.
    keep = np.concatenate([[True], step > 0])
    arc_k, s_k, t_k = arc[keep], s[keep], t[keep]
    out = np.empty((marks.size, 4))
    for axis in range(3):
        out[:, axis] = np.interp(marks, arc_k, s_k[:, axis])
    out[:, 3] = wrap_angle(np.interp(marks, arc_k, np.unwrap(s_k[:, 3])))
    out_t = np.interp(marks, arc_k, t_k)
    lengths = np.linalg.norm(np.diff(np.vstack([s[:1, :3], out[:, :3]]), axis=0), axis=1)
    return out, out_t, lengths


def features(
    states: np.ndarray,
    times: np.ndarray,
    *,
    spacing: float = DEFAULT_SPACING,
    grid: Grid = ROUTING_GRID,
    noise_std: tuple[float, float, float] | None = None,
    rng: np.random.Generator | None = None,
    draws: int = 1,
    spread: tuple[float, float, float, float] | None = None,
    levels: np.ndarray | None = None,
) -> TrajectoryFeatures:
    """Features of a trajectory given as states (N, 4) and times (N,) (recorded or planned).

    With `noise_std` (metres, x y z), each sample's routing cell is taken after adding
    N(0, diag(noise_std^2)) to its position, `draws` times, each copy carrying 1/draws of the
    sample's weight (paper: noise before discretisation, against GPS drift).

    With `spread` (standard deviations in m, m, m, rad), each sample is instead shared among
    the neighbouring cells by exact Gaussian weights: the expectation of that noise, with no
    sampling variance and no rng (`gaussian_spread`). The two are exclusive.

    With `levels` ((L, 4) base cells per cell of each routing level, `RoutingGrid.factors`),
    every charged base cell is charged at each level too, with the same weight: the keys of
    level 0 first, then those of level 1, ... (atc_env/routing.py's nesting rule).
    """
    pts, pts_t, lengths = resample_by_arc_length(states, times, spacing)
    weights = lengths / spacing
    if spread is not None:
        if noise_std is not None:
            raise ValueError("give noise_std or spread, not both")
        cells, key_weights = gaussian_spread_cells(pts, weights, grid, spread)
    elif noise_std is None:
        cells = grid.cell(pts)
        key_weights = weights.copy()
    else:
        if rng is None:
            raise ValueError("noise_std needs an rng (numpy Generator) so that runs are seeded")
        if draws < 1:
            raise ValueError(f"draws must be >= 1, got {draws}")
        sigma = np.asarray(noise_std, dtype=np.float64)
        if sigma.shape != (3,) or np.any(sigma < 0):
            raise ValueError(
                f"noise_std must be three non-negative metres (x, y, z), got {noise_std}"
            )
        noisy = np.repeat(pts, draws, axis=0)
        noisy[:, :3] += rng.normal(size=(noisy.shape[0], 3)) * sigma
        cells = grid.cell(noisy)
        key_weights = np.repeat(weights, draws) / draws
    if levels is None or len(levels) == 1:
        keys = pack_cells(cells)
    else:
        keys = level_keys_of_cells(cells, np.asarray(levels, dtype=np.int64)).ravel()
        key_weights = np.tile(key_weights, len(levels))
    return TrajectoryFeatures(
        states=pts,
        times=pts_t,
        weights=weights,
        keys=keys,
        key_weights=key_weights,
        spacing=float(spacing),
    )


def gaussian_spread(
    points: np.ndarray,
    weights: np.ndarray,
    grid: Grid,
    sigma: tuple[float, float, float, float],
    reach: float = 1.5,
) -> tuple[np.ndarray, np.ndarray]:
    """`gaussian_spread_cells` as packed keys.  -> keys (M * K,), key_weights (M * K,)"""
    cells, shares = gaussian_spread_cells(points, weights, grid, sigma, reach)
    return pack_cells(cells), shares


def gaussian_spread_cells(
    points: np.ndarray,
    weights: np.ndarray,
    grid: Grid,
    sigma: tuple[float, float, float, float],
    reach: float = 1.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Share each point's weight among nearby cells in proportion to a Gaussian around it.

    points (M, 4), weights (M,) -> cells (M * K, 4), key_weights (M * K,) with K the cells of the
    +-ceil(reach * sigma / resolution) block per axis. A cell's share is the Gaussian density at
    its centre, normalised over the block, so each point still counts its full weight. Why: the
    learned weights live on exact 4-D cells; deposits on one cell per sample leave corridors full
    of holes a 3 km primitive cannot thread, and a held-out flight 300 m off a training track
    would see the unseen-cell weight.
    """
    rho = grid.rho
    sig = np.asarray(sigma, dtype=np.float64) / rho  # (4,) in cells
    if sig.shape != (4,) or np.any(sig < 0) or not np.all(np.isfinite(sig)):
        raise ValueError(
            f"spread must be four non-negative standard deviations (m, m, m, rad), got {sigma}"
        )
    half = np.ceil(reach * sig).astype(np.int64)
    axes = [np.arange(-h, h + 1) for h in half]
    offsets = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)  # (K, 4)
    p = np.asarray(points, dtype=np.float64).copy()
    p[:, 3] = wrap_angle(p[:, 3])
    u = p / rho  # (M, 4) position in cell units
    cells = np.floor(u).astype(np.int64)
    # distance from each point to the centres of the cells around its own, in sigmas
    d = (cells[:, None, :] + offsets[None, :, :] + 0.5) - u[:, None, :]  # (M, K, 4)
    safe = np.where(sig > 0, sig, 1.0)
    z2 = np.where(sig > 0, (d / safe) ** 2, 0.0).sum(axis=-1)  # (M, K)
    share = np.exp(-0.5 * z2)
    share /= share.sum(axis=1, keepdims=True)
    neighbours = cells[:, None, :] + offsets[None, :, :]
    # bearing cells wrap: fold them back into the range floor(phi / rho_phi) takes on [-pi, pi)
    n_phi = int(np.floor(np.pi / rho[3]) - np.floor(-np.pi / rho[3]) + 1)
    low = int(np.floor(-np.pi / rho[3]))
    neighbours[..., 3] = (neighbours[..., 3] - low) % n_phi + low
    return neighbours.reshape(-1, 4), (
        share * np.asarray(weights, dtype=np.float64)[:, None]
    ).ravel()


def learner_trajectory(result) -> tuple[np.ndarray, np.ndarray]:
    """The states a planner agent flies: start plus a `planners.search.result.PlanResult`'s dense
    samples.  -> (M, 4), (M,)"""
    states, times = result.dense()
    if states.shape[0] == 0 or not np.allclose(states[0], result.states[0]):
        states = np.vstack([result.states[:1], states])
        times = np.concatenate([result.times[:1], times])
    return states, times


def expert_trajectory(flight) -> tuple[np.ndarray, np.ndarray]:
    """The recorded states and times of an `atc_env.data.flight.Flight`.  -> (N, 4), (N,)"""
    return flight.states, np.asarray(flight.t, dtype=np.float64)


def straight_line(
    start: np.ndarray, goal: np.ndarray, spacing: float = DEFAULT_SPACING
) -> np.ndarray:
    """States along the segment start -> goal every `spacing` m, both ends included.
    (4,), (4,) -> (M, 4)

    What the paper assumes a timed-out learner did ("instantly move directly from the start to
    the goal"); the metrics use it as the path of a time-out.
    """
    a, b = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    n = max(int(np.ceil(np.linalg.norm(b[:3] - a[:3]) / spacing)), 1)
    f = np.linspace(0.0, 1.0, n + 1)[:, None]
    out = a + f * (b - a)
    out[:, 3] = np.arctan2(b[1] - a[1], b[0] - a[0])
    return out


# --- separation ------------------------------------------------------------------------------


def obstacle_tracks(
    trajectories: list[tuple[np.ndarray, np.ndarray]], dt: float = 10.0
) -> tuple[np.ndarray, np.ndarray]:
    """Other aircraft on one clock: [(states (N_k, >=3), times (N_k,)), ...] -> clock (T,),
    positions (K, T, 3).

    Positions are NaN outside each aircraft's time span (not airborne). With no trajectory the
    clock is empty and positions (0, 0, 3).
    """
    if not trajectories:
        return np.empty(0), np.empty((0, 0, 3))
    if dt <= 0:
        raise ValueError(f"dt must be positive, got {dt}")
    t_lo = min(float(np.min(t)) for _, t in trajectories)
    t_hi = max(float(np.max(t)) for _, t in trajectories)
    clock = t_lo + dt * np.arange(int(np.ceil((t_hi - t_lo) / dt)) + 1)
    positions = np.full((len(trajectories), clock.size, 3), np.nan)
    for k, (s, t) in enumerate(trajectories):
        s, t = np.asarray(s, dtype=np.float64), np.asarray(t, dtype=np.float64)
        inside = (clock >= t[0]) & (clock <= t[-1])
        for axis in range(3):
            positions[k, inside, axis] = np.interp(clock[inside], t, s[:, axis])
    return clock, positions


def positions_at(clock: np.ndarray, positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Obstacle positions linearly interpolated at `times`; NaN when either neighbour tick is NaN
    or the time is off the clock.  (T,), (K, T, 3), (M,) -> (K, M, 3)
    """
    times = np.asarray(times, dtype=np.float64)
    K, T = positions.shape[0], clock.shape[0]
    out = np.full((K, times.size, 3), np.nan)
    if K == 0 or T == 0:
        return out
    if T == 1:
        hit = times == clock[0]
        out[:, hit] = positions[:, :1]
        return out
    inside = (times >= clock[0]) & (times <= clock[-1])
    i = np.clip(np.searchsorted(clock, times, side="right") - 1, 0, T - 2)
    f = ((times - clock[i]) / (clock[i + 1] - clock[i]))[None, :, None]
    interp = positions[:, i] * (1.0 - f) + positions[:, i + 1] * f
    out[:, inside] = interp[:, inside]
    return out


def separation_distances(
    feats: TrajectoryFeatures, clock: np.ndarray, positions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical distance from each sample to each other aircraft at the sample's
    time.

    -> d_xy (M, K), d_z (M, K) in metres; +inf where the other aircraft is not airborne.
    """
    other = positions_at(clock, positions, feats.times)  # (K, M, 3)
    delta = feats.states[None, :, :3] - other
    d_xy = np.hypot(delta[..., 0], delta[..., 1]).T
    d_z = np.abs(delta[..., 2]).T
    absent = ~np.isfinite(d_xy) | ~np.isfinite(d_z)
    d_xy[absent] = np.inf
    d_z[absent] = np.inf
    return d_xy, d_z
