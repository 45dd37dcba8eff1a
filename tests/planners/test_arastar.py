"""planners.search.arastar: optimality against a plain Dijkstra, exact plans, real arrivals, bad
input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atc_env.airspace import Airspace
from atc_env.costs import Cost, SeparationCylinders
from atc_env.routing import RoutingGrid
from atc_env.dynamics import DubinsAirplane, Lattice
from atc_env.grid import Grid, wrap_angle
from planners import DEFAULT_TOLERANCE, plan
from planners.corridor import corridor_cost
from reference_search import dijkstra  # tests/ is on sys.path (pytest rootdir-relative import)

MODEL = DubinsAirplane()
TOL = np.array(DEFAULT_TOLERANCE)
# So fine that only identical states share a cell: the search is then exact over primitive
# sequences and must match the plain Dijkstra, which knows no lattice.
FINE = Lattice(resolution=(1.0, 1.0, 1.0, 1e-4))
SMALL = Airspace(radius=30_000.0, floor=-2_000.0, ceiling=10_000.0)


def _in_region(state, goal, tol=TOL):
    d = np.abs(state[:3] - goal[:3])
    return bool(np.all(d <= tol[:3]) and abs(wrap_angle(state[3] - goal[3])) <= tol[3])


def _small_problem(seed, model=MODEL):
    """A goal 3 primitives away (plus an offset), and a routing cost with weights in [0, 1]
    on the cells around, default 1: the optimum bends, and the oracle stays small."""
    rng = np.random.default_rng(seed)
    start = np.array([0.0, 0.0, 1000.0, rng.uniform(-np.pi, np.pi)])
    ends = model.rollout(start, rng.integers(0, model.n_actions, 3))
    goal = ends[-1] + np.array(
        [*rng.uniform(-200, 200, 2), rng.uniform(-10, 10), rng.uniform(-0.05, 0.05)]
    )
    grid = Grid((250.0, 250.0, 125.0, 0.125))
    near = np.column_stack(
        [
            rng.uniform(-12_000, 12_000, 20_000),
            rng.uniform(-12_000, 12_000, 20_000),
            rng.uniform(300, 1700, 20_000),
            rng.uniform(-np.pi, np.pi, 20_000),
        ]
    )
    keys = np.unique(grid.key(near))
    routing = RoutingGrid.from_weights(
        keys, rng.uniform(0.0, 1.0, keys.size), grid=grid, default=1.0
    )
    return start, goal, Cost(routing=routing)


def _check_against_oracle(start, goal, cost, optimum, t0=0.0, **options):
    result = plan(
        start,
        goal,
        cost,
        time_limit=None,
        max_expansions=300_000,
        lattice=FINE,
        airspace=SMALL,
        t0=t0,
        **options,
    )
    assert result.status == "optimal" and result.epsilon == 1.0
    assert result.cost == pytest.approx(optimum, rel=1e-9)
    costs = [p.cost for p in result.passes]
    assert all(b <= a + 1e-9 for a, b in zip(costs, costs[1:])), "costs rose across passes"
    for p in result.passes:
        assert p.cost <= p.epsilon * optimum * (1 + 1e-9), (
            f"pass at eps {p.epsilon} broke its bound"
        )
    assert [p.epsilon for p in result.passes][-1] == 1.0
    return result


@pytest.mark.parametrize(
    "seed, model",
    [(0, MODEL), (1, MODEL), (2, MODEL), (5, DubinsAirplane(slow_speeds=(70.0,)))],
    ids=["seed 0", "seed 1", "seed 2", "two speeds"],
)
def test_routing_optimum_matches_plain_dijkstra(seed, model):
    """ARA* down to eps 1 finds the oracle's optimum: its heuristic never overestimates, with
    slow primitives too."""
    start, goal, cost = _small_problem(seed, model)
    optimum = dijkstra(start, goal, cost, model, TOL, SMALL)
    assert math.isfinite(optimum)
    _check_against_oracle(start, goal, cost, optimum, model=model)
    # Path length only, same problem.
    _check_against_oracle(
        start, goal, Cost(), dijkstra(start, goal, Cost(), model, TOL, SMALL), model=model
    )


def test_greedy_first_pass_keeps_the_bounds_honest():
    """A greedy first pass (every metre to go priced at 1 + default) or none, then ARA* to
    eps 1, its passes starting below the proven bound or walking the schedule: still the
    oracle's optimum, and each pass's cost within its proven bound, under each heuristic."""
    start, goal, cost = _small_problem(4)
    optimum = dijkstra(start, goal, cost, MODEL, TOL, SMALL)
    for greedy in (True, False):
        for kind in ("geometric", "cost3d", "heading"):
            for below in (True, False):
                _check_against_oracle(
                    start,
                    goal,
                    cost,
                    optimum,
                    greedy_first_pass=greedy,
                    greedy_eps=3.0,
                    heuristic=kind,
                    eps_below_bound=below,
                )


def test_ara_passes_start_below_the_bound_already_proven(lfpg_arrivals):
    """After the greedy and guided passes (whose bound is cost / min(g + h)) the first ARA* pass
    starts eps_decrement below that bound, not at eps_initial; walking the schedule instead, the
    passes above the bound come first. Both end with the same kind of honest bound."""
    cost = corridor_cost(lfpg_arrivals, seed=0, default=5.0)
    f = lfpg_arrivals[1]
    settings = dict(time_limit=None, max_expansions=30_000, t0=f.t0, eps_initial=30.0)
    below = plan(f.states[0], f.states[-1], cost, **settings)
    walk = plan(f.states[0], f.states[-1], cost, eps_below_bound=False, **settings)
    proven = below.passes[1].epsilon  # the guided pass's cost / min(g + h)
    assert proven < 29.8
    assert below.passes[2].epsilon == pytest.approx(max(proven - 0.2, 1.0))
    assert walk.passes[2].epsilon == 30.0 and len(walk.passes) > len(below.passes)
    for r in (below, walk):
        assert all(b.cost <= a.cost for a, b in zip(r.passes, r.passes[1:]))
        _check_plan(r, f.states[0], f.states[-1], cost, f.t0)


def test_greedy_first_pass_solves_arrivals_that_flood_without_it(lfpg_arrivals):
    """Arrivals from the south-west must fly past the airport and turn back onto the runway
    heading: under the corridor cost the admissible heuristic (about 1 per metre in the
    corridors, min over bearing) floods there, while every lattice metre costs ~101."""
    cost = corridor_cost(lfpg_arrivals, seed=0)
    for f in (lfpg_arrivals[0], lfpg_arrivals[4]):
        start, goal = f.states[0], f.states[-1]
        off = plan(
            start,
            goal,
            cost,
            time_limit=None,
            max_expansions=10_000,
            eps_initial=151.5,
            eps_final=151.5,
            greedy_first_pass=False,
            heuristic="cost3d",
            t0=f.t0,
        )
        assert off.timed_out and off.status == "expansions"
        on = plan(start, goal, cost, time_limit=None, max_expansions=10_000, t0=f.t0)
        _check_plan(on, start, goal, cost, f.t0)
        first = on.passes[0]
        assert math.isfinite(first.epsilon) and first.epsilon >= 1.0  # a search result, not a seed
        # The proven lower bound cost / eps is below what a feasible path costs: the
        # path-length plan priced under the cost.
        length = plan(
            start,
            goal,
            None,
            time_limit=None,
            max_expansions=200_000,
            eps_initial=5.0,
            eps_final=5.0,
        )
        assert not length.timed_out
        assert on.cost / on.epsilon <= cost.path_cost(*length.dense()) * (1 + 1e-9)
        costs = [p.cost for p in on.passes]
        assert all(b <= a for a, b in zip(costs, costs[1:]))


def test_separation_optimum_matches_plain_dijkstra():
    start, goal, cost = _small_problem(3)
    t0 = 1.6e9
    clock = t0 + np.arange(0.0, 181.0, 30.0)
    # Another aircraft crossing the straight route, in time.
    mid = 0.5 * (start[:3] + goal[:3])
    track = mid + np.outer(np.linspace(-1, 1, clock.size), [0.0, 4000.0, 0.0])
    sep = SeparationCylinders(clock, track[None], v_xy=2500.0, v_z=400.0, u=0.005)
    cost = Cost(cost.routing, sep)
    optimum = dijkstra(start, goal, cost, MODEL, TOL, SMALL, t0=t0)
    result = _check_against_oracle(start, goal, cost, optimum, t0=t0)
    # The optimum differs from the routing-only one: time mattered.
    assert result.cost > dijkstra(start, goal, Cost(cost.routing), MODEL, TOL, SMALL) + 1.0


def _check_plan(result, start, goal, cost, t0=0.0):
    """A plan is an exact rollout, ends in the region, and costs what Cost.path_cost says."""
    assert not result.timed_out
    k = len(result.actions)
    assert result.states.shape == (k + 1, 4) and result.times.shape == (k + 1,)
    np.testing.assert_allclose(result.states[0], start, atol=1e-9)
    rolled = MODEL.rollout(result.states[0], result.actions[:-1])
    np.testing.assert_allclose(rolled[:, :3], result.states[:-1, :3], atol=1e-6)
    np.testing.assert_allclose(wrap_angle(rolled[:, 3] - result.states[:-1, 3]), 0.0, atol=1e-9)
    flown = MODEL.dt * result.final_samples / MODEL.samples
    last = MODEL.propagate(result.states[-2], result.actions[-1], flown)
    np.testing.assert_allclose(last[:3], result.states[-1, :3], atol=1e-6)
    assert _in_region(result.states[-1], goal)
    np.testing.assert_allclose(result.times[:-1], t0 + MODEL.dt * np.arange(k), rtol=0, atol=1e-6)
    assert result.times[-1] == pytest.approx(result.times[-2] + flown)
    dense, times = result.dense()
    assert dense.shape[0] == 1 + MODEL.samples * (k - 1) + result.final_samples
    assert _in_region(dense[-1], goal) and not any(_in_region(s, goal) for s in dense[:-1])
    assert result.cost == pytest.approx(cost.path_cost(dense, times), rel=1e-9)


def test_plans_of_real_arrivals_are_exact_and_priced_like_path_cost(lfpg_arrivals):
    cost = corridor_cost(lfpg_arrivals, seed=0)
    for f in lfpg_arrivals[::24]:
        start, goal = f.states[0], f.states[-1]
        result = plan(start, goal, cost, time_limit=None, max_expansions=60_000, t0=f.t0)
        _check_plan(result, start, goal, cost, f.t0)
        assert result.epsilon >= 1.0 and result.cost < math.inf
    # time-dependent: another recorded arrival as a moving obstacle
    f, other = lfpg_arrivals[2], lfpg_arrivals[1]
    clock = np.arange(f.t0, f.t1 + 600, 30.0)
    pos = np.where(
        ((clock >= other.t0) & (clock <= other.t1))[:, None],
        other.state_at(np.clip(clock, other.t0, other.t1))[:, :3],
        np.nan,
    )
    sep_cost = Cost(separation=SeparationCylinders(clock, pos[None].copy()))
    assert sep_cost.rate(f.states, f.t).max() > 0  # the obstacle matters
    result = plan(
        f.states[0],
        f.states[-1],
        sep_cost,
        time_limit=None,
        max_expansions=60_000,
        eps_initial=20.0,
        t0=f.t0,
    )
    _check_plan(result, f.states[0], f.states[-1], sep_cost, f.t0)


def test_path_length_planner_reaches_every_lfpg_arrival(lfpg_arrivals):
    """A first (eps = 5) solution for every embedded arrival, within an expansion budget."""
    assert len(lfpg_arrivals) >= 30
    for f in lfpg_arrivals:
        result = plan(
            f.states[0],
            f.states[-1],
            None,
            time_limit=None,
            max_expansions=200_000,
            eps_initial=5.0,
            eps_final=5.0,
        )
        assert not result.timed_out, f.callsign
        assert _in_region(result.states[-1], f.states[-1])
        straight = np.linalg.norm(
            np.maximum(np.abs(f.states[0, :3] - f.states[-1, :3]) - TOL[:3], 0)
        )
        assert straight <= result.cost <= 5.0 * 2.0 * straight  # a sane length, within the bound


def test_same_budget_same_plan(lfpg_arrivals):
    f = lfpg_arrivals[5]
    cost = corridor_cost(lfpg_arrivals[:10], seed=1)
    a = plan(
        f.states[0], f.states[-1], cost, time_limit=None, max_expansions=15_000, eps_initial=30.0
    )
    b = plan(
        f.states[0], f.states[-1], cost, time_limit=None, max_expansions=15_000, eps_initial=30.0
    )
    assert a.expansions == b.expansions and a.cost == b.cost and a.status == b.status
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.states, b.states)


def test_bad_input_is_named():
    start, goal = np.array([0.0, 0.0, 1000.0, 0.0]), np.array([20_000.0, 0.0, 1000.0, 0.0])
    with pytest.raises(ValueError, match="start.*NaN"):
        plan(np.array([np.nan, 0, 0, 0]), goal)
    with pytest.raises(ValueError, match="goal.*NaN"):
        plan(start, np.array([0, 0, np.inf, 0]))
    with pytest.raises(ValueError, match="goal.*outside the airspace"):
        plan(start, np.array([1e7, 0.0, 1000.0, 0.0]))
    with pytest.raises(ValueError, match="start.*outside the airspace"):
        plan(np.array([0.0, 0.0, 50_000.0, 0.0]), goal)
    with pytest.raises(ValueError, match="start.*outside the airspace"):
        plan(np.array([0.0, 0.0, -300.0, 0.0]), goal)  # below the floor
    with pytest.raises(ValueError, match="start must be a state"):
        plan(np.zeros(3), goal)
    with pytest.raises(ValueError, match="goal_tolerance"):
        plan(start, goal, goal_tolerance=(500, 500, -1, 0.1))
    with pytest.raises(ValueError, match="budget|time_limit or max_expansions"):
        plan(start, goal, time_limit=None)
    with pytest.raises(ValueError, match="eps"):
        plan(start, goal, eps_initial=0.5)
    with pytest.raises(ValueError, match="cost"):
        plan(start, goal, cost="length")
    with pytest.raises(ValueError, match="unknown planner setting.*greedy_weight"):
        plan(start, goal, greedy_weight=2.0)
    with pytest.raises(ValueError, match="heuristic"):
        plan(start, goal, heuristic="fast")
    with pytest.raises(ValueError, match="greedy_eps"):
        plan(start, goal, greedy_eps=0.5)
    with pytest.raises(ValueError, match="config must be"):
        plan(start, goal, None, {"time_limit": 1.0})
    with pytest.raises(ValueError, match="t0"):
        plan(start, goal, t0=float("nan"))


@pytest.mark.parametrize(
    "settings, match",
    [
        (dict(max_expansions=2.7, time_limit=None), "max_expansions"),
        (dict(max_expansions=0, time_limit=None), "max_expansions"),
        (dict(max_expansions=True, time_limit=None), "max_expansions"),
        (dict(max_expansions=float("nan"), time_limit=None), "max_expansions"),
        (dict(chunk=0), "chunk"),
        (dict(chunk=2.5), "chunk"),
        (dict(max_records=0), "max_records"),
        (dict(max_records=10), "max_records"),
        (dict(time_limit=0.0), "time_limit"),
        (dict(time_limit=float("inf")), "time_limit"),
        (dict(time_limit="5"), "time_limit"),
        (dict(max_passes=0), "max_passes"),
    ],
)
def test_bad_budgets_are_rejected_before_searching(settings, match):
    """No budget can make the search spin: a non-integer or non-positive one is an error."""
    start, goal = np.array([0.0, 0.0, 1000.0, 0.0]), np.array([-100_000.0, 0.0, 1000.0, 0.0])
    with pytest.raises(ValueError, match=match):
        plan(start, goal, **settings)


def test_tiny_budgets_end_the_search():
    """The smallest legal budgets still return promptly with an honest status."""
    start, goal = np.array([0.0, 0.0, 1000.0, 0.0]), np.array([-100_000.0, 0.0, 1000.0, 0.0])
    one = plan(start, goal, time_limit=None, max_expansions=1, chunk=1)
    assert one.timed_out and one.expansions == 1 and one.status == "expansions"
    small = plan(start, goal, time_limit=None, max_expansions=100_000, max_records=64)
    assert small.timed_out and small.status == "memory"


def test_budgets_end_unreachable_searches():
    start = np.array([0.0, 0.0, 1000.0, 0.0])
    # An expansion budget too small for a goal 100 km away, behind the aircraft.
    far = plan(start, np.array([-100_000.0, 0.0, 1000.0, 0.0]), time_limit=None, max_expansions=50)
    assert far.timed_out and far.status == "expansions" and far.states.shape == (0, 4)
    assert far.expansions == 50 and far.cost == math.inf
    # An airspace too small to turn around in (a U-turn needs 8 km): the search runs out of states.
    narrow = Airspace(radius=3_500.0, floor=0.0, ceiling=2_000.0)
    stuck = plan(
        np.array([-2_000.0, 0.0, 1000.0, 0.0]),
        np.array([2_000.0, 0.0, 1000.0, np.pi]),
        time_limit=30.0,
        airspace=narrow,
    )
    assert stuck.timed_out and stuck.status == "exhausted"
    # A height band a level-only aircraft never reaches: the climb bound says so at once.
    level = DubinsAirplane(climb_rates=(0.0,))
    high = plan(start, np.array([20_000.0, 0.0, 2000.0, 0.0]), time_limit=5.0, model=level)
    assert high.timed_out and high.status == "exhausted" and high.expansions == 0
    flat = plan(start, np.array([20_000.0, 0.0, 1000.0, 0.0]), time_limit=5.0, model=level)
    assert not flat.timed_out and flat.status == "optimal"
    # A wall-clock budget ends a search that cannot finish (no assertion on the time itself).
    cost = Cost(RoutingGrid.from_weights(np.array([0]), np.array([0.0])))  # 100 everywhere
    timed = plan(
        start,
        np.array([-60_000.0, 30_000.0, 3000.0, 2.0]),
        cost,
        time_limit=0.3,
        eps_initial=1.0,
        greedy_first_pass=False,
    )
    assert timed.status == "time"


def test_start_inside_the_goal_region():
    start = np.array([100.0, -50.0, 500.0, 0.1])
    result = plan(start, start + np.array([200.0, 100.0, 10.0, 0.05]), time_limit=1.0)
    assert result.cost == 0.0 and len(result.actions) == 0 and not result.timed_out
    np.testing.assert_array_equal(result.dense()[0], start[None])


def test_corridor_cost_needs_flights():
    with pytest.raises(ValueError, match="at least one flight"):
        corridor_cost([])


def test_guided_pass_keeps_to_its_share_and_only_improves(lfpg_arrivals):
    """The guided pass starts from the greedy solution (never dearer than it), ends at its share
    of the expansion budget, and the ARA* passes follow; switched off, no such pass runs."""
    cost = corridor_cost(lfpg_arrivals, seed=0)
    f = lfpg_arrivals[4]
    budget = 40_000
    on = plan(
        f.states[0],
        f.states[-1],
        cost,
        time_limit=None,
        max_expansions=budget,
        t0=f.t0,
        guided_share=0.25,
    )
    greedy, guided = on.passes[0], on.passes[1]
    assert guided.cost <= greedy.cost
    assert guided.expansions - greedy.expansions <= 0.25 * budget
    costs = [p.cost for p in on.passes]
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    _check_plan(on, f.states[0], f.states[-1], cost, f.t0)
    assert (
        guided.expansions - greedy.expansions == 0.25 * budget
    )  # here it did not finish before its share
    off = plan(
        f.states[0],
        f.states[-1],
        cost,
        time_limit=None,
        max_expansions=budget,
        t0=f.t0,
        guided_pass=False,
    )
    assert (off.passes[0].cost, off.passes[0].expansions) == (
        greedy.cost,
        greedy.expansions,
    )  # the same greedy pass
    assert all(p.expansions != guided.expansions for p in off.passes)


def test_guided_share_has_no_clock_under_an_expansion_budget():
    """With an expansion budget the guided pass ends at its share of expansions only (a plan
    does not depend on the machine's load); with the clock alone it ends at its share of time."""
    from planners import PlannerConfig
    from planners.search.budgets import guided_deadline

    both = PlannerConfig(time_limit=60.0, max_expansions=10_000, guided_share=0.3)
    assert guided_deadline(both, 500, 2.0) == (3_500, math.inf)
    assert guided_deadline(both.replace(guided_share=1e-6), 500, 2.0) == (
        501,
        math.inf,
    )  # at least one
    clock = PlannerConfig(time_limit=60.0, guided_share=0.3)
    assert guided_deadline(clock, 500, 2.0) == (np.iinfo(np.int64).max, 2.0 + 18.0)


def test_guided_passes_run_in_turn_each_from_the_best_solution(lfpg_arrivals):
    """guided_eps=(w1, w2): the w1 pass is the one a lone (w1,) schedule runs, the w2 pass follows
    from its solution and can only improve on it; every pass is a real plan."""
    cost = corridor_cost(
        lfpg_arrivals, seed=0, default=5.0
    )  # corridors the guided passes find in 30k
    f = lfpg_arrivals[1]
    settings = dict(time_limit=None, max_expansions=30_000, t0=f.t0)
    one = plan(f.states[0], f.states[-1], cost, guided_eps=(10.0,), **settings)
    two = plan(f.states[0], f.states[-1], cost, guided_eps=(10.0, 5.0), **settings)
    first = [(p.cost, p.expansions) for p in one.passes[:2]]
    assert [
        (p.cost, p.expansions) for p in two.passes[:2]
    ] == first  # greedy pass, then the w1 pass
    costs = [p.cost for p in two.passes]
    assert (
        all(b <= a for a, b in zip(costs, costs[1:])) and two.cost < one.passes[1].cost
    )  # w2 improved here
    _check_plan(two, f.states[0], f.states[-1], cost, f.t0)
    assert (
        plan(f.states[0], f.states[-1], cost, guided_eps=(5.0,), **settings).cost
        == plan(f.states[0], f.states[-1], cost, **settings).cost
    )  # the default schedule


def test_guided_eps_validated_and_models_saved_before_it_keep_their_search():
    from planners import PlannerConfig

    for bad in ((), (0.5,), (5.0, math.inf), [5.0], (5.0, "7")):
        with pytest.raises(ValueError, match="guided_eps"):
            PlannerConfig(guided_eps=bad)
    saved = PlannerConfig(greedy_eps=3.0, guided_eps=(10.0, 3.0)).to_json()
    assert PlannerConfig.from_json(saved, strict=True).guided_eps == (
        10.0,
        3.0,
    )  # a JSON list reads back
    del saved[
        "guided_eps"
    ]  # what a model saved before guided_eps holds: one guided pass at greedy_eps
    assert PlannerConfig.from_json(saved, strict=True).guided_eps == (3.0,)
    del saved[
        "eps_below_bound"
    ]  # ... and before eps_below_bound: the schedule walked from eps_initial
    assert PlannerConfig.from_json(saved, strict=True).eps_below_bound is False
    assert PlannerConfig().eps_below_bound is True


def test_a_guided_pass_that_finds_nothing_hands_over_and_never_spins(lfpg_arrivals):
    """Guided from the start (no greedy pass) with a share too small to find anything: the
    search goes on with ARA* and ends at the expansion budget, as every budget must."""
    cost = corridor_cost(lfpg_arrivals, seed=0)
    f = lfpg_arrivals[0]
    r = plan(
        f.states[0],
        f.states[-1],
        cost,
        time_limit=None,
        max_expansions=3_000,
        greedy_first_pass=False,
        guided_share=0.01,
        t0=f.t0,
    )
    assert r.expansions == 3_000 and r.status in ("expansions", "optimal")


def test_search_memory_reused_between_plans_changes_no_plan(lfpg_arrivals):
    """A plan's result does not depend on what the thread's previous searches left in memory
    (planners.search.memory._Buffers), and a search started while another holds it gets its own."""
    from planners import release_search_memory
    from planners.search.memory import SearchArrays

    f, g = lfpg_arrivals[5], lfpg_arrivals[11]
    cost = corridor_cost(lfpg_arrivals[:10], seed=1)
    settings = dict(time_limit=None, eps_initial=30.0, t0=f.t0)
    first = plan(f.states[0], f.states[-1], cost, max_expansions=4_000, **settings)
    plan(
        g.states[0], g.states[-1], cost, max_expansions=40_000, **settings
    )  # a larger search between
    again = plan(f.states[0], f.states[-1], cost, max_expansions=4_000, **settings)
    np.testing.assert_array_equal(first.states, again.states)
    assert (first.cost, first.expansions, first.epsilon) == (
        again.cost,
        again.expansions,
        again.epsilon,
    )
    held = SearchArrays(1_000, timed=False)
    other = SearchArrays(1_000, timed=False)
    assert not np.shares_memory(held.rs, other.rs) and not np.shares_memory(held.table, other.table)
    held.release()
    other.release()
    reused = SearchArrays(500, timed=False)
    assert (
        np.shares_memory(reused.rs, held.rs) and not reused.table.any()
    )  # same pages, table emptied
    reused.release()
    release_search_memory()
    fresh = SearchArrays(500, timed=False)
    assert not np.shares_memory(fresh.rs, held.rs)
    fresh.release()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_proof_pass_bounds_are_honest_and_tighter(seed):
    """The last proof_share of an expansion budget is one pass at eps 1 (A*): where the budget
    ends before the optimum is proven, the reported bound is still honest (cost <= bound x the
    exact optimum of the Dijkstra oracle), and no looser than the same search without it."""
    start, goal, cost = _small_problem(seed)
    optimum = dijkstra(start, goal, cost, MODEL, TOL, SMALL)
    settings = dict(
        time_limit=None, lattice=FINE, airspace=SMALL, eps_initial=5.0, max_expansions=60
    )
    without = plan(start, goal, cost, proof_share=0.0, **settings)
    proven = plan(start, goal, cost, proof_share=0.5, **settings)
    for result in (without, proven):
        assert result.cost <= result.epsilon * optimum * (1 + 1e-9)
        assert result.expansions <= 60
    assert proven.epsilon <= without.epsilon * (1 + 1e-9) or proven.cost < without.cost
    full = plan(start, goal, cost, proof_share=0.5, **{**settings, "max_expansions": 300_000})
    assert full.status == "optimal" and full.cost == pytest.approx(
        optimum, rel=1e-9
    )  # ends as ARA* does


def test_proof_pass_starts_at_its_share_of_the_budget(lfpg_arrivals):
    """Under a learned-like cost the proof pass starts at (1 - proof_share) of the expansion
    budget, after the guided pass, and proves a tighter bound on a plan no dearer."""
    from planners import PlannerConfig
    from planners.search.budgets import proof_start

    assert proof_start(PlannerConfig(time_limit=60.0, max_expansions=10_000, proof_share=0.1)) == (
        9_000,
        math.inf,
    )
    assert proof_start(PlannerConfig(time_limit=20.0, proof_share=0.25)) == (
        np.iinfo(np.int64).max,
        15.0,
    )
    assert proof_start(PlannerConfig(proof_share=0.0)) == (np.iinfo(np.int64).max, math.inf)
    for bad in (-0.1, 1.0, math.nan, "0.1", True):
        with pytest.raises(ValueError, match="proof_share"):
            PlannerConfig(proof_share=bad)
    cost = corridor_cost(lfpg_arrivals, seed=0, default=5.0)
    f = lfpg_arrivals[1]
    settings = dict(time_limit=None, max_expansions=30_000, t0=f.t0)
    without = plan(f.states[0], f.states[-1], cost, proof_share=0.0, **settings)
    proven = plan(f.states[0], f.states[-1], cost, proof_share=0.2, **settings)
    assert proven.expansions == 30_000 and without.expansions == 30_000
    before = [p for p in proven.passes if p.expansions <= 24_000]
    assert [(p.cost, p.expansions) for p in before] == [
        (p.cost, p.expansions) for p in without.passes[: len(before)]
    ]
    assert proven.cost <= without.cost * (1 + 1e-9) or proven.epsilon < without.epsilon
    assert proven.epsilon < without.epsilon
    _check_plan(proven, f.states[0], f.states[-1], cost, f.t0)
    # a clocked plan that fills its record arrays first starts the proof at that share of them
    memory = dict(time_limit=600.0, max_records=200_000, t0=f.t0)
    unproven = plan(f.states[0], f.states[-1], cost, proof_share=0.0, **memory)
    proven = plan(f.states[0], f.states[-1], cost, proof_share=0.2, **memory)
    assert unproven.status == proven.status == "memory"
    assert proven.epsilon < unproven.epsilon


def test_saved_models_keep_no_proof_share_but_their_callers_get_one():
    from planners import PlannerConfig

    saved = PlannerConfig().to_json()
    del saved["proof_share"]  # a model saved before proof_share trained without a proof pass
    assert PlannerConfig.from_json(saved, strict=True).proof_share == 0.0
    settings = PlannerConfig(proof_share=0.0).search_settings()  # what load_cost hands the planner
    assert "proof_share" not in settings
    assert (
        PlannerConfig.from_json(settings).proof_share == PlannerConfig().proof_share
    )  # the caller's default
