"""The budget-share rules of a plan: where the proof pass starts and where a guided pass ends
(`PlannerConfig.proof_share`, `guided_share`), counted in expansions whenever an expansion
budget is given, so a plan does not depend on the machine's speed or load."""

from __future__ import annotations

import math

import numpy as np

from planners.search.config import PlannerConfig


def proof_start(config: PlannerConfig) -> tuple[int, float]:
    """Where the proof pass (`PlannerConfig.proof_share`) starts: (expansions, seconds), counted
    in expansions alone whenever an expansion budget is given (a plan then does not depend on
    the machine's speed or load), else in seconds of the time limit; or earlier, when the same
    share of the search's record arrays is all that is left
    (`planners.search.anytime.AnytimeSearch._proof_due`)."""
    never = (np.iinfo(np.int64).max, math.inf)
    if config.proof_share == 0.0:
        return never
    if config.max_expansions is not None:
        return max(int((1.0 - config.proof_share) * config.max_expansions), 1), math.inf
    return never[0], (1.0 - config.proof_share) * config.time_limit


def guided_deadline(config: PlannerConfig, done: int, elapsed: float) -> tuple[int, float]:
    """Where a guided pass entered after `done` expansions and `elapsed` seconds ends:
    (expansions, seconds). With an expansion budget its share is counted in expansions alone,
    so a plan does not depend on the machine's speed or load (the time limit still ends the
    whole search); with the clock alone, in seconds."""
    if config.max_expansions:
        return max(done + int(config.guided_share * config.max_expansions), done + 1), math.inf
    return np.iinfo(np.int64).max, elapsed + config.guided_share * config.time_limit
