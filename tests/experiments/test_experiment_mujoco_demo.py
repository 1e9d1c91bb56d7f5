"""The MuJoCo demo: ``hlmdp demo SCENE`` end to end, its typed config, and the ``mujoco_demo`` experiment."""

import json

import pytest

from hlmdp.cli import main as cli_main

KEYS = {"success", "steps", "seconds", "fidelity", "in_graph"}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cold graph cache of this test's own (for a test that checks a first build)."""
    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path / "cache"))


@pytest.fixture
def shared_cache(monkeypatch, quick_graph_cache):
    """The session's cache of quick graphs: the scenes' quick graphs are built once for the tests below."""
    monkeypatch.setenv("HLMDP_CACHE", str(quick_graph_cache))


def test_demo_cli_writes_the_summary(tmp_path, cache, capsys):
    out = tmp_path / "demo"
    rc = cli_main(
        ["demo", "point_mass_open", "--out", str(out), "--quick", "--episodes", "6", "--n-candidates", "8",
         "--max-steps", "60", "--no-video", "--quiet", "--seed", "3"]
    )  # fmt: skip
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert set(s["executors"]) >= {"resample", "target", "replay"}
    for m in [*s["executors"].values(), s["random"], s["composed"]]:
        assert KEYS <= set(m)
        assert m["success"] * 6 == pytest.approx(round(m["success"] * 6))  # a share of the 6 episodes
    assert s["executors"]["resample"]["fidelity"] is None and s["random"]["fidelity"] is None
    assert s["executors"]["target"]["fidelity"] is not None
    g = s["graph"]
    assert g["cells"] == 625 and g["build_s"] > 0 and g["solve_s"] > 0 and not g["from_cache"]
    assert s["episodes"] == 6 and s["seeds"]["demo"] == 3
    assert s["tasks"]["composition_max_rel_error"] < 1e-8  # z(q1 + q2) = z(q1) + z(q2)
    assert s["executors"]["greedy"]["success"] >= s["random"]["success"]
    assert (out / "heatmap_goal.png").exists() and (out / "heatmap_composed.png").exists()
    table = capsys.readouterr().out
    assert "greedy" in table and "composed" in table
    # second run: the graph comes from the cache
    cli_main(["demo", "point_mass_open", "--out", str(out), "--quick", "--episodes", "2", "--n-candidates", "4",
              "--max-steps", "5", "--no-video", "--quiet"])  # fmt: skip
    assert json.loads((out / "summary.json").read_text())["graph"]["from_cache"]


