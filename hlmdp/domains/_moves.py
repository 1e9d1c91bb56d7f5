"""Deterministic-successor construction shared by the thin-walled and product domains (taxi, city).

A domain is described by a successor table ``targets[s, a]`` (``(n, A)`` ints): the state reached from
``s`` under action ``a``. The LMDP's passive dynamics are the uniform random policy over the ``A``
actions (duplicate successors add up, so a blocked move adds to the self-loop, appendix A.1), and the
matching :class:`~hlmdp.mdp.ActionMDP` has one deterministic CSR matrix per action, same state indices.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from hlmdp.mdp import ActionMDP


def successor_passive(targets: np.ndarray) -> sp.csr_matrix:
    """``(n, n)`` row-stochastic passive dynamics of the uniform random policy over the table's actions."""
    n, A = targets.shape
    rows = np.repeat(np.arange(n), A)
    P = sp.csr_matrix((np.full(n * A, 1.0 / A), (rows, targets.ravel())), shape=(n, n))
    P.sum_duplicates()
    return P


def successor_mdp(
    targets: np.ndarray,
    actions: tuple[str, ...],
    *,
    cost: float,
    coords: ArrayLike | None = None,
    name: str,
    meta: dict | None = None,
):
    """Deterministic :class:`~hlmdp.mdp.ActionMDP` from a successor table; every step costs ``cost``."""
    n, A = targets.shape
    T = tuple(sp.csr_matrix((np.ones(n), (np.arange(n), targets[:, a])), shape=(n, n)) for a in range(A))
    reward = np.full((n, A), -float(cost))
    return ActionMDP(T, reward, tuple(actions), coords=coords, name=name, meta=dict(meta or {}))


def thin_wall_targets(open_right: np.ndarray, open_down: np.ndarray) -> np.ndarray:
    """Successor table of the 5 grid moves on a fully free ``(H, W)`` grid with thin walls between cells.

    Args:
        open_right: ``(H, W)`` bool; ``open_right[r, c]`` allows ``(r, c) <-> (r, c + 1)``.
        open_down: ``(H, W)`` bool; ``open_down[r, c]`` allows ``(r, c) <-> (r + 1, c)``.

    Returns:
        ``(H * W, 5)`` successor indices (cells in row-major order); a blocked move stays put.
    """
    H, W = open_right.shape
    r, c = np.divmod(np.arange(H * W), W)
    here = np.arange(H * W)
    up_ok = (r > 0) & open_down[np.maximum(r - 1, 0), c]
    down_ok = (r < H - 1) & open_down[r, c]
    left_ok = (c > 0) & open_right[r, np.maximum(c - 1, 0)]
    right_ok = (c < W - 1) & open_right[r, c]
    return np.stack(
        [
            np.where(up_ok, here - W, here),
            np.where(down_ok, here + W, here),
            np.where(left_ok, here - 1, here),
            np.where(right_ok, here + 1, here),
            here,
        ],
        axis=1,
    )
