"""The world model: recorded arrivals, geometry, dynamics, costs, and the environments.

Importing the package registers the environments (gymnasium 1.x has no plugin entry points):
`gymnasium.make("atc_env/Arrivals-v0")` for one aircraft among replayed traffic, and
`pettingzoo.make("parallel", "atc_env/Arrivals-v0")` (or "aec") for the multi-agent env.
The entry points are strings, so nothing heavy is imported until an env is made.

The public names below are imported on first use (`atc_env.load_arrivals`, `atc_env.Cost`):
the data wing (atc_env/data/), the environment wing (atc_env/envs/) and the modules beside them
(units, separation, grid, dynamics, airspace, routing, costs, errors, atomic, spacing).
"""

from __future__ import annotations

import importlib

_NAMES = {
    "data.load": ("load_arrivals", "load_arrivals_report"),
    "data.flight": ("Flight", "Traffic", "synchronize"),
    "data.cleaning": ("ArrivalOptions", "LoadReport"),
    "data.airports": ("Airport", "get_airport"),
    "costs": ("Cost", "SeparationCylinders"),
    "routing": ("RoutingGrid", "CoarseLevel"),
    "airspace": ("Airspace",),
    "dynamics": ("DubinsAirplane",),
    "errors": ("InputError",),
    "envs.config": ("ArrivalsConfig",),
    "envs.arrivals": ("ArrivalsParallelEnv",),
    "envs.single": ("SingleArrivalEnv",),
}
_HOME = {name: module for module, names in _NAMES.items() for name in names}
_MODULES = {
    "arrivals_v0": "envs.arrivals_v0"
}  # PettingZoo's versioned import, `atc_env.arrivals_v0.parallel_env()`
__all__ = sorted([*_HOME, *_MODULES])


def __getattr__(name: str):
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{_MODULES[name]}")
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def _register() -> None:
    import gymnasium

    if "atc_env/Arrivals-v0" not in gymnasium.registry:
        gymnasium.register(
            id="atc_env/Arrivals-v0", entry_point="atc_env.envs.single:SingleArrivalEnv"
        )
    try:
        import pettingzoo
        from pettingzoo import aec_registry, parallel_registry
    except ImportError:  # pettingzoo older than 1.27 has no registry
        return
    if "atc_env/Arrivals-v0" not in parallel_registry:
        pettingzoo.register(
            "parallel", "atc_env/Arrivals-v0", entry_point="atc_env.envs.arrivals_v0:parallel_env"
        )
    if "atc_env/Arrivals-v0" not in aec_registry:
        pettingzoo.register(
            "aec", "atc_env/Arrivals-v0", entry_point="atc_env.envs.arrivals_v0:env"
        )


_register()
