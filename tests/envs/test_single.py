"""The single-aircraft gymnasium view, through gymnasium's checker, make and make_vec."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import atc_env  # noqa: F401  (registers atc_env/Arrivals-v0)
from atc_env.envs.single import SingleArrivalEnv


def test_check_env():
    env = SingleArrivalEnv(max_cycles=50)
    check_env(env, skip_render_check=True)
    env.close()


def test_make_with_and_without_the_module_prefix():
    for env_id in ("atc_env/Arrivals-v0", "atc_env:atc_env/Arrivals-v0"):
        env = gymnasium.make(env_id, max_cycles=20)
        obs, info = env.reset(seed=3)
        assert env.observation_space.contains(obs)
        assert info["action_mask"].dtype == np.int8
        env.close()


def test_make_vec_runs_four_copies():
    envs = gymnasium.make_vec("atc_env/Arrivals-v0", num_envs=4, max_cycles=15)
    obs, infos = envs.reset(seed=11)
    assert obs.shape == (4,) + envs.single_observation_space.shape and obs.dtype == np.float32
    done = np.zeros(4, dtype=bool)
    reset = np.zeros(4, dtype=bool)
    for _ in range(20):
        obs, rew, term, trunc, infos = envs.step(envs.action_space.sample())
        # The step after an episode's end is the autoreset step, with reward 0.
        assert np.all(rew[~reset] < 0) and np.all(rew[reset] == 0)
        reset = term | trunc
        done |= reset
    assert done.all()  # every copy hit its 15-cycle limit (and autoreset)
    envs.close()


def test_seed_picks_ego_and_replays_the_same_episode():
    def episode(seed):
        env = SingleArrivalEnv(max_cycles=40)
        obs, info = env.reset(seed=seed)
        env.action_space.seed(seed)
        trace = [(info["callsign"], obs.copy())]
        done = False
        while not done:
            obs, rew, term, trunc, info = env.step(env.action_space.sample(info["action_mask"]))
            trace.append((rew, obs.copy()))
            done = term or trunc
        return trace

    a, b = episode(5), episode(5)
    assert len(a) == len(b)
    for (x0, x1), (y0, y1) in zip(a, b):
        assert x0 == y0
        np.testing.assert_array_equal(x1, y1)
    callsigns = {episode(s)[0][0] for s in range(6)}
    assert len(callsigns) > 1, "different seeds should pick different egos"


def test_ego_starts_at_its_first_recorded_state(lfpg_arrivals):
    f = lfpg_arrivals[4]
    env = SingleArrivalEnv(ego=f.callsign, start=f.t0 - 60, duration=600.0)
    obs, info = env.reset(seed=0)
    assert info["callsign"] == f.callsign and info["time"] == pytest.approx(f.t0)
    np.testing.assert_allclose(env.core.agent_state(env.agent), f.states[0], atol=1e-6)
    by_index = SingleArrivalEnv(ego=int(env.candidates[0]), start=f.t0 - 60, duration=600.0)
    assert (
        by_index.candidates.tolist() == env.candidates.tolist()
        and by_index.reset(seed=1)[1]["callsign"] == f.callsign
    )
    with pytest.raises(ValueError, match="no flight with callsign"):
        SingleArrivalEnv(ego="NOSUCH1")
    with pytest.raises(ValueError, match="flight index"):
        SingleArrivalEnv(ego=len(lfpg_arrivals) + 5)
    with pytest.raises(ValueError, match="unknown arrivals option"):
        SingleArrivalEnv(agents=3)


def test_config_dict_or_dataclass_through_make():
    from atc_env.envs.config import ArrivalsConfig

    by_dict = gymnasium.make(
        "atc_env/Arrivals-v0", config={"max_cycles": 25, "airspace": {"radius": 125_000.0}}
    )
    by_object = gymnasium.make(
        "atc_env/Arrivals-v0", config=ArrivalsConfig(max_cycles=25), airspace={"radius": 125_000.0}
    )
    for env in (by_dict, by_object):
        assert (
            env.unwrapped.base.max_cycles == 25
            and env.unwrapped.core.config.airspace.radius == 125_000.0
        )
        env.reset(seed=0)
        steps = 0
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(7)
            done, steps = term or trunc, steps + 1
        assert steps <= 25
    with pytest.raises(TypeError, match="irl.load_cost"):
        gymnasium.make("atc_env/Arrivals-v0", config={"cost": "runs/lfpg"})


def test_action_masks_match_the_infos_and_the_ceiling():
    env = SingleArrivalEnv(max_cycles=60)
    obs, info = env.reset(seed=2)
    np.testing.assert_array_equal(env.action_masks(), info["action_mask"])
    ceiling = env.core.config.airspace.ceiling
    for _ in range(60):
        mask = env.action_masks()
        z = env.core.agent_state(env.agent)[2]
        climbs = env.core.model.controls[:, 1]
        # Independent: a climb is allowed iff it ends at or below the ceiling, a descent iff at or
        # above the floor.
        want = np.where(
            climbs > 0,
            z + 30 * climbs <= ceiling,
            np.where(climbs < 0, z + 30 * climbs >= env.core.config.airspace.floor, True),
        )
        np.testing.assert_array_equal(mask.astype(bool), want)
        assert mask.dtype == np.int8
        obs, _, term, trunc, info = env.step(8)  # straight climb
        if term or trunc:
            break
        np.testing.assert_array_equal(env.action_masks(), info["action_mask"])


def test_reset_options_ego_and_start(lfpg_arrivals):
    env = SingleArrivalEnv()
    f = lfpg_arrivals[int(env.candidates[3])]
    _, info = env.reset(seed=0, options={"ego": f.callsign})
    assert info["callsign"] == f.callsign and info["time"] == pytest.approx(f.t0)
    mid = (f.t0 + f.t1) / 2
    _, info = env.reset(seed=0, options={"ego": f.callsign, "start": mid})
    assert info["callsign"] == f.callsign and info["time"] == pytest.approx(mid)
    want = [np.interp(mid, f.t, v) for v in (f.x, f.y, f.z)]
    np.testing.assert_allclose(env.core.agent_state(env.agent)[:3], want, atol=5.0)
    # A start alone draws the ego among the arrivals airborne then.
    for seed in range(5):
        _, info = env.reset(seed=seed, options={"start": mid})
        g = env.core.flight(env.agent)
        assert g.t0 <= mid <= g.t1 and info["time"] == pytest.approx(mid)
    # Every arrival of the window can be asked for, whatever the previous episode flew
    # (an episode narrows the core to its own window; the options read the env's).
    for k in env.candidates[::-1]:
        _, info = env.reset(seed=0, options={"ego": int(k)})
        assert info["callsign"] == lfpg_arrivals[int(k)].callsign
    assert env.candidates.size == env.window.size and env.reset(seed=0)[1]["callsign"] in {
        lfpg_arrivals[int(k)].callsign for k in env.window
    }
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['egoo'\]"):
        env.reset(seed=0, options={"egoo": f.callsign})
    with pytest.raises(ValueError, match="no flight with callsign"):
        env.reset(seed=0, options={"ego": "NOSUCH1"})
    with pytest.raises(ValueError, match="airborne then"):
        env.reset(seed=0, options={"ego": f.callsign, "start": f.t1 + 600})


def test_non_integer_actions_are_rejected():
    env = SingleArrivalEnv(max_cycles=20)
    env.reset(seed=0)
    for bad in (3.7, "3", 3.0, True):
        with pytest.raises(ValueError, match="integer primitive index"):
            env.step(bad)
    env.step(np.int64(3))
