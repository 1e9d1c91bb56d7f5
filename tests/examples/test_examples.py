"""Every script in examples/ runs at its --quick budget and shows what its docstring says it shows."""

import json
import os
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
TESTED = {
    "solve_and_compose",
    "discover_subtasks",
    "hierarchy_online",
    "mujoco_scene_video",
    "parallel_sweep",
}


def run_example(name: str, *args: str) -> dict:
    """``main(["--quick", *args])`` of ``examples/<name>.py``, loaded as a user would load the file."""
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name=f"example_{name}")["main"](
        ["--quick", *args]
    )


def test_every_example_is_tested():
    assert {p.stem for p in EXAMPLES.glob("*.py")} == TESTED


def test_an_example_runs_as_a_script(tmp_path):
    env = {**os.environ, "HLMDP_CACHE": str(tmp_path / "cache")}
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / "solve_and_compose.py"), "--quick"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "TL OR BR composed without a new solve" in r.stdout


def test_solve_and_compose():
    out = run_example("solve_and_compose")
    assert out["residual"] < 1e-12
    assert out["or_error"] < 1e-12 and out["blend_error"] < 1e-12  # composition is exact (Eqn 3.2)
    assert out["steps_or"] < 0.5 * out["steps_tl"]  # from the bottom-right room, the OR goal is near
    assert out["underflow_refused"] and out["log_z_finite"]


def test_discover_subtasks():
    out = run_example("discover_subtasks")
    assert out["ari"] > 0.99 and out["big_ari"] > 0.99  # k = 4 subtasks are the rooms
    assert out["rank"] == 4 and out["n_big"] == 1525
    divergences = [out["fits"][k].divergence_ for k in sorted(out["fits"])]
    assert np.all(np.diff(divergences) < 0)  # more subtasks, a closer fit


def test_hierarchy_online():
    out = run_example("hierarchy_online")
    steps = out["mean_steps"]
    flat = steps["flat z-learning"]
    assert out["optimum"] < min(steps.values()) and max(steps.values()) <= 100
    assert (
        steps["online MLMDP, k = 4 (geometric blend)"] < flat
    )  # the library helps under the geometric blend


def test_mujoco_scene_video(tmp_path, monkeypatch):
    monkeypatch.setenv("HLMDP_CACHE", str(tmp_path / "cache"))
    out = run_example("mujoco_scene_video", "--out", str(tmp_path / "out"))
    m = out["metrics"]
    assert out["cells"] == 584 and out["predicted"] > 1
    assert m["target"]["success"] > m["random"]["success"]  # planning beats the random baseline
    if out["video"] is not None:
        assert out["video"].stat().st_size > 1000


def test_parallel_sweep_resumes_and_matches_serial(tmp_path):
    """As a script on a 2-process pool: one JSON per cell, a second run resumes, a cell run here agrees."""
    out = tmp_path / "sweep"
    argv = [
        sys.executable,
        str(EXAMPLES / "parallel_sweep.py"),
        "--quick",
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    first = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert first.returncode == 0, first.stderr
    files = sorted(out.glob("*.json"))
    assert [f.stem for f in files] == ["flat_seed0", "flat_seed1", "k4_seed0", "k4_seed1"]
    stamps = [f.stat().st_mtime_ns for f in files]
    second = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert second.returncode == 0 and second.stdout == first.stdout
    assert [f.stat().st_mtime_ns for f in files] == stamps  # resumed: no cell ran again
    cell = json.loads((out / "k4_seed1.json").read_text())
    run_cell = runpy.run_path(str(EXAMPLES / "parallel_sweep.py"), run_name="example_sweep")["run_cell"]
    assert run_cell(cell["config"]) == cell["result"]  # serial here, bit for bit the pool's number
