"""Separation in one place: the minima, loss of separation, closest approach, conflict prediction.

The separation minima are the terminal-area radar minima used throughout (3 NM horizontally,
1,000 ft vertically): two aircraft lose separation when they are closer than both at once
(`separation_lost`). `closest_approach` is the one rule for "how close did two aircraft come":
the closest horizontal distance over the samples where they are within the vertical minimum;
the recorded spacing (atc_env/spacing.py), the separation metrics (irl/metrics.py) and the fly
reports (`SeparationTracker` below) all call it.

Conflict prediction: closest point of approach (CPA) of two aircraft flying straight lines,
the one place the project predicts a loss of separation before it happens; the env infos
(atc_env/envs/arrivals.py), the planner agents' look-ahead (planners/agents/agent.py) and the
separation reports (`SeparationTracker`) all call it. The rule is BlueSky's state-based detection
(`bluesky/traffic/asas/statebased.py`): extrapolate both aircraft along their current velocity;
the horizontal distance |d + w t| (d relative position, w relative velocity) is smallest at
t_cpa = -d.w / |w|^2; the pair is *in conflict* when the time interval in which it is closer than
`min_xy` horizontally overlaps the interval in which it is closer than `min_z` vertically, within
[0, lookahead]. Both intervals have closed forms (a quadratic in t, a linear one), so nothing is
sampled. The minima are `SEPARATION_XY` and `SEPARATION_Z` (3 NM, 1,000 ft) unless given.

`cpa` works on states (positions and velocities) and broadcasts, `cpa_pairs` is the same for every
pair of two sets (the env's infos); `segment_conflicts` applies the
same closed form piecewise to trajectories known on a common clock (planned or recorded
positions, straight between ticks), which is what a planner agent knows of the others.

`SeparationTracker` counts, over the ticks of a rollout, the pairs in loss of separation, the
seconds in loss, the closest approach and the predicted conflicts per pair class (`KINDS`);
`recorded_separation` counts the same for the recordings of a window over the same ticks
(planners/agents/rollout.py reports both).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from atc_env.units import FT, NM

SEPARATION_XY = 3.0 * NM  # m, horizontal separation minimum
SEPARATION_Z = 1000.0 * FT  # m, vertical separation minimum
LOOKAHEAD = 300.0  # s, BlueSky's default look-ahead time (dtlookahead)


def separation_lost(
    a: np.ndarray, b: np.ndarray, min_xy: float = SEPARATION_XY, min_z: float = SEPARATION_Z
) -> np.ndarray:
    """Whether positions a and b are closer than `min_xy` horizontally and `min_z` vertically.

    Broadcasts like numpy: (..., >=3), (..., >=3) -> (...) bool. NaN (not airborne) is never a loss.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    dxy = np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])
    return (dxy < min_xy) & (np.abs(a[..., 2] - b[..., 2]) < min_z)


