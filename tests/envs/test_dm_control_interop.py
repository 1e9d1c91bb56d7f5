"""dm_control environments the user already holds: ``suite.load(...)`` and shimmy's DmControlCompatibilityV0
build the LMDP policy and run through the adapter, step for step as the adapter's own suite task; a raw
dm_control loop on :func:`hlmdp_observation` makes the same choices as the gymnasium env."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("dm_control")

from dm_control import suite

from hlmdp.envs.dm_control_env import DMControlEnv, dm_environment, hlmdp_observation
from hlmdp.evaluate import evaluate
from hlmdp.mujoco.control import JacobianPD
from hlmdp.mujoco.scenes import DiscRegion
from hlmdp.policies import MuJoCoLMDPPolicy, lmdp_policy

STEPS = 120


def _raw_loop(env, pol, steps=STEPS):
    """A raw dm_control loop: the policy acts on hlmdp_observation(env); (actions, rewards)."""
    env.reset()
    pol.new_episode()
    acts, rewards = [], []
    for _ in range(steps):
        a = pol.act(hlmdp_observation(env))
        ts = env.step(a)
        acts.append(a)
        rewards.append(float(ts.reward))
    return np.array(acts), np.array(rewards)


def _adapter_loop(env, pol, seed, steps=STEPS):
    obs, _ = env.reset(seed=seed)
    pol.new_episode()
    acts, rewards = [], []
    for _ in range(steps):
        a = pol.act(obs)
        obs, r, *_ = env.step(a)
        acts.append(a)
        rewards.append(r)
    return np.array(acts), np.array(rewards)


def test_for_env_on_suite_load_matches_the_adapter_and_reaches():
    raw = suite.load("reacher", "easy", task_kwargs={"random": 5})
    before = raw.physics.get_state().copy()
    pol = MuJoCoLMDPPolicy.for_env(raw, seed=0)
    np.testing.assert_array_equal(raw.physics.get_state(), before)  # built without stepping or resetting it
    ref_env = DMControlEnv("reacher", "easy", terminate_on_success=False)
    ref = MuJoCoLMDPPolicy.for_env(ref_env, seed=0)
    assert pol.graph.name == ref.graph.name == "dmc_reacher" and pol.reacher
    assert pol.radius == ref.radius and pol.executor == ref.executor == "receding"
    assert isinstance(pol.local, JacobianPD)
    acts, rewards = _raw_loop(raw, pol)
    ref_acts, ref_rewards = _adapter_loop(ref_env, ref, seed=5)
    np.testing.assert_array_equal(acts, ref_acts)  # same seeds: the same episode, step for step
    np.testing.assert_array_equal(rewards, ref_rewards)
    assert rewards.max() == 1.0 and rewards[-20:].min() == 1.0  # reaches and holds (random: ~0)
    raw.physics.check_invalid_state()  # the caller's physics is not freed by the adapters
    ref_env.close()


def test_point_mass_suite_env_gets_its_disc():
    raw = suite.load("point_mass", "easy", task_kwargs={"random": 1})
    pol = lmdp_policy(raw, seed=0)
    assert pol.graph.name == "dmc_point_mass" and isinstance(pol.region, DiscRegion)
    assert hlmdp_observation(raw).shape == (4,)


def test_the_adapter_on_a_given_environment_seeds_as_suite_load():
    for domain in ("reacher", "point_mass"):
        given = DMControlEnv(environment=suite.load(domain, "easy"))
        own = DMControlEnv(domain, "easy")
        assert given.domain == domain and given.observation_space == own.observation_space
        for seed in (0, 3):
            np.testing.assert_array_equal(given.reset(seed=seed)[0], own.reset(seed=seed)[0])
        given.close()
        own.close()
    flat = DMControlEnv(environment=suite.load("reacher", "easy"), obs_layout="flat")
    assert flat.observation_space.shape == flat.reset(seed=0)[0].shape
    with pytest.raises(TypeError, match="must be a dm_control Environment"):
        DMControlEnv(environment=object())
    with pytest.raises(ValueError, match="defined for reacher, point_mass, pendulum, cartpole, acrobot only"):
        DMControlEnv(environment=suite.load("cheetah", "run"))  # the swing-ups have the layout too


def test_evaluate_runs_a_suite_environment():
    raw = suite.load("reacher", "easy")
    pol = MuJoCoLMDPPolicy.for_env(raw, seed=0)
    res = evaluate(raw, pol, episodes=1, seeds=[4])
    own = evaluate("hlmdp/DMC-reacher-easy-v0", MuJoCoLMDPPolicy.for_env(raw, seed=0), episodes=1, seeds=[4])
    assert res["success"]["mean"] == own["success"]["mean"] == 1.0
    assert res["steps"]["mean"] == own["steps"]["mean"]


def test_shimmy_wrapped_environment():
    shimmy = pytest.importorskip("shimmy")
    import gymnasium as gym

    inner = suite.load("reacher", "easy")
    sh = shimmy.DmControlCompatibilityV0(inner)
    assert dm_environment(sh) is inner and dm_environment(gym.wrappers.RecordEpisodeStatistics(sh)) is inner
    pol = MuJoCoLMDPPolicy.for_env(sh, seed=0)
    assert pol.graph.name == "dmc_reacher" and pol.reacher
    obs, _ = sh.reset(seed=2)
    with pytest.raises(ValueError, match=r"hlmdp_observation\(env\)"):
        pol.act(obs)  # shimmy's observation dict is not the policy's layout: say where to get it
    assert pol.act(hlmdp_observation(sh)).shape == (2,)
    env = DMControlEnv(environment=sh)
    ref = DMControlEnv("reacher", "easy")
    np.testing.assert_array_equal(env.reset(seed=2)[0], ref.reset(seed=2)[0])
    assert dm_environment(object()) is None
