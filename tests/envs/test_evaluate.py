import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from hlmdp.evaluate import evaluate, format_table
from hlmdp.policies import QLearningPolicy, RandomPolicy


class Line(gym.Env):
    """A 1-D line of n cells: action 1 moves right, 0 left; the right end is the goal."""

    metadata = {"render_modes": [], "render_fps": 4}

    def __init__(self, n=6, limit=50):
        self.n, self.limit = n, limit
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s, self.t = int(self.np_random.integers(self.n - 1)), 0
        return self.s, {}

    def step(self, a):
        self.s = int(np.clip(self.s + (1 if a == 1 else -1), 0, self.n - 1))
        self.t += 1
        done = self.s == self.n - 1
        return self.s, -1.0, done, self.t >= self.limit and not done, {"success": done}


def test_evaluate_random_is_deterministic_and_has_spread():
    env = Line()
    a = evaluate(env, RandomPolicy(env.action_space), episodes=5, seeds=3)
    b = evaluate(env, RandomPolicy(env.action_space), episodes=5, seeds=3)
    assert a["steps"]["per_episode"].tolist() == b["steps"]["per_episode"].tolist()
    assert a["steps"]["per_episode"].shape == (3, 5)
    assert a["return"]["mean"] == pytest.approx(-a["steps"]["mean"])
    assert a["success"]["mean"] == pytest.approx(np.mean(a["success"]["per_episode"]))
    assert "success" in format_table("random", a)


def test_qlearning_beats_random_through_env_api():
    env = Line()
    q = QLearningPolicy.train(env, episodes=200, seed=0)
    res = evaluate(env, q, episodes=10, seeds=2)
    rnd = evaluate(env, RandomPolicy(env.action_space), episodes=10, seeds=2)
    assert res["success"]["mean"] == 1.0
    assert res["steps"]["mean"] <= 5.0  # at most n - 1 moves from any start
    assert rnd["steps"]["mean"] > res["steps"]["mean"]
    assert q.curve[:10].mean() > q.curve[-10:].mean()


def test_bad_arguments():
    env = Line()
    with pytest.raises(ValueError, match="episodes must be a positive int"):
        evaluate(env, RandomPolicy(env.action_space), episodes=0)
    with pytest.raises(TypeError, match="env must be an environment id"):
        evaluate(42, RandomPolicy(env.action_space))
    box = gym.make("Pendulum-v1")
    with pytest.raises(TypeError, match="Discrete observation"):
        QLearningPolicy.train(box, episodes=1)


def test_lmdp_policy_in_grid_env_matches_its_own_prediction():
    import gymnasium as gym

    import hlmdp  # noqa: F401 - registers the ids
    from hlmdp.policies import LMDPPolicy

    env = gym.make("hlmdp/FourRooms-v0")
    options = {"goals": [(0, 0)]}
    for model in ("thesis", "embedded"):
        pol = LMDPPolicy.for_env("hlmdp/FourRooms-v0", model=model, options=options)
        p_success, e_steps = pol.predicted_success(env.spec.max_episode_steps)
        res = evaluate(env, pol, episodes=150, seeds=2, options=options)
        n = 300
        se = np.sqrt(max(p_success * (1 - p_success), 1e-4) / n)
        assert abs(res["success"]["mean"] - p_success) < 4 * se + 1e-9, (
            model,
            res["success"]["mean"],
            p_success,
        )
        sd_steps = res["steps"]["per_episode"].std()
        assert abs(res["steps"]["mean"] - e_steps) < 4 * sd_steps / np.sqrt(n), (
            model,
            res["steps"]["mean"],
            e_steps,
        )
    rnd = evaluate(env, RandomPolicy(env.action_space), episodes=50, seeds=2, options=options)
    assert rnd["steps"]["mean"] > res["steps"]["mean"]
    with pytest.raises(ValueError, match="model must be"):
        LMDPPolicy.for_env("hlmdp/FourRooms-v0", model="magic")


def test_factory_sees_the_evaluation_task_from_the_first_seed():
    import hlmdp  # noqa: F401
    from hlmdp.policies import LMDPPolicy

    res = evaluate(
        "hlmdp/FourRooms-v0",
        lambda env, seed: LMDPPolicy.for_env(env, seed=seed),
        episodes=10,
        seeds=3,
        options={"goals": [(0, 0)]},
    )
    assert res["success"]["per_seed"].tolist() == [1.0, 1.0, 1.0]


