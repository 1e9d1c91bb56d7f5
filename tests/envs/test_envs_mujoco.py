"""The MuJoCo gymnasium envs (hlmdp/envs/mujoco_env.py) and the MuJoCo LMDP policy (hlmdp/policies/mujoco.py).

check_env over every id runs in test_envs_registry.py; here: layouts, determinism, the macro-step, the
reacher2 <-> dm_control equivalence, bad options, and the LMDP policy against random.
"""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hlmdp  # noqa: F401 - registers the ids
from hlmdp.envs import MUJOCO_ENV_IDS
from hlmdp.envs.cell_action_env import CellActionEnv
from hlmdp.envs.mujoco_env import MuJoCoEnv
from hlmdp.evaluate import evaluate
from hlmdp.policies import MuJoCoLMDPPolicy, QLearningPolicy, RandomPolicy, lmdp_policy

SCENES = ["point_mass_four_rooms", "point_mass_open", "reacher2", "reacher3"]


def test_ids_and_flavours():
    assert len(MUJOCO_ENV_IDS) == 8
    phys_env, mac_env = gym.make("hlmdp/Reacher2-v0"), gym.make("hlmdp/Reacher2Macro-v0")
    phys, mac = phys_env.unwrapped, mac_env.unwrapped
    assert (phys.macro, mac.macro) == (False, True)
    assert phys.dt == pytest.approx(0.02) and mac.dt == pytest.approx(35 * 0.02)
    # dm_control's 20 s limit, registered as max_episode_steps (the made env has no cap of its own)
    assert (phys_env.spec.max_episode_steps, mac_env.spec.max_episode_steps) == (1000, 28)
    assert phys.max_steps is None and mac.max_steps is None
    assert phys.metadata["render_fps"] == 50 and mac.metadata["render_fps"] == 1


@pytest.mark.parametrize("scene", SCENES)
def test_layout_and_determinism_under_a_seed(scene):
    def run(seed):
        env = MuJoCoEnv(scene, macro=True)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(4):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            out.append(obs)
            assert r == pytest.approx(-env.dt)
            assert info["success"] == term == bool(env.region.contains(env.model, env.data.qpos)[0])
            if term or trunc:
                break
        return env, np.array(out)

    env, a = run(3)
    _, b = run(3)
    _, c = run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0], c[0])
    nq = env.model.nq
    obs = a[-1]
    np.testing.assert_array_equal(obs[:nq], env.data.qpos)
    np.testing.assert_array_equal(obs[nq : 2 * nq], env.data.qvel)
    if env.kind == "reacher":
        assert obs.shape == (2 * nq + 2,)
        mujoco.mj_forward(env.model, env.data)
        np.testing.assert_allclose(obs[-2:], env.data.geom_xpos[env._target_gid, :2])
    else:
        assert obs.shape == (4,)


def test_macro_step_is_hold_then_brake_physics_steps():
    mac, phys = MuJoCoEnv("point_mass_four_rooms", macro=True), MuJoCoEnv("point_mass_four_rooms")
    opts = {"start": (-0.2, -0.2)}
    a, _ = mac.reset(seed=0, options=opts)
    b, _ = phys.reset(seed=0, options=opts)
    np.testing.assert_array_equal(a, b)
    u = np.array([0.7, -0.3], dtype=np.float32)
    a, *_ = mac.step(u)
    for k in range(mac.hold + mac.brake):
        b, *_ = phys.step(u if k < mac.hold else np.zeros(2, np.float32))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert np.abs(a[:2] - (-0.2)).max() > 0.01  # it did move