def test_demo_writes_a_folder_per_scene_by_default(tmp_path, shared_cache, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["--quick", "--episodes", "2", "--max-steps", "5", "--no-video", "--quiet", "--subtasks", "0"]
    assert cli_main(["demo", "point_mass_open", *argv]) == 0
    assert (tmp_path / "results" / "demo" / "point_mass_open" / "summary.json").exists()
    assert cli_main(["demo", "point_mass_open", "--n-candidates", "0", *argv]) == 2  # one line, exit 2
    assert "n_candidates must be an integer >= 1" in capsys.readouterr().err


def test_demo_rejects_unknown_tasks(tmp_path, shared_cache):
    from hlmdp.experiments.mujoco_demo import run_demo

    with pytest.raises(ValueError, match="has no task 'nope'"):
        run_demo("point_mass_open", tmp_path, quick=True, task="nope", video=False)
    with pytest.raises(ValueError, match="composed_executor must be one of"):
        run_demo("point_mass_open", tmp_path, quick=True, composed_executor="random", video=False)


def test_demo_renders_videos_and_runs_a_reacher(tmp_path, shared_cache):
    from hlmdp.experiments.mujoco_demo import run_demo
    from hlmdp.mujoco.render import gl_available

    ok, why = gl_available()
    s = run_demo("reacher2", tmp_path / "r2", quick=True, episodes=4, n_candidates=8, max_steps=15, video=ok)
    assert s["graph"]["cells"] == 576 and s["tasks"]["goal_cells"] > 1  # one task, many goal cells
    assert (tmp_path / "r2" / "workspace_goal.png").exists()
    for m in [*s["executors"].values(), s["random"], s["composed"]]:
        assert KEYS <= set(m)
    if not ok:
        pytest.skip(f"no GL backend could be loaded ({why})")
    assert {"goal.mp4", "goal.gif", "composed.mp4"} <= set(s["files"]["videos"])
    assert s["files"]["frames"] > 0
    for f in s["files"]["videos"]:
        assert (tmp_path / "r2" / f).stat().st_size > 1000


def test_nmf_subtasks_find_the_two_halves_of_the_tiny_scene(tmp_path):
    from types import SimpleNamespace

    from mujoco_models import TINY, tiny_settings

    from hlmdp.experiments._demo_figures import subtask_figures
    from hlmdp.experiments._demo_steps import subtasks
    from hlmdp.mujoco.discretise import build_graph
    from hlmdp.mujoco.scenes import BoxRegion

    g = build_graph(TINY, tiny_settings(samples=16), name="tiny", cache=False, nthread=1)
    rooms = {"L": BoxRegion((-0.06, -0.06), (-0.012, 0.06)), "R": BoxRegion((0.012, -0.06), (0.06, 0.06))}
    sc = SimpleNamespace(name="tiny", rooms=rooms, tags=("point_mass",))
    res, labels = subtasks(g, sc, 2, seed=0)
    assert res["rooms_ari"] == 1.0 and sorted(res["subtask_room"]) == ["L", "R"]
    assert sum(res["cells_per_subtask"]) == g.n
    assert subtask_figures(tmp_path, g, sc, 2, labels) == ["subtasks.png"]
    assert (tmp_path / "subtasks.png").exists()


def test_demo_config_from_flags_and_options(tmp_path, shared_cache):
    import argparse

    from hlmdp.experiment import SettingsError
    from hlmdp.experiments.mujoco_demo import DemoConfig, add_arguments, run_demo
    from hlmdp.parallel import Backend

    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(
        ["point_mass_open", "--quick", "--cells", "8,8", "--backend", "process", "--workers", "2"]
    )
    cfg = DemoConfig.from_args(args)
    assert cfg.quick and cfg.cells == (8, 8) and cfg.backend == Backend("process", 2) and cfg.n_episodes == 8
    assert cfg.scene == "point_mass_open"
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['speed'\]"):
        run_demo("point_mass_open", tmp_path, cfg, speed=2)
    with pytest.raises(SettingsError, match="scene must be one of"):
        DemoConfig(scene="dmc_reacher")  # no second task to compose
    with pytest.raises(SettingsError, match="cells must be a tuple of positive ints"):
        DemoConfig(cells=())
    with pytest.raises(SettingsError, match=r"cells must all be >= 1, got \(8, 0\)"):
        DemoConfig(cells=(8, 0))
    s = run_demo("point_mass_open", tmp_path, DemoConfig(quick=True, video=False), episodes=2,
                 cells=(8, 8), backend="serial", subtasks=0)  # fmt: skip
    assert s["episodes"] == 2 and s["graph"]["cells"] == 64 and s["graph"]["backend"] == "serial"


def test_reacher_demo_reaches_and_holds(tmp_path):
    from hlmdp.experiments.mujoco_demo import format_table, run_demo

    # the cached reacher2 graph at a quarter of its samples, 2 s episodes
    s = run_demo("reacher2", tmp_path, quick=True, episodes=3, n_candidates=8, max_steps=15, video=False,
                 hold_seconds=6.0, subtasks=0)  # fmt: skip
    h = s["reach_and_hold"]
    assert h["episodes"] == 3 and h["seconds"] == 2.0 and len(h["time_in_target_per_episode"]) == 3
    assert h["reached"] == 1.0 and h["time_in_target"] > 0.3  # reached within 0.6 s, then held
    assert all(0 < f < 2.0 for f in h["first_contact_s"])
    assert "reach and hold" in format_table(s)
    assert "receding" in s["executors"]


def test_the_demo_is_an_experiment_of_the_runner(tmp_path, shared_cache):
    from hlmdp.experiment import find_experiments, run_experiment

    exp = find_experiments()["mujoco_demo"]
    rec = run_experiment(exp, tmp_path, quick=True, seeds=2)
    res = rec["results"]
    assert rec["config"]["scene"] == "point_mass_open" and len(res["summaries"]) == 2
    assert [s["seeds"]["demo"] for s in res["summaries"]] == [0, 1]  # seed s: demo seed config.seed + s
    assert set(res["success"]) == {"resample", "greedy", "target", "replay", "receding", "random", "composed"}
    assert (tmp_path / "mujoco_demo.json").exists() and (tmp_path / "mujoco_demo.png").exists()
    assert len(list((tmp_path / ".cells" / "mujoco_demo").glob("*/seed*.json"))) == 2  # per-seed resume
    again = run_experiment(exp, tmp_path, quick=True, seeds=2)  # resumed from the kept seeds
    assert again["results"]["success"] == res["success"]
