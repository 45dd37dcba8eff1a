"""Lower bounds of the cost from a state to the goal region, and their compiled lookups.

From the top down: `kernels` (the heuristic the search evaluates: `H_*` slots,
`heuristic_params`, the bounds combined by max), `heading` (the heading-aware cost-to-go),
`cost3d` (the 3-D cost-to-go), `tables` (what both tables share: caches, digests, cell sides,
their Dijkstras' heap), `region` (the goal region's box and the Dubins target ahead of it),
`dubins` (Dubins car and airplane lengths). Nothing is imported here.
"""
