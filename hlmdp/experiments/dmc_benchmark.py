"""dm_control's own benchmark: full-episode returns of the zero-shot LMDP policy against sampling MPC.

Tasks are the suite's ``reacher-easy``, ``reacher-hard`` and ``point_mass-easy`` (gymnasium ids
``hlmdp/DMC-<task>-v0`` with ``terminate_on_success=False``, so every episode runs dm_control's 1000 steps
and the return is the suite's score). Policies, all acting from the observation alone:

* ``lmdp``: :class:`hlmdp.policies.MuJoCoLMDPPolicy` with its dm_control defaults: the graph of the task's
  own model (scenes ``dmc_reacher`` / ``dmc_point_mass``; one graph per domain serves every target, the
  desirability of each new target is one back-substitution, Sec. 3.2's task composition), the
  ``receding`` executor and the local controller near the target.
* ``local_only``: the ablation, the local controller alone from the first step (no graph).
* ``mppi``: :class:`hlmdp.baselines.MPPIPolicy` on the true simulator (no sampling up front, its
  compute is spent at every step).
* ``random``: uniform controls.

Recorded: ``returns[task][policy] = {mean, sd, min, per_episode}``; ``time_in_target[task][policy]``
(per episode, steps whose reward reaches 1 - 1e-6: the effector inside the reward's bound);
``first_contact[task][policy]`` (first such step, -1 if none); ``sample_steps[task]`` (physics steps
spent sampling the LMDP graph; the other policies sample nothing up front); ``seconds_per_step[policy]``
(wall clock of ``act`` per env step over all tasks) and ``seconds_per_step_per_task[policy][task]``;
``lookahead_per_step[policy][task]`` (simulated physics steps per env step); the env seeds (episode ``i``
uses seed ``first_seed + i``, for the env and the policy; the controllers were developed on seeds
1000-1009 and checked on 5000-5049, so the default 7000-7049 are fresh) and the machine's load average
(timings are wall clock on a shared machine).
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np

from hlmdp.baselines import MPPIPolicy, episode_returns
from hlmdp.experiment import Config, Experiment
from hlmdp.mujoco.control import PD_GAINS, JacobianPD
from hlmdp.policies import MuJoCoLMDPPolicy, Policy, RandomPolicy

TASKS = ("reacher-easy", "reacher-hard", "point_mass-easy")
POLICIES = ("lmdp", "local_only", "mppi", "random")
HIT = 1.0 - 1e-6  # a step "in the target": the reward's bound is met


@dataclass(frozen=True)
class DmcBenchmarkConfig(Config):
    """``episodes`` full episodes per task on env seeds ``first_seed + i`` (``max_steps``: cut episodes,
    for smoke tests only); MPPI's ``mppi_horizon`` and ``mppi_samples``."""

    tasks: tuple[str, ...] = TASKS
    policies: tuple[str, ...] = POLICIES
    episodes: int = 50
    first_seed: int = 7000
    max_steps: int | None = None
    mppi_horizon: int = 20
    mppi_samples: int = 64


class LocalOnly(Policy):
    """The ablation: the local controller from the first step, everywhere (no graph, no look-ahead)."""

    def __init__(self, env: gym.Env) -> None:
        task = env.unwrapped.task_description()
        self.reacher = task.region is None
        gains = dataclasses.replace(PD_GAINS[task.controller], near=1.0)
        self.pd = JacobianPD.of(env.unwrapped.model, gains)
        self.nq = env.unwrapped.model.nq
        self.target = None if self.reacher else np.array(task.region.pos)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to seed: the controller is deterministic."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        nq = self.nq
        target = obs[2 * nq :] if self.reacher else self.target
        return self.pd.control(obs[:nq], obs[nq : 2 * nq], target).astype(np.float32)


def make_policy(name: str, env: gym.Env, config: DmcBenchmarkConfig) -> Policy:
    """The policy ``name`` for ``env`` (each is reset with the episode's seed by :func:`episode_returns`)."""
    if name == "lmdp":
        return MuJoCoLMDPPolicy.for_env(env, seed=0)
    if name == "local_only":
        return LocalOnly(env)
    if name == "mppi":
        return MPPIPolicy.for_env(env, seed=0, horizon=config.mppi_horizon, samples=config.mppi_samples)
    if name == "random":
        return RandomPolicy(env.action_space)
    raise ValueError(f"unknown policy {name!r}; choose from {POLICIES}")


