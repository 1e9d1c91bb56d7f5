"""The steps of the MuJoCo demo (:mod:`hlmdp.experiments.mujoco_demo`): solve, execute, reach and hold, subtasks.

Each step takes the scene's cell graph and the demo's :class:`~hlmdp.experiments.mujoco_demo.DemoConfig`
and returns plain numbers (and, for the figures, the executed episodes); the demo module assembles them
into its summary.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from sklearn.metrics import adjusted_rand_score

from hlmdp.desirability import Desirability
from hlmdp.envs.mujoco_env import MuJoCoEnv, UnionRegion
from hlmdp.mujoco.control import PD_GAINS, JacobianPD
from hlmdp.mujoco.execute import Episodes, execute, random_starts
from hlmdp.mujoco.executors import EXECUTORS, ExecutorOptions
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.scenes import Region, Scene, TargetRegion
from hlmdp.policies import MuJoCoLMDPPolicy
from hlmdp.subtasks import SubtaskNMF
from hlmdp.tasks import TaskBasis

__all__ = ["DemoSettings", "Recorded", "execute_all", "reach_and_hold", "solve_tasks", "subtasks"]


class DemoSettings(Protocol):
    """The demo settings the steps read (:class:`hlmdp.experiments.mujoco_demo.DemoConfig` has them)."""

    scene: str
    quick: bool
    seed: int
    n_candidates: int
    max_steps: int
    composed_executor: str
    nthread: int | None
    video: bool
    hold_seconds: float

    @property
    def n_episodes(self) -> int: ...


def solve_tasks(graph: CellGraph, r1: Region, r2: Region, names: tuple[str, str], solver: str) -> dict:
    """Solve both tasks at once, re-solve the first, and compose their OR zero-shot (Eqn 3.2)."""
    lm = graph.lmdp
    cells1, cells2 = graph.region_cells(r1), graph.region_cells(r2)
    q1, q2 = lm.goal(cells1), lm.goal(cells2)
    shared = np.intersect1d(cells1, cells2)
    if shared.size:  # q1 + q2 would exceed 1 there: the OR of Eqn 3.2 with w = (1, 1) needs disjoint goals
        raise ValueError(
            f"{graph.name}: the goal regions {names[0]!r} and {names[1]!r} share {shared.size} cell(s) "
            f"(e.g. cell {int(shared[0])}); the zero-shot OR needs disjoint regions: choose other tasks"
        )
    # Sparse LU fill-in grows fast on 3-D grids (~15 s at 14k cells); power iteration converges quickly
    # there because every step leaves to a shadow with probability alpha / (1 + alpha).
    method = solver if solver != "auto" else ("direct" if graph.n <= 5000 else "power")
    t0 = time.perf_counter()
    Z = lm.solve(np.stack([q1, q2], axis=1), method=method)  # two tasks at once (the task basis)
    solve_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    lm.solve(q1, method=method)  # re-solve (the direct solver reuses its cached factorisation)
    resolve_s = time.perf_counter() - t0
    residual = max(lm.residual(Z[:, 0], q1), lm.residual(Z[:, 1], q2))
    # Zero-shot OR composition from the two-task basis (Eqn 3.2: q_B = Q_B w => z_I = Z w, here w = (1, 1)),
    # checked against solving the composed task directly.
    basis = TaskBasis(lm, Z[: lm.n_interior], np.stack([q1, q2], axis=1), names=list(names))
    comp = basis.compose(q1 + q2)
    z_direct = lm.solve(q1 + q2, method=method)
    comp_err = float(np.max(np.abs(comp.z - z_direct) / np.maximum(np.abs(z_direct), 1e-300)))
    return {
        "cells1": cells1, "cells2": cells2, "comp": comp, "comp_err": comp_err, "method": method,
        "solve_s": solve_s, "resolve_s": resolve_s, "residual": residual,
        "task1": Desirability.from_z(lm, Z[:, 0]), "task_or": Desirability.from_z(lm, comp.z),
    }  # fmt: skip


def _record(cfg: DemoSettings) -> int:
    """Episodes whose trajectories the videos and heat-maps draw."""
    return 0 if not cfg.video else (1 if cfg.quick else 2)


def execute_all(graph: CellGraph, plan: dict, r1: Region, r2: Region, cfg: DemoSettings) -> dict:
    """Every executor on the goal and ``cfg.composed_executor`` on the OR of both goals, each from its own
    seed stream; with the graph's predicted macro-steps."""
    E, task1, task_or = cfg.n_episodes, plan["task1"], plan["task_or"]
    s_starts, s_comp, *s_exec = np.random.SeedSequence(cfg.seed).spawn(2 + len(EXECUTORS) + 1)
    starts = random_starts(graph, E, exclude=r1, seed=np.random.default_rng(s_starts))
    starts_c = _starts_outside(graph, E, [r1, r2], np.random.default_rng(s_comp))
    start_cells = graph.locate(starts)
    pred_u = float(np.mean(graph.predicted_steps(task1, plan["cells1"], start_cells)))
    pred_p = float(np.mean(graph.predicted_steps(None, plan["cells1"], start_cells)))
    both = np.union1d(plan["cells1"], plan["cells2"])
    pred_c = float(np.mean(graph.predicted_steps(task_or, both, graph.locate(starts_c))))
    kw = {"max_steps": cfg.max_steps, "nthread": cfg.nthread}
    runs: dict = {"metrics": {}, "execute_s": {}}
    for i, ex in enumerate(EXECUTORS):
        t0 = time.perf_counter()
        rec = _record(cfg) if ex in ("greedy", "random") else 0
        ep = execute(graph, None if ex == "random" else task1, r1, starts, ExecutorOptions(ex, cfg.n_candidates),
                     seed=np.random.default_rng(s_exec[i]), record=rec, **kw)  # fmt: skip
        runs["execute_s"][ex] = time.perf_counter() - t0
        runs[ex] = ep
        runs["metrics"][ex] = {**ep.metrics(), "predicted_steps": pred_p if ex == "random" else pred_u}
    t0 = time.perf_counter()
    either = UnionRegion((r1, r2), f"{r1.label} OR {r2.label}")
    ep_c = execute(graph, task_or, either, starts_c, ExecutorOptions(cfg.composed_executor, cfg.n_candidates),
                   seed=np.random.default_rng(s_exec[-1]), record=_record(cfg), **kw)  # fmt: skip
    runs["execute_s"]["composed"] = time.perf_counter() - t0
    runs["composed"] = ep_c
    runs["composed_metrics"] = {
        **ep_c.metrics(), "predicted_steps": pred_c, "executor": cfg.composed_executor,
        "reached": _which_goal(graph, ep_c, [r1, r2]),
    }  # fmt: skip
    return runs