def closest_approach(
    a: np.ndarray, b: np.ndarray, min_z: float = SEPARATION_Z, among: np.ndarray | None = None
) -> tuple[float, int]:
    """The closest horizontal distance of positions a and b over the samples where they are
    within `min_z` vertically (and `among` is True, if given).

    a, b (N, >=3) m, sample by sample (NaN, not airborne, is never within). -> (distance m, the
    first sample at that distance), or (inf, -1) when no sample is within `min_z`.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    within = np.abs(a[..., 2] - b[..., 2]) < min_z
    if among is not None:
        within = among & within
    if not within.any():
        return math.inf, -1
    dxy = np.where(within, np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]), np.inf)
    k = int(np.argmin(dxy))
    return float(dxy[k]), k


class Prediction(NamedTuple):
    """Arrays of the broadcast shape of the inputs (positions without their last axis)."""

    t_cpa: np.ndarray  # s, time to the closest horizontal approach, clipped to [0, lookahead]
    d_cpa: np.ndarray  # m, horizontal distance then
    dz_cpa: np.ndarray  # m, vertical distance then
    t_in: np.ndarray  # s, time to loss of separation (inf when there is no conflict)
    t_out: np.ndarray  # s, time separation is regained (inf if not within the look-ahead)
    conflict: np.ndarray  # bool, loss of separation predicted within [0, lookahead]


def cpa(
    p_a: np.ndarray,
    v_a: np.ndarray,
    p_b: np.ndarray,
    v_b: np.ndarray,
    lookahead: float = LOOKAHEAD,
    min_xy: float = SEPARATION_XY,
    min_z: float = SEPARATION_Z,
) -> Prediction:
    """Closest point of approach and conflict of aircraft a and b on straight lines.

    Positions (..., 3) m and velocities (..., 3) m/s broadcast against each other; NaN inputs
    (an aircraft not airborne) give no conflict. A pair already in loss has t_in 0.
    """
    if not lookahead >= 0:
        raise ValueError(f"lookahead must be >= 0 seconds, got {lookahead}")
    d = np.asarray(p_b, dtype=np.float64) - np.asarray(p_a, dtype=np.float64)
    w = np.asarray(v_b, dtype=np.float64) - np.asarray(v_a, dtype=np.float64)
    d, w = np.broadcast_arrays(d, w)
    shape = d.shape[:-1]
    out = np.empty((6, int(np.prod(shape, dtype=np.int64))))
    _cpa_many(
        np.ascontiguousarray(d.reshape(-1, 3)),
        np.ascontiguousarray(w.reshape(-1, 3)),
        float(lookahead),
        float(min_xy),
        float(min_z),
        out,
    )
    out = out.reshape((6,) + shape)
    return Prediction(out[0], out[1], out[2], out[3], out[4], out[5] != 0.0)


def cpa_pairs(
    p_a: np.ndarray,
    v_a: np.ndarray,
    p_b: np.ndarray,
    v_b: np.ndarray,
    lookahead: float = LOOKAHEAD,
    min_xy: float = SEPARATION_XY,
    min_z: float = SEPARATION_Z,
) -> Prediction:
    """`cpa` of every a (M, 3) against every b (P, 3): (M, P) arrays, without broadcasting
    copies (the env's infos call it every step)."""
    if not lookahead >= 0:
        raise ValueError(f"lookahead must be >= 0 seconds, got {lookahead}")
    pa, va = np.asarray(p_a, dtype=np.float64), np.asarray(v_a, dtype=np.float64)
    pb, vb = np.asarray(p_b, dtype=np.float64), np.asarray(v_b, dtype=np.float64)
    out = np.empty((6, pa.shape[0], pb.shape[0]))
    _cpa_grid(pa, va, pb, vb, float(lookahead), float(min_xy), float(min_z), out)
    return Prediction(out[0], out[1], out[2], out[3], out[4], out[5] != 0.0)


@numba.njit(cache=True, nogil=True)
def _cpa_many(d, w, lookahead, min_xy, min_z, out):
    """The closed form per pair (rows of d, w); out (6, N): t_cpa, d_cpa, dz_cpa, t_in, t_out,
    conflict."""
    for n in range(d.shape[0]):
        _cpa_one(
            d[n, 0],
            d[n, 1],
            d[n, 2],
            w[n, 0],
            w[n, 1],
            w[n, 2],
            lookahead,
            min_xy,
            min_z,
            out[:, n],
        )


@numba.njit(cache=True, nogil=True)
def _cpa_grid(pa, va, pb, vb, lookahead, min_xy, min_z, out):
    for m in range(pa.shape[0]):
        for n in range(pb.shape[0]):
            _cpa_one(
                pb[n, 0] - pa[m, 0],
                pb[n, 1] - pa[m, 1],
                pb[n, 2] - pa[m, 2],
                vb[n, 0] - va[m, 0],
                vb[n, 1] - va[m, 1],
                vb[n, 2] - va[m, 2],
                lookahead,
                min_xy,
                min_z,
                out[:, m, n],
            )


@numba.njit(cache=True, inline="always")
def _cpa_one(dx, dy, dz, wx, wy, wz, lookahead, min_xy, min_z, res):
    """One pair: relative position d, velocity w -> res[:] = t_cpa, d_cpa, dz_cpa, t_in, t_out,
    conflict."""
    r2 = min_xy * min_xy
    w2 = wx * wx + wy * wy
    moving = w2 > 1e-12
    t_min = -(dx * wx + dy * wy) / w2 if moving else 0.0  # unclipped
    t_cpa = min(max(t_min, 0.0), lookahead)
    res[0] = t_cpa
    res[1] = math.sqrt((dx + wx * t_cpa) ** 2 + (dy + wy * t_cpa) ** 2)
    res[2] = abs(dz + wz * t_cpa)
    # Horizontal intrusion |d + w t| < min_xy: t_min -+ sqrt(min_xy^2 - d2_min) / |w|.
    if moving:
        d2_min = max((dx + wx * t_min) ** 2 + (dy + wy * t_min) ** 2, 0.0)
        h_hit = d2_min < r2
        half = math.sqrt(max(r2 - d2_min, 0.0) / w2)
        h_in, h_out = t_min - half, t_min + half
    else:
        h_hit = dx * dx + dy * dy < r2
        h_in, h_out = -math.inf, math.inf
    # Vertical intrusion |dz + wz t| < min_z.
    if abs(wz) > 1e-12:
        v1, v2 = (-min_z - dz) / wz, (min_z - dz) / wz
        v_hit = True
        v_in, v_out = min(v1, v2), max(v1, v2)
    else:
        v_hit = abs(dz) < min_z
        v_in, v_out = -math.inf, math.inf
    t_in = max(h_in, v_in, 0.0)
    t_out = min(h_out, v_out)
    finite = math.isfinite(dx + dy + dz + wx + wy + wz)
    conflict = finite and h_hit and v_hit and t_in < t_out and t_in <= lookahead
    res[3] = t_in if conflict else math.inf
    res[4] = t_out if conflict and t_out <= lookahead else math.inf
    res[5] = 1.0 if conflict else 0.0


def segment_conflicts(
    a: np.ndarray,
    b: np.ndarray,
    dt: float,
    min_xy: float = SEPARATION_XY,
    min_z: float = SEPARATION_Z,
) -> tuple[bool, float, float]:
    """Loss of separation between two trajectories on one clock, straight between ticks.

    a, b (T, 3) m at ticks dt apart (NaN where not airborne). Each interval between two ticks is
    one `cpa` problem (the segment velocities, look-ahead dt). -> (conflict, seconds from the
    first tick to the first loss (inf if none), closest horizontal distance among the segments
    where both are within min_z at their CPA, m).
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"need two (T, 3) trajectories of one clock, got {a.shape} and {b.shape}")
    if a.shape[0] < 2:
        lost = bool(
            a.shape[0] == 1
            and np.hypot(*(a[0, :2] - b[0, :2])) < min_xy
            and abs(a[0, 2] - b[0, 2]) < min_z
        )
        return (
            lost,
            0.0 if lost else np.inf,
            float(np.hypot(*(a[0, :2] - b[0, :2]))) if a.shape[0] else np.inf,
        )
    va, vb = np.diff(a, axis=0) / dt, np.diff(b, axis=0) / dt
    pred = cpa(a[:-1], va, b[:-1], vb, lookahead=dt, min_xy=min_xy, min_z=min_z)
    hits = np.flatnonzero(pred.conflict)
    close = pred.dz_cpa < min_z
    closest = float(np.nanmin(np.where(close, pred.d_cpa, np.inf))) if close.any() else np.inf
    if hits.size == 0:
        return False, np.inf, closest
    first = int(hits[0])
    return True, float(first * dt + pred.t_in[first]), closest


KINDS = ("agent-agent", "agent-replay", "replay-replay")  # pair classes of `SeparationTracker`


class SeparationTracker:
    """Pairs of aircraft within the separation minima, and predicted conflicts, over ticks.

    A pair is in loss at a tick when `separation_lost` says so; a conflict is predicted at a tick
    when `cpa` on the current positions and velocities (the displacement since the previous
    tick, BlueSky's state-based rule) finds one within `lookahead`.
    """

    def __init__(self, min_xy: float, min_z: float, lookahead: float = LOOKAHEAD) -> None:
        self.min_xy, self.min_z, self.lookahead = min_xy, min_z, lookahead
        self.pairs: dict[tuple[str, str], dict] = {}
        self.predicted: dict[tuple[str, str], dict] = {}
        self.closest = dict.fromkeys(KINDS, math.inf)  # m, horizontal, among pairs within min_z
        self._times: list[float] = []
        self._last: dict[str, tuple[float, np.ndarray]] = {}

    def add(self, time: float, names: list[str], states: np.ndarray, is_agent: np.ndarray) -> None:
        """One tick: states (M, 4) of everything airborne."""
        last, self._last = self._last, {n: (time, s[:3].copy()) for n, s in zip(names, states)}
        self._times.append(time)
        if len(names) < 2:
            return
        pos = states[:, :3]
        dxy = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
        dz = np.abs(pos[:, None, 2] - pos[None, :, 2])
        lost = separation_lost(pos[:, None, :], pos[None, :, :], self.min_xy, self.min_z)
        kind_of = np.add.outer(
            is_agent.astype(int), is_agent.astype(int)
        )  # 0 replay-replay .. 2 agent-agent
        iu, ju = np.triu_indices(len(names), k=1)
        for kind in range(3):
            name = KINDS[2 - kind]
            closest, _ = closest_approach(
                pos[iu], pos[ju], self.min_z, among=kind_of[iu, ju] == kind
            )
            self.closest[name] = min(self.closest[name], closest)
        vel = np.full(pos.shape, np.nan)
        for m, n in enumerate(names):
            if n in last and time > last[n][0]:
                vel[m] = (pos[m] - last[n][1]) / (time - last[n][0])
        pred = cpa(
            pos[:, None, :],
            vel[:, None, :],
            pos[None, :, :],
            vel[None, :, :],
            self.lookahead,
            self.min_xy,
            self.min_z,
        )
        for a, b in zip(*np.nonzero(np.triu(pred.conflict, k=1))):
            key = tuple(sorted((names[a], names[b])))
            rec = self.predicted.setdefault(
                key,
                {
                    "kind": KINDS[2 - kind_of[a, b]],
                    "ticks": 0,
                    "first_time": time,
                    "lead_s": float(pred.t_in[a, b]),
                },
            )
            rec["ticks"] += 1
        for a, b in zip(*np.nonzero(np.triu(lost, k=1))):
            key = tuple(sorted((names[a], names[b])))
            kind = KINDS[2 - kind_of[a, b]]
            rec = self.pairs.setdefault(
                key,
                {
                    "pair": list(key),
                    "kind": kind,
                    "first_time": time,
                    "ticks": 0,
                    "min_xy_m": math.inf,
                    "min_z_m": math.inf,
                },
            )
            rec["ticks"] += 1
            rec["min_xy_m"] = round(min(rec["min_xy_m"], float(dxy[a, b])), 1)
            rec["min_z_m"] = round(min(rec["min_z_m"], float(dz[a, b])), 1)

    def summary(self) -> dict:
        losses = sorted(self.pairs.values(), key=lambda r: r["first_time"])
        ticks = np.diff(self._times)
        dt = float(np.median(ticks)) if ticks.size else 0.0
        for rec in losses:
            rec["seconds"] = rec["ticks"] * dt
            rec["predicted"] = tuple(rec["pair"]) in self.predicted
        counts = {kind: sum(r["kind"] == kind for r in losses) for kind in KINDS}
        table = {}
        for kind in KINDS:
            mine = [r for r in losses if r["kind"] == kind]
            pred = [r for r in self.predicted.values() if r["kind"] == kind]
            closest = self.closest[kind]
            table[kind] = {
                "pairs_in_loss": len(mine),
                "seconds_in_loss": sum(r["seconds"] for r in mine),
                "closest_approach_m": round(closest, 1) if math.isfinite(closest) else None,
                "pairs_with_predicted_conflict": len(pred),
                "predicted_conflict_ticks": sum(r["ticks"] for r in pred),
            }
        return {
            "separation_minima": {"xy_m": self.min_xy, "z_m": self.min_z},
            "tick_s": dt,
            "loss_counts": counts,
            "separation": table,
            "losses": losses,
        }


def recorded_separation(
    env, ticks: np.ndarray, min_xy: float, min_z: float, lookahead: float
) -> dict:
    """The tracker's summary for the recordings of the window's flights over the same ticks
    (`env` an `atc_env.envs.arrivals.ArrivalsParallelEnv`: its flights, members and callsigns)."""
    tracker = SeparationTracker(min_xy, min_z, lookahead)
    flights = [env.flights[i] for i in env.members]
    names = [f"aircraft_{i}" for i in env.members]
    for t in ticks:
        on = [m for m, f in enumerate(flights) if f.t0 <= t <= f.t1]
        if not on:
            continue
        states = np.vstack([flights[m].state_at(np.array([t])) for m in on])
        tracker.add(float(t), [names[m] for m in on], states, np.zeros(len(on), dtype=bool))
    out = tracker.summary()
    for rec in out["losses"]:
        rec["callsigns"] = [env.flight(n).callsign for n in rec["pair"]]
    return out
