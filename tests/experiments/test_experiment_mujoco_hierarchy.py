"""Smoke test of the ``mujoco_hierarchy`` experiment (quick settings, cold graph cache)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def record(tmp_path_factory, monkeypatch_module, quick_graph_cache):
    from hlmdp.experiment import find_experiments, run_experiment

    out = tmp_path_factory.mktemp("mujoco_hierarchy")
    # the session's cache of the quick graphs (shared with the long variant and mujoco_hierarchy_continue):
    # whichever of them runs first builds the graphs inside the experiment, the others load them
    monkeypatch_module.setenv("HLMDP_CACHE", str(quick_graph_cache))
    rec = run_experiment(find_experiments()["mujoco_hierarchy"], out, quick=True)
    return rec, out


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_files_and_keys(record):
    rec, out = record
    assert (out / "mujoco_hierarchy.png").stat().st_size > 10_000
    on_disk = json.loads((out / "mujoco_hierarchy.json").read_text())
    res = on_disk["results"]
    assert set(res["graphs"]) == {"reacher2", "reacher3"}
    assert len(res["targets"]) == len(rec["config"]["targets"])
    cfg = rec["config"]
    for key, g in res["graphs"].items():
        gc = cfg["graphs"][key]
        assert g["cells"] == int(np.prod(gc["overrides"]["cells"]))
        assert g["n_boundary"] == g["cells"]  # one shadow per cell (appendix A.1)
        assert len(g["goal_cells"]) == len(res["targets"]) and min(g["goal_cells"]) >= 1
        names = {"flat"}
        for k in gc["ks"]:
            names |= {f"k{k}", f"k{k}_geometric"}
        assert names <= set(g["agents"])
        deep = [a for a in g["agents"] if a.startswith("L")]
        assert len(deep) == 2, deep  # the deep hierarchy, narrative and geometric
        assert len(g["agents"][deep[0]]["sizes"]) >= 2
        for lib, sizes in g["library_sizes"].items():
            assert all(a > b for a, b in zip([g["cells"], *sizes], sizes, strict=False)), (lib, sizes)


def test_curves_and_numbers(record):
    rec, _ = record
    res, cfg = rec["results"], rec["config"]
    E, T, R = cfg["epochs"], cfg["max_steps"], len(rec["seeds"])
    assert R == 2
    for g in res["graphs"].values():
        for name, a in g["agents"].items():
            curve = np.asarray(a["curve"], dtype=float)
            assert curve.shape == (E * len(res["targets"]),), name
            assert np.all(np.isfinite(curve)) and curve.min() >= 1 and curve.max() <= T
            assert np.isfinite(a["sd"]) and a["seconds"] > 0
            assert np.isclose(a["mean_steps"], curve.mean())
            assert 0 < a["revealed_nongoal_share"] < 1  # some exits seen, not all (few epochs)
            if name != "flat":
                assert 0 <= a["subtask_reward_share"] <= 1 and a["subtask_reward_mean"] >= 0
        # the exact optimum beats the passive dynamics; library controllers take at least one step and at
        # most the cap. (The LMDP optimum minimises state plus KL cost, not steps, so another controller may
        # need fewer expected steps than it: no ordering against optimal_steps holds in general.)
        opt, passive = np.asarray(g["optimal_steps"]), np.asarray(g["passive_steps"])
        assert np.all(opt < passive) and np.all(opt >= 1)
        for steps in g["library_steps"].values():
            assert np.all(np.asarray(steps) >= 1) and np.all(np.asarray(steps) <= T)


def test_subtasks_and_execution(record):
    rec, _ = record
    g = rec["results"]["graphs"]["reacher2"]
    sub = g["subtasks"]
    labels = np.asarray(sub["labels"])
    assert labels.shape == (g["cells"],) and labels.min() >= 0 and labels.max() < sub["k"]
    assert int(np.sum(sub["cells_per_subtask"])) == g["cells"]
    ex = g["execute"]
    for name in ["exact", "random", *rec["config"]["execute"]["agents"]]:
        m = ex[name]
        assert m["episodes"] == rec["config"]["execute"]["episodes"]
    assert ex["exact"]["success"] >= ex["random"]["success"]
    # (its wall time is a benchmark matter, not a test: under a shared machine's load it is no property)


def test_long_variant_quick(tmp_path, monkeypatch, quick_graph_cache):
    from hlmdp.experiment import find_experiments, run_experiment

    monkeypatch.setenv("HLMDP_CACHE", str(quick_graph_cache))
    short = {
        "epochs": 6
    }  # the variant's wiring (its ks, one graph, its plot); its quick 30 epochs ran 4x longer
    rec = run_experiment(find_experiments()["mujoco_hierarchy_long"], tmp_path, quick=True, overrides=short)
    g = rec["results"]["graphs"]
    assert list(g) == ["reacher2"]
    E = rec["config"]["epochs"]
    assert {"flat", "k8", "k8_geometric"} <= set(g["reacher2"]["agents"])
    for a in g["reacher2"]["agents"].values():
        assert len(a["curve"]) == 4 * E and np.all(np.isfinite(a["curve"]))
    assert (tmp_path / "mujoco_hierarchy_long.png").exists()
