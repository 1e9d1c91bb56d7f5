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
