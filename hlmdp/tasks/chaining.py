"""Greedy AND-chaining of library goals (Sec. 3.4), batched over runs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hlmdp.lmdp import LMDP
from hlmdp.tasks.basis import TaskBasis
from hlmdp.utils import as_generator


@dataclass(frozen=True)
class ChainResult:
    """Result of :func:`and_chain`.

    Attributes:
        order: ``(runs, n_goals)`` goal indices in the order they were reached (-1 after the run stopped).
        times: ``(runs, n_goals)`` step at which each of those goals was reached (-1 likewise).
        steps: ``(runs,)`` total steps taken.
        completed: ``(runs,)`` bool, every goal reached within ``max_steps``.
        paths: ``(runs, max_steps + 1)`` interior state visited at each step (-1 after the run stopped).
    """

    order: np.ndarray
    times: np.ndarray
    steps: np.ndarray
    completed: np.ndarray
    paths: np.ndarray


def _chain_goals(basis: TaskBasis, goals: ArrayLike) -> np.ndarray:
    """Validated goals of :func:`and_chain`: distinct library column indices, a non-empty 1-D array."""
    goals = np.atleast_1d(np.asarray(goals))
    if goals.ndim != 1 or goals.size == 0 or not np.issubdtype(goals.dtype, np.integer):
        raise ValueError(f"goals must be a non-empty 1-D sequence of library column indices, got {goals!r}")
    if np.any((goals < 0) | (goals >= basis.n_tasks)) or len(set(goals.tolist())) != goals.size:
        raise ValueError(
            f"goals must be distinct library columns in 0..{basis.n_tasks - 1}, got {goals.tolist()}"
        )
    return goals


def and_chain(
    basis: TaskBasis,
    goals: ArrayLike,
    start: ArrayLike,
    *,
    runs: int = 1,
    max_steps: int = 1000,
    seed: int | np.random.Generator | None = None,
) -> ChainResult:
    """Greedy AND-chaining of goals (Sec. 3.4): pursue the OR-composition of the remaining goals, drop a
    goal once reached, and continue under the composition of the rest, until all are reached.

    Each goal is a library task (a column of ``basis``); the composed desirability of the remaining set
    ``R`` is ``sum_{j in R} Z[:, j]`` over the interior with boundary ``sum_{j in R} Q_B[:, j]``, sampled
    through the controlled dynamics of Eqn 2.13. Entering a boundary state ends the current *leg*: goals
    with ``Q_B[b, j] > 0`` at that boundary state ``b`` are dropped and the episode continues from the
    interior state the agent was in when it entered ``b`` (for a shadow boundary, the state it shadows),
    as Sec. 3.4's "continue the episode from the terminal state". Sampling uses the dense ``P`` (fine for
    the thesis grids, ``O(n_states^2)`` memory). Entering a boundary state that is no
    remaining goal ends the run (incomplete). Runs are advanced together (vectorised over runs).

    Args:
        basis: the library.
        goals: column indices of the goals to chain.
        start: interior start state (int) or ``(runs,)`` start states.
        runs: number of independent runs.
        max_steps: step limit over the whole chain.
        seed: int, Generator or None.

    Returns:
        :class:`ChainResult`.
    """
    lm = basis.lm
    rng = as_generator(seed)
    goals = _chain_goals(basis, goals)
    s = _chain_starts(lm, start, runs, max_steps)
    Zg = np.vstack([basis.Z[:, goals], basis.Q_B[:, goals]])  # (n_states, G)
    if np.any(Zg < 0):
        raise ValueError("AND-chaining needs non-negative library desirabilities (controlled dynamics)")
    P = lm.P.toarray()
    chains = _Chains(runs, goals.size, max_steps, s)
    for t in range(1, max_steps + 1):
        idx = np.flatnonzero(chains.alive)
        if idx.size == 0:
            break
        z = chains.remaining[idx].astype(np.float64) @ Zg.T  # (r, n_states) composed desirability per run
        nxt = _controlled_draw(P[s[idx]], z, rng)
        chains.steps[idx] = t
        into_b = nxt >= lm.n_interior
        s[idx[~into_b]] = nxt[~into_b]
        for r_local in np.flatnonzero(into_b):  # boundary entries are rare events (at most G per run)
            r = idx[r_local]
            chains.enter(r, chains.remaining[r] & (Zg[nxt[r_local], :] > 0), goals, t)
        live = idx[chains.alive[idx]]
        chains.paths[live, t] = s[live]
    return chains.result()


def _chain_starts(lm: LMDP, start: ArrayLike, runs: int, max_steps: int) -> np.ndarray:
    """Validated ``(runs,)`` interior start states of :func:`and_chain` (a copy)."""
    for name, v in (("runs", runs), ("max_steps", max_steps)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    s = np.asarray(start)
    if s.size == 0 or not np.issubdtype(s.dtype, np.integer) or s.shape not in ((), (1,), (runs,)):
        raise ValueError(f"start must be an interior state index or ({runs},) of them (runs), got {start!r}")
    s = np.broadcast_to(s, (runs,)).astype(np.int64).copy()
    if np.any((s < 0) | (s >= lm.n_interior)):
        raise ValueError(f"start states must be interior states 0..{lm.n_interior - 1}")
    return s


def _controlled_draw(p: np.ndarray, z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One next state per row of ``p`` (``(r, n_states)`` passive rows) from ``u ∝ p z`` (Eqn 2.13), by
    inverse CDF; a row with no desirable successor falls back to the passive ``p``."""
    u = p * z
    tot = u.sum(axis=1)
    u[tot <= 0] = p[tot <= 0]
    u /= u.sum(axis=1, keepdims=True)
    nxt = (u.cumsum(axis=1) < rng.random((u.shape[0], 1))).sum(axis=1)
    return np.minimum(nxt, p.shape[1] - 1)


class _Chains:
    """What :func:`and_chain` tracks per run: goals left, goals reached (in order, with their step), steps
    taken, states visited, and whether the run goes on."""

    def __init__(self, runs: int, n_goals: int, max_steps: int, s: np.ndarray) -> None:
        self.remaining = np.ones((runs, n_goals), dtype=bool)
        self.alive = np.ones(runs, dtype=bool)
        self.order = -np.ones((runs, n_goals), dtype=np.int64)
        self.times = -np.ones((runs, n_goals), dtype=np.int64)
        self.n_done = np.zeros(runs, dtype=np.int64)
        self.steps = np.zeros(runs, dtype=np.int64)
        self.paths = -np.ones((runs, max_steps + 1), dtype=np.int64)
        self.paths[:, 0] = s

    def enter(self, r: int, hit: np.ndarray, goals: np.ndarray, t: int) -> None:
        """Run ``r`` entered, at step ``t``, a boundary state that is the goal of the columns ``hit``
        (none: the run ends incomplete); they are dropped, and the run ends when none is left."""
        if not hit.any():
            self.alive[r] = False
            return
        for j in np.flatnonzero(hit):
            self.order[r, self.n_done[r]] = goals[j]
            self.times[r, self.n_done[r]] = t
            self.n_done[r] += 1
        self.remaining[r] &= ~hit
        if not self.remaining[r].any():
            self.alive[r] = False

    def result(self) -> ChainResult:
        done = self.n_done == self.remaining.shape[1]
        return ChainResult(
            order=self.order, times=self.times, steps=self.steps, completed=done, paths=self.paths
        )
