"""What the batched learners share: runs, seeding, the learning-rate schedule, episodes and task sequences.

A batched learner advances ``runs`` independent runs together in numpy. Each epoch is one episode per run;
the learning rate of Eqn A.5, ``alpha0 / (1 + decay * epoch)``, counts epochs since the current task
started. :class:`BatchedLearner` holds that bookkeeping and the lockstep training loop; a learner adds its
model, :meth:`~BatchedLearner.set_task` and one batched ``_episode``. :func:`run_sequence` presents tasks
one after another (the multitask protocol of Alg. 1 and Alg. 2).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from hlmdp.utils import as_generator, progress, quiet_progress

__all__ = [
    "BatchedLearner",
    "Curves",
    "check_schedule",
    "draw",
    "learning_rate",
    "padded_rows",
    "run_sequence",
]


def check_schedule(runs: object, alpha0: float, decay: float) -> None:
    """Shared argument checks of the batched learners: ``runs >= 1``, ``alpha0`` in (0, 1], ``decay >= 0``."""
    if isinstance(runs, bool) or not isinstance(runs, int | np.integer) or runs < 1:
        raise ValueError(f"runs must be a positive int, got {runs!r}")
    if not (np.isfinite(alpha0) and 0.0 < alpha0 <= 1.0):
        raise ValueError(f"alpha0 must be in (0, 1], got {alpha0}")
    if not (np.isfinite(decay) and decay >= 0.0):
        raise ValueError(f"decay must be >= 0, got {decay}")


def learning_rate(epoch: ArrayLike, alpha0: float = 1.0, decay: float = 0.05) -> np.ndarray | float:
    """Learning-rate schedule of Eqn A.5: ``alpha0 / (1 + decay * epoch)``.

    Args:
        epoch: epochs since the current task started (int or array, ``>= 0``).
        alpha0: initial rate (``alpha0 = 1`` in the thesis).
        decay: decay constant (``0.05`` in the thesis).

    Returns:
        The rate, a float for a scalar ``epoch``, else an array of ``epoch``'s shape.
    """
    e = np.asarray(epoch, dtype=np.float64)
    if not np.all(np.isfinite(e)) or not (np.isfinite(alpha0) and np.isfinite(decay)):
        raise ValueError(f"epoch, alpha0 and decay must be finite, got {epoch}, {alpha0}, {decay}")
    if np.any(e < 0):
        raise ValueError(f"epoch must be >= 0 (counted from the task start), got {epoch}")
    out = alpha0 / (1.0 + decay * e)
    return float(out) if out.ndim == 0 else out


@dataclass
class Curves:
    """Learning curves of ``runs`` independent runs over ``epochs`` episodes.

    Attributes:
        steps: ``(runs, epochs)`` int, steps taken in each episode; entering a non-goal boundary counts as
            ``max_steps`` (appendix A.4), as does running out of steps.
        success: ``(runs, epochs)`` bool, the episode ended in a goal boundary (``q_B > 0``).
    """

    steps: np.ndarray
    success: np.ndarray

    def __post_init__(self) -> None:
        self.steps = np.asarray(self.steps)
        self.success = np.asarray(self.success, dtype=bool)
        if self.steps.ndim != 2 or self.steps.shape != self.success.shape:
            raise ValueError(
                f"steps and success must both be (runs, epochs), got {self.steps.shape} and {self.success.shape}"
            )

    @property
    def runs(self) -> int:
        return self.steps.shape[0]

    @property
    def epochs(self) -> int:
        return self.steps.shape[1]

    @classmethod
    def concatenate(cls, parts: list[Curves]) -> Curves:
        """Join curves of the same runs along the epoch axis (e.g. tasks presented one after another)."""
        if not parts:
            raise ValueError("nothing to concatenate: give at least one Curves")
        return cls(
            np.concatenate([c.steps for c in parts], axis=1),
            np.concatenate([c.success for c in parts], axis=1),
        )


def padded_rows(P: sp.csr_matrix, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Padded neighbour tables of the given CSR rows, built once for vectorised sampling.

    Args:
        P: ``(n, n)`` row-stochastic CSR.
        rows: the rows to tabulate (default all).

    Returns:
        ``nbr`` ``(len(rows), K)`` int successor indices and ``prob`` ``(len(rows), K)`` their probabilities,
        ``K`` the largest row support. Short rows are padded with their last successor at probability 0,
        so a padded slot is never drawn and always indexes a valid state.
    """
    P = sp.csr_matrix(P)
    rows = np.arange(P.shape[0]) if rows is None else np.asarray(rows)
    sub = P[rows].tocsr()
    sub.eliminate_zeros()
    sub.sort_indices()
    counts = np.diff(sub.indptr)
    if np.any(counts == 0):
        bad = int(rows[np.flatnonzero(counts == 0)[0]])
        raise ValueError(f"row {bad} of P has no successor; every tabulated row needs one")
    K = int(counts.max())
    pos = np.arange(K)[None, :]
    take = sub.indptr[:-1, None] + np.minimum(pos, counts[:, None] - 1)
    nbr = sub.indices[take].astype(np.int64)
    prob = np.where(pos < counts[:, None], sub.data[take], 0.0)
    return nbr, prob


