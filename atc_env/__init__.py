"""The world model: recorded arrivals, geometry, dynamics, costs, and the environments.

Importing the package registers the environments (gymnasium 1.x has no plugin entry points):
`gymnasium.make("atc_env/Arrivals-v0")` for one aircraft among replayed traffic, and
`pettingzoo.make("parallel", "atc_env/Arrivals-v0")` (or "aec") for the multi-agent env.
The entry points are strings, so nothing heavy is imported until an env is made.

The public names below are imported on first use (`atc_env.load_arrivals`, `atc_env.Cost`):
the data wing (atc_env/data/), the environment wing (atc_env/envs/) and the modules beside them
(units, separation, grid, dynamics, airspace, routing, costs, errors, atomic, spacing).
`lazy_exports` gives this package, its two wings, `planners` and `irl` those first-use names;
it lives here, not in a submodule, so `import atc_env` loads no module of the package.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, owners: Mapping[str, str], modules: Mapping[str, str] | None = None
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """(`__getattr__`, `__dir__`) for `package`: `owners` maps a public name to the module that
    defines it, `modules` a public name to a module given whole (both absolute). A name is looked
    up once, then kept in the package's globals, so later lookups skip `__getattr__`."""
    modules = dict(modules or {})
    public = sorted({*owners, *modules})

    def __getattr__(name: str):
        if name in modules:
            value = importlib.import_module(modules[name])
        elif name in owners:
            value = getattr(importlib.import_module(owners[name]), name)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(public))

    return __getattr__, __dir__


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
_MODULES = {"arrivals_v0": "atc_env.envs.arrivals_v0"}  # PettingZoo's versioned import
_OWNERS = {name: f"{__name__}.{module}" for module, names in _NAMES.items() for name in names}
__getattr__, __dir__ = lazy_exports(__name__, _OWNERS, _MODULES)
__all__ = sorted([*_OWNERS, *_MODULES])


def _register() -> None:
    import gymnasium

    if "atc_env/Arrivals-v0" not in gymnasium.registry:
        gymnasium.register(
            id="atc_env/Arrivals-v0", entry_point="atc_env.envs.single:SingleArrivalEnv"
        )
    if "atc_env/Arrivals-v1" not in gymnasium.registry:
        # v0's task set up for RL; its look-ahead and potential are the planner's, so the entry
        # point is in planners (a name, imported by gymnasium.make: atc_env imports no planners;
        # docs/architecture.md)
        gymnasium.register(
            id="atc_env/Arrivals-v1", entry_point="planners.agents.rl_env:ArrivalsV1"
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
