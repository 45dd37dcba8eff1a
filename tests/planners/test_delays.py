"""planners.agents.delays: speed control keeps a plan's path exactly and only delays it."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.airspace import Airspace
from atc_env.costs import Cost, SeparationCylinders
from atc_env.dynamics import DubinsAirplane
from atc_env.separation import SEPARATION_XY, SEPARATION_Z, separation_lost
from planners import plan
from planners.agents.delays import _rolled_out, delay_speed, delayed_actions, slow_down

HALF = DubinsAirplane(slow_speeds=(50.0,))


def test_the_delaying_speed_is_the_fastest_of_speed_k_over_k_plus_1():
    assert delay_speed(DubinsAirplane()) is None
    assert delay_speed(HALF) == (1, 15)
    assert delay_speed(DubinsAirplane(slow_speeds=(50.0, 75.0))) == (
        3,
        30,
    )  # 75 = 100 x 3/4, the second set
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
    length = [
        np.linalg.norm(np.diff(s[:, :3], axis=0), axis=1).sum() for s in (fine_free, fine_slow)
    ]
    assert length[1] == pytest.approx(length[0], rel=1e-6)
    assert (
        delayed_actions(free.actions, HALF, free.actions.size) is None
    )  # not that many primitives apart


def _in_trail():
    """An aircraft 7 km ahead on the line y = 0 at 80 m/s, in a height band too thin to pass
    above or below: (airspace, start, goal, cost with its hard minimum, losses(plan) -> ticks)."""
    band = Airspace(radius=80_000.0, floor=2_850.0, ceiling=3_150.0)
    start, goal = np.array([-30_000.0, 0.0, 3_000.0, 0.0]), np.array([30_000.0, 0.0, 3_000.0, 0.0])
    clock = np.arange(0.0, 1_500.0, 10.0)
    ahead = np.column_stack(
        [-23_000.0 + 80.0 * clock, np.zeros_like(clock), np.full_like(clock, 3_000.0)]
    )
    ahead[ahead[:, 0] > 31_000.0] = np.nan  # it has landed
    cost = Cost(
        separation=SeparationCylinders(
            clock, ahead[None].copy(), u=0.0, hard_xy=SEPARATION_XY, hard_z=SEPARATION_Z
        )
    )

    def losses(result):
        s, t = result.dense()
        other = np.stack([np.interp(t, clock, ahead[:, j]) for j in range(3)], axis=-1)
        return int(separation_lost(s[:, :3], other).sum())

    return band, start, goal, cost, losses


def test_slowing_down_keeps_the_minima_behind_a_slower_aircraft():
    """In trail of a slower aircraft: the free plan loses separation, the slowed-down plan flies
    the same path without, with the fewest units that do."""
    band, start, goal, cost, losses = _in_trail()
    free = plan(start, goal, None, airspace=band, max_expansions=40_000, time_limit=None)
    assert losses(free) > 0
    slowed, units = slow_down(free, HALF, cost, 0.0)
    assert units >= 1 and losses(slowed) == 0 and np.isfinite(slowed.cost)
    np.testing.assert_allclose(slowed.states[-1], free.states[-1], atol=1e-6)
    fewer = _rolled_out(free, delayed_actions(free.actions, HALF, units - 1), HALF, 0.0)
    assert losses(fewer) > 0  # one unit less would not do
    assert slow_down(free, HALF, cost, 0.0, max_units=units - 1) is None


def test_a_search_with_slow_primitives_falls_in_behind_instead_of_a_detour():
    """The same encounter searched directly: at one speed the hard minimum forces a detour of
    kilometres; with primitives at 80 m/s as well the plan stays on the line behind it, cheaper;
    neither comes within the minima (the planner supports slow primitives; the agents use them
    through `slow_down`; docs/design.md, "Tried and not kept")."""
    band, start, goal, cost, losses = _in_trail()
    plans = {}
    for model in (DubinsAirplane(), DubinsAirplane(slow_speeds=(80.0,))):
        r = plan(
            start, goal, cost, model=model, airspace=band, max_expansions=40_000, time_limit=None
        )
        assert not r.timed_out and losses(r) == 0
        s, _ = r.dense()
        assert r.cost == pytest.approx(
            Cost().path_cost(s), rel=1e-9
        )  # no soft part: the cost is the length
        plans[len(model.speeds)] = (r, s, model)
    (one, s1, _), (two, s2, slow) = plans[1], plans[2]
    assert np.abs(s1[:, 1]).max() > SEPARATION_XY  # around it
    assert np.abs(s2[:, 1]).max() < 1_000.0 and two.cost < 0.9 * one.cost  # behind it
    assert np.any(slow.controls[two.actions, 2] == 80.0)
