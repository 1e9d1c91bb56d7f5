"""Smoke test of hlmdp/experiments/gym_comparison.py on its quick budget, and its shortest-path optimum."""

import importlib.util

import numpy as np
import scipy.sparse as sp

from hlmdp.experiment import find_experiments, run_experiment
from hlmdp.experiments.gym_comparison import PPO_MISSING, _graph_distance


def test_graph_distance_follows_the_edges_towards_the_goal():
    # a one-way chain 0 -> 1 -> 2 -> 3 (3 absorbing) and a state 4 that only leaves to 0
    rows, cols = [0, 1, 2, 3, 4], [1, 2, 3, 3, 0]
    P = sp.csr_matrix((np.ones(5), (rows, cols)), shape=(5, 5))
    np.testing.assert_array_equal(_graph_distance(P, np.array([3])), [3, 2, 1, 0, 4])
    assert np.isinf(_graph_distance(P, np.array([0]))[1:4]).all()  # nothing leads back to 0 but from 4


def test_gym_comparison_quick(tmp_path):
    # Q-learning's training budgets are wiring only here (no assertion reads its numbers): 1 and 10 episodes
    # instead of the quick 10 and 100, which were half of the run (MuJoCo steps of the cell-action env)
    budgets = {"budgets": [0, 1, 10]}
    rec = run_experiment(find_experiments()["gym_comparison"], tmp_path, quick=True, overrides=budgets)
    res = rec["results"]
    assert (tmp_path / "gym_comparison.json").exists() and (tmp_path / "gym_comparison.png").exists()
    for label, env in res["envs"].items():
        assert env["composition_error"] < 1e-9, label  # z of the OR = sum of the parts' z
        for task in ("base", "composed"):
            r = env[task]
            assert set(r["qlearning"]) == {"0", "1", "10"}
            # the LMDP needs no training episodes; measured 1.0 on every quick cell
            assert r["lmdp"]["success"] >= 0.9, (label, task)
            assert r["lmdp"]["success"] > r["random"]["success"], (label, task)
            assert 1 <= r["optimum"]["steps"] < r["random"]["steps"], (label, task)
            if label == "FourRooms":  # deterministic moves: no successful episode beats the shortest path
                assert r["optimum"]["steps"] <= r["lmdp"]["steps"]
            assert (r["ppo"] is None) == (not res["ppo"]["available"])
    assert res["ppo"]["timesteps"] == 512
    if importlib.util.find_spec("stable_baselines3") is None:
        assert res["ppo"] == {"available": False, "timesteps": 512, "reason": PPO_MISSING}
    dmc = res["reachers"]["hlmdp/DMC-reacher-easy-v0"]
    assert dmc["lmdp"]["success"] >= 0.8 and dmc["lmdp"]["steps"] < dmc["random"]["steps"]
