"""dm_control's benchmark protocol: full episodes to the suite's time limit, the hard reacher id, env kwargs
through ``hlmdp evaluate``, and the task geometry the policies read (control step, reward bound, target)."""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("dm_control")

from hlmdp import evaluate as ev
from hlmdp.envs.dm_control_env import DMControlEnv
from hlmdp.envs.registry import DMC_ENV_IDS

IDS = sorted(DMC_ENV_IDS)


def test_hard_reacher_is_registered():
    assert "hlmdp/DMC-reacher-hard-v0" in IDS
    env = gym.make("hlmdp/DMC-reacher-hard-v0")
    u = env.unwrapped
    assert (u.domain, u.task) == ("reacher", "hard")
    env.reset(seed=3)
    # dm_control's reward bound is the target radius plus the finger radius (0.015 + 0.01 on hard)
    assert u.reward_bound == pytest.approx(0.025)
    assert u.control_timestep == pytest.approx(0.02)
    np.testing.assert_allclose(u.target_xy, env.unwrapped.physics.named.data.geom_xpos["target", :2])
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_terminate_on_success_false_runs_to_the_time_limit(env_id):
    env = gym.make(env_id, terminate_on_success=False)
    assert env.unwrapped.terminate_on_success is False
    env.reset(seed=0)
    phys = env.unwrapped.physics
    steps, hits = 0, 0
    while True:
        # park the effector on the target every step: reward 1, success flagged, but no termination
        if env.unwrapped.domain == "reacher":
            phys.data.qvel[:] = 0
        elif env.unwrapped.domain in ("pendulum", "cartpole", "acrobot"):  # upright, centred, at rest
            phys.data.qpos[:] = 0
            phys.data.qvel[:] = 0
        else:
            phys.data.qpos[:] = phys.named.model.geom_pos["target", :2]
            phys.data.qvel[:] = 0
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        steps += 1
        hits += bool(info["success"])
        assert not term
        if trunc:
            break
    assert steps == 1000  # dm_control's 20 s at 0.02 s per step (cartpole, acrobot: 10 s at 0.01 s)
    if env.unwrapped.domain != "reacher":
        assert hits == 1000
    env.close()


def test_terminate_on_success_default_and_validation():
    env = DMControlEnv("point_mass", "easy")
    assert env.terminate_on_success
    env.reset(seed=0)
    env.physics.data.qpos[:] = 0.0
    env.physics.data.qvel[:] = 0.0
    _, r, term, trunc, info = env.step(np.zeros(2))
    assert r > 1 - 1e-6 and term and info["success"] and not trunc
    env.close()
    with pytest.raises(TypeError, match="terminate_on_success"):
        DMControlEnv("reacher", "easy", terminate_on_success="no")


def test_evaluate_cli_passes_env_kwargs(tmp_path, capsys):
    p = argparse.ArgumentParser()
    ev.add_arguments(p)
    out = tmp_path / "r.json"
    argv = ["hlmdp/DMC-point_mass-easy-v0", "--policy", "random", "--episodes", "1", "--seeds", "1"]
    kw = ["--env-kwargs", '{"terminate_on_success": false}']
    assert ev.main(p.parse_args([*argv, *kw, "--quiet", "--json", str(out)])) == 0
    res = json.loads(out.read_text())
    assert res["env_kwargs"] == {"terminate_on_success": False}
    assert res["steps"]["mean"] == 1000
    assert ev.main(p.parse_args([*argv, "--env-kwargs", "[1]", "--quiet"])) == 2
    assert "--env-kwargs must be a JSON object" in capsys.readouterr().err
    assert ev.main(p.parse_args([*argv, "--env-kwargs", '{"no_such_kwarg": 1}', "--quiet"])) == 2
