"""`corridor_cost`: a routing cost shaped like a learned one (low weights in the cells the recorded
arrivals pass, the default 100 elsewhere), used by the planner's tests, benchmarks and examples
before a trained cost exists.
"""

from __future__ import annotations

import numpy as np

from atc_env.costs import Cost
from atc_env.routing import DEFAULT_WEIGHT, PAPER_ROUTING_RESOLUTION, RoutingGrid
from atc_env.grid import Grid


def corridor_cost(
    flights, seed: int = 0, low: tuple[float, float] = (0.0, 1.0), default: float = DEFAULT_WEIGHT
) -> Cost:
    """Routing cost with a weight drawn uniformly from `low` in every cell the flights' states
    pass (4-D cells of the routing grid, bearing included) and `default` elsewhere."""
    if not flights:
        raise ValueError("corridor_cost needs at least one flight")
    grid = Grid(PAPER_ROUTING_RESOLUTION)
    keys = np.unique(np.concatenate([grid.key(f.states) for f in flights]))
    weights = np.random.default_rng(seed).uniform(low[0], low[1], size=keys.shape[0])
    return Cost(routing=RoutingGrid.from_weights(keys, weights, grid=grid, default=default))
