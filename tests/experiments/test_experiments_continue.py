"""Smoke tests of the continuing-episode experiments (fig6_4_continue, fig4_2_continue, city_hierarchy,
mujoco_hierarchy_continue) on --quick."""

import json

import pytest

from hlmdp.experiment import find_experiments, run_experiment


@pytest.fixture(scope="module")
def experiments():
    return find_experiments()


def _check_agents(agents, names, epochs, cap):
    assert set(names) <= set(agents), set(agents)
    for a in agents.values():
        assert len(a["curve"]) == epochs
        assert 0 < a["mean_steps"] <= cap
        assert a["sd"] >= 0 and 0 <= a["success"] <= 1 and 0 < a["first30"] <= cap
        assert a["ratio_to_flat"] > 0
    assert agents["flat"]["ratio_to_flat"] == 1.0


def test_fig6_4_continue_quick(experiments, tmp_path):
    rec = run_experiment(experiments["fig6_4_continue"], tmp_path, quick=True)
    cfg, res = rec["config"], rec["results"]
    names = ["flat", "L12_exact", "L12_learned", "L12-4_exact", "L12-4_learned"]
    _check_agents(res["agents"], names, cfg["epochs"] * len(res["tasks"]), cfg["max_steps"])
    saved = json.loads((tmp_path / "fig6_4_continue.json").read_text())
    assert saved["results"]["agents"]["flat"]["mean_steps"] == pytest.approx(
        res["agents"]["flat"]["mean_steps"]
    )
    assert (tmp_path / "fig6_4_continue.png").stat().st_size > 0


def test_fig4_2_continue_quick(experiments, tmp_path):
    rec = run_experiment(experiments["fig4_2_continue"], tmp_path, quick=True)
    cfg, res = rec["config"], rec["results"]
    assert set(res["goals"]) == {"corner", "room"}
    for r in res["goals"].values():
        _check_agents(r["agents"], ["flat", "k4_exact", "k4_learned"], cfg["epochs"] * 2, cfg["max_steps"])
    assert (tmp_path / "fig4_2_continue.png").stat().st_size > 0


def test_city_hierarchy_quick(experiments, tmp_path):
    rec = run_experiment(experiments["city_hierarchy"], tmp_path, quick=True)
    cfg, res = rec["config"], rec["results"]
    names = ["flat", "L6_exact", "L6_learned", "L6-2_exact", "L6-2_learned"]
    _check_agents(res["agents"], names, cfg["epochs"] * 2, cfg["max_steps"])
    assert (tmp_path / "city_hierarchy.png").stat().st_size > 0


def test_mujoco_hierarchy_continue_quick(experiments, tmp_path, monkeypatch, quick_graph_cache):
    monkeypatch.setenv("HLMDP_CACHE", str(quick_graph_cache))  # mujoco_hierarchy's quick graphs, built once
    rec = run_experiment(experiments["mujoco_hierarchy_continue"], tmp_path, quick=True)
    cfg, res = rec["config"], rec["results"]
    assert set(res["graphs"]) == {"reacher2", "reacher3"}
    for g in res["graphs"].values():
        _check_agents(g["agents"], ["flat"], cfg["epochs"] * len(res["targets"]), cfg["max_steps"])
        assert g["best"] in g["agents"] and g["best_ratio"] == g["agents"][g["best"]]["ratio_to_flat"]
    assert (tmp_path / "mujoco_hierarchy_continue.png").stat().st_size > 0
