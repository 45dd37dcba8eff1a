"""The world model: recorded arrivals, geometry, dynamics, costs, and the environments.

Importing the package registers the environments (gymnasium 1.x has no plugin entry points):
`gymnasium.make("atc_env/Arrivals-v0")` for one aircraft among replayed traffic, and
`pettingzoo.make("parallel", "atc_env/Arrivals-v0")` (or "aec") for the multi-agent env.
The entry points are strings, so nothing heavy is imported until an env is made.
"""

from __future__ import annotations


def _register() -> None:
    import gymnasium

    if "atc_env/Arrivals-v0" not in gymnasium.registry:
        gymnasium.register(id="atc_env/Arrivals-v0", entry_point="atc_env.single:SingleArrivalEnv")
    try:
        import pettingzoo
        from pettingzoo import aec_registry, parallel_registry
    except ImportError:  # pettingzoo older than 1.27 has no registry
        return
    if "atc_env/Arrivals-v0" not in parallel_registry:
        pettingzoo.register("parallel", "atc_env/Arrivals-v0", entry_point="atc_env.arrivals:parallel_env")
    if "atc_env/Arrivals-v0" not in aec_registry:
        pettingzoo.register("aec", "atc_env/Arrivals-v0", entry_point="atc_env.arrivals:env")


_register()
