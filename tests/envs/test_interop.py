"""What users hold, taken as it is: evaluate() runs stable-baselines3-style models, plain obs -> action
functions and (env, seed) factories, told apart by type and signature; a wrong kind is a TypeError naming
the wrappers. The real stable-baselines3 runs here only where it is installed (a stand-in elsewhere)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hlmdp  # noqa: F401 - registers the ids
from hlmdp.evaluate import evaluate
from hlmdp.policies import (
    FunctionPolicy,
    PolicyFactory,
    PredictModel,
    PredictPolicy,
    QLearningPolicy,
    as_policy,
    to_action,
)

GRID = "hlmdp/FourRooms-v0"


class StandIn:
    """stable-baselines3's predict contract: (action, state), the action a 0-d int64 array for a Discrete
    space; it records whether it was asked for its deterministic action."""

    def __init__(self, q: QLearningPolicy) -> None:
        self.q, self.calls = q, []

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        self.calls.append(deterministic)
        return np.array(self.q.act(observation), dtype=np.int64), state


@pytest.fixture(scope="module")
def q_policy() -> QLearningPolicy:
    env = gym.make(GRID)
    q = QLearningPolicy.train(env, episodes=300, seed=0)  # greedy: a deterministic function of obs
    env.close()
    return q


def _same(a: dict, b: dict) -> None:
    for m in ("success", "return", "steps"):
        np.testing.assert_array_equal(a[m]["per_episode"], b[m]["per_episode"])


def test_evaluate_takes_an_sb3_style_model_and_its_predict(q_policy):
    ref = evaluate(GRID, q_policy, episodes=3, seeds=2)
    model = StandIn(q_policy)
    assert isinstance(model, PredictModel)
    _same(evaluate(GRID, model, episodes=3, seeds=2), ref)
    assert model.calls and all(model.calls)  # always its deterministic action
    _same(evaluate(GRID, model.predict, episodes=3, seeds=2), ref)  # the bound method: not a factory
    assert isinstance(as_policy(model), PredictPolicy)


def test_evaluate_takes_a_plain_function_and_a_factory(q_policy):
    ref = evaluate(GRID, q_policy, episodes=3, seeds=2)
    _same(evaluate(GRID, lambda obs: q_policy.act(obs), episodes=3, seeds=2), ref)
    _same(evaluate(GRID, lambda obs: float(q_policy.act(obs)), episodes=3, seeds=2), ref)  # 2.0 -> 2
    _same(evaluate(GRID, lambda env, seed: q_policy, episodes=3, seeds=2), ref)  # two arguments: a factory
    _same(evaluate(GRID, PolicyFactory(lambda env, seed: StandIn(q_policy)), episodes=3, seeds=2), ref)

    def with_default(obs, scale=1):  # one *required* positional argument: obs -> action
        return q_policy.act(obs) * scale

    _same(evaluate(GRID, with_default, episodes=3, seeds=2), ref)
    _same(evaluate(GRID, FunctionPolicy(lambda *a: q_policy.act(a[0])), episodes=3, seeds=2), ref)


def test_what_is_no_policy_is_a_type_error_naming_the_wrappers():
    wrap = r"FunctionPolicy\(fn\).*PolicyFactory\(fn\)"
    with pytest.raises(TypeError, match=wrap):
        evaluate(GRID, lambda *a: 0, episodes=1, seeds=1)  # unreadable: never guessed
    with pytest.raises(TypeError, match=rf"3 required positional arguments: wrap it as .*{wrap}"):
        evaluate(GRID, lambda a, b, c: 0, episodes=1, seeds=1)
    with pytest.raises(TypeError, match=r"the class QLearningPolicy: pass an instance"):
        evaluate(GRID, QLearningPolicy, episodes=1, seeds=1)
    with pytest.raises(TypeError, match=r"predict\(obs, deterministic=\.\.\.\).*got int"):
        evaluate(GRID, 3, episodes=1, seeds=1)
    with pytest.raises(TypeError, match=r"factory's result must be .*got a function of 2"):
        evaluate(GRID, lambda env, seed: lambda e, s: 0, episodes=1, seeds=1)
    with pytest.raises(TypeError, match=r"predict must return \(action, state\)"):
        PredictPolicy(lambda obs, deterministic=True: 1).act(0)


def test_actions_are_converted_to_the_action_space():
    d, box = gym.spaces.Discrete(4), gym.spaces.Box(-1, 1, (2,), dtype=np.float32)
    assert to_action(np.array(3, dtype=np.int64), d) == 3 and type(to_action(np.float64(2.0), d)) is int
    with pytest.raises(ValueError, match="one integer"):
        to_action(2.5, d)
    with pytest.raises(ValueError, match="one integer"):
        to_action([1, 2], d)
    a = to_action([[0.5, -0.5]], box)  # a batch of one, as predict returns on a vectorised observation
    assert a.shape == (2,) and a.dtype == np.float32
    with pytest.raises(ValueError, match=r"\(2,\) entries"):
        to_action([1.0, 2.0, 3.0], box)


def test_a_box_env_takes_a_function_returning_lists():
    env_id = "hlmdp/PointMassOpenMacro-v0"
    env = gym.make(env_id)
    nu = env.action_space.shape[0]
    env.close()
    res = evaluate(env_id, lambda obs: [[0.0] * nu], episodes=1, seeds=1, max_steps=3)  # (1, nu) -> (nu,)
    assert res["steps"]["mean"] == 3


def test_real_stable_baselines3_when_installed():
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.PPO("MlpPolicy", gym.make(GRID), n_steps=64, seed=0)  # untrained: the adapter is tested
    res = evaluate(GRID, model, episodes=1, seeds=1, max_steps=5)  # predict returns 0-d int64 arrays
    assert res["steps"]["mean"] >= 1