def _starts_outside(graph: CellGraph, n: int, regions: list[Region], rng: np.random.Generator) -> np.ndarray:
    ok = np.ones(graph.n, dtype=bool)
    for r in regions:
        ok[graph.region_cells(r)] = False
    out = random_starts(graph, 4 * n, seed=rng)
    keep = out[ok[graph.locate(out)]]
    if len(keep) < n:
        raise ValueError("too few start cells outside the goal regions")
    return keep[:n]


def _which_goal(graph: CellGraph, ep: Episodes, regions: list[Region]) -> dict:
    """How many successful composed episodes ended in each region (judged on the final true state)."""
    return {
        getattr(r, "label", str(i)): int((r.contains(graph.model, ep.final) & ep.success).sum())
        for i, r in enumerate(regions)
    }


@dataclass
class Recorded:
    """Recorded true ``qpos`` trajectories (what the figures draw)."""

    trajectories: list[np.ndarray]


def reach_and_hold(graph: CellGraph, task: Desirability, region: TargetRegion, cfg: DemoSettings) -> dict:
    """Reach with ``receding`` and hold with the local controller: the LMDP policy in the reacher env.

    Every episode starts at rest at a random start outside the goal and runs ``hold_seconds`` of physics
    steps in the env (:class:`~hlmdp.envs.mujoco_env.MuJoCoEnv`, the target fixed, episodes not ended on
    success); the policy (:class:`~hlmdp.policies.MuJoCoLMDPPolicy` on the demo's graph and its ``task``)
    hands over to its :class:`~hlmdp.mujoco.control.JacobianPD` while the fingertip is within the hand-off
    radius of the target centre and re-decides every ``hold`` steps elsewhere (no braking).
    ``time_in_target`` is the share of steps the env reports the true fingertip inside the target.
    """
    E, dt = cfg.n_episodes, graph.model.opt.timestep
    T = max(1, round(cfg.hold_seconds / (3 if cfg.quick else 1) / dt))
    ss_starts, ss_exec = np.random.SeedSequence([cfg.seed, 13]).spawn(2)
    starts = random_starts(graph, E, exclude=region, seed=np.random.default_rng(ss_starts))
    pd = JacobianPD.of(graph.model, PD_GAINS["reacher"])
    policy = MuJoCoLMDPPolicy(
        graph, reacher=True, radius=region.radius, executor=ExecutorOptions("receding", cfg.n_candidates),
        seed=np.random.default_rng(ss_exec), local=pd,
    )  # fmt: skip
    policy.set_desirability(task, target=np.asarray(region.pos))
    env = MuJoCoEnv(
        cfg.scene, target=region.pos, radius=region.radius, max_steps=None, terminate_on_success=False
    )
    inside, trajectories, record = np.zeros((E, T), dtype=bool), [], _record(cfg)
    try:
        for e in range(E):
            obs, _ = env.reset(options={"start": starts[e]})
            policy.new_episode()
            traj = [obs[: env.nq].copy()]
            for t in range(T):
                obs, _, _, _, info = env.step(policy.control(obs))  # the float64 control, as planned
                inside[e, t] = info["success"]
                if e < record:
                    traj.append(obs[: env.nq].copy())
            if e < record:
                trajectories.append(np.array(traj))
    finally:
        env.close()
        policy.close()
    share, hit = inside.mean(axis=1), inside.any(axis=1)
    first = np.where(hit, inside.argmax(axis=1) + 1, -1) * dt
    summary = {
        "executor": "receding + local hold",
        "episodes": E,
        "seconds": T * dt,
        "time_in_target": float(share.mean()),
        "time_in_target_per_episode": share.tolist(),
        "reached": float(hit.mean()),
        "first_contact_s": [float(f) if f >= 0 else None for f in first],
        "hand_off_radius": pd.near,
    }
    return {"summary": summary, "episodes": Recorded(trajectories)}


