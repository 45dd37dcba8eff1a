"""atc_env.spacing: the spacing recorded pairs kept within 1,000 ft, per flow phase, on the real
arrivals."""

from __future__ import annotations

import numpy as np

from atc_env.data.airports import get_airport
from atc_env.spacing import PHASES, flow_phase, recorded_spacing, spacing_table


def test_recorded_spacing_per_flow_phase(lfpg_arrivals, lfpo_arrivals):
    """The four LFPG pairs under 3 NM within 1,000 ft (none at LFPO), phases as documented."""
    pairs = recorded_spacing(lfpg_arrivals, get_airport("LFPG"))
    lost = sorted((p for p in pairs if p["lost_3nm"]), key=lambda p: p["closest_xy_m"])
    assert len(lost) == 4 and 3_000.0 < lost[0]["closest_xy_m"] < 4_000.0
    assert all(
        p["phase"] in PHASES and abs(p["dz_m"]) < 304.8 and p["closest_xy_m"] < 30_000.0
        for p in pairs
    )
    assert not [p for p in recorded_spacing(lfpo_arrivals, get_airport("LFPO")) if p["lost_3nm"]]
    # phases: 10 km before a threshold landing east, heading east is final, west downwind, north en
    # route
    states = np.array(
        [
            [-10_000.0, 0.0, 500.0, 0.0],
            [-10_000.0, 3_000.0, 900.0, np.pi],
            [-10_000.0, 0.0, 900.0, np.pi / 2],
            [-60_000.0, 0.0, 3000.0, np.pi],
        ]
    )
    assert flow_phase(states, (0.0, 0.0), 0.0).tolist() == [2, 1, 0, 0]
    table = spacing_table(pairs, 5750.0)
    assert table["all"]["under_3nm"] == 4 and sum(table[p]["pairs"] for p in PHASES) == table[
        "all"
    ]["pairs"] == len(pairs)
    assert (
        0.0 <= table["all"]["inside_learned_v_xy"] <= 1.0
        and "inside_learned_v_xy" not in spacing_table(pairs)["all"]
    )