def _lookahead(policy: Policy, steps: int) -> float:
    if isinstance(policy, MuJoCoLMDPPolicy):
        return policy.decisions * policy.lookahead_per_decision() / steps
    if isinstance(policy, MPPIPolicy):
        return policy.physics_steps / steps
    return 0.0


def run(config: DmcBenchmarkConfig, seeds: list[int]) -> dict:
    for t in config.tasks:
        if t not in TASKS:
            raise ValueError(f"unknown task {t!r}; choose from {TASKS}")
    env_seeds = list(range(config.first_seed, config.first_seed + config.episodes))
    out: dict[str, Any] = {
        "env_seeds": env_seeds,
        "load_average_start": list(os.getloadavg()),
        "returns": {},
        "time_in_target": {},
        "first_contact": {},
        "sample_steps": {},
        "graph": {},
        "seconds_per_step_per_task": {},
        "lookahead_per_step": {},
        "local_share": {},
        "wall_seconds": {},
    }
    spent: dict[str, list[float]] = {}
    for task in config.tasks:
        env = gym.make(f"hlmdp/DMC-{task}-v0", terminate_on_success=False)
        for key in ("returns", "time_in_target", "first_contact"):
            out[key][task] = {}
        for name in config.policies:
            policy = make_policy(name, env, config)
            if name == "lmdp":
                out["sample_steps"][task] = int(policy.graph.report["physics_steps"])
                rep = policy.graph.report
                out["graph"][task] = {"scene": policy.graph.name, "cells": int(policy.graph.n)} | {
                    k: rep.get(k) for k in ("self_loop_share", "drift_max_cells")
                }
            res, hits, first, wall = _episodes(env, policy, env_seeds, config.max_steps)
            R = res["returns"]
            out["returns"][task][name] = {
                "mean": float(R.mean()),
                "sd": float(R.std()),
                "min": float(R.min()),
                "per_episode": R.tolist(),
            }
            out["time_in_target"][task][name] = hits.tolist()
            out["first_contact"][task][name] = first.tolist()
            steps = int(res["steps"].sum())
            out["seconds_per_step_per_task"].setdefault(name, {})[task] = res["seconds_per_step"]
            out["lookahead_per_step"].setdefault(name, {})[task] = _lookahead(policy, steps)
            out["wall_seconds"].setdefault(name, {})[task] = wall
            if isinstance(policy, MuJoCoLMDPPolicy):
                out["local_share"][task] = policy.local_steps / steps
            spent.setdefault(name, []).append(res["seconds_per_step"] * steps)
            spent.setdefault(name + "/steps", []).append(steps)
            policy.close()
        env.close()
    out["seconds_per_step"] = {
        name: float(sum(spent[name]) / max(1, sum(spent[name + "/steps"]))) for name in config.policies
    }
    out["load_average_end"] = list(os.getloadavg())
    return out


def _episodes(
    env: gym.Env, policy: Policy, env_seeds: list[int], max_steps: int | None
) -> tuple[dict, np.ndarray, np.ndarray, float]:
    """:func:`episode_returns` of ``policy``, the steps in the target and the first of them per episode,
    and the wall time."""
    hits = np.zeros(len(env_seeds), dtype=np.int64)
    first = np.full(len(env_seeds), -1, dtype=np.int64)

    def on_step(e: int, t: int, r: float) -> None:
        if r >= HIT:
            hits[e] += 1
            if first[e] < 0:
                first[e] = t

    t0 = time.perf_counter()
    res = episode_returns(env, policy, env_seeds, max_steps=max_steps, on_step=on_step)
    return res, hits, first, time.perf_counter() - t0


CONFIG = DmcBenchmarkConfig()
QUICK = replace(CONFIG, episodes=3)

EXPERIMENT = Experiment(
    id="dmc_benchmark",
    title="dm_control's reacher-easy/hard and point_mass-easy: zero-shot LMDP vs MPPI vs random, full episodes",
    thesis="Sec. 3.2 (zero-shot task composition) on dm_control's own benchmark protocol",
    run=run,
    config=CONFIG,
    quick=QUICK,
)
