"""The PettingZoo arrivals env on the real LFPG arrivals of the embedded OpenSky sample."""

from __future__ import annotations

import functools
import types
import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    seed_test,
)

from atc_env.airspace import Airspace
from atc_env.dynamics import DubinsAirplane
from atc_env.envs import arrivals_v0
from atc_env.envs.observation import GOAL_SCALE, OBS_BOUND

STRAIGHT_LEVEL = DubinsAirplane().action_index(0.0, 0.0)
DESCEND = DubinsAirplane().action_index(0.0, -6.0)


@pytest.fixture(scope="module")
def busy(lfpg_arrivals):
    """A window start with several arrivals airborne, and those arrivals as agents."""
    t0 = np.array([f.t0 for f in lfpg_arrivals])
    t1 = np.array([f.t1 for f in lfpg_arrivals])
    grid = np.arange(t0.min(), t1.max(), 60.0)
    counts = ((t0[None, :] <= grid[:, None]) & (t1[None, :] >= grid[:, None] + 600)).sum(axis=1)
    start = float(grid[np.argmax(counts)])
    up = tuple(int(i) for i in np.flatnonzero((t0 <= start) & (t1 >= start + 600)))
    assert len(up) >= 3
    return {"start": start, "agents": up, "duration": 900.0}


def random_episode(env, seed: int, steps: int = 10_000):
    """Whole episode with actions drawn from the seeded spaces under the masks."""
    obs, infos = env.reset(seed=seed)
    history = [({k: v.copy() for k, v in obs.items()}, None)]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: int(env.action_space(a).sample(infos[a]["action_mask"])) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        history.append(({k: v.copy() for k, v in obs.items()}, (rew, term, trunc)))
    return history


def test_package_names_are_lazy_and_the_versioned_import_is_the_env():
    import subprocess
    import sys

    import atc_env
    import atc_env.data
    import atc_env.envs
    from atc_env.envs import arrivals

    code = (
        "import sys, atc_env; print(sorted(m for m in sys.modules "
        "if m.startswith(('atc_env.', 'pandas', 'scipy', 'numba'))))"
    )
    assert subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split() == ["[]"]
    for package in (atc_env, atc_env.data, atc_env.envs):
        assert all(getattr(package, name) is not None for name in package.__all__)
        assert set(package.__all__) <= set(dir(package))
        with pytest.raises(AttributeError):
            package.no_such_name  # noqa: B018
    assert atc_env.arrivals_v0 is arrivals_v0 and arrivals_v0.parallel_env is arrivals.parallel_env
    assert (
        atc_env.ArrivalsConfig is arrivals_v0.ArrivalsConfig
        and atc_env.load_arrivals is atc_env.data.load_arrivals
    )
    env = arrivals_v0.parallel_env(agents=1)
    assert isinstance(
        env, atc_env.ArrivalsParallelEnv
    ) and env.flight_t0.shape == env.flight_t1.shape == (len(env.flights),)


# -- PettingZoo's own checks ----------------------------------------------------------------


def test_api_test_aec():
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message=r"reset option\(s\) \['options'\]"
        )  # the API test's probe
        api_test(arrivals_v0.env(), num_cycles=100)
        api_test(arrivals_v0.env(max_cycles=60, fixed_agents=False), num_cycles=100)


def test_parallel_api_test():
    for kwargs in ({}, {"max_cycles": 80, "fixed_agents": False}):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            parallel_api_test(arrivals_v0.parallel_env(**kwargs), num_cycles=1000)
        # A key-set warning would mean an agent got the wrong dicts; only the probe's option is
        # expected.
        assert [
            str(w.message) for w in caught if "unknown to the arrivals env" not in str(w.message)
        ] == []


def test_seed_tests():
    noisy = functools.partial(
        arrivals_v0.env, max_cycles=40, start_noise=(200.0, 200.0, 20.0, 0.02)
    )
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"reset option")
        seed_test(noisy, num_cycles=60)
    parallel_seed_test(
        functools.partial(
            arrivals_v0.parallel_env, max_cycles=40, start_noise=(200.0, 200.0, 20.0, 0.02)
        )
    )


