"""Gymnasium conventions: the time limit lives in the registry, ``is_success`` beside ``success``."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import TimeAwareObservation, TimeLimit

import hlmdp.envs  # noqa: F401 - registers the ids
from hlmdp.envs import GridEnv
from hlmdp.envs.grid import ENV_DOMAINS
from hlmdp.envs.mujoco_env import MuJoCoEnv
from hlmdp.envs.registry import GRID_ENV_IDS, MAX_EPISODE_STEPS, MUJOCO_ENV_IDS, MUJOCO_SCENES

STAY = 4  # GridEnv four_rooms action "stay": never reaches the goal from a non-goal start


@pytest.mark.parametrize("env_id", sorted(GRID_ENV_IDS))
def test_grid_registry_limit_is_the_domain_default(env_id):
    domain = GRID_ENV_IDS[env_id]["domain"]
    assert gym.spec(env_id).max_episode_steps == MAX_EPISODE_STEPS[env_id] == ENV_DOMAINS[domain].max_steps


@pytest.mark.parametrize("env_id", sorted(MUJOCO_ENV_IDS))
def test_mujoco_registry_limit_is_the_scene_default(env_id):
    kw = MUJOCO_ENV_IDS[env_id]
    assert kw["scene"] in MUJOCO_SCENES
    direct = MuJoCoEnv(kw["scene"], macro=kw["macro"])  # the scene's own seconds / dt
    assert gym.spec(env_id).max_episode_steps == MAX_EPISODE_STEPS[env_id] == direct.max_steps
    direct.close()


def _run_stay(env, seed=0):
    env.reset(seed=seed)
    n = 0
    while True:
        _, _, terminated, truncated, info = env.step(STAY)
        n += 1
        if terminated or truncated:
            return n, terminated, truncated, info


@pytest.mark.parametrize("limit", [7, 100, 500])
def test_make_max_episode_steps_shortens_and_lengthens(limit):
    env = gym.make("hlmdp/FourRooms-v0", max_episode_steps=limit)
    assert any(isinstance(w, TimeLimit) for w in _wrappers(env))
    n, terminated, truncated, info = _run_stay(env)
    assert (n, terminated, truncated) == (limit, False, True)
    assert info["steps"] == limit


def test_default_length_unchanged_made_and_direct():
    made = _run_stay(gym.make("hlmdp/FourRooms-v0"))
    direct = _run_stay(GridEnv("four_rooms"))
    assert made[:3] == direct[:3] == (100, False, True)


def test_no_time_limit_without_the_wrapper():
    env = GridEnv("four_rooms", max_steps=None)
    env.reset(seed=0)
    for _ in range(2000):
        _, _, terminated, truncated, _ = env.step(STAY)
        assert not (terminated or truncated)


def test_time_aware_observation_reads_the_registered_limit():
    env = TimeAwareObservation(gym.make("hlmdp/FourRooms-v0"))
    obs, _ = env.reset(seed=0)
    assert obs[-1] == 0 and env.observation_space.high[-1] == 100
    for _ in range(3):
        obs, *_ = env.step(STAY)
    assert obs[-1] == 3


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


@pytest.mark.parametrize(
    "bad, err", [(0, ValueError), (-3, ValueError), ("forever", ValueError), (2.5, TypeError)]
)
def test_bad_max_steps(bad, err):
    with pytest.raises(err, match="max_steps must be"):
        GridEnv("four_rooms", max_steps=bad)
    with pytest.raises(err, match="max_steps must be"):
        MuJoCoEnv("point_mass_open", max_steps=bad)


def test_is_success_beside_success_grid():
    env = gym.make("hlmdp/FourRooms-v0")
    _, info = env.reset(seed=0, options={"start": (9, 10)})
    assert info["is_success"] is info["success"] is False
    _, _, terminated, _, info = env.step(1)  # down onto the goal (10, 10)
    assert terminated and info["is_success"] is info["success"] is True


def test_is_success_beside_success_mujoco():
    env = gym.make("hlmdp/PointMassOpenMacro-v0")
    _, info = env.reset(seed=0)
    assert info["is_success"] is False
    rng = np.random.default_rng(0)
    for _ in range(5):
        _, _, terminated, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        assert info["is_success"] == info["success"] == terminated
    env.close()
