"""Shared construction of the grid domains: ASCII layouts and the passive random walk over free cells (appendix A.1).

The shadow boundaries (:func:`hlmdp.lmdp.with_shadow_boundaries`) and the move table
(:data:`hlmdp.mdp.GRID_MOVES`) live in the core.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from hlmdp.lmdp import ALPHA, COST, LMDP, with_shadow_boundaries
from hlmdp.mdp import GRID_MOVES, grid_successors


def check_int(name: str, value: object, minimum: int, what: str | None = None) -> int:
    """A domain size: an int ``>= minimum`` (``TypeError`` / ``ValueError`` naming it; ``what`` names the domain)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < minimum:
        if what is not None:
            raise ValueError(f"a {what} needs {name} >= {minimum} states, got {value}")
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def parse_layout(rows: list[str] | str) -> np.ndarray:
    """Boolean free-cell mask from an ASCII layout: ``#`` is a wall, every other character a free cell.

    A space is a free cell like ``.``, wherever it stands: leading and trailing spaces are cells, so no row
    is shifted. A string layout is split into lines after dropping leading and trailing newlines; empty
    lines are skipped. An indented triple-quoted layout therefore needs ``textwrap.dedent`` first: its
    indentation would be cells (a ``UserWarning`` says so when every row starts with a space; a ragged
    indentation raises).
    """
    if isinstance(rows, str):
        rows = rows.strip("\r\n").splitlines()
    elif isinstance(rows, list | tuple):
        bad = [type(r).__name__ for r in rows if not isinstance(r, str)]
        if bad:
            raise TypeError(f"layout rows must be strings, got a {bad[0]}")
    else:
        raise TypeError(f"layout must be a string or a list of row strings, got {type(rows).__name__}")
    rows = [r for r in rows if r]
    if not rows:
        raise ValueError("layout is empty: give rows of '#' (wall) and '.' (free)")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        bad = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
        raise ValueError(
            f"layout row {bad} has {len(rows[bad])} characters, row 0 has {len(rows[0])} (spaces are free "
            f"cells, also leading ones: textwrap.dedent an indented layout)"
        )
    indent = min(len(r) - len(r.lstrip(" ")) for r in rows)
    if indent:
        warnings.warn(
            f"every layout row starts with {indent} space(s), read as free cells (columns 0..{indent - 1}); "
            f"if that is indentation, textwrap.dedent the layout",
            UserWarning,
            stacklevel=3,
        )
    free = np.array([[c != "#" for c in r] for r in rows])
    if not free.any():
        raise ValueError("layout has no free cell")
    return free


def grid_passive(
    free: np.ndarray, moves: np.ndarray = GRID_MOVES, probs: ArrayLike | None = None
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Passive dynamics of a random policy on a grid; a move into a wall or off the grid stays put.

    Args:
        free: ``(H, W)`` boolean mask of free cells.
        moves: ``(A, 2)`` (d_row, d_col) displacements.
        probs: ``(A,)`` action probabilities (uniform by default).

    Returns:
        ``P_II`` (``(n, n)`` CSR, row-stochastic over free cells in row-major order) and ``coords`` ``(n, 2)``.
    """
    coords, targets = grid_successors(free, moves)
    n = len(coords)
    probs = np.full(len(moves), 1.0 / len(moves)) if probs is None else np.asarray(probs, dtype=np.float64)
    if probs.shape != (len(moves),) or np.any(probs < 0) or abs(probs.sum() - 1) > 1e-9:
        raise ValueError(
            f"probs must be {len(moves)} non-negative action probabilities summing to 1, got {probs}"
        )
    # one block of n entries per move, in move order; duplicate targets (blocked moves) add up
    rows, cols, vals = np.tile(np.arange(n), len(moves)), targets.T.ravel(), np.repeat(probs, n)
    P = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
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


__all__ = ["check_int", "grid_lmdp", "grid_passive", "parse_layout"]
