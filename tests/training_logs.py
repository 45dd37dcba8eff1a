"""Helpers shared by the training tests: short real flights and logs compared bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np


def tail(flight, n=400):
    """The last n seconds of a recorded arrival (about 30 km to the runway)."""
    return dataclasses.replace(
        flight,
        t=flight.t[-n:],
        x=flight.x[-n:],
        y=flight.y[-n:],
        z=flight.z[-n:],
        phi=flight.phi[-n:],
    )


def comparable_log(trainer):
    """A trainer's log without wall-clock seconds, NaN made comparable."""
    rows = []
    for r in trainer.records:
        row = dataclasses.asdict(r)
        row.pop("plan_seconds")
        rows.append(
            {k: ("nan" if isinstance(v, float) and np.isnan(v) else v) for k, v in row.items()}
        )
    return rows
