"""dm_control's pendulum swing-up by the LMDP alone, zero training: a phase-space graph and a video.

Run it with ``python examples/dmc_swingup_video.py --out results/swingup_example`` (about a minute the
first time: the graph of the suite's own pendulum is sampled once, then loaded from the cache); ``--quick``
samples a coarse graph and runs 250 steps. It shows:

1. the task description of ``hlmdp/DMC-pendulum-swingup-v0``: the suite's own reward on a phase-space
   scene, cells over ``(angle, angular velocity)`` (a :class:`hlmdp.envs.descriptions.PhaseTask`);
2. ``lmdp_policy``: the average-cost LMDP of cost ``1 - reward`` (Todorov 2009: ``z`` the principal
   eigenvector of ``diag(q) P``), acting every macro-step from the moving state on the landing with the
   highest ``log z``; no local controller, no hand-written energy pump;
3. one full episode scored as dm_control scores it (the return over 1000 steps) and the share of steps
   upright;
4. a video of the swing and the balance (needs an offscreen GL: OSMesa or EGL; skipped with a message
   otherwise).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import hlmdp  # noqa: F401 - registers the ids
from hlmdp.mujoco.render import gl_available, write_video
from hlmdp.policies import lmdp_policy


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a coarse graph, 250 steps")
    parser.add_argument("--seed", type=int, default=0, help="the episode's env seed")
    parser.add_argument("--out", type=Path, default=Path("results/swingup_example"), help="video folder")
    args = parser.parse_args(argv)
    # quick: a coarse graph, 250 steps, every fifth step filmed; else the scene's graph, the suite's episode
    overrides, steps, every = ({"cells": (60, 50), "samples": 8}, 250, 5) if args.quick else (None, 1000, 2)
    gl, why = gl_available()
    env = gym.make(
        "hlmdp/DMC-pendulum-swingup-v0",
        terminate_on_success=False,
        render_mode="rgb_array" if gl else None,
    )

    # 1-2. The task description and its policy: the graph of the suite's own model, z of its reward.
    task = env.unwrapped.task_description()
    policy = lmdp_policy(env, seed=0, graph_overrides=overrides)
    g = policy.graph
    print(f"{task.scene}: {g.n} cells over (angle, velocity), {g.report['physics_steps']:.3g} steps sampled")
    print(f"average cost of the controlled chain: {policy.task.average_cost:.3f} per macro-step")

    # 3. One episode from the observation alone.
    obs, _ = env.reset(seed=args.seed)
    policy.reset(seed=args.seed)
    policy.new_episode()
    rewards, frames = [], []
    for t in range(steps):
        obs, r, *_ = env.step(policy.act(obs))
        rewards.append(r)
        if gl and t % every == 0:
            frames.append(env.render())
    rewards = np.array(rewards)
    up = np.flatnonzero(rewards >= 1.0 - 1e-6)
    first = int(up[0]) if up.size else -1
    print(
        f"return {rewards.sum():.1f} over {steps} steps; upright from step {first}, {up.size} steps upright"
    )

    # 4. The video.
    video = None
    if gl:
        video = write_video(np.array(frames), args.out / "pendulum_swingup.mp4", fps=50 / every)
        print(f"video: {video}")
    else:
        print(f"no video: {why}")
    policy.close()
    env.close()
    return {"return": float(rewards.sum()), "first_upright": first, "upright": int(up.size), "video": video}


if __name__ == "__main__":
    main()
