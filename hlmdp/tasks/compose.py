"""Composition of library desirabilities (Eqn 3.2), in linear and in log space, and its result."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hlmdp.lmdp import LMDP

COMPOSE_METHODS = ("lstsq", "lambda", "nnls")


def log_compose(log_Z: ArrayLike, w: ArrayLike) -> np.ndarray:
    """``log(Z w)`` from ``log Z`` for non-negative weights (Eqn 3.2 in log space).

    ``log z_I = logsumexp_j(log Z[:, j] + log w_j)`` over the tasks with ``w_j > 0``: exact where the
    columns of ``Z`` underflow float64. Args: ``log_Z`` ``(n_interior, n_tasks)`` (``-inf`` allowed),
    ``w`` ``(n_tasks,)`` finite and ``>= 0``. Returns ``(n_interior,)`` (``-inf`` where every term is 0).
    """
    log_Z = np.asarray(log_Z, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    if log_Z.ndim != 2 or w.shape != (log_Z.shape[1],):
        raise ValueError(f"log_Z must be (n_interior, k) and w (k,), got {log_Z.shape} and {w.shape}")
    if np.any(np.isnan(log_Z)) or np.any(log_Z == np.inf):
        raise ValueError("log_Z has NaN or +inf entries")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(
            "w must be finite and non-negative for a log-space composition (a negative weight would "
            "subtract desirabilities); compose with method='nnls'"
        )
    pos = w > 0
    if not pos.any():
        return np.full(log_Z.shape[0], -np.inf)
    terms = log_Z[:, pos] + np.log(w[pos])
    mx = np.max(terms, axis=1)
    safe = np.where(np.isfinite(mx), mx, 0.0)
    with np.errstate(divide="ignore"):
        return safe + np.log(np.sum(np.exp(terms - safe[:, None]), axis=1))


def signed_log_compose(log_Z: ArrayLike, w: ArrayLike) -> np.ndarray:
    """``log max(Z w, 0)`` from ``log Z`` for weights of any sign, one row per row of ``w`` (Eqn 3.2).

    ``sum_j w_j Z_j = e^c sum_j sign(w_j) e^{log Z_j + log|w_j| - c}``, ``c`` the largest exponent at each
    state, so the dominant term is ``±1`` and nothing underflows that a float can tell from 0 against it.
    Args: ``log_Z`` ``(n_interior, k)`` (``-inf`` allowed), ``w`` ``(m, k)`` or ``(k,)``. Returns ``(m,
    n_interior)`` (``-inf`` where the composition is ``<= 0``)."""
    log_Z = np.asarray(log_Z, dtype=np.float64)
    w = np.atleast_2d(np.asarray(w, dtype=np.float64))
    if log_Z.ndim != 2 or w.ndim != 2 or w.shape[1] != log_Z.shape[1]:
        raise ValueError(f"log_Z must be (n_interior, k) and w (m, k), got {log_Z.shape} and {w.shape}")
    with np.errstate(divide="ignore"):
        e = log_Z[None, :, :] + np.log(np.abs(w))[:, None, :]  # (m, n, k)
    c = e.max(axis=2, keepdims=True)
    c = np.where(np.isfinite(c), c, 0.0)
    y = np.einsum("mnk,mk->mn", np.exp(e - c), np.sign(w))
    with np.errstate(divide="ignore"):
        return np.where(y > 0, np.log(np.where(y > 0, y, 1.0)) + c[..., 0], -np.inf)


def log_columns(lm: LMDP, Q: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """``log Z`` of the tasks ``Q`` (columns; ``Z`` their interior desirabilities from the linear solve): the
    log-space solve (:meth:`~hlmdp.lmdp.LMDP.log_solve`) for each column where ``Z`` underflowed to 0,
    ``log Z`` elsewhere; ``-inf`` only where no goal is reachable."""
    with np.errstate(divide="ignore"):
        out = np.log(Z)
    for j in np.flatnonzero((Z == 0).any(axis=0)):
        out[:, j] = lm.log_solve(Q[:, j])[: lm.n_interior]
    return out


@dataclass(frozen=True)
class Composition:
    """Result of :meth:`~hlmdp.tasks.TaskBasis.compose`.

    Attributes:
        z: ``(n_states,)`` composed desirability: interior ``Z w``, boundary the given ``q_B`` (in the
            offline setting the task is known, Alg. 1 line 2); None when composed in log space.
        w: ``(n_tasks,)`` library weights.
        error: task-similarity error ``||Q_B w - q_B||_2`` (Sec. 3.3); 0 for an exact composition.
        method: the method used.
        log_z: ``(n_states,)`` ``log z`` of the same composition when composed with ``log=True`` (exact
            where ``z`` underflows), else None.
    """

    z: np.ndarray | None
    w: np.ndarray
    error: float
    method: str
    log_z: np.ndarray | None = None


def _check_goal(lm: LMDP, q_B: np.ndarray) -> None:
    """Raise, as :meth:`~hlmdp.lmdp.LMDP.solve` does, for a task without a goal an interior state can enter."""
    if not np.any(q_B > 0):
        raise ValueError("task has no goal: q_B is all zero, so z would be 0 everywhere")
    if not np.any(lm.N @ q_B > 0):
        raise ValueError(
            f"task has no reachable goal: no interior state of {lm.name} transitions into a boundary "
            f"state with q_B > 0"
        )
