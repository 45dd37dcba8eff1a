"""The arrivals env's settings, reset options, seeds and actions: each bad value of issue 25 is a
TypeError or ValueError naming the setting and what it may be (atc_env/envs/limits.py), through
the env, `gymnasium.make` and the `fly` command alike; valid values keep working."""

from __future__ import annotations

import math
import re

import gymnasium
import numpy as np
import pytest

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)
from atc_env.envs import arrivals_v0, limits
from atc_env.envs.config import ArrivalsConfig
from atc_env.envs.single import SingleArrivalEnv
from irl.commands.cli import main

NAN, INF = float("nan"), float("inf")

# (setting, bad value, error type, what the message must say): the cases of issue 25 first.
BAD = [
    (
        "separation_xy",
        -1.0,
        ValueError,
        r"separation_xy must be a finite number in \(0, 200,000\] m, got -1",
    ),
    (
        "separation_xy",
        NAN,
        ValueError,
        r"separation_xy must be a finite number in \(0, 200,000\] m, got nan",
    ),
    ("separation_z", 0.0, ValueError, r"separation_z must be a finite number in \(0, 15,000\] m"),
    (
        "goal_tolerance",
        (NAN, 500.0, 25.0, 0.125),
        ValueError,
        r"goal_tolerance\[0\] must be a finite number > 0, got nan",
    ),
    (
        "start_noise",
        (NAN, 0.0, 0.0, 0.0),
        ValueError,
        r"start_noise\[0\] must be a finite number in \[0, 100,000\]",
    ),
    ("start_noise", (1.0, 2.0, 3.0), ValueError, "start_noise must hold 4 numbers, got 3"),
    ("dt", 1e-6, ValueError, r"dt must be a finite number in \[1, 600\] s, got 1e-06"),
    (
        "max_cycles",
        INF,
        ValueError,
        r"max_cycles must be a whole number in \[1, 100,000\], got inf",
    ),
    ("max_cycles", 2.5, ValueError, r"max_cycles must be a whole number in \[1, 100,000\]"),
    ("max_cycles", 10**9, ValueError, r"max_cycles must be a whole number in \[1, 100,000\]"),
    ("duration", 1e12, ValueError, r"duration must be a finite number in \(0, 2,592,000\] s"),
    ("k_nearest", 10**9, ValueError, r"k_nearest must be a whole number in \[0, 64\]"),
    ("reward_scale", INF, ValueError, r"reward_scale must be a finite number in \(0, 1,000,000\]"),
    ("shaping_gamma", NAN, ValueError, r"shaping_gamma must be a finite number in \(0, 1\]"),
    (
        "conflict_lookahead",
        -1.0,
        ValueError,
        r"conflict_lookahead must be a finite number in \[0, 86,400\] s",
    ),
    ("render_size", 10**6, ValueError, r"render_size must be a whole number in \[16, 4,096\]"),
    (
        "render_radius",
        0.0,
        ValueError,
        r"render_radius must be a finite number in \[1,000, 1,000,000\] m",
    ),
    ("trail_length", 0, ValueError, r"trail_length must be a whole number in \[1, 10,000\]"),
    (
        "slow_speeds",
        tuple(range(1, 40)),
        ValueError,
        "slow_speeds may hold at most 16 numbers, got 39",
    ),
    (
        "start",
        0.0,
        ValueError,
        "start must be UNIX seconds or ISO 8601 UTC between 1990-01-01 and 2100-01-01, got 0.0",
    ),
    ("start", INF, ValueError, "start must be UNIX seconds or ISO 8601 UTC"),
    ("agents", (), ValueError, r"agents names no flight \(an empty tuple\)"),
    (
        "airspace",
        {"radius": 1e5, "top": 3.0},
        ValueError,
        r"airspace: unknown field\(s\) \['top'\]",
    ),
    (
        "airspace",
        {"floor": -300.0, "ceiling": 0.0},
        ValueError,
        "airspace.ceiling must be positive",
    ),
    # wrong types: a TypeError naming the setting
    ("dt", "30", TypeError, r"dt must be a finite number in \[1, 600\] s, got '30' \(str\)"),
    ("max_cycles", True, TypeError, "max_cycles must be a whole number"),
    ("goal_tolerance", 500.0, TypeError, "goal_tolerance must be a tuple of 4 numbers"),
    ("start_noise", "0000", TypeError, "start_noise must be a tuple of 4 numbers"),
    ("slow_speeds", "50", TypeError, "slow_speeds must be a tuple of at most 16 numbers"),
    ("fixed_agents", "no", TypeError, "fixed_agents must be True or False"),
    ("airport", 42, TypeError, r"airport must be an ICAO code \(text\)"),
    ("path", 42, TypeError, "path must be a path to state vectors"),
    ("start", [1.6e9], TypeError, "start must be UNIX seconds"),
    ("airspace", {"radius": "far"}, TypeError, "airspace radius must be a number of metres"),
]


