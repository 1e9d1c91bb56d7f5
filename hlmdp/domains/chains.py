"""One-dimensional domains: the corridor (Fig 3.1) and the ring (appendix A.1.2)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from hlmdp.domains._build import check_int
from hlmdp.lmdp import ALPHA, COST, LMDP, with_shadow_boundaries

# Left-biased corridor of Fig 3.1: LEFT 6/9, STAY 2/9, RIGHT 1/9.
THESIS_DRIFT = (6 / 9, 2 / 9, 1 / 9)


def _check_probs(drift: ArrayLike) -> np.ndarray:
    p = np.asarray(drift, dtype=np.float64)
    if p.shape != (3,) or np.any(p < 0) or abs(p.sum() - 1) > 1e-9:
        raise ValueError(f"drift must be three probabilities (left, stay, right) summing to 1, got {drift!r}")
    return p


def _chain(n: int, probs: np.ndarray, wrap: bool) -> sp.csr_matrix:
    i = np.arange(n)
    left, right = i - 1, i + 1
    if wrap:
        left, right = left % n, right % n
    else:  # a move off either end stays put
        left = np.where(left < 0, i, left)
        right = np.where(right >= n, i, right)
    rows = np.concatenate([i, i, i])
    cols = np.concatenate([left, i, right])
    P = sp.csr_matrix((np.repeat(probs, n), (rows, cols)), shape=(n, n))
    P.sum_duplicates()
    return P


def corridor(
    n: int = 25, drift: ArrayLike | None = None, *, alpha: float = ALPHA, cost: float = COST
) -> LMDP:
    """1-D corridor of ``n`` cells; passive moves ``drift = (left, stay, right)`` (uniform by default).

    A move off either end stays put. ``coords`` are ``(0, i)`` so the corridor is a 1 x n grid.
    """
    n = check_int("n", n, 2, "corridor")
    probs = np.full(3, 1 / 3) if drift is None else _check_probs(drift)
    coords = np.stack([np.zeros(n, dtype=np.int64), np.arange(n)], axis=1)
    return with_shadow_boundaries(
        _chain(n, probs, wrap=False),
        alpha=alpha,
        cost=cost,
        coords=coords,
        name="corridor",
        meta={"drift": probs},
    )


def ring(n: int = 200, *, alpha: float = ALPHA, cost: float = COST) -> LMDP:
    """Ring of ``n`` states (appendix A.1.2): stay / left / right each 1/3 with wrap-around.

    ``meta["tasks"]`` maps Q1..Q4 to the interior indices of positions 50, 100, 150, 200 (1-based) for
    ``n = 200`` (in general ``n/4, n/2, 3n/4, n``), and ``meta["order"]`` is the presentation order Q1, Q3, Q2, Q4.
    """
    n = check_int("n", n, 4, "ring (four distinct tasks Q1..Q4)")
    lm = with_shadow_boundaries(_chain(n, np.full(3, 1 / 3), wrap=True), alpha=alpha, cost=cost, name="ring")
    positions = [(n * k) // 4 for k in (1, 2, 3, 4)]
    lm.meta.update(
        tasks={f"Q{k + 1}": p - 1 for k, p in enumerate(positions)}, order=("Q1", "Q3", "Q2", "Q4")
    )
    return lm
