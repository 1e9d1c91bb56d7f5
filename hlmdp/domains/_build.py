"""Shared construction of thesis domains: passive grid moves and shadow boundaries (appendix A.1)."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from hlmdp.lmdp import LMDP

ALPHA = 0.1  # shadow-boundary weight, appendix A.1 (Eqn A.2)
COST = 0.1  # interior state cost: r_I = -0.1

# (d_row, d_col) for up, down, left, right, stay: the 5 actions of appendix A.1.
GRID_MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)])


def with_shadow_boundaries(
    P_II: Any,
    *,
    alpha: float = ALPHA,
    cost: float = COST,
    coords: Any = None,
    name: str | None = None,
    meta: dict | None = None,
) -> LMDP:
    """LMDP with one shadow boundary per interior state (appendix A.1).

    ``P_IB = alpha * I`` is appended to the row-stochastic interior dynamics ``P_II`` and each interior row
    of ``[P_II, P_IB]`` is normalised to sum to 1 (SPEC section 2), so interior state ``i`` leaves to its
    shadow (boundary state ``n + i``) with probability ``alpha / (1 + alpha)``. Interior ``q_I = exp(-cost)``.
    """
    if alpha <= 0:
        raise ValueError(f"alpha must be > 0 (shadow exits need positive probability), got {alpha}")
    if cost < 0:
        raise ValueError(f"cost must be >= 0 (r_I = -cost <= 0), got {cost}")
    P_II = sp.csr_matrix(P_II, dtype=np.float64)
    n = P_II.shape[0]
    if P_II.shape != (n, n):
        raise ValueError(f"P_II must be square, got shape {P_II.shape}")
    sums = np.asarray(P_II.sum(axis=1)).ravel()
    if np.any(np.abs(sums - 1) > 1e-9) or np.any(P_II.data < 0):
        row = int(
            np.flatnonzero((np.abs(sums - 1) > 1e-9) | (np.asarray((P_II < 0).sum(axis=1)).ravel() > 0))[0]
        )
        raise ValueError(
            f"row {row} of P_II sums to {sums[row]:.12g} or has a negative entry; P_II must be row-stochastic "
            f"(P[s, s'] = p(s' | s)) before the shadow exits are added"
        )
    top = sp.hstack([P_II, alpha * sp.identity(n)])
    top = sp.diags(1.0 / np.asarray(top.sum(axis=1)).ravel()) @ top
    P = sp.vstack([top, sp.hstack([sp.csr_matrix((n, n)), sp.identity(n)])]).tocsr()
    q = np.concatenate([np.full(n, np.exp(-cost)), np.zeros(n)])
    return LMDP(P, q, n, coords=coords, name=name, meta=meta)


def parse_layout(rows: list[str] | str) -> np.ndarray:
    """Boolean free-cell mask from an ASCII layout (``#`` wall, ``.`` free; other characters are free)."""
    if isinstance(rows, str):
        rows = [r for r in rows.strip("\n").splitlines()]
    rows = [r.strip() for r in rows if r.strip()]
    if not rows:
        raise ValueError("layout is empty: give rows of '#' (wall) and '.' (free)")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        bad = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
        raise ValueError(f"layout row {bad} has {len(rows[bad])} characters, row 0 has {len(rows[0])}")
    free = np.array([[c != "#" for c in r] for r in rows])
    if not free.any():
        raise ValueError("layout has no free cell")
    return free


def grid_passive(
    free: np.ndarray, moves: np.ndarray = GRID_MOVES, probs: Any = None
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Passive dynamics of a random policy on a grid; a move into a wall or off the grid stays put.

    Args:
        free: ``(H, W)`` boolean mask of free cells.
        moves: ``(A, 2)`` (d_row, d_col) displacements.
        probs: ``(A,)`` action probabilities (uniform by default).

    Returns:
        ``P_II`` (``(n, n)`` CSR, row-stochastic over free cells in row-major order) and ``coords`` ``(n, 2)``.
    """
    free = np.asarray(free, dtype=bool)
    coords = np.argwhere(free)
    n = len(coords)
    index = -np.ones(free.shape, dtype=np.int64)
    index[free] = np.arange(n)
    probs = np.full(len(moves), 1.0 / len(moves)) if probs is None else np.asarray(probs, dtype=np.float64)
    if probs.shape != (len(moves),) or np.any(probs < 0) or abs(probs.sum() - 1) > 1e-9:
        raise ValueError(
            f"probs must be {len(moves)} non-negative action probabilities summing to 1, got {probs}"
        )
    rows, cols, vals = [], [], []
    H, W = free.shape
    for (dr, dc), p in zip(moves, probs, strict=True):
        r, c = coords[:, 0] + dr, coords[:, 1] + dc
        inside = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        target = np.arange(n)
        ok = inside.copy()
        ok[inside] = free[r[inside], c[inside]]
        target[ok] = index[r[ok], c[ok]]
        rows.append(np.arange(n))
        cols.append(target)
        vals.append(np.full(n, p))
    P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    P.sum_duplicates()
    return P, coords


def grid_lmdp(
    free: np.ndarray,
    *,
    alpha: float = ALPHA,
    cost: float = COST,
    name: str = "grid",
    meta: dict | None = None,
) -> LMDP:
    """Shadow-boundary LMDP of the uniform 5-action random walk on a grid of free cells."""
    P_II, coords = grid_passive(free)
    meta = {"free": np.asarray(free, dtype=bool), **(meta or {})}
    return with_shadow_boundaries(P_II, alpha=alpha, cost=cost, coords=coords, name=name, meta=meta)
