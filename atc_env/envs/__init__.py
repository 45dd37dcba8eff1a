"""The environment wing: recorded arrivals as PettingZoo and gymnasium environments.

`arrivals` holds the multi-agent `ArrivalsParallelEnv` and its card (the module docstring),
`arrivals_v0` the versioned import PettingZoo users write (`from atc_env.envs import arrivals_v0`),
`single` the one-aircraft gymnasium view `SingleArrivalEnv`. Below them: `config`
(`ArrivalsConfig`), `world` (the replay and the agents' motion), `step` (the helpers of the
parallel env's `step()`), `observation` and `infos` (what an agent sees and is told), `rewards`
(the reward's parts and terminal bound) and `render` (the pictures, which import nothing of the
env). Names are imported on first use, so importing the package loads none of them
(`atc_env.envs.render` stays free of the env).
"""

from __future__ import annotations

from atc_env import lazy_exports

_NAMES = {
    "arrivals": ("ArrivalsParallelEnv",),
    "config": ("ArrivalsConfig", "start_seconds"),
    "observation": ("OBS_BOUND", "GOAL_SCALE", "observation_size"),
    "single": ("SingleArrivalEnv",),
    "world": ("World",),
}
_OWNERS = {name: f"{__name__}.{module}" for module, names in _NAMES.items() for name in names}
__getattr__, __dir__ = lazy_exports(__name__, _OWNERS)
__all__ = sorted(_OWNERS)
