"""Policies and baselines refuse observations that are no state: a grid observation 2.7 is not state 2, and
a NaN or infinite observation, Q-table or setting is refused naming it."""

import gymnasium as gym
import numpy as np
import pytest

from hlmdp import policies
from hlmdp.baselines import MPPIPolicy, TaskReward, episode_returns


@pytest.fixture(scope="module")
def four_rooms_policy():
    env = gym.make("hlmdp/FourRooms-v0")
    try:
        yield policies.lmdp_policy(env, seed=0)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("obs", "match"),
    [
        (2.7, r"observation 2\.7 is not a state of this policy \(integer states 0\.\."),
        (np.float64(np.nan), r"observation nan is not a state"),
        (np.inf, r"observation inf is not a state"),
        (-1, r"observation -1 is not a state"),
        ("3", r"observations must be integer states"),
        (True, r"observations must be integer states"),
    ],
)
def test_grid_policies_refuse_observations_that_are_no_state(four_rooms_policy, obs, match):
    with pytest.raises(ValueError, match=match):
        four_rooms_policy.act(obs)
    with pytest.raises(ValueError, match=match):
        policies.QLearningPolicy(np.zeros((5, 4))).act(obs)


def test_grid_policies_still_take_integral_observations(four_rooms_policy):
    assert 0 <= four_rooms_policy.act(np.int64(2)) < 5  # a numpy integer is its state (the action is drawn)
    assert policies.QLearningPolicy(np.eye(5, 4)).act(2.0) == 2  # an integral float is its state
    np.testing.assert_array_equal(policies.QLearningPolicy(np.eye(5, 4)).act_batch(np.array([1, 3])), [1, 3])
    with pytest.raises(ValueError, match=r"observation 1\.5 is not a state"):
        four_rooms_policy.act_batch(np.array([1.5, 2.0]))


def test_q_table_must_be_finite():
    with pytest.raises(ValueError, match="Q must be finite"):
        policies.QLearningPolicy(np.full((5, 4), np.nan))


def test_mppi_and_task_reward_refuse_nan_and_inf():
    with pytest.raises(ValueError, match=r"shaping must be a finite number >= 0, got inf"):
        TaskReward("reacher", bound=0.05, shaping=np.inf)
    with pytest.raises(ValueError, match=r"bound must be a finite number > 0, got inf"):
        TaskReward("reacher", bound=np.inf)
    with pytest.raises(ValueError, match=r"target must be a finite"):
        TaskReward("reacher", bound=0.05, target=(np.nan, 0.0))
    env = gym.make("hlmdp/DMC-reacher-easy-v0")
    try:
        with pytest.raises(ValueError, match=r"temperature must be a finite number >= 0"):
            MPPIPolicy.for_env(env, temperature=np.inf)
        with MPPIPolicy.for_env(env, samples=4, horizon=2, iterations=1) as pol:
            with pytest.raises(ValueError, match=r"observation must be finite, got \[nan"):
                pol.act(np.full(env.observation_space.shape, np.nan))
        with pytest.raises(ValueError, match=r"seeds must be integers >= 0, got 1\.7"):
            episode_returns(env, policies.RandomPolicy(env.action_space), [1.7], max_steps=2)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--episodes", "0"], r"--episodes must be >= 1, got 0"),
        (["--seeds", "-3"], r"--seeds must be >= 1, got -3"),
        (["--train-episodes", "-5"], r"--train-episodes must be >= 1, got -5"),
        (["--seeds", "100000000000000000000"], r"episodes need at least .* use fewer --episodes or --seeds"),
        (["--options", '{"goal": NaN}'], r"--options must hold finite numbers, got NaN"),
        (["--env-kwargs", '{"max_episode_steps": Infinity}'], r"--env-kwargs must hold finite numbers"),
    ],
)
def test_evaluate_flags_are_checked_before_work(capsys, tmp_path, extra, match):
    import re

    from hlmdp.cli import main

    assert main(["evaluate", "hlmdp/FourRooms-v0", "--json", str(tmp_path / "r.json"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert re.search(match, err), err
    assert not (tmp_path / "r.json").exists()