@pytest.mark.parametrize(
    "name, value, error, message", BAD, ids=[f"{b[0]}={b[1]!r}"[:40] for b in BAD]
)
def test_bad_settings_name_the_setting_and_its_range(name, value, error, message):
    with pytest.raises(error, match=message):
        ArrivalsConfig(**{name: value})
    with pytest.raises(
        error, match=message
    ):  # the env, its dict config and gymnasium.make check the same way
        arrivals_v0.parallel_env(config={name: value})
    if name not in ("agents", "fixed_agents"):  # the single-aircraft env takes neither
        with pytest.raises(error, match=message):
            gymnasium.make("atc_env/Arrivals-v0", config={name: value})


def test_the_ranges_hold_at_their_ends():
    for setting in (
        {"dt": 1.0},
        {"dt": 600.0},
        {"max_cycles": 100_000},
        {"max_cycles": 50.0},
        {"k_nearest": 0},
        {"start_noise": (100_000.0, 0.0, 10_000.0, math.pi)},
        {"separation_xy": 200_000.0},
        {"duration": limits.MAX_DURATION},
        {"start": "2021-10-07T12:00:00+00:00"},
        {"trail_length": 1},
    ):
        ArrivalsConfig(**setting)
    assert (
        ArrivalsConfig(
            max_cycles=np.int64(7), dt=np.float32(30.0), airspace={"radius": 1e5}
        ).airspace.radius
        == 1e5
    )


def test_the_replay_table_is_bounded(monkeypatch):
    """dt and the window set the replay table's size (flights x ticks); one over the limit is
    refused before it is allocated, naming dt and duration."""
    monkeypatch.setattr("atc_env.envs.world.MAX_REPLAY_BYTES", 2**20)
    arrivals_v0.parallel_env(agents=1, duration=600.0)
    with pytest.raises(
        ValueError,
        match=r"the window replays \d+ flights over [\d,]+ ticks of dt=1 s, .* shorten duration",
    ):
        arrivals_v0.parallel_env(agents=1, dt=1.0, duration=7200.0)


@pytest.fixture(scope="module")
def env():
    return arrivals_v0.parallel_env(agents=1, max_cycles=20)


@pytest.mark.parametrize(
    "action",
    [
        2**63,
        -(2**63) - 1,
        15,
        -1,
        np.uint64(2**64 - 1),
        np.int64(99),
        np.array(2**62),
        np.array([15], dtype=np.int8),
    ],
)
def test_out_of_range_actions_name_the_agent_and_the_range(env, action):
    env.reset(seed=0)
    agent = env.agents[0]
    with pytest.raises(
        ValueError, match=rf"action -?\d+ for {agent} is out of range: actions must lie in 0..14"
    ):
        env.step({agent: action})
    single = SingleArrivalEnv(max_cycles=5)
    single.reset(seed=0)
    with pytest.raises(
        ValueError, match=f"for {single.agent} is out of range: actions must lie in 0..14"
    ):
        single.step(action)


