"""The spacing controllers kept: closest horizontal spacing of recorded pairs within 1,000 ft.

For every pair of recorded arrivals airborne together, the closest horizontal distance over the
times both are within the vertical minimum (1,000 ft) of each other (`closest_approach`,
atc_env/separation.py), on a common clock (`synchronize`, 5 s by default). Pairs that come no
closer than `max_range` (30 km) never interact and are left out. Each pair is put in the flow
phase of its closest moment:

- final: within 25 km of the landing runway's threshold and heading within 30 deg of the
  landing direction (the intercept and the final approach);
- downwind: within 45 km of the threshold and heading within 45 deg of the reciprocal of the
  landing direction (the downwind leg, flown opposite to the landing direction);
- en route: everything else (arrival routes, base turns, intercept headings further out).

A pair whose two aircraft are in different phases takes the phase of the one nearer its
threshold (the later one in the sequence is the one the spacing constrains). `spacing_table`
sums the pairs up per phase and says what share came inside a learned cylinder; the
`atc-irl spacing` command (irl/commands/spacing.py) writes the table (JSON) and a PNG histogram
with the learned J_o radius and the 3 NM minimum drawn on it.
"""

from __future__ import annotations

import numpy as np

from atc_env.data.airports import Airport
from atc_env.data.flight import Flight, synchronize
from atc_env.separation import SEPARATION_XY, SEPARATION_Z, closest_approach
from atc_env.units import wrap_angle

PHASES = ("en route", "downwind", "final")
FINAL_RANGE, FINAL_HEADING = 25_000.0, np.radians(30.0)  # m, rad
DOWNWIND_RANGE, DOWNWIND_HEADING = 45_000.0, np.radians(45.0)


def flow_phase(
    states: np.ndarray, threshold: tuple[float, float], landing_phi: float
) -> np.ndarray:
    """Phase index (into PHASES) of states (N, 4) flying to a runway threshold (x, y) landing
    along phi."""
    s = np.asarray(states, dtype=np.float64)
    dist = np.hypot(s[:, 0] - threshold[0], s[:, 1] - threshold[1])
    off = np.abs(wrap_angle(s[:, 3] - landing_phi))
    phase = np.zeros(s.shape[0], dtype=np.int64)
    phase[(dist < DOWNWIND_RANGE) & (np.pi - off < DOWNWIND_HEADING)] = 1
    phase[(dist < FINAL_RANGE) & (off < FINAL_HEADING)] = 2
    return phase


def recorded_spacing(
    flights: list[Flight],
    airport: Airport,
    dt: float = 5.0,
    min_z: float = SEPARATION_Z,
    max_range: float = 30_000.0,
) -> list[dict]:
    """One record per interacting pair: callsigns, closest horizontal spacing (m) within `min_z`,
    the vertical distance and UNIX time then, the phase, and whether 3 NM was lost."""
    if len(flights) < 2:
        return []
    traffic = synchronize(flights, dt=dt)
    states = traffic.states  # (F, T, 4), NaN where not airborne
    ends = [airport.runway(f.runway) if f.runway is not None else None for f in flights]
    phases = np.zeros(states.shape[:2], dtype=np.int64)
    dist = np.full(states.shape[:2], np.inf)
    for i, end in enumerate(ends):
        on = traffic.airborne[i]
        if end is not None and on.any():
            phases[i, on] = flow_phase(states[i, on], (end.x, end.y), end.phi)
            dist[i, on] = np.hypot(states[i, on, 0] - end.x, states[i, on, 1] - end.y)
    out = []
    for i in range(len(flights)):
        for j in range(i + 1, len(flights)):
            both = traffic.airborne[i] & traffic.airborne[j]
            if not both.any():
                continue
            closest, k = closest_approach(states[i], states[j], min_z, among=both)
            if k < 0 or closest >= max_range:
                continue
            nearer = i if dist[i, k] <= dist[j, k] else j
            out.append(
                {
                    "pair": [flights[i].callsign, flights[j].callsign],
                    "closest_xy_m": round(closest, 1),
                    "dz_m": round(float(np.abs(states[i, k, 2] - states[j, k, 2])), 1),
                    "time": float(traffic.clock[k]),
                    "phase": PHASES[phases[nearer, k]],
                    "runways": [flights[i].runway, flights[j].runway],
                    "lost_3nm": bool(closest < SEPARATION_XY),
                }
            )
    return out


def spacing_table(records: list[dict], v_xy: float | None = None) -> dict:
    """Per phase (and all): pairs, closest spacing min / 10% / median (km), pairs under 3 NM, and
    with a learned radius, the share of pairs that came inside it."""
    table = {}
    for phase in (*PHASES, "all"):
        d = np.array([r["closest_xy_m"] for r in records if phase == "all" or r["phase"] == phase])
        row = {"pairs": int(d.size)}
        if d.size:
            row.update(
                min_km=round(float(d.min()) / 1e3, 2),
                p10_km=round(float(np.percentile(d, 10)) / 1e3, 2),
                median_km=round(float(np.median(d)) / 1e3, 2),
                under_3nm=int((d < SEPARATION_XY).sum()),
            )
            if v_xy is not None:
                row["inside_learned_v_xy"] = round(float((d < v_xy).mean()), 3)
        table[phase] = row
    return table
