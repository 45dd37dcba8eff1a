"""The slots of the search's shared arrays and the codes its kernels return: the one layout
the compiled loop (`planners.search.kernels`), the steps over OPEN and INCONS
(`planners.search.open_list`), the record arrays (`planners.search.memory`) and the driver
(`planners.search.anytime`) agree on. Plain integers: numba compiles them in as constants."""

from __future__ import annotations

# Status codes of `improve`.
PASS_DONE, CHUNK_DONE, EXHAUSTED, FULL = 0, 1, 2, 3
# Slots of the int64 counter array `ctr`.
N_REC, HEAP_N, INCONS_N, EXPANSIONS, PASS_ID, GOAL_PARENT, GOAL_ACTION, GOAL_K, REOPEN = range(9)
N_CTR = 9
# Slots of the float64 array `fctr`.
F_INCUMBENT, F_EPS, F_WEIGHT = 0, 1, 2  # best solution's cost, the pass's inflation, greedy weight
# Record flag bits.
SUPERSEDED, IN_INCONS, H_FULL = 1, 2, 4
# What a primitive of one expansion leads to.
SUCCESSOR, AT_GOAL, PRUNED = 0, 1, 2
# Slots of the float64 array `lat`: the lattice resolution and the airspace.
L_RES = 0  # 4: x, y, z, phi cell sides
L_RADIUS, L_FLOOR, L_CEILING = 4, 5, 6
N_LAT = 7
