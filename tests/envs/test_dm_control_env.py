import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hlmdp.envs.dm_control_env import DMControlEnv
from hlmdp.evaluate import evaluate
from hlmdp.policies import RandomPolicy


@pytest.mark.parametrize("domain", ["reacher", "point_mass"])
def test_check_env_and_layout(domain):
    env = DMControlEnv(domain, "easy")
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    n = env.physics.model.nq
    assert obs.shape == ((2 * n + 2) if domain == "reacher" else 2 * n,)
    np.testing.assert_array_equal(obs[:n], env.physics.data.qpos)
    if domain == "reacher":
        np.testing.assert_allclose(obs[-2:], env.physics.named.data.geom_xpos["target", :2])
    assert info == {"success": False, "is_success": False}
    env.close()


def test_seeded_reset_is_deterministic_and_success_is_dm_reward():
    env = DMControlEnv("reacher", "easy", obs_layout="flat")
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # put the fingertip on the target: dm_control's reward is 1 and the episode terminates with success
    env.reset(seed=7)
    phys = env.physics
    target = phys.named.model.geom_pos["target", :2].copy()
    best, best_d = None, np.inf
    for s in np.linspace(-np.pi, np.pi, 181):
        for w in np.linspace(-2.8, 2.8, 113):
            phys.data.qpos[:] = (s, w)
            phys.forward()
            dd = np.linalg.norm(phys.named.data.geom_xpos["finger", :2] - target)
            if dd < best_d:
                best, best_d = (s, w), dd
    phys.data.qpos[:] = best
    phys.data.qvel[:] = 0
    _, r, terminated, truncated, info = env.step(np.zeros(2))
    assert r == 1.0 and terminated and info["success"] and not truncated
    env.close()


def test_render_and_harness():
    env = DMControlEnv("point_mass", "easy", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 0
    res = evaluate(env, RandomPolicy(env.action_space), episodes=1, seeds=1, max_steps=20)
    assert res["steps"]["mean"] == 20
    env.close()


def test_bad_task():
    with pytest.raises(ValueError, match="unknown dm_control task reacher-impossible"):
        DMControlEnv("reacher", "impossible")
    with pytest.raises(ValueError, match="obs_layout"):
        DMControlEnv("reacher", "easy", obs_layout="xyz")