def test_policy_and_harness_validation():
    env = Line()
    with pytest.raises(ValueError, match="seeds must be >= 0"):
        evaluate(env, RandomPolicy(env.action_space), seeds=[-1])
    with pytest.raises(ValueError, match="max_steps must be a positive int"):
        evaluate(env, RandomPolicy(env.action_space), max_steps=0)
    assert evaluate(env, RandomPolicy(env.action_space), episodes=1, seeds=np.int64(2))["seeds"] == [0, 1]
    with pytest.raises(ValueError, match="episodes must be an int >= 0"):
        QLearningPolicy.train(env, episodes=-1)
    with pytest.raises(ValueError, match="gamma must be in"):
        QLearningPolicy.train(env, episodes=1, gamma=3)
    q = QLearningPolicy.train(env, episodes=2, seed=0)
    with pytest.raises(ValueError, match="observation 500 is not a state"):
        q.act(500)


def test_evaluate_vec_matches_prediction_and_is_deterministic():
    import hlmdp  # noqa: F401
    from hlmdp.evaluate import evaluate_vec
    from hlmdp.policies import LMDPPolicy

    opts = {"goals": [(0, 0)]}
    pol = LMDPPolicy.for_env("hlmdp/FourRooms-v0", options=opts)
    _, e_steps = pol.predicted_success(100)
    a = evaluate_vec("hlmdp/FourRooms-v0", pol, episodes=400, num_envs=8, seed=3, options=opts)
    b = evaluate_vec("hlmdp/FourRooms-v0", pol, episodes=400, num_envs=8, seed=3, options=opts)
    assert a["steps"]["per_episode"].tolist() == b["steps"]["per_episode"].tolist()
    assert a["success"]["mean"] == 1.0
    assert abs(a["steps"]["mean"] - e_steps) < 4 * a["steps"]["sd"] / np.sqrt(400)
    with pytest.raises(TypeError, match="has no act_batch"):
        evaluate_vec("hlmdp/FourRooms-v0", object())
    with pytest.raises(ValueError, match="num_envs must be a positive int"):
        evaluate_vec("hlmdp/FourRooms-v0", pol, num_envs=0)


def test_act_batch_agrees_with_act():
    env = Line()
    q = QLearningPolicy.train(env, episodes=50, seed=0)
    states = np.arange(env.observation_space.n)
    greedy = {int(s): {q.act(s) for _ in range(20)} for s in states}
    batch = q.act_batch(np.repeat(states, 20)).reshape(len(states), 20)
    for s in states:
        assert set(batch[s].tolist()) == greedy[int(s)]
    with pytest.raises(ValueError, match="observation 99 is not a state"):
        q.act_batch([0, 99])


def test_a_stop_whose_exception_was_lost_ends_evaluate_at_the_next_episode():
    """A Ctrl-C handler that raises inside a finaliser has its KeyboardInterrupt dropped; the stop it noted
    must still end the episode loop (before, 100000 episodes ran on and the CLI hung)."""
    import signal

    from hlmdp import parallel

    env, calls = Line(), []

    def act(obs):
        if not calls:
            parallel.request_stop(signal.SIGINT)  # what the CLI's handler notes before its exception is lost
        calls.append(obs)
        return 1

    try:
        with pytest.raises(KeyboardInterrupt):
            evaluate(env, act, episodes=100_000, seeds=1)
    finally:
        parallel.reset_stop()
    assert 0 < len(calls) <= env.n  # the first episode finished, no second one started


def test_a_finished_cli_command_leaves_no_stop_behind(tmp_path):
    """A command's interrupt is forgotten when it ends, so in-process work after it is not stopped."""
    import signal

    from hlmdp import cli, parallel

    def interrupted(args):
        parallel.request_stop(signal.SIGINT)
        return 0

    parser = cli.build_parser
    try:
        cli.build_parser = lambda **kwargs: _OneCommand(interrupted)
        assert cli.main(["x"]) == 130
    finally:
        cli.build_parser = parser
    assert parallel.stop_requested() is None
    env = Line()
    evaluate(env, lambda obs: 1, episodes=2, seeds=1)


class _OneCommand:
    def __init__(self, func):
        self.func = func

    def parse_args(self, argv):
        import argparse

        return argparse.Namespace(func=self.func, quiet=True)