def test_reacher2_runs_the_same_physics_as_dm_control():
    from hlmdp.envs.dm_control_env import DMControlEnv

    dmc = DMControlEnv("reacher", "easy", obs_layout="hlmdp")
    d_obs, _ = dmc.reset(seed=5)
    env = MuJoCoEnv("reacher2")
    obs, _ = env.reset(seed=0, options={"target": d_obs[4:], "start": d_obs[:2]})
    env.data.qvel[:] = d_obs[2:4]  # dm_control starts at rest too; copy to be exact
    obs = env._obs()
    np.testing.assert_allclose(obs, d_obs, rtol=0, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(100):
        u = rng.uniform(-1, 1, 2)
        d_obs, *_ = dmc.step(u)
        obs, *_ = env.step(u)
    np.testing.assert_allclose(obs, d_obs, rtol=0, atol=1e-9)
    dmc.close()


def test_success_is_judged_on_the_true_state_and_or_goals():
    env = MuJoCoEnv("point_mass_open", goal=["corner", "corner_bl"])
    # start just outside the bottom-left box and push into it
    env.reset(seed=0, options={"start": (-0.3 + 3 * 0.024 + 0.01, -0.25)})
    for _ in range(100):
        obs, _, term, trunc, info = env.step(np.array([-1.0, 0.0], np.float32))
        if term:
            break
    assert term and info["success"] and not trunc
    assert obs[0] <= -0.3 + 3 * 0.024
    env.reset(seed=0, options={"goal": "corner", "start": (0.25, 0.0)})
    for _ in range(300):
        obs, _, term, trunc, info = env.step(np.array([0.0, 1.0], np.float32))
        if term:
            break
    assert term and obs[1] >= 0.3 - 3 * 0.024


@pytest.mark.parametrize(
    "scene, options, match",
    [
        ("point_mass_four_rooms", {"goal": "kitchen"}, "unknown goal"),
        ("point_mass_four_rooms", {"goals": "corner"}, "unknown reset option"),
        ("point_mass_four_rooms", {"goal_box": ((-0.01, -0.05), (0.01, 0.05))}, "inside a wall"),
        ("point_mass_four_rooms", {"goal_box": ((0.2, 0.2), (0.4, 0.4))}, "inside the arena"),
        ("point_mass_four_rooms", {"goal_box": "corner"}, "goal_box must be"),
        ("point_mass_four_rooms", {"start": (0.0, -0.05)}, "in a wall"),
        ("point_mass_four_rooms", {"start": (0.28, 0.28)}, "already in the goal"),
        ("reacher2", {"target": (0.5, 0.0)}, "out of the fingertip's reach"),
        ("reacher2", {"target": "nowhere"}, "target must be"),
        ("reacher2", {"goal": "target", "target": (0.1, 0.1)}, "not both"),
        ("reacher2", {"radius": -1.0}, "radius must be"),
        ("reacher3", {"start": (0.0, 3.0, 0.0)}, "joint range"),
    ],
)
def test_bad_options_raise(scene, options, match):
    env = MuJoCoEnv(scene)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_bad_construction_and_actions():
    with pytest.raises(ValueError, match="unknown scene"):
        MuJoCoEnv("cartpole")
    env = MuJoCoEnv("reacher3")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))


def test_lmdp_policy_beats_random_on_four_rooms_macro():
    env_id = "hlmdp/PointMassFourRoomsMacro-v0"
    lmdp = evaluate(env_id, lambda env, seed: lmdp_policy(env, seed=seed), episodes=10, seeds=2)
    rand = evaluate(env_id, lambda env, seed: RandomPolicy(env.action_space), episodes=10, seeds=2)
    # measured: LMDP 1.00 (13 macro-steps), random 0.05 (50-step limit)
    assert lmdp["success"]["mean"] >= 0.9
    assert rand["success"]["mean"] <= 0.3
    assert lmdp["steps"]["mean"] < 0.5 * rand["steps"]["mean"]
    again = evaluate(env_id, lambda env, seed: lmdp_policy(env, seed=seed), episodes=3, seeds=[1])
    np.testing.assert_array_equal(again["steps"]["per_episode"][0], lmdp["steps"]["per_episode"][1, :3])


