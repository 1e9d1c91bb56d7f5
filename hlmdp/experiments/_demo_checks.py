"""The demo's size checks, run before any work: a graph or a batch of episodes beyond the machine, NMF
subtasks the grid cannot give, a reach-and-hold episode shorter than one physics step."""

from __future__ import annotations

import math
import os
from typing import Protocol

import mujoco

from hlmdp.experiments._demo_steps import SUBTASK_CELLS
from hlmdp.mujoco.budget import check_execution_budget, check_graph_budget, check_simulation_time
from hlmdp.mujoco.executors import PLANNING_EXECUTORS
from hlmdp.mujoco.grid import GridSettings
from hlmdp.mujoco.scenes import read_model, scene
from hlmdp.parallel import Backend
from hlmdp.utils import max_workers


class DemoSizes(Protocol):
    """The settings of :class:`hlmdp.experiments.mujoco_demo.DemoConfig` the size checks read."""

    scene: str
    quick: bool
    n_candidates: int
    max_steps: int
    nthread: int | None
    backend: Backend
    subtasks: int | None
    hold_seconds: float

    @property
    def n_episodes(self) -> int: ...


__all__ = ["check_sizes"]


def check_sizes(cfg: DemoSizes, settings: GridSettings, threads: int) -> None:
    """Refuse, before any work, a demo whose graph or executed episodes need more memory or time than the
    machine has (:mod:`hlmdp.mujoco.budget`; the message gives the estimate and the flag to change), NMF
    subtasks the grid cannot give, and a reach-and-hold episode shorter than one physics step."""
    if cfg.nthread is not None and cfg.nthread > max_workers():
        raise ValueError(
            f"--nthread must be at most {max_workers()} (4 per CPU, at least 32), got {cfg.nthread}"
        )
    sc = scene(cfg.scene)
    model = mujoco.MjModel.from_xml_string(read_model(cfg.scene, render=False))
    workers = threads if cfg.backend.kind == "serial" else (cfg.backend.workers or os.cpu_count() or 1)
    n_all = math.prod(settings.cells)
    fix = "a smaller --cells or --samples"
    check_graph_budget(settings, model.nq, model.nu, name=cfg.scene, threads=workers, n_cells=n_all, fix=fix)
    look = max(cfg.n_candidates + 3**model.nu, settings.samples)  # receding's grid; target's stored controls
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    check_execution_budget(cfg.n_episodes, look, nstate, model.nu, fix="fewer --episodes or --n-candidates")
    runs = len(PLANNING_EXECUTORS) + 2  # every executor, the random baseline, the composed goal
    macro = settings.hold + settings.brake
    steps = float(cfg.n_episodes) * cfg.max_steps * runs * look * macro
    if "reacher" in sc.tags:  # reach and hold: a receding decision every `hold` physics steps
        T = cfg.hold_seconds / (3 if cfg.quick else 1) / model.opt.timestep
        steps += float(cfg.n_episodes) * T * (1 + (3**model.nu + cfg.n_candidates) * macro / settings.hold)
    check_simulation_time(steps, threads, what=f"{cfg.n_episodes:,} episodes of up to {cfg.max_steps:,} "
                          f"macro-steps x {runs} runs", fix="fewer --max-steps, --episodes or --n-candidates" + (", or a shorter --hold-seconds" if "reacher" in sc.tags else ""))  # fmt: skip
    k = sc.subtasks if cfg.subtasks is None else cfg.subtasks
    if k > 0 and n_all > SUBTASK_CELLS:
        raise ValueError(f"NMF subtasks need the dense task basis of at most {SUBTASK_CELLS} cells; the grid "
                         f"{settings.cells} has {n_all:,}: use --subtasks 0 or a smaller --cells")  # fmt: skip
    if k > n_all:
        raise ValueError(f"--subtasks must be at most the {n_all} cells of the grid, got {k}")
    if "reacher" in sc.tags and round(cfg.hold_seconds / (3 if cfg.quick else 1) / model.opt.timestep) < 1:
        least = model.opt.timestep * (3 if cfg.quick else 1)
        raise ValueError(f"--hold-seconds must be at least one physics step ({least:g} s{' with --quick' if cfg.quick else ''}), got {cfg.hold_seconds:g}")  # fmt: skip
