"""Smoke test of the ``dmc_benchmark`` experiment (quick settings, episodes cut short)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("dm_control")


def test_dmc_benchmark_layout(tmp_path):
    from hlmdp.experiment import find_experiments, run_experiment

    exp = find_experiments()["dmc_benchmark"]
    assert exp.settings(quick=True).episodes == 3 and exp.config.episodes == 50
    over = {"episodes": 2, "max_steps": 40, "mppi_samples": 8, "mppi_horizon": 5}
    rec = run_experiment(exp, tmp_path, quick=True, overrides=over)
    res = json.loads((tmp_path / "dmc_benchmark.json").read_text())["results"]
    assert res == json.loads(json.dumps(rec["results"]))
    tasks, pols = (
        ("reacher-easy", "reacher-hard", "point_mass-easy"),
        ("lmdp", "local_only", "mppi", "random"),
    )
    assert res["env_seeds"] == [7000, 7001]
    for t in tasks:
        assert set(res["returns"][t]) == set(pols)
        for p in pols:
            r = res["returns"][t][p]
            assert len(r["per_episode"]) == 2 and r["min"] <= r["mean"]
            assert len(res["time_in_target"][t][p]) == 2
            assert all(0 <= h <= 40 for h in res["time_in_target"][t][p])
        assert res["sample_steps"][t] > 0
        assert res["lookahead_per_step"]["mppi"][t] == 8 * 5
        assert res["lookahead_per_step"]["random"][t] == 0
    assert res["sample_steps"]["reacher-easy"] == res["sample_steps"]["reacher-hard"]  # one graph
    assert set(res["seconds_per_step"]) == set(pols)
    assert set(res["seconds_per_step_per_task"]["lmdp"]) == set(tasks)


def test_dmc_benchmark_swing_up_and_lmdp_alone_rows(tmp_path, monkeypatch):
    """A swing-up's rows (lmdp is its phase-space policy; lmdp_alone and local_only do not apply) and
    point_mass's lmdp_alone row (its phase-space graph), on tiny graphs."""
    from hlmdp.experiment import find_experiments, run_experiment
    from hlmdp.mujoco.scenes import SCENES
    from hlmdp.policies import PhaseLMDPPolicy

    build = PhaseLMDPPolicy.for_env.__func__

    def tiny(cls, env, **kw):
        scene = SCENES[env.unwrapped.phase_task_description().scene]
        cells = tuple(max(3, c // 6) for c in scene.discretisation.cells)
        return build(cls, env, **{**kw, "graph_overrides": {"cells": cells, "samples": 2}})

    monkeypatch.setattr(PhaseLMDPPolicy, "for_env", classmethod(tiny))
    exp = find_experiments()["dmc_benchmark"]
    assert set(exp.config.tasks) >= {"pendulum-swingup", "cartpole-swingup", "acrobot-swingup"}
    tasks, pols = ("pendulum-swingup", "point_mass-easy"), ("lmdp", "lmdp_alone", "local_only", "random")
    over = {"episodes": 1, "max_steps": 30, "tasks": tasks, "policies": pols, "first_seed": 11}
    res = run_experiment(exp, tmp_path, quick=True, overrides=over)["results"]
    assert set(res["returns"]["pendulum-swingup"]) == {"lmdp", "random"}
    assert res["skipped"] == {"pendulum-swingup": ["lmdp_alone", "local_only"]}
    assert set(res["returns"]["point_mass-easy"]) == set(pols)
    assert res["graph"]["pendulum-swingup"]["scene"] == "dmc_pendulum"
    assert res["graph"]["pendulum-swingup"]["cells"] == 20 * 16
    assert res["phase_graph"]["point_mass-easy"]["scene"] == "dmc_point_mass_phase"
    assert res["phase_graph"]["point_mass-easy"]["sample_steps"] > 0
    assert res["graph"]["point_mass-easy"]["scene"] == "dmc_point_mass"  # lmdp keeps its rest-state graph
    assert res["lookahead_per_step"]["lmdp"]["pendulum-swingup"] > 0
    assert set(res["seconds_per_step"]) == set(pols)