def test_lmdp_policy_on_physics_steps_and_dm_control_reacher():
    # one physics step per act, the policy keeping its own macro-step schedule
    pm = evaluate(
        "hlmdp/PointMassFourRooms-v0",
        lambda env, seed: lmdp_policy(env, seed=seed),
        episodes=4,
        seeds=1,
    )
    assert pm["success"]["mean"] == 1.0
    # dm_control's reacher: the target is read from the observation, dm_control's reward decides success
    dmc = evaluate(
        "hlmdp/DMC-reacher-easy-v0", lambda env, seed: lmdp_policy(env, seed=seed), episodes=4, seeds=1
    )
    assert dmc["success"]["mean"] >= 0.75  # measured 1.0 over 20 episodes; random 0.5


def test_policy_validation():
    env = gym.make("hlmdp/PointMassOpenMacro-v0")
    with pytest.raises(ValueError, match="unknown executor"):
        lmdp_policy(env, executor="teleport")
    pol = lmdp_policy(env, options={"goal": "corner_bl"})
    assert isinstance(pol, MuJoCoLMDPPolicy)
    with pytest.raises(ValueError, match="observation must have shape"):
        pol.act(np.zeros(6))
    with pytest.raises(ValueError, match="apply to the MuJoCo envs only"):
        lmdp_policy("hlmdp/FourRooms-v0", executor="greedy")
    with pytest.raises(ValueError, match="take no options"):
        lmdp_policy("hlmdp/DMC-reacher-easy-v0", options={"target": (0.1, 0.1)})


@pytest.mark.parametrize("executor", ["resample", "target", "replay"])
def test_other_executors_reach_the_goal(executor):
    res = evaluate(
        "hlmdp/PointMassOpenMacro-v0",
        lambda env, seed: lmdp_policy(env, seed=seed, executor=executor),
        episodes=5,
        seeds=1,
    )
    assert res["success"]["mean"] >= 0.8


def test_cell_action_env_trains_tabular_q():
    from hlmdp.mujoco.discretise import discretise

    graph = discretise("point_mass_open")
    env = CellActionEnv(MuJoCoEnv("point_mass_open", macro=True, max_steps=30), graph)
    assert env.observation_space.n == graph.n and env.action_space.n == 9
    obs, _ = env.reset(seed=0)
    assert obs == graph.locate(env.unwrapped.data.qpos[None])[0]
    q = QLearningPolicy.train(env, episodes=5, seed=0)
    assert q.Q.shape == (graph.n, 9) and q.curve.shape == (5,)


def test_render_and_close_free_the_renderer():
    env = MuJoCoEnv("reacher2", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0, options={"goal": "target_b"})
    img = env.render()
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 0
    env.close()
    assert env._renderer is None
    with pytest.warns(UserWarning, match="render_mode=None"):
        assert MuJoCoEnv("reacher2").render() is None


def test_reacher_policy_solves_each_observed_target_zero_shot():
    pol = lmdp_policy("hlmdp/Reacher2Macro-v0", seed=0)
    res = evaluate("hlmdp/Reacher2Macro-v0", pol, episodes=6, seeds=[0])
    assert res["success"]["mean"] >= 5 / 6  # measured 1.0 over 60 episodes (random 0.29)
    assert len(pol._tasks) == 6  # one solved task per episode's random target


def _evaluate_cli(tmp_path, *argv):
    import argparse
    import json

    from hlmdp import evaluate as ev

    p = argparse.ArgumentParser()
    ev.add_arguments(p)
    out = tmp_path / f"r{len(list(tmp_path.iterdir()))}.json"
    rc = ev.main(p.parse_args([*argv, "--quiet", "--json", str(out)]))
    return rc, (json.loads(out.read_text()) if rc == 0 else None)