def test_aec_actions_are_checked_before_the_bounds_wrapper_casts_them():
    aec = arrivals_v0.env(agents=1, max_cycles=5)
    aec.reset(seed=0)
    agent = aec.agent_selection
    for bad in (2**63, 15, np.uint64(2**64 - 1)):
        with pytest.raises(
            ValueError, match=f"for {agent} is out of range: actions must lie in 0..14"
        ):
            aec.step(bad)
    with pytest.raises(ValueError, match=f"no action for live agent {agent}"):
        aec.step(None)
    aec.step(
        np.array([7], dtype=np.int32)
    )  # one-element integer arrays are actions, as in the parallel env
    aec.step(np.int64(7))
    with pytest.raises(
        ValueError, match="agents=0: the AEC env needs one agent at least"
    ):  # was a ZeroDivisionError
        arrivals_v0.env(agents=0)


def test_reset_options_and_seeds(env):
    with pytest.raises(
        TypeError, match=r"the arrivals env's reset options must be a dict or None, got 1 \(int\)"
    ):
        env.reset(options=1)
    with pytest.raises(ValueError, match="reset option start must be UNIX seconds or ISO 8601 UTC"):
        env.reset(options={"start": NAN})
    with pytest.raises(TypeError, match="reset option start must be UNIX seconds"):
        env.reset(options={"start": [1]})
    with pytest.warns(
        UserWarning, match=r"\['options'\] unknown to the arrivals env, ignored"
    ):  # PettingZoo's api_test
        env.reset(seed=0, options={"options": 1})
    for seed, error in ((-1, ValueError), (1.5, TypeError), ("0", TypeError), (True, TypeError)):
        with pytest.raises(error, match="seed must be None or an integer >= 0"):
            env.reset(seed=seed)
    env.reset(seed=np.int64(3), options=None)
    single = SingleArrivalEnv(max_cycles=5)
    with pytest.raises(
        TypeError, match=r"Arrivals-v0 reset options must be a dict or None, got 1 \(int\)"
    ):
        single.reset(options=1)
    with pytest.raises(
        ValueError,
        match=r"unknown reset option\(s\) \['options'\]; Arrivals-v0 takes \['ego', 'start'\]",
    ):
        single.reset(options={"options": 1})
    with pytest.raises(
        TypeError, match="ego must be a callsign, an icao24 code, a flight index or None, got True"
    ):
        single.reset(options={"ego": True})
    with pytest.raises(ValueError, match="reset option start must be UNIX seconds"):
        single.reset(options={"start": 1e300})
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
        single.reset(seed=-5)
    single.reset(seed=np.int64(2))


def test_a_long_single_aircraft_episode_stays_in_the_window_limit():
    single = SingleArrivalEnv(max_cycles=100_000, dt=600.0)
    assert single.episode_duration == limits.MAX_DURATION
    single.reset(seed=0)


@pytest.mark.parametrize(
    "flags, message",
    [
        (
            ["--separation-nm", "-1"],
            r"--separation-nm \(in m\) must be a finite number in \(0, 200,000\] m, got -1852.0",
        ),
        (["--separation-nm", "nan"], r"--separation-nm \(in m\) must be a finite number"),
        (["--separation-ft", "inf"], r"--separation-ft \(in m\) must be a finite number"),
        (["--duration", "1e12"], r"--duration must be a finite number in \(0, 2,592,000\] s"),
        (["--start", "0"], "--start must be UNIX seconds or ISO 8601 UTC"),
        (
            ["--start", "tomorrow"],
            "--start 'tomorrow' is neither UNIX seconds nor an ISO 8601 time",
        ),
        (["--slow-speeds", "nan"], r"--slow-speeds\[0\] must be a finite number > 0 m/s"),
        (
            ["--time-limit", "nan"],
            "--time-limit / --max-expansions: time_limit must be a positive number",
        ),
        (["--seed", "-1"], "seed must be None or an integer >= 0"),
    ],
)
def test_fly_checks_its_values_with_the_envs_rules(tmp_path, capsys, flags, message):
    assert main(["fly", *flags, "--out", str(tmp_path / "fly")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("atc-irl fly: error: ")
    assert re.search(message, err), err
    assert not (tmp_path / "fly").exists()  # refused before anything was read or written
