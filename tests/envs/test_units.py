"""One home for the units and the angle wrap (atc_env/units.py)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from atc_env import grid
from atc_env.units import wrap, wrap_angle

ROOT = Path(__file__).resolve().parents[2]


@numba.njit(cache=True)
def _wrap_in_numba(values):
    out = np.empty_like(values)
    for i in range(values.size):
        out[i] = wrap(values[i])
    return out


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrap_is_the_same_in_numba_and_numpy(phi):
    w = float(wrap_angle(phi))
    assert -math.pi <= w < math.pi
    assert abs(math.remainder(w - phi, 2 * math.pi)) < 1e-9 * max(1.0, abs(phi))
    assert _wrap_in_numba(np.array([phi]))[0] == w == float(grid.wrap_angle(phi))
    assert float(wrap_angle(w)) == w  # idempotent, bit for bit


def test_wrap_edges_stay_in_range():
    eps = np.array([0.0, 1e-17, 2e-16, 4e-16, 1e-15, 1e-9])
    values = np.concatenate(
        [-np.pi - eps, np.pi + eps, np.pi - eps, -np.pi + eps, 3 * np.pi + eps, -3 * np.pi - eps]
    )
    for w in (wrap_angle(values), _wrap_in_numba(values)):
        assert np.all((w >= -np.pi) & (w < np.pi))
    assert wrap_angle(np.pi) == -np.pi and wrap_angle(0.3) == 0.3 and np.isnan(wrap_angle(np.nan))
    assert wrap_angle(np.zeros((2, 3))).shape == (2, 3)


def test_the_constants_live_in_one_place():
    """No module but atc_env/units.py spells out the foot or the nautical mile (the minima are built
    on them)."""
    pattern = re.compile(r"\b1852(\.0)?\b|\b0\.3048\b")
    offenders = []
    for package in ("atc_env", "planners", "irl", "examples", "benchmarks"):
        for path in (ROOT / package).rglob("*.py"):
            if path.name == "units.py":
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line.split("#")[0]):
                    offenders.append(f"{path.relative_to(ROOT)}:{n}")
    assert offenders == []
