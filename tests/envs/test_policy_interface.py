"""One policy interface: every policy is a Policy, lmdp_policy picks the controller from the env's task
description, and building a MuJoCo policy reads the task from the env without resetting it."""

import gymnasium as gym
import numpy as np
import pytest

import hlmdp  # noqa: F401 - registers the ids
from hlmdp.baselines import MPPIPolicy
from hlmdp.envs.descriptions import GridTask, MuJoCoTask
from hlmdp.evaluate import evaluate, evaluate_vec
from hlmdp.mujoco.scenes import BoxRegion, DiscRegion
from hlmdp.policies import (
    BatchPolicy,
    LMDPPolicy,
    MuJoCoLMDPPolicy,
    Policy,
    QLearningPolicy,
    RandomPolicy,
    lmdp_policy,
)


def test_every_policy_is_a_policy_and_evaluate_takes_nothing_else():
    env = gym.make("hlmdp/FourRooms-v0")
    grid = lmdp_policy(env, seed=0)
    assert isinstance(grid, LMDPPolicy) and isinstance(grid, BatchPolicy)
    assert isinstance(QLearningPolicy(np.zeros((3, 2))), BatchPolicy)
    assert isinstance(RandomPolicy(env.action_space), BatchPolicy)
    assert issubclass(MuJoCoLMDPPolicy, Policy) and issubclass(MPPIPolicy, Policy)
    assert not issubclass(MuJoCoLMDPPolicy, BatchPolicy)

    class Acts:  # acts, but is no Policy
        def reset(self, seed=None):
            pass

        def act(self, obs):
            return 0

    with pytest.raises(TypeError, match=r"must be a hlmdp\.policies\.Policy"):
        evaluate(env, Acts(), episodes=1, seeds=1)
    with pytest.raises(TypeError, match=r"factory's result must be a hlmdp\.policies\.Policy"):
        evaluate(env, lambda e, s: Acts(), episodes=1, seeds=1)
    env.close()


def test_evaluate_vec_needs_a_batch_policy():
    pol = MuJoCoLMDPPolicy.for_env("hlmdp/PointMassOpenMacro-v0", seed=0)
    with pytest.raises(TypeError, match=r"not a hlmdp\.policies\.BatchPolicy"):
        evaluate_vec("hlmdp/PointMassOpenMacro-v0", pol, episodes=1, num_envs=1)


def test_lmdp_policy_dispatches_on_the_task_description():
    grid, mj = gym.make("hlmdp/FourRooms-v0"), gym.make("hlmdp/PointMassOpenMacro-v0")
    assert isinstance(grid.unwrapped.task_description(), GridTask)
    assert isinstance(mj.unwrapped.task_description(), MuJoCoTask)
    assert type(lmdp_policy(grid)) is LMDPPolicy
    assert type(lmdp_policy(mj)) is MuJoCoLMDPPolicy
    with pytest.raises(ValueError, match=r"needs a grid env.*lmdp_policy"):
        LMDPPolicy.for_env(mj)  # never an unrelated class
    with pytest.raises(ValueError, match="takes no model / temperature"):
        lmdp_policy(mj, model="embedded")
    grid.close()
    mj.close()


def test_for_env_reads_the_task_without_resetting_the_env():
    env = gym.make("hlmdp/PointMassFourRoomsMacro-v0")
    env.reset(seed=5)
    base = env.unwrapped
    qpos, rng_state = base.data.qpos.copy(), base.np_random.bit_generator.state
    pol = MuJoCoLMDPPolicy.for_env(env, options={"goal": "corner_bl"}, seed=0)
    np.testing.assert_array_equal(base.data.qpos, qpos)  # the episode goes on where it was
    assert base.np_random.bit_generator.state == rng_state  # and the env's random stream is untouched
    assert pol.region == base.scene.tasks["corner_bl"] == base.task_description().region  # the task is set
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['speed'\]"):
        MuJoCoLMDPPolicy.for_env(env, options={"speed": 1})
    env.close()


def test_each_env_describes_its_own_task():
    pm = gym.make("hlmdp/PointMassOpen-v0", goal_box=((0.0, 0.0), (0.1, 0.1))).unwrapped
    t = pm.task_description()
    assert t == MuJoCoTask("point_mass_open", False, region=BoxRegion((0.0, 0.0), (0.1, 0.1), "goal box"))
    r = gym.make("hlmdp/Reacher3Macro-v0").unwrapped.task_description()
    assert r.region is None and r.radius == 0.05 and r.macro and r.controller == "reacher"
    dmc = gym.make("hlmdp/DMC-point_mass-easy-v0").unwrapped
    d = dmc.task_description()
    assert d.scene == "dmc_point_mass" and d.executor == "receding" and d.local
    assert isinstance(d.region, DiscRegion) and d.region.radius == dmc.reward_bound
    np.testing.assert_array_equal(d.region.pos, dmc.physics.named.model.geom_pos["target", :2])
    reacher = gym.make("hlmdp/DMC-reacher-hard-v0").unwrapped.task_description()
    assert reacher.region is None and reacher.scene == "dmc_reacher" and reacher.radius > 0
    with pytest.raises(ValueError, match="obs_layout='hlmdp'"):
        gym.make("hlmdp/DMC-reacher-easy-v0", obs_layout="flat").unwrapped.task_description()
    with pytest.raises(ValueError, match="either a fixed region or a target radius"):
        MuJoCoTask("reacher2", False)
