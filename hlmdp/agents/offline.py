"""The offline multitask LMDP (Alg. 1, thesis Sec. 3.2-3.3): a z-learner told each task and warm-started.

For each task of a sequence the agent is told ``q_B``, initialises its estimate (appendix A.3), then
z-learns for a fixed number of episodes with the learning rate reset (:class:`~hlmdp.agents.ZLearning`).
The initialisation is what the offline agent adds to the flat one: a composition from a task library
(Eqn 3.2-3.3, :meth:`hlmdp.tasks.TaskBasis.compose`), the previous task's estimate, or a blank slate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hlmdp.agents.base import run_sequence
from hlmdp.agents.zlearning import ZLearning
from hlmdp.lmdp import LMDP
from hlmdp.tasks import TaskBasis
from hlmdp.utils import as_generator, quiet_progress

__all__ = ["INITS", "MLMDPResult", "offline_mlmdp"]

INITS = ("exact", "rollover", "reset")


@dataclass(frozen=True)
class MLMDPResult:
    """Result of :func:`offline_mlmdp`.

    Attributes:
        steps: ``(runs, n_tasks * epochs)`` steps per episode, tasks concatenated in presentation order.
        success: ``(runs, n_tasks * epochs)`` bool, episode ended in a goal boundary.
        init_error: ``(runs, n_tasks)`` ``||z0_I - z*_I||_2`` of the initial estimate of each task.
        task_error: ``(n_tasks,)`` task-similarity error ``||Q_B w - q_B||`` of the composition (NaN unless
            ``init="exact"``).
        z: ``(runs, n_states)`` final estimates.
    """

    steps: np.ndarray
    success: np.ndarray
    init_error: np.ndarray
    task_error: np.ndarray
    z: np.ndarray


def _task_columns(lm: LMDP, tasks: ArrayLike) -> np.ndarray:
    """Tasks as the columns of an ``(n_boundary, n_tasks)`` array, each validated."""
    if isinstance(tasks, np.ndarray) and tasks.ndim == 2:
        Q = lm.check_task(tasks)
    else:
        cols = [lm.check_task(t) for t in tasks]
        if not cols or any(c.ndim != 1 for c in cols):
            raise ValueError(f"tasks must be a non-empty sequence of ({lm.n_boundary},) tasks")
        Q = np.column_stack(cols)
    if Q.ndim != 2 or Q.shape[1] == 0:
        raise ValueError(f"tasks must be an (n_boundary={lm.n_boundary}, n_tasks) array, got shape {Q.shape}")
    return Q


class _Initialiser:
    """``start(j, q_B) -> z0`` for :func:`~hlmdp.agents.base.run_sequence` (``None``: z = 1, appendix A.2)
    that records each task's initialisation error ``||z0_I - z*_I||`` per run, and for ``"exact"`` the
    composition's task-similarity error."""

    def __init__(
        self, agent: ZLearning, init: str, library: TaskBasis | None, compose_method: str, z_star: np.ndarray
    ) -> None:
        self.agent, self.init, self.library, self.compose_method = agent, init, library, compose_method
        self.z_star = z_star  # (n_interior, n_tasks)
        self.init_error = np.zeros((agent.runs, z_star.shape[1]))
        self.task_error = np.full(z_star.shape[1], np.nan)

    def __call__(self, j: int, q_B: np.ndarray) -> np.ndarray | None:
        z0 = self._estimate(j, q_B)
        nI, runs = self.agent.n_interior, self.agent.runs
        z0_I = np.ones(nI) if z0 is None else z0[..., :nI]
        self.init_error[:, j] = np.linalg.norm(np.broadcast_to(z0_I, (runs, nI)) - self.z_star[:, j], axis=1)
        return z0

    def _estimate(self, j: int, q_B: np.ndarray) -> np.ndarray | None:
        if self.init == "exact":
            comp = self.library.compose(q_B, method=self.compose_method)
            self.task_error[j] = comp.error
            return np.maximum(comp.z, 0.0)
        if self.init == "rollover" and j > 0:
            z0 = np.array(self.agent.z, dtype=np.float64)
            z0[:, self.agent.n_interior :] = q_B
            return z0
        return None  # the flat agent's blank slate


def offline_mlmdp(
    lm: LMDP,
    tasks: ArrayLike,
    *,
    init: str = "exact",
    library: TaskBasis | None = None,
    compose_method: str = "lstsq",
    epochs: int = 500,
    max_steps: int = 100,
    runs: int = 1,
    seed: int | np.random.Generator | None = None,
    **agent_options: str | float,
) -> MLMDPResult:
    """The offline multitask LMDP (Alg. 1) over a sequence of tasks, batched over ``runs``.

    For each task in turn the agent is told ``q_B`` and initialises its estimate (A.3), then runs
    ``epochs`` episodes of z-learning (at most ``max_steps`` steps each) with the learning rate reset to
    ``alpha0`` (``hlmdp.agents.ZLearning.set_task``):

    * ``init="exact"``: ``z0 = Z w`` with ``w`` from :meth:`TaskBasis.compose` on ``library`` (default: the
      full singleton basis, so ``z0 = z*``; with a smaller / distilled library this is the inexact
      initialisation of Eqn 3.3). Negative composed entries (possible with least squares) are clipped to
      0 because the controlled dynamics need ``z >= 0``; the boundary entries are the known ``q_B``.
    * ``init="rollover"``: keep the previous task's learned ``z`` (interior), with the new ``q_B`` as boundary
      (ones for the first task, like reset).
    * ``init="reset"``: ``z = 1`` at every state (A.2), the flat agent's blank slate (``set_task(q_B, None)``).

    Args:
        lm: the LMDP.
        tasks: ``(n_boundary, n_tasks)`` array of tasks as columns, or a sequence of ``(n_boundary,)`` tasks,
            in presentation order.
        init: ``"exact"``, ``"rollover"`` or ``"reset"``.
        library: task library for ``init="exact"``.
        compose_method: ``"lstsq"`` (Alg. 1 line 3), ``"lambda"`` or ``"nnls"``.
        epochs: episodes per task.
        max_steps: step limit per episode.
        runs: independent runs advanced together.
        seed: int, Generator or None.
        **agent_options: passed to :class:`hlmdp.agents.ZLearning` (``sampling``, ``weighted``, ``alpha0``,
            ``decay``).

    Returns:
        :class:`MLMDPResult`.
    """
    if init not in INITS:
        raise ValueError(f"init must be one of {INITS}, got {init!r}")
    Q = _task_columns(lm, tasks)
    if epochs < 1 or max_steps < 1:
        raise ValueError(f"epochs and max_steps must be >= 1, got {epochs}, {max_steps}")
    if init == "exact" and library is None:
        library = TaskBasis.from_lmdp(lm)
    z_star = lm.solve(Q)[: lm.n_interior]  # (n_interior, n_tasks) for the initialisation errors
    agent = ZLearning(lm, runs, seed=as_generator(seed), **agent_options)
    start = _Initialiser(agent, init, library, compose_method, z_star)
    with quiet_progress():  # one step of its callers' loops: no progress bar of its own
        curves = run_sequence(agent, list(Q.T), epochs, max_steps, start=start)
    return MLMDPResult(curves.steps, curves.success, start.init_error, start.task_error, np.array(agent.z))
