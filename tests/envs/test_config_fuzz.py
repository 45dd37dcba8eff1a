"""Fuzzing the arrivals envs' settings, reset options, seeds and actions (issue 25).

Hypothesis draws `ArrivalsConfig` field values (NaN, inf, negative, huge, wrong lengths and
types, as well as valid ones), builds the parallel env, the gymnasium env (`gymnasium.make`) or
the AEC env from them, resets it with drawn seeds and options and steps it with drawn actions.
The invariant, for every case: a working env (observations inside its Box, finite rewards) or a
TypeError / ValueError whose message names the argument; never another exception, no case over
its deadline, no hang, and no allocation over `MAX_PEAK` (tracemalloc, numpy's arrays included).

    pytest tests/envs/test_config_fuzz.py --hypothesis-profile=explore --hypothesis-show-statistics
"""

from __future__ import annotations

import math
import tracemalloc
import warnings
from datetime import timedelta

import gymnasium
import numpy as np
import pytest
from conftest import fuzz_examples, no_hang
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)
from atc_env.airspace import Airspace
from atc_env.costs import Cost
from atc_env.envs import arrivals_v0
from atc_env.envs.world import cached_arrivals
from atc_env.errors import InputError

MAX_PEAK = 1 << 30  # bytes traced at once by one case (the replay table's own limit is 1 GiB)
FUZZ = settings(
    max_examples=fuzz_examples(),
    deadline=timedelta(seconds=60),
    suppress_health_check=list(HealthCheck),
)

NAN, INF = float("nan"), float("inf")
# Values no setting takes, or only some do.
ODD = st.sampled_from(
    [
        NAN,
        INF,
        -INF,
        -1.0,
        0.0,
        1e-6,
        1e300,
        -1e300,
        2**63,
        10**30,
        10**400,
        -(2**63),
        True,
        False,
        "x",
        "30",
        "",
        None,
        [],
        (),
        {},
        np.float64(NAN),
        np.int64(-5),
        np.uint64(2**64 - 1),
        1 + 2j,
        object(),
    ]
)
FLOATS = st.floats(allow_nan=True, allow_infinity=True)
START = 1633604455.0  # 2021-10-07T11:00:55Z, inside the embedded sample


def numbers(low: float, high: float):
    """Numbers of a range around the valid one (its ends and beyond), twice as often as odd
    values."""
    return st.one_of(
        st.floats(low, high), st.integers(int(max(low, -1e18)), int(min(high, 1e18))), FLOATS | ODD
    )


def tuples(element, sizes=(0, 6)):
    return st.one_of(st.lists(element, min_size=sizes[0], max_size=sizes[1]).map(tuple), ODD)


