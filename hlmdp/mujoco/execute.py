"""Carrying graph plans out in the simulator, from the true continuous state: the batch loop.

:func:`execute` advances many episodes at once: each macro-step is one batched ``mujoco.rollout`` call over
the active episodes (``hold`` steps of a chosen control, then ``brake`` zero steps, as in the graph), the
control chosen by an executor (:mod:`hlmdp.mujoco.executors`) from the true simulator state. The current
cell is always read off the true state, and success is judged on the true state (``region.contains``),
never on cells.

Metrics (:meth:`Episodes.metrics`): success rate; macro-steps and simulated seconds to the goal (means over
the successful episodes); target fidelity (share of macro-steps landing in the intended cell, ``None`` where
there is none); the share of executed cell transitions ``s -> s'`` already in the graph (``counts > 0``).
:meth:`hlmdp.mujoco.graph.CellGraph.predicted_steps` gives the graph's expected macro-steps to the goal
cells from given cells.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from hlmdp.desirability import Desirability
from hlmdp.mujoco.executors import ExecutorOptions, check_task, choose_controls
from hlmdp.mujoco.graph import CellGraph
from hlmdp.mujoco.scenes import Region
from hlmdp.mujoco.simulator import Simulator
from hlmdp.utils import as_generator, check_count, progress

__all__ = ["Episodes", "execute", "random_starts"]


@dataclass
class Episodes:
    """Outcome of a batch of executed episodes.

    Attributes:
        executor: the executor's name.
        success: ``(E,)`` bool, the true state reached the goal region within ``max_steps``.
        steps: ``(E,)`` macro-steps taken (to the goal, or ``max_steps``).
        seconds: ``(E,)`` simulated seconds taken.
        from_cell, to_cell, intended: ``(T,)`` per executed macro-step (over all episodes): the true cell
            before and after, and the intended cell (-1 when the executor has none).
        episode: ``(T,)`` episode of each executed macro-step.
        in_graph: ``(T,)`` bool, ``counts[from, to] > 0``.
        trajectories: for the first ``record`` episodes, ``(steps * (hold + brake) + 1, nq)`` true ``qpos``.
        starts: ``(E, nq)`` start positions.
        final: ``(E, nq)`` true positions at the end of each episode.
    """

    executor: str
    success: np.ndarray
    steps: np.ndarray
    seconds: np.ndarray
    from_cell: np.ndarray
    to_cell: np.ndarray
    intended: np.ndarray
    episode: np.ndarray
    in_graph: np.ndarray
    starts: np.ndarray
    final: np.ndarray
    trajectories: list[np.ndarray] = field(default_factory=list)

    def metrics(self) -> dict[str, Any]:
        """``success``, ``steps``, ``seconds`` (means over successes, None if none), ``fidelity``, ``in_graph``."""
        ok = self.success
        has = self.intended >= 0
        return {
            "success": float(ok.mean()),
            "steps": float(self.steps[ok].mean()) if ok.any() else None,
            "seconds": float(self.seconds[ok].mean()) if ok.any() else None,
            "fidelity": float((self.to_cell[has] == self.intended[has]).mean()) if has.any() else None,
            "in_graph": float(self.in_graph.mean()) if len(self.in_graph) else None,
            "episodes": len(ok),
            "transitions": len(self.from_cell),
        }


def random_starts(
    graph: CellGraph, n: int, *, exclude: Region | None = None, seed: int | np.random.Generator | None = None
) -> np.ndarray:
    """``(n, nq)`` uniformly random true start positions in free cells (cells of ``exclude`` region left out).

    Points keep ``settings.margin`` from every cell face, so no start touches a wall.
    """
    rng = as_generator(seed)
    ok = np.ones(graph.n, dtype=bool)
    if exclude is not None:
        ok[graph.region_cells(exclude)] = False
    cells = rng.choice(np.flatnonzero(ok), size=n)
    m = graph.settings.margin
    lo = graph.grid.cell_lo(graph.grid.unflat(graph.flat[cells])) + m
    return lo + rng.random((n, graph.grid.d)) * (graph.grid.width - 2 * m)


def execute(
    graph: CellGraph,
    task: Desirability | None,
    region: Region,
    starts: np.ndarray,
    executor: str | ExecutorOptions = "greedy",
    *,
    max_steps: int = 100,
    record: int = 0,
    seed: int | np.random.Generator | None = None,
    nthread: int | None = None,
) -> Episodes:
    """Run ``E`` episodes of one executor in the simulator, all in parallel.

    Args:
        graph: the :class:`~hlmdp.mujoco.graph.CellGraph`.
        task: the task's :class:`~hlmdp.desirability.Desirability` (``graph.solve(region)``); None for
            ``"random"``.
        region: the goal region (``contains(model, qpos)`` judges success on the true state).
        starts: ``(E, nq)`` true start positions (at rest).
        executor: the :class:`~hlmdp.mujoco.executors.ExecutorOptions`, or the name of one of
            :data:`~hlmdp.mujoco.executors.EXECUTORS` (with its default settings).
        max_steps: macro-step limit per episode.
        record: keep the full true ``qpos`` trajectory of the first ``record`` episodes (for videos).
        seed: seed of the controls and cell draws.
        nthread: rollout threads.

    Returns:
        :class:`Episodes`.
    """
    options = ExecutorOptions.of(executor)
    model = graph.model
    starts = np.array(starts, dtype=np.float64, ndmin=2)
    if starts.shape[1] != model.nq:
        raise ValueError(f"starts must have shape (E, nq={model.nq}), got {starts.shape}")
    check_count("max_steps", max_steps, 1)
    check_count("record", record, 0)
    task = check_task(graph, options.rule, task)
    rng = as_generator(seed)
    hold, brake = graph.settings.hold, graph.settings.brake
    run = _Run(starts, region.contains(model, starts).astype(bool), min(record, len(starts)))
    with Simulator(model, nthread=nthread) as sim:
        state = sim.states_at(starts)
        for _ in progress(range(max_steps), desc=options.executor):
            act = np.flatnonzero(~run.done)
            if act.size == 0:
                break
            ctrl, intended = choose_controls(graph, task, state[act], options, rng=rng, sim=sim)
            # The executed macro-step (for resample/greedy this repeats the chosen, deterministic rollout).
            new = run.advance(sim, state[act], ctrl, act, hold, brake)
            run.log(act, graph.locate(state[act, sim.qpos]), graph.locate(new[:, sim.qpos]), intended)
            state[act] = new
            run.finish(act, region.contains(model, new[:, sim.qpos]))
        final = state[:, sim.qpos].copy()
    return run.episodes(options.executor, graph.counts, (hold + brake) * model.opt.timestep, final)


class _Run:
    """The bookkeeping of a batch of episodes in :func:`execute`: progress, logs and recorded trajectories."""

    def __init__(self, starts: np.ndarray, success: np.ndarray, record: int) -> None:
        self.starts, self.success, self.record = starts, success, record
        self.done = success.copy()
        self.steps = np.zeros(len(starts), dtype=np.int64)
        self.from_cell: list[np.ndarray] = []
        self.to_cell: list[np.ndarray] = []
        self.intended: list[np.ndarray] = []
        self.episode: list[np.ndarray] = []
        self.trajs: list[list[np.ndarray]] = [[starts[i][None]] for i in range(record)]

    def advance(
        self, sim: Simulator, states: np.ndarray, ctrl: np.ndarray, act: np.ndarray, hold: int, brake: int
    ) -> np.ndarray:
        """One macro-step of the active episodes ``act``, keeping the trajectories of the recorded ones."""
        want = act < self.record
        if not want.any():
            return sim.macro(states, ctrl, hold, brake)
        new, traj = sim.macro(states, ctrl, hold, brake, trajectory=True)
        for j in np.flatnonzero(want):
            self.trajs[act[j]].append(traj[j, :, sim.qpos])
        return new

    def log(self, act: np.ndarray, s: np.ndarray, s_next: np.ndarray, intended: np.ndarray) -> None:
        self.from_cell.append(s)
        self.to_cell.append(s_next)
        self.intended.append(intended)
        self.episode.append(act)

    def finish(self, act: np.ndarray, hit: np.ndarray) -> None:
        """Count the step of the active episodes ``act``; those that ``hit`` the goal are done."""
        self.steps[act] += 1
        self.success[act] |= hit
        self.done[act] |= hit

    def episodes(self, executor: str, counts: sp.csr_matrix, dt_macro: float, final: np.ndarray) -> Episodes:
        def cat(parts: list[np.ndarray]) -> np.ndarray:
            return np.concatenate(parts) if parts else np.zeros(0, np.int64)

        f, t = cat(self.from_cell), cat(self.to_cell)
        return Episodes(
            executor=executor,
            success=self.success,
            steps=self.steps,
            seconds=self.steps * dt_macro,
            from_cell=f,
            to_cell=t,
            intended=cat(self.intended),
            episode=cat(self.episode),
            in_graph=np.asarray(counts[f, t]).ravel() > 0 if len(f) else np.zeros(0, bool),
            starts=self.starts,
            final=final,
            trajectories=[np.concatenate(tr) for tr in self.trajs],
        )
