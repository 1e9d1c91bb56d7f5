"""Sampling MPC baseline (hlmdp.baselines): the suite's reward, determinism, and that it beats random."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("dm_control")
pytest.importorskip("mujoco")

from hlmdp.baselines import MPPIPolicy, TaskReward, episode_returns, seconds_per_step
from hlmdp.envs.dm_control_env import DMControlEnv
from hlmdp.policies import Policy


def _env(domain: str = "reacher", task: str = "easy") -> DMControlEnv:
    return DMControlEnv(domain, task, success_reward=np.inf)  # never terminates: full episodes


class _Random(Policy):
    def __init__(self, space, seed):
        self.space = space
        self.space.seed(seed)

    def reset(self, seed=None):
        pass

    def act(self, obs):
        return self.space.sample()


@pytest.mark.parametrize("domain", ["reacher", "point_mass"])
def test_task_reward_matches_the_suite_reward(domain):
    """TaskReward computed from states agrees with dm_control's own reward along a random episode."""
    env = _env(domain)
    try:
        obs, _ = env.reset(seed=3)
        rew = TaskReward.of_env(env)
        nq = env.physics.model.nq
        rng = np.random.default_rng(0)
        got, want = [], []
        mpc = MPPIPolicy.for_env(env, horizon=10, samples=16, seed=0)
        for t in range(150):
            # steer with MPC, with random controls mixed in, so every reward branch is exercised
            a = rng.uniform(-1, 1, size=env.action_space.shape) if t % 3 == 0 else mpc.act(obs)
            obs, r, *_ = env.step(a)
            target = obs[2 * nq :] if domain == "reacher" else np.asarray(rew.target)
            got.append(rew.task(env.physics.model.ptr, obs[None, :nq], a[None], target)[0])
            want.append(r)
        mpc.close()
        np.testing.assert_allclose(got, want, atol=1e-9)
        assert max(want) > 0.5 and min(want) < 0.5  # inside and outside the target both seen
    finally:
        env.close()


def test_determinism_under_a_seed():
    env = _env()
    try:
        env.reset(seed=5)
        a = MPPIPolicy.for_env(env, horizon=5, samples=8, seed=11)
        b = MPPIPolicy.for_env(env, horizon=5, samples=8, seed=11)
        c = MPPIPolicy.for_env(env, horizon=5, samples=8, seed=12)
        obs, _ = env.reset(seed=5)
        ua, ub, uc = [], [], []
        for _ in range(10):
            ua.append(a.act(obs))
            ub.append(b.act(obs))
            uc.append(c.act(obs))
            obs, *_ = env.step(ua[-1])
        np.testing.assert_array_equal(ua, ub)
        assert not np.array_equal(ua, uc)
        assert a.physics_steps == 10 * 5 * 8  # one rollout of samples x horizon per decision
        for p in (a, b, c):
            p.close()
    finally:
        env.close()


def test_beats_random_on_reacher_easy():
    """Over 150 steps MPC holds the fingertip in the target most of the time; random almost never does."""
    env = _env()
    try:
        seeds = [0, 1]
        with MPPIPolicy.for_env(env, horizon=15, samples=32, seed=0) as mpc:
            ours = episode_returns(env, mpc, seeds, max_steps=150)
        rand = episode_returns(env, _Random(env.action_space, 0), seeds, max_steps=150)
        assert ours["returns"].min() >= 50, ours["returns"]
        assert ours["returns"].mean() >= rand["returns"].mean() + 50
        assert ours["steps"].tolist() == [150, 150]
        assert ours["seconds_per_step"] > 0
    finally:
        env.close()


def test_seconds_per_step_is_positive():
    env = _env("point_mass")
    try:
        with MPPIPolicy.for_env(env, horizon=4, samples=4, seed=0) as p:
            s = seconds_per_step(env, p, steps=20)
        assert 0 < s < 1
    finally:
        env.close()


def test_point_mass_random_shooting_reaches():
    """temperature=0 (random shooting) drives the point mass into the target from a corner-ish start."""
    env = _env("point_mass")
    try:
        with MPPIPolicy.for_env(env, horizon=20, samples=32, temperature=0.0, seed=1) as p:
            out = episode_returns(env, p, [2], max_steps=300)
        assert out["returns"][0] > 50
    finally:
        env.close()


def test_bad_arguments():
    env = _env()
    try:
        env.reset(seed=0)
        m = env.physics.model.ptr
        rew = TaskReward.of_env(env)
        with pytest.raises(ValueError, match="horizon"):
            MPPIPolicy(m, rew, horizon=0)
        with pytest.raises(ValueError, match="samples"):
            MPPIPolicy(m, rew, samples=1.5)
        with pytest.raises(ValueError, match="noise"):
            MPPIPolicy(m, rew, noise=0)
        with pytest.raises(ValueError, match="temperature"):
            MPPIPolicy(m, rew, temperature=-1)
        with pytest.raises(TypeError, match="MjModel"):
            MPPIPolicy("<mujoco/>", rew)
        with pytest.raises(TypeError, match="TaskReward"):
            MPPIPolicy(m, {"domain": "reacher"})
        with pytest.raises(ValueError, match="domain"):
            TaskReward("cheetah", 0.1)
        with pytest.raises(ValueError, match="bound"):
            TaskReward("reacher", 0.0)
        p = MPPIPolicy(m, rew, horizon=2, samples=2)
        with pytest.raises(ValueError, match="observation must have shape"):
            p.act(np.zeros(3))
        p.close()
        with pytest.raises(RuntimeError, match="closed"):
            p.act(np.zeros(p.n_obs))
        with pytest.raises(ValueError, match="max_steps"):
            episode_returns(env, p, [0], max_steps=0)
    finally:
        env.close()
    flat = DMControlEnv("reacher", "easy", obs_layout="flat")
    try:
        with pytest.raises(ValueError, match="obs_layout='hlmdp'"):
            MPPIPolicy.for_env(flat)
    finally:
        flat.close()