def test_evaluate_cli_qlearning_on_a_mujoco_id_runs_tabular_q_over_cells(tmp_path):
    argv = ["hlmdp/PointMassOpenMacro-v0", "--policy", "qlearning", "--episodes", "4", "--seeds", "2"]
    rc, res = _evaluate_cli(tmp_path, *argv, "--train-episodes", "20")
    assert rc == 0 and res["tabular"] == "CellActionEnv"
    steps, ok = np.array(res["steps"]["per_episode"]), np.array(res["success"]["per_episode"], bool)
    assert steps.shape == (2, 4)
    # a failure runs to the macro-step env's 50-step limit; a success ends earlier; return = -0.5 s a step
    assert np.all(steps[~ok] == 50) and np.all(steps[ok] < 50)
    np.testing.assert_allclose(res["return"]["per_episode"], -0.5 * steps)
    _, again = _evaluate_cli(tmp_path, *argv, "--train-episodes", "20")
    assert again["steps"]["per_episode"] == res["steps"]["per_episode"]  # seeded
    # a reacher with a fixed target is a table over cells too
    rc, res = _evaluate_cli(
        tmp_path, "hlmdp/Reacher2Macro-v0", "--policy", "qlearning", "--options", '{"goal": "target"}',
        "--episodes", "2", "--seeds", "1", "--train-episodes", "5",
    )  # fmt: skip
    assert rc == 0 and res["options"] == {"goal": "target"}


@pytest.mark.parametrize(
    "env_id, options, match",
    [
        ("hlmdp/PointMassOpen-v0", None, r"needs the macro-step env \(hlmdp/PointMassOpenMacro-v0\)"),
        ("hlmdp/Reacher3Macro-v0", None, "cannot serve reacher3's random targets"),
        ("hlmdp/DMC-point_mass-easy-v0", None, "not DMControlEnv"),
    ],
)
def test_tabular_q_is_refused_where_cells_cannot_hold_the_policy(tmp_path, capsys, env_id, options, match):
    env = gym.make(env_id)
    with pytest.raises(ValueError, match=match):
        CellActionEnv.for_env(env, options=options)
    env.close()
    rc, _ = _evaluate_cli(tmp_path, env_id, "--policy", "qlearning", "--episodes", "1", "--seeds", "1")
    assert rc == 2
    assert "hlmdp evaluate: tabular Q over graph cells" in capsys.readouterr().err


def test_evaluate_cli_bad_options(tmp_path, capsys):
    rc, _ = _evaluate_cli(tmp_path, "hlmdp/PointMassOpenMacro-v0", "--options", "[1]")
    assert rc == 2 and "--options must be a JSON object" in capsys.readouterr().err
    rc, _ = _evaluate_cli(tmp_path, "hlmdp/PointMassOpenMacro-v0", "--options", '{"goal": "kitchen"}')
    assert rc == 2 and "unknown goal 'kitchen'" in capsys.readouterr().err


def test_render_flags_off_by_default_match_render_frames():
    from hlmdp.mujoco.render import render_frames

    opts = {"start": (-0.2, 0.1)}
    imgs = {}
    for sh in (False, True):
        env = MuJoCoEnv("point_mass_four_rooms", render_mode="rgb_array", width=96, height=72, shadows=sh,
                        reflections=sh)  # fmt: skip
        env.reset(seed=0, options=opts)
        imgs[sh] = env.render()
        env.render()  # a second frame from the same renderer
        env.close()
    frame = render_frames(MuJoCoEnv("point_mass_four_rooms").model, np.array([opts["start"]]), width=96,
                          height=72)[0]  # fmt: skip
    np.testing.assert_array_equal(imgs[False], frame)
    assert np.abs(imgs[True].astype(int) - imgs[False]).sum() > 0  # the flags do change the picture


def test_mujoco_env_builds_the_scene_subclass_and_sets_tasks_publicly():
    from hlmdp.envs.mujoco_env import PointMassEnv, ReacherEnv

    pm, r = MuJoCoEnv("point_mass_open"), MuJoCoEnv("reacher2", target=(0.1, 0.1))
    assert type(pm) is PointMassEnv and type(r) is ReacherEnv and isinstance(r, MuJoCoEnv)
    assert type(gym.make("hlmdp/Reacher3Macro-v0").unwrapped) is ReacherEnv
    r.set_task({"goal": "target_b"})  # the task alone, no reset
    assert r.region.pos == (-0.15, -0.05) and not r.random_target
    pm.set_task({"goal_box": ((0.1, 0.1), (0.2, 0.2))})
    assert pm.region.label == "goal box"
    with pytest.raises(ValueError, match="unknown point_mass scene 'reacher2'"):
        PointMassEnv("reacher2")
