"""Fixed-point iterations: power iteration on ``z = G P z`` (Sec. 4.4), shifted inverse power iteration
(Eqn 4.11-4.12), and the two for the stationary distribution of a stochastic matrix (Fig 4.3)."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

from hlmdp.solvers._base import (
    TINY,
    ConvergenceWarning,
    LMDPLike,
    _check_iters,
    _check_on_underflow,
    _check_tol,
    _check_underflow,
    _full,
    _prepare,
    _start,
)


def _iterate(
    step: Callable[[np.ndarray], np.ndarray],
    z: np.ndarray,
    *,
    tol: float,
    max_iter: int,
    history: list | None,
    what: str,
) -> np.ndarray:
    """Fixed-point loop shared by the power methods: ``z <- step(z)`` until the largest *relative* change
    ``|z_k - z_{k-1}| / z_k`` over the states with normal ``z_k`` is at most ``tol`` (what the policy
    ``u ~ p z`` needs: an absolute change says nothing where ``z`` is small); warns (``ConvergenceWarning``)
    at ``max_iter``. States whose ``z`` falls below the smallest normal float64 are left to the underflow
    check. Appends each iterate to ``history``."""
    for _ in range(max_iter):
        z_new = step(z)
        normal = np.abs(z_new) >= TINY
        diff = np.abs(z_new - z)
        change = float(np.max(diff[normal] / np.abs(z_new[normal]))) if normal.any() else 0.0
        z = z_new
        if history is not None:
            history.append(z.copy())
        if change <= tol:
            break
    else:
        warnings.warn(
            f"{what} did not reach tol={tol:g} in {max_iter} steps", ConvergenceWarning, stacklevel=3
        )
    return z


def power_iteration(
    lm: LMDPLike,
    q_B: ArrayLike,
    *,
    z0: ArrayLike | None = None,
    tol: float = 1e-12,
    max_iter: int = 100_000,
    return_history: bool = False,
    on_underflow: str = "raise",
):
    """``z`` by power iteration on ``z = G P z`` (thesis Sec. 4.4), starting from ``z_I = 1`` (A.2).

    Stops when the largest relative change ``|z_k - z_{k-1}| / z_k`` is at most ``tol`` (positive,
    finite). Warns (``ConvergenceWarning``) at ``max_iter``; raises :class:`~hlmdp.solvers.UnderflowError` (or warns,
    ``on_underflow="warn"``) when ``z`` underflows where a goal is reachable. With ``return_history`` also
    returns the list of iterates ``z_I`` (including ``z0``).
    """
    tol = _check_tol(tol)
    _check_iters(max_iter)
    _check_on_underflow(on_underflow)
    q_B = _prepare(lm, q_B)
    b = lm.N @ q_B
    z = _start(lm, z0, b)
    history = [z.copy()] if return_history else None
    M = lm.M
    z = _iterate(lambda z: M @ z + b, z, tol=tol, max_iter=max_iter, history=history, what="power iteration")
    _check_underflow(lm, z, b, what="power iteration", on_underflow=on_underflow, rtol=None)
    out = _full(lm, z, q_B)
    return (out, history) if return_history else out


def inverse_power_iteration(
    lm: LMDPLike,
    q_B: ArrayLike,
    *,
    delta: float = 1.0 - 1e-6,
    z0: ArrayLike | None = None,
    tol: float = 1e-12,
    max_iter: int = 1000,
    return_history: bool = False,
    on_underflow: str = "raise",
):
    """``z`` by shifted inverse power iteration on ``(delta I - G P)^{-1}`` (Eqn 4.11-4.12).

    With the block form ``G P = [[M, N], [0, I]]`` one inverse step maps ``[z_I, q_B]`` to
    ``[(delta I - M)^{-1} (z_I + N q_B / (delta - 1)), q_B / (delta - 1)]``; rescaling by ``delta - 1``
    keeps the boundary at ``q_B``, so each step is ``z_I <- (delta I - M)^{-1} ((delta - 1) z_I + N q_B)``.
    The error is multiplied by ``(delta - 1)(delta I - M)^{-1}`` each step, i.e. it contracts by
    ``max_mu |1 - delta| / |delta - mu|`` over the eigenvalues ``mu`` of ``M``. That is below 1 for every
    ``mu`` when ``delta > (1 + ||M||_inf) / 2`` (Gershgorin); smaller shifts can diverge and are refused.
    Stops, warns and checks for underflow like :func:`power_iteration` (relative change at most ``tol``).
    """
    tol = _check_tol(tol)
    _check_on_underflow(on_underflow)
    if not 0.0 < delta <= 1.0:
        raise ValueError(f"delta must be in (0, 1] (the target eigenvalue is 1), got {delta}")
    _check_iters(max_iter)
    q_B = _prepare(lm, q_B)
    bound = float(np.max(np.asarray(abs(lm.M).sum(axis=1)))) if lm.n_interior else 0.0
    if delta <= (1.0 + bound) / 2.0:
        raise ValueError(
            f"delta = {delta} is too far from 1 for {lm.name}: inverse power iteration converges for "
            f"delta > (1 + ||M||_inf) / 2 = {(1 + bound) / 2:.6g}; the default is 1 - 1e-6"
        )
    b = lm.N @ q_B
    A = (delta * sp.identity(lm.n_interior, format="csc") - lm.M).tocsc()
    try:
        lu = spla.splu(A)
    except RuntimeError as err:
        raise ValueError(f"delta I - M is singular for {lm.name} at delta = {delta}") from err
    z = _start(lm, z0, b)
    history = [z.copy()] if return_history else None
    z = _iterate(
        lambda z: lu.solve((delta - 1.0) * z + b),
        z,
        tol=tol,
        max_iter=max_iter,
        history=history,
        what="inverse power iteration",
    )
    np.maximum(z, 0.0, out=z)
    _check_underflow(lm, z, b, what="inverse power iteration", on_underflow=on_underflow, rtol=None)
    out = _full(lm, z, q_B)
    return (out, history) if return_history else out


def _start_distribution(x0: ArrayLike, n: int) -> np.ndarray:
    x = np.asarray(x0, dtype=np.float64)
    if x.shape != (n,) or np.any(x < 0) or not np.isfinite(x).all() or x.sum() <= 0:
        raise ValueError(
            f"x0 must be a non-negative (n={n},) vector with a positive sum, got shape {x.shape}"
        )
    return x / x.sum()


def _normalised_iterates(
    step: Callable[[np.ndarray], np.ndarray], x0: ArrayLike, n: int, n_iter: int
) -> np.ndarray:
    """``(n_iter + 1, n)`` iterates ``x <- step(x) / sum`` from ``x0`` (normalised to sum 1 first)."""
    if isinstance(n_iter, bool) or not isinstance(n_iter, int | np.integer) or n_iter < 0:
        raise ValueError(f"n_iter must be an integer >= 0, got {n_iter!r}")
    x = _start_distribution(x0, n)
    out = [x]
    for _ in range(n_iter):
        x = step(x)
        x = x / x.sum()
        out.append(x)
    return np.array(out)


def _check_stochastic(P: np.ndarray) -> None:
    P = np.asarray(P)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f"P must be a square (n, n) matrix, got shape {P.shape}")
    if not np.all(np.isfinite(P)) or np.any(P < 0) or not np.allclose(P.sum(axis=1), 1.0):
        raise ValueError("P must be finite and row-stochastic (non-negative rows summing to 1)")


def stationary_power(P: np.ndarray, x0: np.ndarray, n_iter: int) -> np.ndarray:
    """Power iteration ``x <- x P`` for the stationary distribution of row-stochastic ``P``.

    Returns the ``(n_iter + 1, n)`` iterates (including ``x0``), each normalised to sum 1.
    """
    _check_stochastic(P)
    return _normalised_iterates(lambda x: x @ P, x0, P.shape[0], n_iter)


def stationary_inverse_power(
    P: np.ndarray, x0: np.ndarray, n_iter: int, delta: float = 1.0 - 1e-6
) -> np.ndarray:
    """Shifted inverse power iteration ``x <- x (delta I - P)^{-1}`` (Eqn 4.11), normalised to sum 1.

    Returns the ``(n_iter + 1, n)`` iterates (including ``x0``).
    """
    _check_stochastic(P)
    if not (np.isfinite(delta) and 0.0 < delta < 1.0):
        raise ValueError(f"delta must be in (0, 1) (delta I - P is singular at 1), got {delta!r}")
    n = P.shape[0]
    lu = sla.lu_factor((delta * np.eye(n) - P).T)
    return _normalised_iterates(lambda x: sla.lu_solve(lu, x), x0, n, n_iter)