def test_max_cycles_test_on_the_defaults(busy):
    max_cycles_test(
        arrivals_v0
    )  # the module itself: env() and parallel_env() with default arguments
    mod = types.SimpleNamespace(
        env=functools.partial(arrivals_v0.env, **busy),
        parallel_env=functools.partial(arrivals_v0.parallel_env, **busy),
    )
    max_cycles_test(mod)


def test_supersuit_vector_env_on_the_defaults():
    import supersuit as ss

    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(arrivals_v0.parallel_env())),
        2,
        num_cpus=0,
    )
    n = vec.num_envs
    assert n == 2 * len(arrivals_v0.parallel_env().possible_agents)
    obs, infos = vec.reset(seed=0)
    assert obs.shape == (n, 38) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    finished, rewards = 0, []
    for _ in range(600):
        obs, rew, term, trunc, infos = vec.step(rng.integers(0, 15, size=n))
        assert (
            obs.shape == (n, 38) and np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= OBS_BOUND)
        )
        finished += int(np.sum(term | trunc))
        rewards.append(rew)
    # Episodes ended (random flight leaves the airspace or runs out of cycles) and restarted.
    assert finished >= n and np.all(np.concatenate(rewards) <= 0.0)
    vec.close()


def test_fixed_agents_are_all_there_at_reset(lfpg_arrivals):
    env = arrivals_v0.parallel_env()
    obs, infos = env.reset(seed=0)
    assert env.agents == env.possible_agents and len(env.agents) == env.config.agents == 3
    for a in env.agents:
        f = env.flight(a)
        assert f.t0 <= env.start <= f.t1 - env.config.dt
        want = [np.interp(env.start, f.t, v) for v in (f.x, f.y, f.z)]
        np.testing.assert_allclose(env.agent_state(a)[:3], want, atol=5.0)
    # The default start is the first moment three arrivals are airborne together.
    t0, t1 = np.array([f.t0 for f in lfpg_arrivals]), np.array([f.t1 for f in lfpg_arrivals])
    up = lambda t: int(np.sum((t0 <= t) & (t1 >= t + 30.0)))  # noqa: E731
    assert up(env.start) >= 3 and all(up(t) < 3 for t in t0 if t < env.start)
    # Agents never appear later: the set only shrinks.
    rng = np.random.default_rng(0)
    seen = set(env.agents)
    while env.agents:
        env.step({a: int(rng.integers(15)) for a in env.agents})
        assert set(env.agents) <= seen
        seen = set(env.agents)


# -- episodes ---------------------------------------------------------------------------


def test_whole_episode_determinism():
    for fixed in (True, False):
        make = functools.partial(
            arrivals_v0.parallel_env,
            max_cycles=60,
            start_noise=(300.0, 300.0, 30.0, 0.05),
            fixed_agents=fixed,
        )
        check_determinism(make)


def check_determinism(make):
    a, b, c = random_episode(make(), 7), random_episode(make(), 7), random_episode(make(), 8)
    assert len(a) == len(b) > 10
    for (oa, ra), (ob, rb) in zip(a, b):
        assert oa.keys() == ob.keys()
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        assert ra == rb
    first = next(iter(a[0][0]))
    assert not np.array_equal(a[0][0][first], c[0][0][first]), (
        "a different seed should perturb the start"
    )


def test_replay_without_agents_follows_the_recording(lfpg_arrivals):
    env = arrivals_v0.parallel_env(agents=0, duration=1800.0, max_cycles=80)
    env.reset(seed=0)
    assert env.agents == []
    checked = 0
    for _ in range(80):
        names, states, is_agent = env.airborne()
        assert not is_agent.any()
        expected = {
            f"aircraft_{i}"
            for i, f in enumerate(lfpg_arrivals)
            if f.t0 <= env.time <= f.t1 and i in env.members
        }
        assert set(names) == expected
        for name, s in zip(names, states):
            f = lfpg_arrivals[int(name.split("_")[1])]
            # Independent of the env's spline path: linear interpolation of the flight's samples.
            want = [np.interp(env.time, f.t, v) for v in (f.x, f.y, f.z)]
            np.testing.assert_allclose(s[:3], want, atol=5.0)
            checked += 1
        env.step({})
    assert checked > 100


