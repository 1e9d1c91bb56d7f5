"""Action-based MDPs over the same states as an LMDP's interior (grid moves, taxi).

An :class:`ActionMDP` is what a Q-learner or a gymnasium env acts in: ``n`` states (an LMDP's interior
states, same indices), ``A`` actions, transitions ``T[a][s, s']`` (row-stochastic CSR per action), a
per-step reward ``reward[s, a] <= 0``. Goals are chosen per task (a set of terminal states), not
stored here; the LMDP's shadow boundaries are not part of the action-based model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

__all__ = ["GRID_ACTIONS", "GRID_MOVES", "ActionMDP", "grid_mdp", "grid_successors"]

# The 5 grid actions of appendix A.1 and their (d_row, d_col) displacements, in one table for every domain.
GRID_ACTIONS = ("up", "down", "left", "right", "stay")
GRID_MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)])
GRID_MOVES.flags.writeable = False


@dataclass(frozen=True)
class ActionMDP:
    """A finite MDP with ``A`` actions over ``n`` states.

    Attributes:
        T: tuple of ``A`` row-stochastic ``(n, n)`` CSR matrices, ``T[a][s, s'] = p(s' | s, a)``.
        reward: ``(n, A)`` per-step rewards (``<= 0``).
        actions: action names.
        coords: optional ``(n, d)`` coordinates (grid cells), as the matching LMDP's.
        name: a label.
    """

    T: tuple
    reward: np.ndarray
    actions: tuple[str, ...]
    coords: np.ndarray | None = None
    name: str = "mdp"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.T:
            raise ValueError("an ActionMDP needs at least one action")
        if len(self.actions) != len(self.T):
            raise ValueError(f"{len(self.actions)} action names for {len(self.T)} actions")
        T = tuple(sp.csr_matrix(Ta, dtype=np.float64) for Ta in self.T)
        object.__setattr__(self, "T", T)
        n = T[0].shape[0]
        for a, Ta in enumerate(T):
            if Ta.shape != (n, n):
                raise ValueError(f"T[{a}] has shape {Ta.shape}, expected ({n}, {n})")
            if not np.all(np.isfinite(Ta.data)) or np.any(Ta.data < 0):
                bad = np.flatnonzero(~np.isfinite(Ta.data) | (Ta.data < 0))[0]
                s = int(np.searchsorted(Ta.indptr, bad, side="right") - 1)
                raise ValueError(f"row {s} of T[{a}] ({self.actions[a]}) has a negative or non-finite entry")
            sums = np.asarray(Ta.sum(axis=1)).ravel()
            if np.any(np.abs(sums - 1) > 1e-9):
                s = int(np.flatnonzero(np.abs(sums - 1) > 1e-9)[0])
                raise ValueError(f"row {s} of T[{a}] ({self.actions[a]}) sums to {sums[s]:.6g}, not 1")
        reward = np.array(self.reward, dtype=np.float64)
        if reward.shape != (n, len(T)):
            raise ValueError(f"reward must have shape ({n}, {len(T)}), got {reward.shape}")
        if not np.all(np.isfinite(reward)) or np.any(reward > 0):
            s, a = (int(i) for i in np.argwhere(~np.isfinite(reward) | (reward > 0))[0])
            raise ValueError(
                f"reward[{s}, {a}] = {reward[s, a]} must be finite and <= 0 (costs: r = -cost, appendix A.1)"
            )
        reward.setflags(write=False)
        object.__setattr__(self, "reward", reward)

    @property
    def n_states(self) -> int:
        return self.T[0].shape[0]

    @property
    def n_actions(self) -> int:
        return len(self.T)

    def passive(self, policy: ArrayLike | None = None) -> sp.csr_matrix:
        """Markov chain under a state-independent action distribution (uniform by default), Eqn A.1."""
        pi = np.full(self.n_actions, 1.0 / self.n_actions) if policy is None else np.asarray(policy, float)
        out = sum(p * Ta for p, Ta in zip(pi, self.T, strict=True))
        return sp.csr_matrix(out)


def grid_successors(free: ArrayLike, moves: ArrayLike = GRID_MOVES) -> tuple[np.ndarray, np.ndarray]:
    """Cell reached by each move from each free cell; a move into a wall or off the grid stays put.

    Args:
        free: ``(H, W)`` boolean mask of free cells.
        moves: ``(A, 2)`` (d_row, d_col) displacements (default the 5 grid moves of appendix A.1).

    Returns:
        ``coords`` ``(n, 2)`` of the free cells in row-major order (the state indices) and ``targets``
        ``(n, A)``, ``targets[s, a]`` the state reached from ``s`` by move ``a``.
    """
    free = np.asarray(free, dtype=bool)
    coords = np.argwhere(free)
    n = len(coords)
    index = -np.ones(free.shape, dtype=np.int64)
    index[free] = np.arange(n)
    H, W = free.shape
    targets = np.empty((n, len(moves)), dtype=np.int64)
    for a, (dr, dc) in enumerate(moves):
        r, c = coords[:, 0] + dr, coords[:, 1] + dc
        ok = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        ok[ok] = free[r[ok], c[ok]]
        targets[:, a] = np.where(ok, index[np.clip(r, 0, H - 1), np.clip(c, 0, W - 1)], np.arange(n))
    return coords, targets


def grid_mdp(free: ArrayLike, *, cost: float = 0.1, name: str = "grid") -> ActionMDP:
    """Deterministic 5-action grid MDP (up, down, left, right, stay); blocked moves stay put.

    States are the free cells in row-major order, the same indices as the grid LMDP's interior.
    Every step costs ``cost`` (reward ``-cost``).
    """
    free = np.asarray(free, dtype=bool)
    coords, targets = grid_successors(free)
    n, A = targets.shape
    T = tuple(sp.csr_matrix((np.ones(n), (np.arange(n), targets[:, a])), shape=(n, n)) for a in range(A))
    reward = np.full((n, A), -float(cost))
    return ActionMDP(T, reward, GRID_ACTIONS, coords=coords, name=name, meta={"free": free})
