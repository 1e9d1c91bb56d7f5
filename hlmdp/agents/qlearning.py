"""Batched tabular Q-learning on an action-based MDP: the baseline learner of the thesis' comparisons.

``R`` independent epsilon-greedy runs on one :class:`~hlmdp.mdp.ActionMDP` advance together in numpy,
with the same episode rules and learning-rate schedule as :class:`~hlmdp.agents.ZLearning`:

* A task is a set of goal states. Entering a goal state ends the episode with success (the step into it
  counts). The MDP has no other terminal states; an episode that does not reach a goal stops at
  ``max_steps`` and counts ``max_steps``.
* Each epoch every run starts at a uniformly random **non-goal** state (a goal state is terminal, so an
  episode started on one would be empty; the LMDP agents start on any interior state because their goal
  is the shadow boundary one step beyond).
* Update on ``s, a -> r, s'``: ``Q[s, a] += alpha * (r + gamma * max_a' Q[s', a'] - Q[s, a])`` with the
  bootstrap dropped when ``s'`` is a goal; ``alpha = alpha0 / (1 + decay * epoch)`` (Eqn A.5).
* Action choice: with probability ``epsilon`` uniform, else greedy with ties broken uniformly at random
  (with ``Q0 = 0`` and negative rewards the initial estimate is optimistic, which drives exploration).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hlmdp.agents.base import BatchedLearner, draw, padded_rows
from hlmdp.mdp import ActionMDP

__all__ = ["QLearning"]


class QLearning(BatchedLearner):
    """``runs`` independent tabular Q-learning runs on one action-based MDP, advanced together in numpy.

    Args:
        mdp: the :class:`~hlmdp.mdp.ActionMDP` (e.g. ``grid_mdp(four_rooms_layout())``).
        runs: number of independent runs ``R``.
        seed: ``int | Generator | None``; same seed, same curves.
        epsilon: exploration probability of the epsilon-greedy policy, in ``[0, 1]``.
        gamma: discount in ``(0, 1]`` (1: the first-exit problem, like the LMDP's).
        alpha0, decay: learning-rate schedule of Eqn A.5.

    Attributes:
        Q: ``(runs, n_states, n_actions)`` action values.
        epoch: ``(runs,)`` epochs since the current task started.
        goals: ``(n_states,)`` bool mask of the current task's goal states (``None`` before a task is set).
        agent_steps: total transitions taken so far (all runs).
    """

    label = "Q-learning"
    task_argument = "goals"

    def __init__(
        self,
        mdp: ActionMDP,
        runs: int,
        *,
        seed: int | np.random.Generator | None = None,
        epsilon: float = 0.1,
        gamma: float = 1.0,
        alpha0: float = 1.0,
        decay: float = 0.05,
    ) -> None:
        if not isinstance(mdp, ActionMDP):
            raise TypeError(f"mdp must be an hlmdp.mdp.ActionMDP, got {type(mdp).__name__}")
        super().__init__(runs, seed=seed, alpha0=alpha0, decay=decay)
        if not (np.isfinite(epsilon) and 0.0 <= epsilon <= 1.0):
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        if not (np.isfinite(gamma) and 0.0 < gamma <= 1.0):
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        self.mdp = mdp
        self.epsilon = float(epsilon)
        self.gamma = float(gamma)
        n, A = mdp.n_states, mdp.n_actions
        tables = [padded_rows(Ta) for Ta in mdp.T]
        K = max(t[0].shape[1] for t in tables)
        # (n, A, K) successor tables; shorter rows padded with probability 0.
        self.nbr = np.zeros((n, A, K), dtype=np.int64)
        self.prob = np.zeros((n, A, K))
        for a, (nb, pr) in enumerate(tables):
            self.nbr[:, a, :] = np.concatenate([nb, np.repeat(nb[:, -1:], K - nb.shape[1], axis=1)], axis=1)
            self.prob[:, a, : pr.shape[1]] = pr
        self.reward = np.array(mdp.reward, dtype=np.float64)
        self.Q = np.zeros((self.runs, n, A))
        self.goals: np.ndarray | None = None

    def set_task(self, goals: ArrayLike, Q0: ArrayLike | None = None) -> None:
        """Start a new task with goal states ``goals`` (indices); reset ``Q`` and the epoch counter.

        Args:
            goals: state indices whose entry ends the episode with success.
            Q0: ``None`` -> zeros; ``(n_states, n_actions)`` shared, or ``(runs, n_states, n_actions)``.
        """
        n, A = self.mdp.n_states, self.mdp.n_actions
        g = np.atleast_1d(np.asarray(goals))
        if g.size == 0:
            raise ValueError("goals is empty: give at least one goal state")
        if not np.issubdtype(g.dtype, np.integer):
            raise TypeError(f"goal states must be integer indices, got dtype {g.dtype}")
        if np.any((g < 0) | (g >= n)):
            bad = int(g[(g < 0) | (g >= n)][0])
            raise ValueError(f"goal state {bad} is out of range: states are 0..{n - 1}")
        mask = np.zeros(n, dtype=bool)
        mask[g] = True
        if mask.all():
            raise ValueError("every state is a goal: no episode could start")
        Q = self.per_run(Q0, (n, A), 0.0, "Q0")
        if not np.all(np.isfinite(Q)):
            raise ValueError("Q0 must be finite")
        self.goals = mask
        self._starts = np.flatnonzero(~mask)
        self.Q = Q
        self.epoch = np.zeros(self.runs, dtype=np.int64)

    def greedy(self) -> np.ndarray:
        """``(runs, n_states)`` greedy actions of the current estimates (first maximiser)."""
        return np.argmax(self.Q, axis=2)

    @property
    def has_task(self) -> bool:
        return self.goals is not None

    def _episode(self, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
        rng = self.rng
        Q = self.Q
        A = self.mdp.n_actions
        steps = np.full(self.runs, max_steps, dtype=np.int64)
        success = np.zeros(self.runs, dtype=bool)
        idx = np.arange(self.runs)
        s = self._starts[rng.integers(self._starts.size, size=self.runs)]
        alpha_all = self.rates()
        for t in range(1, max_steps + 1):
            m = idx.size
            q = Q[idx, s]  # (m, A)
            best = q >= q.max(axis=1, keepdims=True)
            a_greedy = draw(best.astype(np.float64), rng.random(m))  # uniform among tied maximisers
            explore = rng.random(m) < self.epsilon
            a = np.where(explore, rng.integers(A, size=m), a_greedy)
            k = draw(self.prob[s, a], rng.random(m))
            s_next = self.nbr[s, a, k]
            done = self.goals[s_next]
            boot = np.where(done, 0.0, Q[idx, s_next].max(axis=1))
            alpha = alpha_all[idx]
            td = self.reward[s, a] + self.gamma * boot - q[np.arange(m), a]
            Q[idx, s, a] += alpha * td
            self.agent_steps += m
            if done.any():
                ended = idx[done]
                steps[ended] = t
                success[ended] = True
                keep = ~done
                idx, s = idx[keep], s_next[keep]
                if idx.size == 0:
                    break
            else:
                s = s_next
        return steps, success
