"""Fixed-point iterations: power iteration on ``z = G P z`` (Sec. 4.4), shifted inverse power iteration
(Eqn 4.11-4.12), and the two for the stationary distribution of a stochastic matrix (Fig 4.3)."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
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
from hlmdp.solvers.linear import sparse_lu

POWER_CHECK_EVERY = 10  # power steps between convergence tests: the test costs about one sparse product


def _relative_change(z_new: np.ndarray, z: np.ndarray) -> float:
    """Largest ``|z_new - z| / |z_new|`` over the entries with normal ``z_new`` (0 when there are none).

    In place on two temporaries, with no boolean-indexed copies where every entry is normal."""
    scale = np.abs(z_new)
    d = np.subtract(z_new, z)
    np.abs(d, out=d)
    normal = scale >= TINY
    if not normal.all():
        if not normal.any():
            return 0.0
        d[~normal] = 0.0
        scale[~normal] = 1.0
    np.divide(d, scale, out=d)
    return float(np.max(d))


def _iterate(
    step: Callable[[np.ndarray], np.ndarray],
    z: np.ndarray,
    *,
    tol: float,
    max_iter: int,
    history: list | None,
    what: str,
    check_every: int = 1,
) -> np.ndarray:
    """Fixed-point loop shared by the power methods: ``z <- step(z)`` until the largest *relative* change
    ``|z_k - z_{k-1}| / z_k`` over the states with normal ``z_k`` is at most ``tol`` (what the policy
    ``u ~ p z`` needs: an absolute change says nothing where ``z`` is small); warns (``ConvergenceWarning``)
    at ``max_iter``. States whose ``z`` falls below the smallest normal float64 are left to the underflow
    check. Appends each iterate to ``history``.

    The change is tested only at steps ``k`` that are multiples of ``check_every`` (and at ``max_iter``),
    on the last step ``z_k - z_{k-1}`` as before: where the change falls monotonically (a contraction near
    its fixed point) the loop stops at the first tested step at or after the one where a test every step
    would have stopped, i.e. at most ``check_every - 1`` steps later, with ``z`` closer to the fixed point.
    """
    for k in range(1, max_iter + 1):
        z_new = step(z)
        if history is not None:
            history.append(z_new.copy())
        if (k % check_every == 0 or k == max_iter) and _relative_change(z_new, z) <= tol:
            return z_new
        z = z_new
    warnings.warn(f"{what} did not reach tol={tol:g} in {max_iter} steps", ConvergenceWarning, stacklevel=3)
    return z


def _check_every(check_every: int) -> int:
    if isinstance(check_every, bool) or not isinstance(check_every, int | np.integer) or check_every < 1:
        raise ValueError(
            f"check_every must be a positive int (steps between convergence tests), got {check_every!r}"
        )
    return int(check_every)


def _affine_step(M: sp.csr_matrix, b: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """``z -> M z + b`` with ``b`` added only on its non-zero rows (the states next to a goal): the same
    floats as ``M @ z + b`` without a second pass over all ``n`` states."""
    rows = np.flatnonzero(np.any(b != 0, axis=1) if b.ndim == 2 else b != 0)
    b_rows = b[rows]

    def step(z: np.ndarray) -> np.ndarray:
        out = M @ z
        out[rows] += b_rows
        return out

    return step


def power_iteration(
    lm: LMDPLike,
    q_B: ArrayLike,
    *,
    z0: ArrayLike | None = None,
    tol: float = 1e-12,
    max_iter: int = 100_000,
    return_history: bool = False,
    on_underflow: str = "raise",
    check_every: int = POWER_CHECK_EVERY,
):
    """``z`` by power iteration on ``z = G P z`` (thesis Sec. 4.4), starting from ``z_I = 1`` (A.2).

    Stops when the largest relative change ``|z_k - z_{k-1}| / z_k`` is at most ``tol`` (positive,
    finite), tested every ``check_every`` steps (default :data:`POWER_CHECK_EVERY`; the test costs about
    as much as a step, so the loop runs at about one sparse product per step): at most
    ``check_every - 1`` steps after a test every step would stop (``check_every=1``). Warns
    (``ConvergenceWarning``) at ``max_iter``; raises :class:`~hlmdp.solvers.UnderflowError` (or warns,
    ``on_underflow="warn"``) when ``z`` underflows where a goal is reachable. With ``return_history`` also
    returns the list of iterates ``z_I`` (including ``z0``).
    """
    tol = _check_tol(tol)
    _check_iters(max_iter)
    check_every = _check_every(check_every)
    _check_on_underflow(on_underflow)
    q_B = _prepare(lm, q_B)
    b = lm.N @ q_B
    z = _start(lm, z0, b)
    history = [z.copy()] if return_history else None
    z = _iterate(
        _affine_step(lm.M, b),
        z,
        tol=tol,
        max_iter=max_iter,
        history=history,
        what="power iteration",
        check_every=check_every,
    )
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
    Stops, warns and checks for underflow like :func:`power_iteration` (relative change at most ``tol``),
    but tests every step: a step is a triangular solve, far dearer than the test, and it converges in a
    few steps. ``delta I - M`` is factorised by :func:`~hlmdp.solvers.sparse_lu`.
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
        lu = sparse_lu(A)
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
