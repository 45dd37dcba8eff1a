"""What an arrivals step costs, and what the rest of an unfinished arrival is charged.

The reward is minus the IRL path cost (atc_env/costs.py, `Cost.path_cost`): each primitive is
charged its chord lengths between sample points times (1 + J), split here into the named parts
length (the 1), routing (J_a) and separation (J_o).

An arrival that ends without reaching its goal (truncated: it left the airspace, went below
the floor or ran out of cycles) is charged, on its last step, a bound on the cost still to go
from where it is: `cost_to_go_bound`, the cost of a path the aircraft could fly from there to
its goal, so no truncation returns more than flying on to the goal at best:

- horizontally, the Dubins car path is at most the straight distance plus kappa pi r
  (Savla, Frazzoli and Bullo, "Traveling salesperson problems for the Dubins vehicle", IEEE
  TAC 2008, Lemma 3.1: kappa < 2.658; tests/envs/test_rewards.py checks it against
  planners/heuristics/dubins.py), with r the minimum turn radius (4 km);
- vertically, whole circles of 2 pi r are added until the climb rate covers the height change
  (the helices of the paper's Algorithm 1,
  `planners.heuristics.dubins.dubins_airplane_heuristic`, whose length this bounds), and the
  3-D length of a constant climb over that horizontal length H is sqrt(H^2 + dz^2);
- under a routing cost every metre costs at most 1 + max J_a (the largest weight or the
  default of unseen cells), so the bound is that factor times the length.

The separation part is not in the bound: it depends on traffic that will have moved on.
Because the bound is an upper bound on the optimal cost to go V*, a policy that truncates at s'
after flying cost c returns -(c + bound(s')) <= -(c + V*(s')) <= -V*(start): completing the
arrival optimally is optimal. With `shaping_gamma` the env adds potential-based shaping
gamma Phi(s') - Phi(s) with Phi = -scale * bound (Ng, Harada and Russell 1999), Phi = 0 at the
end of an arrival, which leaves the optimal policies unchanged.

Under a learned cost that bound is loose: every metre is priced at the largest rate, ~100 off
the corridors, while a good path flies the corridors at 1 + J of about 1 to 2. A tighter bound
can come from outside atc_env through `ArrivalsConfig.cost_to_go`, a callable (states (N, 4),
goals (N, 4)) -> (N,) upper bounds in the same units (m, each metre times 1 + J, as
`Cost.path_cost` charges; +inf where it has none): the cost of any path the aircraft can fly
to its goal region is one (`planners.agents.cost_to_go.PlannedCostToGo` plans such a path with
a fixed expansion budget). `cost_to_go` takes the elementwise minimum of the hook and
`cost_to_go_bound`, the minimum of two upper bounds being one too, so the argument above holds
unchanged; the terminal charge and the shaping potential both use it. None (the default) is the
Dubins bound alone, exactly. The hook is called with copies, on the agents' states after the
step (truncated ones may lie outside the airspace) and, with shaping, before it.
"""

from __future__ import annotations

import math

import numpy as np

from atc_env.dynamics import DubinsAirplane

DUBINS_KAPPA = 2.658  # Savla, Frazzoli and Bullo (2008), Lemma 3.1: Dubins length <= d + kappa pi r
PARTS = ("length", "routing", "separation", "terminal", "shaping")  # names in info["rewards"]


def path_length_bound(states: np.ndarray, goals: np.ndarray, model: DubinsAirplane) -> np.ndarray:
    """Length (m) of a Dubins-airplane path from each state to its goal: an upper bound on the
    shortest one.  (N, 4), (N, 4) -> (N,)"""
    s, g = np.asarray(states, dtype=np.float64), np.asarray(goals, dtype=np.float64)
    r = model.min_turn_radius
    d = np.hypot(g[..., 0] - s[..., 0], g[..., 1] - s[..., 1])
    dz = np.abs(g[..., 2] - s[..., 2])
    # Horizontal metres needed to change height at the maximum climb rate. The Dubins car path
    # (length L in [d, d + kappa pi r]) plus ceil((needed - L) / 2 pi r) circles covers them;
    # counting circles from d instead of L never needs fewer, so the sum bounds that path.
    needed = dz * model.steepest_climb
    circles = np.ceil(np.maximum(needed - d, 0.0) / (2.0 * math.pi * r))
    horizontal = d + DUBINS_KAPPA * math.pi * r + circles * 2.0 * math.pi * r
    return np.hypot(horizontal, dz)