def draw(weights: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
    """Inverse-CDF draw of one column per row of non-negative ``weights`` ``(m, K)`` (rows need not sum to 1).

    Returns ``(m,)`` column indices ``k`` with ``P(k) = weights[k] / sum(weights)``; ``uniforms`` in [0, 1).
    """
    c = np.cumsum(weights, axis=1)
    u = uniforms * c[:, -1]
    k = np.sum(c <= u[:, None], axis=1)
    return np.minimum(k, weights.shape[1] - 1)


def _check_positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return int(value)


class BatchedLearner(ABC):
    """``runs`` independent runs of one learner, advanced together; the base of the z- and Q-learners.

    Args:
        runs: number of independent runs ``R``.
        seed: ``int | Generator | None``; one stream (:attr:`rng`) drives every draw, so the same seed
            gives the same curves.
        alpha0, decay: learning-rate schedule of Eqn A.5.

    Attributes:
        runs, rng, alpha0, decay: as given (``rng`` normalised to a Generator).
        epoch: ``(runs,)`` epochs since the current task started (drives the learning rate).
        agent_steps: total transitions taken so far (all runs).

    A subclass sets :attr:`label` (the progress-bar text) and :attr:`task_argument` (what ``set_task``
    takes, for the error when none was set) and implements :attr:`has_task`, ``set_task`` and
    ``_episode(max_steps) -> (steps, success)``, one batched episode of every run.
    """

    label = "learning"
    task_argument = "task"

    def __init__(
        self,
        runs: int,
        *,
        seed: int | np.random.Generator | None = None,
        alpha0: float = 1.0,
        decay: float = 0.05,
    ) -> None:
        check_schedule(runs, alpha0, decay)
        self.runs = int(runs)
        self.rng = as_generator(seed)
        self.alpha0 = float(alpha0)
        self.decay = float(decay)
        self.epoch = np.zeros(self.runs, dtype=np.int64)
        self.agent_steps = 0

    @property
    @abstractmethod
    def has_task(self) -> bool:
        """Whether a task has been set (training needs one)."""

    def rates(self) -> np.ndarray:
        """``(runs,)`` learning rates at each run's current epoch (Eqn A.5)."""
        return learning_rate(self.epoch, self.alpha0, self.decay)

    def per_run(self, x0: ArrayLike | None, shape: tuple[int, ...], fill: float, name: str) -> np.ndarray:
        """A fresh ``(runs, *shape)`` estimate: ``fill`` everywhere for ``x0=None``, else ``x0`` given
        once for all runs (``shape``) or per run (``(runs, *shape)``), copied. Values are the caller's to check."""
        if x0 is None:
            return np.full((self.runs, *shape), fill)
        x0 = np.asarray(x0, dtype=np.float64)
        if x0.shape == shape:
            x = np.tile(x0, (self.runs,) + (1,) * len(shape))
        elif x0.shape == (self.runs, *shape):
            x = x0.copy()
        else:
            raise ValueError(
                f"{name} must have shape {shape} or (runs={self.runs}, {', '.join(map(str, shape))}), "
                f"got {x0.shape}"
            )
        return x

    def check_train(self, epochs: object, max_steps: object) -> tuple[int, int]:
        """Validate :meth:`train`'s arguments and that a task is set; return them as ints."""
        epochs = _check_positive_int("epochs", epochs)
        max_steps = _check_positive_int("max_steps", max_steps)
        if not self.has_task:
            raise ValueError(f"no task: call set_task({self.task_argument}) before train()")
        return epochs, max_steps

    def train(self, epochs: int, max_steps: int) -> Curves:
        """Run ``epochs`` episodes per run in lockstep; return the learning curves ``(runs, epochs)``."""
        epochs, max_steps = self.check_train(epochs, max_steps)
        return self.train_lockstep(epochs, max_steps)

    def train_lockstep(self, epochs: int, max_steps: int) -> Curves:
        """Every run starts episode ``e`` together; ``epoch`` advances for all runs at once."""
        steps = np.empty((self.runs, epochs), dtype=np.int64)
        success = np.zeros((self.runs, epochs), dtype=bool)
        for e in progress(range(epochs), desc=self.label):
            steps[:, e], success[:, e] = self._episode(max_steps)
            self.epoch += 1
        return Curves(steps, success)

    @abstractmethod
    def _episode(self, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """One episode of every run in lockstep: ``(runs,)`` steps taken and ``(runs,)`` success."""


Task = TypeVar("Task")  # what a learner's set_task takes: a q_B array, or Q-learning's goal states


def run_sequence(
    agent: BatchedLearner,
    tasks: Sequence[Task],
    epochs: int,
    max_steps: int,
    *,
    desc: str = "",
    start: Callable[[int, Task], ArrayLike | None] | None = None,
) -> Curves:
    """Present ``tasks`` one after another, ``epochs`` episodes each; the curves concatenated.

    Args:
        agent: the learner (its ``set_task`` takes each task; a ``(n_boundary,)`` ``q_B`` for the LMDP agents).
        tasks: the tasks in presentation order.
        epochs, max_steps: episodes per task and step limit per episode.
        desc: the label of the progress bar over the tasks (default the agent's class name).
        start: ``start(j, task)`` returns the initial estimate of task ``j``, passed to
            ``agent.set_task(task, estimate)``; called just before the task is set. Default: the agent's
            own blank slate.

    Returns:
        :class:`Curves` with ``steps`` / ``success`` of shape ``(runs, len(tasks) * epochs)``.
    """
    parts = []
    for j, task in enumerate(progress(tasks, total=len(tasks), desc=desc or type(agent).__name__)):
        if start is None:
            agent.set_task(task)
        else:
            agent.set_task(task, start(j, task))
        with quiet_progress():  # one bar over the tasks, none per task
            parts.append(agent.train(epochs, max_steps))
    return Curves.concatenate(parts)
