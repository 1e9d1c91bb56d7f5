"""The figures and videos of the MuJoCo demo (:mod:`hlmdp.experiments.mujoco_demo`).

Desirability heat-maps over the grid (point masses: the floor; 2-link reachers: the joint angles) and on the
reachers' workspace, the NMF subtask maps, and MP4/GIF videos of recorded episodes (rendered through
:mod:`hlmdp.mujoco.render`; skipped with a message where no GL backend loads).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from hlmdp.experiments._demo_steps import Recorded
from hlmdp.mujoco.execute import Episodes
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.render import (
    floor_heat_model,
    gl_available,
    heatmap_png,
    render_frames,
    workspace_png,
    write_video,
)
from hlmdp.mujoco.scenes import Scene, load_model, read_model

__all__ = ["axes", "subtask_figures", "write_figures"]


def axes(graph: CellGraph, point_mass: bool) -> tuple[str, str]:
    """Axis labels of a 2-D grid: the floor in metres, or the first two joints in radians."""
    if point_mass:
        return ("x (m)", "y (m)")
    m = graph.model
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    return (f"{names[0]} (rad)", f"{names[1]} (rad)")


def subtask_figures(out: Path, graph: CellGraph, sc: Scene, k: int, labels: np.ndarray) -> list[str]:
    """The subtask label maps (grid and, for reachers, workspace); returns the files written into ``out``."""
    files = []
    if graph.grid.d == 2:
        heatmap_png(graph, labels.astype(float), out / "subtasks.png", log=False, cmap="tab10",
                    label="subtask (argmax of D)", title=f"{sc.name}: {k} NMF subtasks of the task basis",
                    axes=axes(graph, "point_mass" in sc.tags))  # fmt: skip
        files.append("subtasks.png")
    if "reacher" in sc.tags:
        workspace_png(graph, labels.astype(float), out / "subtasks_workspace.png", log=False, cmap="tab10",
                      label="subtask (argmax of D)", title=f"{sc.name}: {k} NMF subtasks on the workspace")  # fmt: skip
        files.append("subtasks_workspace.png")
    return files


def write_figures(
    out: Path, graph: CellGraph, sc: Scene, tasks: tuple[str, str], z1: np.ndarray, z_or: np.ndarray,
    ep_goal: Episodes | Recorded, ep_comp: Episodes, *, quick: bool, video: bool,
) -> dict:  # fmt: skip
    """Heat-maps of the goal's and the composed task's ``z`` with their episodes, then the videos."""
    files: dict = {}
    r1, r2 = sc.tasks[tasks[0]], sc.tasks[tasks[1]]
    n = graph.n
    point_mass = "point_mass" in sc.tags
    if graph.grid.d == 2:
        ax = axes(graph, point_mass)
        heatmap_png(graph, z1[:n], out / "heatmap_goal.png", title=f"{sc.name}: z of goal {tasks[0]!r}",
                    regions=[r1] if point_mass else [], trajectories=ep_goal.trajectories if point_mass else None,
                    axes=ax)  # fmt: skip
        heatmap_png(graph, z_or[:n], out / "heatmap_composed.png",
                    title=f"z of {tasks[0]!r} OR {tasks[1]!r} (zero-shot)", regions=[r1, r2] if point_mass else [],
                    trajectories=ep_comp.trajectories if point_mass else None, axes=ax)  # fmt: skip
        files["heatmaps"] = ["heatmap_goal.png", "heatmap_composed.png"]
    if not point_mass:
        workspace_png(
            graph, z1[:n], out / "workspace_goal.png", regions=[r1], title=f"{sc.name}: z of {tasks[0]!r}"
        )
        workspace_png(graph, z_or[:n], out / "workspace_composed.png", regions=[r1, r2],
                      title=f"{sc.name}: z of {tasks[0]!r} OR {tasks[1]!r}")  # fmt: skip
        files.setdefault("heatmaps", []).extend(["workspace_goal.png", "workspace_composed.png"])
    if video:
        files.update(_videos(out, graph, sc, (r1, z1, ep_goal), (z_or, ep_comp), quick=quick))
    return files


def _videos(out: Path, graph: CellGraph, sc: Scene, goal: tuple, composed: tuple, *, quick: bool) -> dict:
    """MP4 (and a GIF of the goal) of the recorded episodes; ``video_skipped`` says why when GL is missing."""
    ok, why = gl_available()
    if not ok:
        print(
            f"no video: no GL backend could be loaded ({why}); set MUJOCO_GL=osmesa or egl", file=sys.stderr
        )
        return {"video_skipped": why}
    (r1, z1, ep_goal), (z_or, ep_comp) = goal, composed
    point_mass = "point_mass" in sc.tags
    files: dict = {}
    t0 = time.perf_counter()
    nframes = 0
    for tag, ep, z, reg in (("goal", ep_goal, z1, r1), ("composed", ep_comp, z_or, None)):
        if not ep.trajectories:
            continue
        n = graph.n
        model = floor_heat_model(read_model(sc.name), graph, z[:n]) if point_mass else load_model(sc.name)
        target = None
        if not point_mass and hasattr(r1, "pos"):
            target = ("target", np.asarray((reg or r1).pos))
        traj = np.concatenate(ep.trajectories)
        frames = render_frames(model, traj, every=2, target=target)
        nframes += len(frames)
        fps = 1.0 / (2 * graph.model.opt.timestep)
        write_video(frames, out / f"{tag}.mp4", fps=fps)
        files.setdefault("videos", []).append(f"{tag}.mp4")
        if tag == "goal":
            write_video(frames[::2][: 150 if not quick else 40], out / "goal.gif", fps=fps / 2)
            files["videos"].append("goal.gif")
    files["render_s"] = time.perf_counter() - t0
    files["frames"] = nframes
    return files