def subtasks(graph: CellGraph, sc: Scene, k: int, *, seed: int) -> tuple[dict, np.ndarray]:
    """NMF subtasks of the full (singleton-goal) task basis; do the scene's rooms emerge?

    The basis is dense ``(n, n)``, so this is for graphs of a few thousand cells at most. Each cell is
    labelled by its strongest subtask (``argmax_j D[s, j]``); with rooms defined, the labels of the cells
    inside rooms are compared with the rooms (adjusted Rand index; 1 = the rooms exactly). Returns the
    numbers and the ``(n,)`` labels.
    """
    if graph.n > 5000:
        raise ValueError(f"NMF subtasks need the dense {graph.n} x {graph.n} task basis; use --subtasks 0")
    t0 = time.perf_counter()
    basis = TaskBasis.from_lmdp(graph.lmdp)
    nmf = SubtaskNMF(k, random_state=seed, max_iter=300).fit(basis.Z)
    fit_s = time.perf_counter() - t0
    labels = nmf.D_.argmax(axis=1)
    res: dict = {
        "k": k,
        "fit_s": fit_s,
        "reconstruction_err": float(nmf.reconstruction_err_),
        "cells_per_subtask": np.bincount(labels, minlength=k).tolist(),
    }
    if sc.rooms:
        room = -np.ones(graph.n, dtype=np.int64)
        for i, r in enumerate(sc.rooms.values()):
            room[r.contains(graph.model, graph.centres)] = i
        inside = room >= 0
        res["rooms_ari"] = float(adjusted_rand_score(room[inside], labels[inside]))
        res["rooms"] = list(sc.rooms)
        # for each subtask: the room holding most of its cells, and that share
        best = [np.bincount(room[inside & (labels == j)], minlength=len(sc.rooms)) for j in range(k)]
        res["subtask_room"] = [list(sc.rooms)[int(b.argmax())] if b.sum() else None for b in best]
        res["subtask_room_share"] = [float(b.max() / b.sum()) if b.sum() else None for b in best]
    return res, labels