def test_agents_appear_at_their_recorded_start(lfpg_arrivals):
    env = arrivals_v0.parallel_env(agents=3, max_cycles=200, fixed_agents=False)
    _, infos = env.reset(seed=0)
    seen = set(env.agents)
    for name in env.agents:
        np.testing.assert_allclose(
            env.agent_state(name)[:3], env.flight(name).states[0, :3], atol=5.0
        )
    while env.agents:
        before = set(env.agents)
        obs, _, term, trunc, infos = env.step({a: STRAIGHT_LEVEL for a in env.agents})
        for name in set(env.agents) - before - seen:
            f = env.flight(name)
            assert f.t0 <= env.time < f.t0 + env.config.dt + 1e-6
            want = [np.interp(env.time, f.t, v) for v in (f.x, f.y, f.z)]
            np.testing.assert_allclose(env.agent_state(name)[:3], want, atol=5.0)
            assert name in obs and not term[name] and not trunc[name]
            seen.add(name)
    assert seen == set(env.possible_agents)


def test_goal_is_tested_along_the_primitive():
    env = arrivals_v0.parallel_env(agents=1, max_cycles=10)
    env.reset(seed=0)
    (name,) = env.agents
    goal = env.goal(name)
    # Place the aircraft so the goal lies at the primitive's midpoint and the end is 1.5 km past it.
    back = 0.5 * env.model.speed * env.model.dt
    env.world.states[0] = [
        goal[0] - back * np.cos(goal[3]),
        goal[1] - back * np.sin(goal[3]),
        goal[2],
        goal[3],
    ]
    start = env.world.states[0].copy()
    end = env.model.propagate(start, STRAIGHT_LEVEL)
    assert np.hypot(*(end[:2] - goal[:2])) > env.config.goal_tolerance[0]
    _, _, term, trunc, infos = env.step({name: STRAIGHT_LEVEL})
    assert term[name] and not trunc[name] and infos[name]["goal_reached"]
    # It stops at the first sample point inside the goal region.
    samples = env.model.sample(start, STRAIGHT_LEVEL)[0]
    inside = np.all(np.abs(samples - goal) <= env.config.goal_tolerance, axis=1)
    np.testing.assert_allclose(env.agent_state(name), samples[np.argmax(inside)])
    assert 0 < np.argmax(inside) < env.model.samples - 1
    assert env.agents == []


def test_truncated_below_the_floor_and_out_of_the_airspace():
    env = arrivals_v0.parallel_env(agents=1, max_cycles=200)
    env.reset(seed=0)
    (name,) = env.agents
    while env.agents:
        _, _, term, trunc, infos = env.step({name: DESCEND})
    assert trunc[name] and not term[name]
    assert (
        env.agent_state(name)[2] < env.config.airspace.floor
        and infos[name]["outcome"] == "airspace"
    )
    assert (
        infos[name]["action_mask"][DESCEND] == 0 and infos[name]["action_mask"][STRAIGHT_LEVEL] == 1
    )

    env = arrivals_v0.parallel_env(
        config={"agents": 1, "max_cycles": 200, "airspace": {"radius": 120_000.0}}
    )
    assert env.config.airspace == Airspace(radius=120_000.0)
    env.reset(seed=0)
    x, y = env.agent_state(name)[:2]
    env.world.states[0, 3] = np.arctan2(y, x)  # point it away from the airport
    while env.agents:
        _, _, term, trunc, _ = env.step({name: STRAIGHT_LEVEL})
    assert trunc[name] and not term[name]
    assert np.hypot(*env.agent_state(name)[:2]) > 120_000.0
    assert not env.config.airspace.contains(env.agent_state(name))


