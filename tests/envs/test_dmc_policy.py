"""The LMDP policy on dm_control's own tasks: graphs of the suite's models, the receding schedule with the
local hold by default, full-episode returns far above random, and planning on log z where z underflows."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("dm_control")

from hlmdp import desirability
from hlmdp.baselines import episode_returns
from hlmdp.mujoco.control import JacobianPD
from hlmdp.mujoco.scenes import DiscRegion
from hlmdp.policies import MuJoCoLMDPPolicy, lmdp_policy


@pytest.mark.parametrize(
    "env_id, scene, floor",
    [
        ("hlmdp/DMC-reacher-easy-v0", "dmc_reacher", 700),
        ("hlmdp/DMC-reacher-hard-v0", "dmc_reacher", 600),
        ("hlmdp/DMC-point_mass-easy-v0", "dmc_point_mass", 600),
    ],
)
def test_for_env_on_every_dm_control_task(env_id, scene, floor):
    env = gym.make(env_id, terminate_on_success=False)
    pol = lmdp_policy(env, seed=0)
    assert isinstance(pol, MuJoCoLMDPPolicy) and pol.graph.name == scene
    assert pol.executor == "receding" and isinstance(pol.local, JacobianPD)
    u = env.unwrapped
    if u.domain == "reacher":
        assert pol.reacher and pol.radius == pytest.approx(u.reward_bound)  # target + finger radius
    else:
        assert isinstance(pol.region, DiscRegion) and pol.region.radius == pytest.approx(u.reward_bound)
    # one full episode on a seed outside the benchmark's range: measured 960-990 (random: 0-50)
    r = episode_returns(env, pol, [77])
    assert r["steps"][0] == 1000 and r["returns"][0] >= floor
    env.close()


def test_own_scenes_keep_greedy_and_no_local_hold():
    pol = MuJoCoLMDPPolicy.for_env("hlmdp/PointMassOpen-v0")
    assert pol.executor == "greedy" and pol.local is None
    with pytest.raises(ValueError, match="physics-step env"):
        MuJoCoLMDPPolicy.for_env("hlmdp/PointMassOpenMacro-v0", local=True)
    with pytest.raises(ValueError, match="radius applies to reachers only"):
        MuJoCoLMDPPolicy.for_env("hlmdp/DMC-point_mass-easy-v0", radius=0.1)
    with pytest.raises(TypeError, match="local must be a bool"):
        MuJoCoLMDPPolicy.for_env("hlmdp/DMC-point_mass-easy-v0", local="yes")


def test_local_hold_off_and_greedy_on_dm_control_still_run():
    env = gym.make("hlmdp/DMC-reacher-easy-v0", terminate_on_success=False)
    pol = MuJoCoLMDPPolicy.for_env(env, executor="greedy", local=False, seed=0)
    assert pol.local is None
    r = episode_returns(env, pol, [78], max_steps=200)
    assert r["steps"][0] == 200
    env.close()


def test_underflowing_z_plans_on_log_z(monkeypatch):
    # every z counts as underflowed: the policy solves in log space and plans on it
    monkeypatch.setattr(desirability, "UNDERFLOW", np.inf)
    env = gym.make("hlmdp/DMC-point_mass-easy-v0", terminate_on_success=False)
    pol = MuJoCoLMDPPolicy.for_env(env, seed=0, local=False)
    obs, _ = env.reset(seed=79)
    pol.act(obs)
    lm = pol.graph.lmdp
    want = lm.log_solve(lm.goal(pol.graph.region_cells(pol.region)))
    np.testing.assert_allclose(pol.log_desirability(), want)
    r = episode_returns(env, pol, [79])
    assert r["returns"][0] > 100  # random: under 1
    env.close()
