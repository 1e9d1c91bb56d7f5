"""A MuJoCo scene to an LMDP graph to executed plans and a video: the point mass in four walled rooms.

Run it with ``python examples/mujoco_scene_video.py --out results/mujoco_example`` (about a minute the first
time: the graph is sampled once, then loaded from the cache); ``--quick`` samples 8 landings per cell
instead of 64 and runs 4 episodes per executor. It shows:

1. ``discretise``: the scene's free cells, each sampled with random held controls (batched
   ``mujoco.rollout``), counted into a passive dynamics ``P`` and a shadow-boundary LMDP (cached on disk);
2. ``graph.solve(region)``: the desirability of a goal region (a :class:`hlmdp.desirability.Desirability`,
   in log space where ``z`` would underflow), and the graph's own prediction of the steps it takes;
3. ``execute``: the plan run back in the simulator from random true states, by two executors and the
   random baseline, judged on the true state;
4. a video of the first episode (needs an offscreen GL: OSMesa or EGL; skipped with a message otherwise).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hlmdp.mujoco import discretise, execute, random_starts, scene
from hlmdp.mujoco.render import gl_available, render_frames, write_video


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="8 samples per cell, 4 episodes per executor")
    parser.add_argument(
        "--out", type=Path, default=Path("results/mujoco_example"), help="where the video goes"
    )
    args = parser.parse_args(argv)
    samples, episodes = (8, 4) if args.quick else (64, 32)

    # 1. The graph: cells over qpos, passive dynamics from sampled macro-steps (hold a random control,
    #    then brake), one LMDP over the free cells. Any GridSettings field can be overridden here.
    name = "point_mass_four_rooms"
    graph = discretise(name, samples=samples)
    print(f"{name}: {graph.n} cells, {graph.lmdp}")

    # 2. A task: the scene's regions are named; solve one as a goal.
    goal = scene(name).tasks["corner"]
    task = graph.solve(goal)
    starts = random_starts(graph, episodes, exclude=goal, seed=0)
    predicted = graph.predicted_steps(task, graph.region_cells(goal), graph.locate(starts)).mean()
    print(f"goal 'corner': the graph predicts {predicted:.1f} macro-steps on average from the starts")

    # 3. Execution in the simulator. "greedy" moves towards the best-valued well-sampled successor cell;
    #    "target" draws the next cell from the controlled dynamics and applies the stored control that
    #    lands there from the true state; task=None is the random baseline.
    results = {}
    for executor, plan in [("greedy", task), ("target", task), ("random", None)]:
        episodes_run = execute(graph, plan, goal, starts, executor, max_steps=100, record=1, seed=0)
        results[executor] = episodes_run.metrics()
        m = results[executor]
        steps = "-" if m["steps"] is None else f"{m['steps']:.1f}"
        print(f"{executor:7s} success {m['success']:.2f}, macro-steps to the goal {steps}")
        if executor == "greedy":
            trajectory = episodes_run.trajectories[0]  # true qpos at every physics step of episode 0

    # 4. The video of the first greedy episode.
    ok, reason = gl_available()
    video = None
    if ok:
        frames = render_frames(graph.model, trajectory, every=4)
        video = write_video(frames, args.out / "greedy_episode.mp4", fps=25)
        print(f"wrote {video} ({len(frames)} frames)")
    else:
        print(f"no video: {reason}")
    return {"cells": graph.n, "predicted": float(predicted), "metrics": results, "video": video}


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
