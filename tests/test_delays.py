"""planners.delays: speed control keeps a plan's path exactly and only delays it."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.airspace import Airspace
from atc_env.costs import Cost, SeparationCylinders
from atc_env.dynamics import DubinsAirplane
from atc_env.units import SEPARATION_XY, SEPARATION_Z, separation_lost
from planners.arastar import plan
from planners.delays import _rolled_out, delay_speed, delayed_actions, slow_down

HALF = DubinsAirplane(slow_speeds=(50.0,))


def test_the_delaying_speed_is_the_fastest_of_speed_k_over_k_plus_1():
    assert delay_speed(DubinsAirplane()) is None
    assert delay_speed(HALF) == (1, 15)
    assert delay_speed(DubinsAirplane(slow_speeds=(50.0, 75.0))) == (3, 30)  # 75 = 100 x 3/4, the second set
    assert delay_speed(DubinsAirplane(slow_speeds=(70.0,))) is None
    with pytest.raises(ValueError, match="no slow speed"):
        delayed_actions(np.array([7, 7, 7]), DubinsAirplane(slow_speeds=(70.0,)), 1)


@pytest.mark.parametrize("units", [1, 2, 5])
def test_delay_units_keep_the_path_and_add_30_s_each(lfpg_arrivals, units):
    """A real arrival's plan with delay units: the same end state and flown length (the slow
    primitives draw the same arcs), every unit 30 s later, the last primitive untouched."""
    f = lfpg_arrivals[2]
    free = plan(f.states[0], f.states[-1], None, time_limit=None, max_expansions=30_000, t0=f.t0)
    actions = delayed_actions(free.actions, HALF, units)
    assert actions.size == free.actions.size + units and actions[-1] == free.actions[-1]
    assert np.sum(actions >= 15) == 2 * units
    slowed = _rolled_out(free, actions, HALF, f.t0)
    np.testing.assert_allclose(slowed.states[-1], free.states[-1], atol=1e-6)
    assert slowed.times[-1] - free.times[-1] == pytest.approx(30.0 * units)
    fine_free, _ = free.dense(200)
    fine_slow, _ = slowed.dense(200)
    length = [np.linalg.norm(np.diff(s[:, :3], axis=0), axis=1).sum() for s in (fine_free, fine_slow)]
    assert length[1] == pytest.approx(length[0], rel=1e-6)
    assert delayed_actions(free.actions, HALF, free.actions.size) is None  # not that many primitives apart


def test_slowing_down_keeps_the_minima_behind_a_slower_aircraft():
    """An aircraft 7 km ahead on the same line at 80 m/s, no room above or below: the free plan
    loses separation, the slowed-down plan flies the same path without, with the fewest units."""
    band = Airspace(radius=80_000.0, floor=2_850.0, ceiling=3_150.0)
    start, goal = np.array([-30_000.0, 0.0, 3_000.0, 0.0]), np.array([30_000.0, 0.0, 3_000.0, 0.0])
    clock = np.arange(0.0, 1_500.0, 10.0)
    ahead = np.column_stack([-23_000.0 + 80.0 * clock, np.zeros_like(clock), np.full_like(clock, 3_000.0)])
    ahead[ahead[:, 0] > 31_000.0] = np.nan  # it has landed
    cost = Cost(separation=SeparationCylinders(clock, ahead[None].copy(), u=0.0, hard_xy=SEPARATION_XY, hard_z=SEPARATION_Z))

    def losses(result):
        s, t = result.dense()
        other = np.stack([np.interp(t, clock, ahead[:, j]) for j in range(3)], axis=-1)
        return int(separation_lost(s[:, :3], other).sum())

    free = plan(start, goal, None, airspace=band, max_expansions=40_000, time_limit=None)
    assert losses(free) > 0
    slowed, units = slow_down(free, HALF, cost, 0.0)
    assert units >= 1 and losses(slowed) == 0 and np.isfinite(slowed.cost)
    np.testing.assert_allclose(slowed.states[-1], free.states[-1], atol=1e-6)
    fewer = _rolled_out(free, delayed_actions(free.actions, HALF, units - 1), HALF, 0.0)
    assert losses(fewer) > 0  # one unit less would not do
    assert slow_down(free, HALF, cost, 0.0, max_units=units - 1) is None