BROAD = {  # around and beyond each setting's range, and values of other types
    "airport": st.sampled_from(["", "XXXX", "ZZZZZ", "lfpg "]) | ODD,
    "path": st.sampled_from(["/nonexistent/states.csv", "/nonexistent/*.parquet", "states.txt"])
    | ODD,
    "start": st.sampled_from(["yesterday", "2200-01-01", "1970-01-01", "2021-10-07T12:00:00+02:00"])
    | FLOATS
    | ODD,
    "duration": numbers(-10.0, 4e6),
    "agents": st.integers(-3, 60)
    | st.lists(st.integers(-2, 60) | st.sampled_from(["AFR", "NOSUCH1", ""]), max_size=3).map(tuple)
    | ODD,
    "fixed_agents": ODD,
    "replay_others": ODD,
    "dt": numbers(0.0, 700.0),
    "slow_speeds": tuples(st.floats(-10, 150) | FLOATS, (0, 20)),
    "max_cycles": numbers(-5, 200_000),
    "k_nearest": numbers(-2, 100),
    "cost": st.sampled_from(["runs/lfpg", 42]),
    "reward_scale": numbers(0.0, 2e6),
    "shaping_gamma": numbers(-0.5, 1.5),
    "cost_to_go": st.sampled_from([42, "planned"]) | ODD,
    "potential": st.sampled_from([42, "planner"]) | ODD,
    "goal_tolerance": tuples(st.floats(-10, 1e4) | FLOATS, (3, 5)),
    "airspace": st.builds(
        dict, radius=numbers(-1.0, 2e5), floor=numbers(-1e3, 1e3), ceiling=numbers(-100.0, 2e4)
    )
    | ODD,
    "start_noise": tuples(st.floats(-10, 2e5) | FLOATS, (3, 5)),
    "separation_xy": numbers(-1.0, 3e5),
    "separation_z": numbers(-1.0, 2e4),
    "conflict_lookahead": numbers(-1.0, 1e5),
    "render_size": numbers(-5, 10**7),
    "render_radius": numbers(-1.0, 2e6),
    "trail_length": numbers(-5, 10**6),
}
VALID = {  # inside each setting's range
    "airport": st.sampled_from(["LFPG", "lfpg", " LFPG ", "LFPO"]),
    "path": st.none(),
    "start": st.floats(START - 3600, START + 3600)
    | st.sampled_from(["2021-10-07T11:30:00", "2021-10-07T12:00:00Z"]),
    "duration": st.floats(60.0, 30 * 86_400.0),
    "agents": st.integers(0, 4) | st.lists(st.integers(0, 47), min_size=1, max_size=3).map(tuple),
    "fixed_agents": st.booleans(),
    "replay_others": st.booleans(),
    "dt": st.floats(1.0, 600.0),
    "slow_speeds": st.lists(st.floats(1.0, 99.0), max_size=3, unique=True).map(tuple),
    "max_cycles": st.integers(1, 500),
    "k_nearest": st.integers(0, 10),
    "cost": st.sampled_from([None, Cost()]),
    "reward_scale": st.floats(1e-6, 1e3),
    "shaping_gamma": st.none() | st.floats(0.01, 1.0),
    "cost_to_go": st.none(),
    "potential": st.none(),
    "goal_tolerance": st.tuples(*[st.floats(1.0, 1e4)] * 4),
    "airspace": st.just(Airspace())
    | st.builds(
        dict, radius=st.floats(5e4, 2e5), floor=st.floats(-500.0, 0.0), ceiling=st.floats(5e3, 2e4)
    ),
    "start_noise": st.tuples(
        st.floats(0, 1e3), st.floats(0, 1e3), st.floats(0, 100.0), st.floats(0, 0.5)
    ),
    "separation_xy": st.floats(100.0, 2e5),
    "separation_z": st.floats(10.0, 15e3),
    "conflict_lookahead": st.floats(0.0, 86_400.0),
    "render_size": st.integers(16, 800),
    "render_radius": st.floats(1e3, 1e6),
    "trail_length": st.integers(1, 100),
}
SETTINGS = {
    name: st.one_of(VALID[name], VALID[name], VALID[name], BROAD[name]) for name in VALID
}  # valid 3 times in 4
# Words besides its own name by which a message may name a setting (data-dependent window errors).
ALIASES = {
    "airport": ("airport", "ICAO", "arrivals at"),
    "path": ("path", "state-vector", "directory", "unreadable format"),
    "start": ("start", "airborne", "window"),
    "duration": ("duration", "airborne", "window"),
    "agents": ("agent", "flight", "callsign", "airborne", "window"),
    "fixed_agents": ("agents",),
    "slow_speeds": ("slow_speeds",),
    "cost": ("cost", "load_cost"),
    "airspace": ("airspace",),
}
KINDS = ["parallel", "gymnasium", "aec"]
# Valid values twice as often as odd ones, so that most cases reach the steps.
OPTIONS = st.one_of(
    st.none(),
    st.just({}),
    st.fixed_dictionaries({"start": st.floats(START - 3600, START + 3600)}),
    st.dictionaries(
        st.sampled_from(["start", "ego", "options"]),
        st.integers(-2, 60) | st.sampled_from(["AFR", "2021-10-07T12:00:00"]) | FLOATS | ODD,
        max_size=2,
    )
    | st.dictionaries(st.integers() | st.text(max_size=3) | st.none(), st.integers(), max_size=2)
    | ODD,
)
SEEDS = st.one_of(
    st.none(), st.integers(0, 2**32), st.integers(0, 2**32), st.integers(-3, 2**70) | ODD
)
ACTIONS = st.one_of(
    st.integers(0, 14),
    st.integers(0, 14),
    st.integers(0, 14),
    st.integers(-(2**70), 2**70)
    | st.sampled_from(
        [
            np.int64(7),
            np.uint8(3),
            np.array(7),
            np.array([7]),
            np.array([7, 8]),
            np.float32(3),
            3.0,
            None,
            "7",
            True,
        ]
    )
    | ODD,
)