@pytest.mark.parametrize("slow_speeds", [(), (80.0, 60.0)], ids=["one speed", "three speeds"])
def test_reward_is_minus_path_length_by_default(slow_speeds):
    env = arrivals_v0.parallel_env(agents=3, max_cycles=30, slow_speeds=slow_speeds)
    env.reset(seed=0)
    m = DubinsAirplane(slow_speeds=slow_speeds)
    assert env.action_space(env.agents[0]).n == 15 * (1 + len(slow_speeds))
    turn, climb = m.controls[:, 0], m.controls[:, 1]
    speed = np.repeat([100.0, *slow_speeds], 15)  # 15 primitives per speed, the fastest first
    # Closed form of what the env charges: 10 equal chords of each primitive's helix.
    step = m.dt / m.samples
    chords = m.samples * np.hypot(speed * step * np.sinc(turn * step / 2 / np.pi), climb * step)
    assert np.all(chords <= m.primitive_lengths() + 1e-9)
    rng = np.random.default_rng(1)
    while env.agents:
        actions = {a: int(rng.integers(m.n_actions)) for a in env.agents}
        _, rew, term, trunc, _ = env.step(actions)
        for a, act in actions.items():
            if not (
                term[a] or trunc[a]
            ):  # the last step stops at the goal or adds the terminal charge
                np.testing.assert_allclose(-rew[a], 1e-3 * chords[act], rtol=1e-9)


