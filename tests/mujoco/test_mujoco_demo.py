import json

import pytest

from hlmdp.cli import main as cli_main

KEYS = {"success", "steps", "seconds", "fidelity", "in_graph"}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path / "cache"))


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


def test_demo_rejects_unknown_tasks(tmp_path, cache):
    from hlmdp.mujoco.demo import run_demo

    with pytest.raises(ValueError, match="has no task 'nope'"):
        run_demo("point_mass_open", tmp_path, quick=True, task="nope", video=False)
    with pytest.raises(ValueError, match="composed_executor must be one of"):
        run_demo("point_mass_open", tmp_path, quick=True, composed_executor="random", video=False)


def test_demo_renders_videos_and_runs_a_reacher(tmp_path, cache):
    from hlmdp.mujoco.demo import run_demo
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

    from hlmdp.mujoco.demo import _subtasks
    from hlmdp.mujoco.discretise import build_graph
    from hlmdp.mujoco.scenes import BoxRegion

    g = build_graph(TINY, tiny_settings(samples=16), name="tiny", cache=False, nthread=1)
    rooms = {"L": BoxRegion((-0.06, -0.06), (-0.012, 0.06)), "R": BoxRegion((0.012, -0.06), (0.06, 0.06))}
    res = _subtasks(g, SimpleNamespace(name="tiny", rooms=rooms), 2, tmp_path, seed=0)
    assert res["rooms_ari"] == 1.0 and sorted(res["subtask_room"]) == ["L", "R"]
    assert sum(res["cells_per_subtask"]) == g.n
    assert (tmp_path / "subtasks.png").exists()


def test_demo_config_from_flags_and_options(tmp_path, cache):
    import argparse

    from hlmdp.mujoco.demo import DemoConfig, add_arguments, run_demo
    from hlmdp.parallel import Backend

    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(
        ["point_mass_open", "--quick", "--cells", "8,8", "--backend", "process", "--workers", "2"]
    )
    cfg = DemoConfig.from_args(args)
    assert cfg.quick and cfg.cells == (8, 8) and cfg.backend == Backend("process", 2) and cfg.n_episodes == 8
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['speed'\]"):
        run_demo("point_mass_open", tmp_path, cfg, speed=2)
    s = run_demo("point_mass_open", tmp_path, DemoConfig(quick=True, video=False), episodes=2,
                 cells=(8, 8), backend="serial", workers=None, subtasks=0)  # fmt: skip
    assert s["episodes"] == 2 and s["graph"]["cells"] == 64 and s["graph"]["backend"] == "serial"


def test_reacher_demo_reaches_and_holds(tmp_path):
    from hlmdp.mujoco.demo import format_table, run_demo

    # the cached reacher2 graph at a quarter of its samples, 2 s episodes
    s = run_demo("reacher2", tmp_path, quick=True, episodes=3, n_candidates=8, max_steps=15, video=False,
                 hold_seconds=6.0, subtasks=0)  # fmt: skip
    h = s["reach_and_hold"]
    assert h["episodes"] == 3 and h["seconds"] == 2.0 and len(h["time_in_target_per_episode"]) == 3
    assert h["reached"] == 1.0 and h["time_in_target"] > 0.3  # reached within 0.6 s, then held
    assert all(0 < f < 2.0 for f in h["first_contact_s"])
    assert "reach and hold" in format_table(s)
    assert "receding" in s["executors"]