@pytest.fixture(scope="module", autouse=True)
def warm():
    """Both airports' arrivals in the process (and numba compiled), so a case's deadline measures
    the case."""
    for airport in ("LFPG", "LFPO"):
        cached_arrivals(airport, None)
    env = arrivals_v0.parallel_env(agents=1)
    env.reset(seed=0)
    env.step({env.agents[0]: 7})


def names_it(error: Exception, drawn: dict, extra: tuple[str, ...] = ()) -> bool:
    if isinstance(error, InputError) and error.path is not None and "path" in drawn:
        return True  # names the file it could not read
    text = str(error)
    words = [w for name in drawn for w in (name, *ALIASES.get(name, ()))] + list(extra)
    return any(w in text for w in words)


def head(error: Exception) -> str:
    """The start of a message, up to its verb: what the statistics count."""
    return str(error).split(" must")[0].split(" is ")[0].split(":")[0][:48]


def make(kind: str, config: dict):
    if kind == "parallel":
        return arrivals_v0.parallel_env(config=config)
    if kind == "aec":
        return arrivals_v0.env(config=config)
    return gymnasium.make("atc_env/Arrivals-v0", config=config)


def fly(env, kind: str, seed, options, actions) -> str:
    """Reset and step a built env; -> what happened (for the statistics)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter(
                "ignore"
            )  # unknown reset options of the parallel env are a warning, by design
            out = env.reset(seed=seed, options=options)
    except (TypeError, ValueError) as error:
        assert names_it(
            error, {"seed": 0, "options": 0}, ("option", "start", "ego", "flight", "airborne")
        ), error
        return f"reset refused ({head(error)})"
    for action in actions:
        if kind == "gymnasium":
            space = env.observation_space
            try:
                obs, reward, term, trunc, _ = env.step(action)
            except (TypeError, ValueError) as error:
                assert "action" in str(error) or "step() called" in str(error), error
                return "action refused"
            assert space.contains(obs) and math.isfinite(reward)
            if term or trunc:
                return "episode over"
        elif kind == "aec":
            if not env.agents:
                return "episode over"
            agent = env.agent_selection
            if env.terminations.get(agent) or env.truncations.get(agent):
                action = None
            try:
                env.step(action)
            except (TypeError, ValueError) as error:
                assert agent in str(error) or "action" in str(error), error
                return "action refused"
            if env.agents:
                obs, reward = env.observe(env.agent_selection), env.rewards[env.agent_selection]
                assert env.observation_space(env.agent_selection).contains(obs) and math.isfinite(
                    reward
                )
        else:
            if not env.agents:
                return "episode over"
            try:
                obs, rewards, _, _, _ = env.step({a: action for a in env.agents})
            except (TypeError, ValueError) as error:
                assert any(a in str(error) for a in env.possible_agents) or "action" in str(
                    error
                ), error
                return "action refused"
            for a, o in obs.items():
                assert env.observation_space(a).contains(o), (a, o)
            assert all(math.isfinite(r) for r in rewards.values())
    if kind == "parallel" and isinstance(out, tuple):
        for a, o in out[0].items():
            assert env.observation_space(a).contains(o)
    return "flown"


@FUZZ
@given(
    drawn=st.lists(st.sampled_from(sorted(SETTINGS)), min_size=0, max_size=3, unique=True).flatmap(
        lambda names: st.fixed_dictionaries({n: SETTINGS[n] for n in names})
    ),
    kind=st.sampled_from(KINDS),
    seed=SEEDS,
    options=OPTIONS,
    actions=st.lists(ACTIONS, min_size=1, max_size=4),
)
def test_env_settings_options_and_actions(drawn, kind, seed, options, actions):
    config = dict(drawn)
    if kind == "gymnasium":  # the single-aircraft env flies one ego: it refuses these two by name
        config.pop("agents", None), config.pop("fixed_agents", None)
    tracemalloc.start()
    try:
        with no_hang():
            try:
                env = make(kind, config)
            except (TypeError, ValueError) as error:
                assert names_it(error, config), (config, error)
                event(f"{kind}: refused ({head(error)})")
                return
            event(f"{kind}: {fly(env, kind, seed, options, actions)}")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MAX_PEAK, f"{peak / 2**30:.1f} GiB allocated for {config}"
