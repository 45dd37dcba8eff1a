"""The arrivals environment, version 0, as PettingZoo users import it.

    from atc_env.envs import arrivals_v0
    env = arrivals_v0.parallel_env(agents=3)

The env card (observations, actions, rewards, infos, version history) is atc_env/envs/arrivals.py's
docstring; registered as "atc_env/Arrivals-v0" in PettingZoo's parallel and AEC registries.
"""

from __future__ import annotations

from atc_env.envs.arrivals import ArrivalsParallelEnv, env, parallel_env, raw_env
from atc_env.envs.config import ArrivalsConfig

__all__ = ["ArrivalsConfig", "ArrivalsParallelEnv", "env", "parallel_env", "raw_env"]