def test_observations_decode_to_the_world_state():
    env = arrivals_v0.parallel_env(agents=4, max_cycles=60, k_nearest=3, fixed_agents=False)
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(2)
    cfg = env.config
    for _ in range(60):
        for a in env.agents:
            o = obs[a]
            assert o.dtype == np.float32 and env.observation_space(a).contains(o)
            s, g = env.agent_state(a), env.goal(a)
            radius, ceiling = cfg.airspace.radius, cfg.airspace.ceiling
            np.testing.assert_allclose(o[:3] * [radius, radius, ceiling], s[:3], atol=2.0)
            fwd, lft = o[5] * radius, o[6] * radius
            world = [
                fwd * np.cos(s[3]) - lft * np.sin(s[3]),
                fwd * np.sin(s[3]) + lft * np.cos(s[3]),
            ]
            np.testing.assert_allclose(world, g[:2] - s[:2], atol=5.0)
            # The approach-scale copy of the goal offset: 0.5 sign log1p(|m| / (0.5 GOAL_SCALE)).
            off = np.array([fwd, lft, o[7] * ceiling])
            near = 0.5 * np.sign(off) * np.log1p(np.abs(off) / (0.5 * np.asarray(GOAL_SCALE)))
            np.testing.assert_allclose(o[10:13], near, atol=1e-3)
            assert np.all(np.abs(o[10:13]) < OBS_BOUND)  # inside the box, never clipped
            assert infos[a]["distance_to_goal"] == pytest.approx(np.linalg.norm(g[:3] - s[:3]))
            # The nearest neighbour in the observation is the brute-force nearest.
            names, states, _ = env.airborne()
            others = states[[n != a for n in names]]
            if len(others):
                d = np.hypot(others[:, 0] - s[0], others[:, 1] - s[1])
                got = np.hypot(o[13], o[14]) * radius
                assert o[18] == 1.0 and got == pytest.approx(d.min(), abs=5.0)
            # Losses of separation, brute force over everything airborne.
            dz = np.abs(states[:, 2] - s[2])
            dxy = np.hypot(states[:, 0] - s[0], states[:, 1] - s[1])
            want = {
                n
                for n, x, z in zip(names, dxy, dz)
                if n != a and x < cfg.separation_xy and z < cfg.separation_z
            }
            assert set(infos[a]["separation_losses"]) == want
        if not env.agents:
            break
        obs, _, _, _, infos = env.step({a: int(rng.integers(15)) for a in env.agents})


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="unknown arrivals option"):
        arrivals_v0.parallel_env(max_cycle=3)
    with pytest.raises(ValueError, match="unknown arrivals option"):
        arrivals_v0.parallel_env(config={"max_cycle": 3})
    with pytest.raises(ValueError, match="no flight with callsign"):
        arrivals_v0.parallel_env(agents=("NOSUCH1",))
    with pytest.raises(ValueError, match="max_cycles"):
        arrivals_v0.parallel_env(max_cycles=0)
    with pytest.raises(ValueError, match="slow_speeds must lie strictly between 0 and speed"):
        arrivals_v0.parallel_env(slow_speeds=(120.0,))
    with pytest.raises(ValueError, match="ISO 8601"):
        arrivals_v0.parallel_env(start="yesterday")
    with pytest.raises(ValueError, match="no arrival is airborne"):
        arrivals_v0.parallel_env(start="2020-01-01T00:00:00", duration=60.0)
    with pytest.raises(
        ValueError,
        match="start must be UNIX seconds or ISO 8601 UTC between 1990-01-01 and 2100-01-01",
    ):
        arrivals_v0.parallel_env(start=0.0, duration=60.0)
    with pytest.raises(TypeError, match=r"irl.load_cost\('runs/lfpg'\)"):
        arrivals_v0.parallel_env(cost="runs/lfpg")
    with pytest.raises(TypeError, match="irl.load_cost"):
        arrivals_v0.parallel_env(cost=42)
    with pytest.raises(TypeError, match="Airspace"):
        arrivals_v0.parallel_env(airspace=130_000.0)
    with pytest.raises(TypeError, match="agents"):
        arrivals_v0.parallel_env(agents=True)
    with pytest.raises(ValueError, match="shaping_gamma"):
        arrivals_v0.parallel_env(shaping_gamma=1.5)
    env = arrivals_v0.parallel_env(agents=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action for live agent"):
        env.step({})
    with pytest.raises(ValueError, match="actions must lie in"):
        env.step({env.agents[0]: 15})
    with pytest.raises(ValueError, match="unknown agent"):
        env.step({env.agents[0]: 0, "aircraft_999": 0})
    for bad in (3.7, 3.0, "3", True, None, np.float32(3), np.array([1, 2])):
        with pytest.raises(ValueError, match="integer primitive index|no action"):
            env.step({env.agents[0]: bad})
    for good in (np.int64(3), np.array(3), np.array([3], dtype=np.int32)):
        env.reset(seed=0)
        start = env.agent_state(env.agents[0])
        env.step({env.agents[0]: good})
        np.testing.assert_allclose(
            env.agent_state(env.possible_agents[0]), env.model.propagate(start, 3), atol=1e-9
        )


def test_config_as_dict_dataclass_or_keywords():
    cfg = arrivals_v0.ArrivalsConfig(agents=2, max_cycles=50, airspace=Airspace(radius=125_000.0))
    by_object = arrivals_v0.parallel_env(config=cfg)
    by_dict = arrivals_v0.parallel_env(
        config={"agents": 2, "max_cycles": 50, "airspace": {"radius": 125_000.0}}
    )
    by_keywords = arrivals_v0.parallel_env(
        agents=2, max_cycles=50, airspace=Airspace(radius=125_000.0)
    )
    assert by_object.config == by_dict.config == by_keywords.config == cfg
    assert (
        arrivals_v0.parallel_env(config=cfg, max_cycles=7).config.max_cycles == 7
    )  # keywords override
    assert arrivals_v0.ArrivalsConfig.build(cfg.to_dict()) == cfg  # round trip
    with pytest.raises(TypeError, match="config must be"):
        arrivals_v0.parallel_env(config=[("agents", 2)])


def test_agents_one_callsign_string_and_too_many(lfpg_arrivals):
    env = arrivals_v0.parallel_env()
    env.reset(seed=0)
    callsign = env.flight(env.agents[1]).callsign
    one = arrivals_v0.parallel_env(agents=callsign, start=env.start)
    assert one.config.agents == (callsign,) and one.possible_agents == [env.agents[1]]
    # How many arrivals are airborne together at most, by brute force over the recording.
    t0, t1 = np.array([f.t0 for f in lfpg_arrivals]), np.array([f.t1 for f in lfpg_arrivals])
    most = max(int(np.sum((t0 <= t) & (t1 >= t + 30.0))) for t in t0)
    arrivals_v0.parallel_env(agents=most)
    with pytest.raises(ValueError, match=f"at most {most} arrivals"):
        arrivals_v0.parallel_env(agents=most + 1)
    with pytest.raises(
        ValueError, match=f"only {len(env.members)} arrivals are in the time window"
    ):
        arrivals_v0.parallel_env(agents=1000, fixed_agents=False, start=env.start)
    airborne = int(np.sum((t0 <= env.start) & (t1 >= env.start + 30.0)))
    with pytest.raises(
        ValueError, match=f"only {airborne} arrivals are airborne at the window start"
    ):
        arrivals_v0.parallel_env(agents=airborne + 1, start=env.start)


def test_finished_agents_cannot_act():
    env = arrivals_v0.parallel_env(agents=2, max_cycles=200)
    env.reset(seed=0)
    first, second = env.agents
    while first in env.agents:
        env.step({first: DESCEND, second: STRAIGHT_LEVEL})
    assert second in env.agents
    with pytest.raises(ValueError, match=f"action for {first}, which has finished \\(airspace\\)"):
        env.step({first: STRAIGHT_LEVEL, second: STRAIGHT_LEVEL})
    env.step({first: None, second: STRAIGHT_LEVEL})  # None for a finished agent is the AEC protocol
    # AEC: a finished agent's last turn takes None; an action then is named.
    aec = arrivals_v0.env(agents=2, max_cycles=200)
    aec.reset(seed=0)
    for agent in aec.agent_iter():
        if aec.terminations[agent] or aec.truncations[agent]:
            with pytest.raises(ValueError, match="step it with None"):
                aec.step(STRAIGHT_LEVEL)
            break
        aec.step(DESCEND if agent == first else STRAIGHT_LEVEL)


def test_reset_option_start_is_honoured_and_unknown_ones_warned():
    env = arrivals_v0.parallel_env()
    env.reset(seed=0)
    default = env.start
    later = default + 1800.0
    _, infos = env.reset(seed=0, options={"start": later})
    assert env.start == later and all(i["time"] == later for i in infos.values())
    for a in env.agents:
        f = env.flight(a)
        assert f.t0 <= later <= f.t1
    env.reset(seed=0)
    assert env.start == default  # the next reset without it is the configured window again
    with pytest.warns(UserWarning, match=r"\['ego'\] unknown to the arrivals env"):
        env.reset(seed=0, options={"ego": "x"})


def test_agents_by_callsign_and_iso_start(lfpg_arrivals):
    f = lfpg_arrivals[5]
    from datetime import datetime, timezone

    iso = datetime.fromtimestamp(f.t0 - 120, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")
    env = arrivals_v0.parallel_env(start=iso, agents=(f.callsign,), fixed_agents=False)
    assert env.possible_agents == ["aircraft_5"]
    _, infos = env.reset(seed=0)
    while "aircraft_5" not in infos:
        _, _, _, _, infos = env.step({a: STRAIGHT_LEVEL for a in env.agents})
    assert (
        infos["aircraft_5"]["callsign"] == f.callsign and infos["aircraft_5"]["icao24"] == f.icao24
    )


def test_reward_under_a_routing_and_separation_cost():
    from atc_env.costs import Cost, SeparationCylinders
    from atc_env.routing import RoutingGrid
    from atc_env.grid import Grid

    probe = arrivals_v0.parallel_env(
        agents=4, start="2021-10-07T12:10:00", max_cycles=20, fixed_agents=False
    )
    probe.reset(seed=0)
    rng = np.random.default_rng(4)
    # Random weights on the routing cells around the agents' next 20 primitives.
    pts = np.concatenate(
        [
            probe.model.sample(np.repeat(probe.agent_state(a)[None], 15, 0), np.arange(15)).reshape(
                -1, 4
            )
            for a in probe.agents
        ]
    )
    grid_keys = np.unique(Grid((250.0, 250.0, 125.0, 0.125)).key(pts))
    routing = RoutingGrid.from_weights(grid_keys, rng.uniform(-5, 50, grid_keys.size))
    sep = SeparationCylinders(
        np.array([0.0, 1.0]), np.zeros((0, 2, 3)), v_xy=20_000.0, v_z=2_000.0, u=0.5
    )
    env = arrivals_v0.parallel_env(
        agents=4,
        start="2021-10-07T12:10:00",
        max_cycles=20,
        cost=Cost(routing, sep),
        fixed_agents=False,
    )
    env.reset(seed=0)
    n = env.model.samples
    for _ in range(5):
        acts = {a: int(rng.integers(15)) for a in env.agents}
        before = {a: env.agent_state(a) for a in env.agents}
        t0 = env.time
        times = t0 + env.model.dt * np.arange(0, n + 1) / n
        # Every other aircraft's path this step: agents along their primitive, replay linear in
        # time.
        tracks = []
        for a in env.agents:
            tracks.append(
                (a, np.vstack([before[a], env.model.sample(before[a], acts[a])[0]])[:, :3])
            )
        k = env.world.k
        for r, name in enumerate(env.replay_names):
            p0, p1 = env.replay_states[r, k, :3], env.replay_states[r, k + 1, :3]
            tracks.append((name, p0 + (p1 - p0) * (times[:, None] - t0) / env.model.dt))
        _, rew, term, trunc, _ = env.step(acts)
        for a, act in acts.items():
            assert not (term[a] or trunc[a])
            others = np.stack([p for name, p in tracks if name != a])  # (K, n+1, 3)
            # Independent route: the costs module's own Cost.path_cost with cylinders on a fine
            # clock.
            cyl = SeparationCylinders(
                times, np.ascontiguousarray(others), v_xy=20_000.0, v_z=2_000.0, u=0.5
            )
            path = np.vstack([before[a], env.model.sample(before[a], act)[0]])
            want = Cost(routing, cyl).path_cost(path, times)
            assert -rew[a] == pytest.approx(1e-3 * want, rel=1e-9)


def test_infos_predict_conflicts_by_closest_point_of_approach():
    """`predicted_conflicts` is atc_env.separation.cpa on the env's own positions and last-step
    velocities; every loss of separation now is among them with time_to_loss 0."""
    from atc_env.separation import cpa

    env = arrivals_v0.parallel_env(
        start="2021-10-07T12:00:00", duration=3600.0, agents=16, max_cycles=120, fixed_agents=False
    )
    env.reset(seed=0)
    seen = losses = 0
    while env.agents:
        acting = list(env.agents)
        before = {a: env.agent_state(a) for a in acting}
        _, _, term, trunc, infos = env.step({a: 7 for a in acting})  # straight and level: they meet
        names, states, _ = env.airborne()
        where = {n: s[:3] for n, s in zip(names, states)}
        for a in acting:
            if term[a] or trunc[a]:
                continue
            info = infos[a]
            found = {c["with"]: c for c in info["predicted_conflicts"]}
            for other in info["separation_losses"]:
                assert found[other]["time_to_loss"] == 0.0
                losses += 1
            v_own = (env.agent_state(a)[:3] - before[a][:3]) / env.config.dt
            for other, c in found.items():
                if other in env.agents and other in before:
                    v_other = (env.agent_state(other)[:3] - before[other][:3]) / env.config.dt
                    p = cpa(where[a], v_own, where[other], v_other, env.config.conflict_lookahead)
                    assert p.conflict and p.t_in == pytest.approx(c["time_to_loss"])
                    assert p.d_cpa == pytest.approx(
                        c["distance_at_cpa"]
                    ) and p.t_cpa == pytest.approx(c["time_to_cpa"])
                seen += 1
            times = [c["time_to_loss"] for c in info["predicted_conflicts"]]
            assert times == sorted(times) and all(
                0.0 <= t <= env.config.conflict_lookahead for t in times
            )
    assert seen > 10 and losses > 0