def max_rate(cost) -> float:
    """The largest routing rate J_a anywhere (`RoutingGrid.largest_rate`); 0 without routing."""
    routing = getattr(cost, "routing", None)
    return 0.0 if routing is None else routing.largest_rate()


def cost_to_go_bound(
    states: np.ndarray, goals: np.ndarray, model: DubinsAirplane, cost=None
) -> np.ndarray:
    """Cost (m, (1 + J)-weighted) of a flyable path to the goal, an upper bound on the cheapest:
    (1 + max J_a) times `path_length_bound`.  (N, 4), (N, 4) -> (N,)"""
    return (1.0 + max_rate(cost)) * path_length_bound(states, goals, model)


def hook_values(hook, states: np.ndarray, goals: np.ndarray, name: str) -> np.ndarray:
    """`hook(states, goals)` on copies, checked: one value >= 0 (or +inf) per state.
    (N, 4), (N, 4) -> (N,)"""
    s, g = np.array(states, dtype=np.float64), np.array(goals, dtype=np.float64)
    out = np.asarray(hook(s, g), dtype=np.float64)
    if out.shape != (s.shape[0],):
        raise ValueError(
            f"{name} must return one value per state, shape {(s.shape[0],)}, got {out.shape}"
        )
    if np.isnan(out).any() or (out < 0).any():
        raise ValueError(f"{name} must return values >= 0 (or +inf), got {out}")
    return out


def cost_to_go(
    states: np.ndarray, goals: np.ndarray, model: DubinsAirplane, cost=None, hook=None
) -> np.ndarray:
    """The terminal charge (m): `cost_to_go_bound`, or its elementwise minimum with
    `hook(states, goals)` (`ArrivalsConfig.cost_to_go`).  (N, 4), (N, 4) -> (N,)"""
    bound = cost_to_go_bound(states, goals, model, cost)
    if hook is None or bound.size == 0:
        return bound
    return np.minimum(bound, hook_values(hook, states, goals, "cost_to_go"))


def potential(
    states: np.ndarray,
    goals: np.ndarray,
    model: DubinsAirplane,
    cost=None,
    hook=None,
    estimate=None,
) -> np.ndarray:
    """The shaping potential's cost to go (m): `estimate(states, goals)`
    (`ArrivalsConfig.potential`), else the terminal charge `cost_to_go`.  (N, 4), (N, 4) -> (N,)"""
    if estimate is None or len(states) == 0:
        return cost_to_go(states, goals, model, cost, hook)
    return hook_values(estimate, states, goals, "potential")


def primitive_costs(
    before: np.ndarray, samples: np.ndarray, routing=None, separation_rate: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Length, routing and separation parts (m) of each agent's primitive, charged as
    `Cost.path_cost` does: chord length times J at the chord's end sample.

    before (A, 4), samples (A, n, 4) at the primitive's sample points, separation_rate (A, n) J_o
    at those points (None: no separation cost) -> {"length", "routing", "separation"}: (A,) each.
    """
    points = np.concatenate([before[:, None, :3], samples[:, :, :3]], axis=1)
    chord = np.linalg.norm(np.diff(points, axis=1), axis=2)  # (A, n)
    zero = np.zeros(chord.shape[0])
    parts = {"length": chord.sum(axis=1), "routing": zero, "separation": zero}
    if routing is not None and chord.size:
        parts["routing"] = (
            chord * routing.values(samples.reshape(-1, 4)).reshape(chord.shape)
        ).sum(axis=1)
    if separation_rate is not None:
        parts["separation"] = (chord * separation_rate).sum(axis=1)
    return parts
