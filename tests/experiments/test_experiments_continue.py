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
        ratios = [a["ratio_to_flat"] for name, a in g["agents"].items() if name != "flat"]
        assert g["best_ratio"] == min(ratios)
    assert res["best_ratio_to_flat"] == {key: g["best_ratio"] for key, g in res["graphs"].items()}
    assert (tmp_path / "mujoco_hierarchy_continue.png").stat().st_size > 0


def test_mujoco_hierarchy_continue_passes_its_weighting_to_the_agents(monkeypatch):
    """``weighting`` / ``evidence_decay`` reach every hierarchical agent (the library-in-control option)."""
    from dataclasses import replace

    from hlmdp.experiments import mujoco_hierarchy_continue as mhc

    seen = []

    def compare(lm, tasks, named, highers, seeds, **kw):
        seen.append(kw)
        return {"flat": {"ratio_to_flat": 1.0}, "k4_exact": {"ratio_to_flat": 0.5}}

    class Graph:
        n, lmdp = 3, None

    monkeypatch.setattr(mhc, "compare", compare)
    monkeypatch.setattr(mhc, "discretise", lambda scene, **o: Graph())
    monkeypatch.setattr(mhc, "prefix_hierarchies", lambda lm, specs: {tuple(s): None for s in specs})
    monkeypatch.setattr(mhc, "expected_episode_steps", lambda *a: {"mean_steps": 1.0})
    monkeypatch.setattr(mhc.mh, "regions", lambda targets: [])
    cfg = replace(
        mhc.QUICK, weighting="evidence", evidence_decay=0.25, graphs=dict(list(mhc.QUICK.graphs.items())[:1])
    )
    Graph.lmdp = type("L", (), {"n_interior": 4, "n_boundary": 2, "goal": None, "solve": None})()
    out = mhc.run(cfg, [0, 1])
    assert [(k["weighting"], k["evidence_decay"]) for k in seen] == [("evidence", 0.25)]
    assert out["best_ratio_to_flat"] == {next(iter(cfg.graphs)): 0.5}
