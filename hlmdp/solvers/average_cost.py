"""The average-cost LMDP: the desirability as the principal eigenvector of ``diag(q) P`` (pure functions).

The thesis solves *first-exit* LMDPs throughout (``z = G P z`` with goal boundary states, Eqn 2.11-2.12,
:mod:`hlmdp.solvers`). This module solves the *average-cost* formulation of Todorov (2009, "Efficient
computation of optimal actions", PNAS 106: 11478) for tasks with a per-state cost and no terminal goal
(swing up and balance, reach and stay). With passive dynamics ``p(s'|s)``, a state cost ``cost(s)`` and
the control cost ``lam * KL(u(.|s) || p(.|s))`` of every step, the optimal average cost per step ``c`` and
the differential cost-to-go ``v`` satisfy::

    c + v(s) = cost(s) - lam * log sum_s' p(s'|s) exp(-v(s') / lam),

so ``z = exp(-v / lam)`` solves ``diag(q) P z = eta z`` with ``q = exp(-cost / lam)``: ``z`` is the
principal (Perron) eigenvector, ``eta = exp(-c / lam)`` its eigenvalue, and the optimal controlled dynamics
are ``u*(s'|s) ∝ p(s'|s) z(s')`` (the rule of Eqn 2.13, :func:`hlmdp.solvers.controlled`). ``z`` is defined
up to a scale and returned with ``max z = 1`` (``log z <= 0``). Under ``u*`` the stationary mean of
``cost + lam * KL`` is ``c``.

Rows of ``P`` may sum to less than one: the missing mass is an exit to a state with ``z = 0`` (a boundary
the controlled dynamics never enter).

Solvers (``method=``), measured on sampled cell graphs of 1e4-2e5 states:

* ``"power"`` (default): normalised power iteration on ``diag(q) P + shift * eta_k I`` in linear space
  (``eta_k`` the current eigenvalue estimate). The shift keeps the eigenvectors and makes a periodic
  graph converge; it maps a real subdominant ratio ``rho`` to ``(rho + shift) / (1 + shift)``, so it is
  small (0.1). Where ``z`` underflows float64 at a state next to one with normal ``z`` (costs-to-go beyond
  ~700 ``lam``), the iteration continues in log space from where it stopped.
* ``"log_power"``: the same iteration in log space throughout, ``x <- log q + log(P e^x)``; exact at any
  scale and about ten times slower per step (an ``exp`` per nonzero).
* ``"eigs"``: ARPACK (``scipy.sparse.linalg.eigs``), then the power iteration from its vector: ARPACK's
  tolerance is relative to ``||z||``, so on its own it leaves the small entries of ``z`` (the far states a
  policy ranks) wrong.

:func:`finite_horizon` solves the *finite-horizon* problem of the same cost (Todorov 2009's first-exit
relative with a fixed number of steps): with ``steps`` steps to go and no final cost, ``z_H = 1`` and
``z_t = diag(q) P z_{t+1}``, i.e. ``steps`` unshifted power steps from ones. It needs no convergence, so its
cost is fixed (``steps`` sparse products): for a task whose cost changes every episode (a reacher's target)
a horizon longer than the longest reach gives the policy of the average-cost solution at a fraction of its
iterations (the receding executor re-plans from every state, so ``z`` is a receding-horizon value).

The functions take a square CSR ``P`` and a cost vector (not an LMDP: an average-cost problem has no
boundary) and import nothing from the rest of the package; re-exported from :mod:`hlmdp.solvers`;
:meth:`hlmdp.desirability.Desirability.from_average_cost` builds a task from them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

from hlmdp.solvers._base import TINY, ConvergenceWarning, _check_iters, _check_tol

__all__ = [
    "AVERAGE_METHODS",
    "AverageCost",
    "average_cost",
    "average_cost_residual",
    "finite_horizon",
    "log_matvec",
]

AVERAGE_METHODS = ("power", "log_power", "eigs")


@dataclass(frozen=True)
class AverageCost:
    """The solution of an average-cost LMDP.

    Attributes:
        log_z: ``(n,)`` ``log z`` with maximum 0 (``-inf`` where ``z = 0``: no path avoids the exits).
        z: ``(n,)`` ``z`` where it is exact in float64, None where it underflows (then use ``log_z``).
        log_eta: log of the principal eigenvalue ``eta``.
        lam: the control-cost weight ``lambda``.
        iterations: power steps taken (linear and log space together).
        method: the solver (``"finite_horizon"`` for :func:`finite_horizon`, whose ``log_eta`` is the growth
            of its last step: it tends to the average-cost ``eta`` as the horizon grows).
    """

    log_z: np.ndarray
    z: np.ndarray | None
    log_eta: float
    lam: float
    iterations: int
    method: str

    @property
    def average_cost(self) -> float:
        """The optimal average cost per step, ``c = -lam * log eta`` (state cost plus ``lam`` times KL)."""
        return -self.lam * self.log_eta


def _check(
    P: ArrayLike | sp.spmatrix, cost: ArrayLike, lam: object
) -> tuple[sp.csr_matrix, np.ndarray, float]:
    """``P`` as CSR (square, finite, non-negative, rows summing to at most 1), ``cost`` ``(n,)`` finite and
    ``lam > 0``; ``ValueError`` naming what is wrong otherwise."""
    P = sp.csr_matrix(P, dtype=np.float64, copy=True)
    n = P.shape[0]
    if P.shape != (n, n) or n == 0:
        raise ValueError(f"P must be a non-empty square matrix, got shape {P.shape}")
    P.eliminate_zeros()
    if P.nnz and (not np.all(np.isfinite(P.data)) or P.data.min() < 0):
        raise ValueError("P must have finite non-negative entries")
    sums = np.asarray(P.sum(axis=1)).ravel()
    if np.any(sums > 1 + 1e-9):
        row = int(np.argmax(sums))
        raise ValueError(
            f"P's rows must sum to at most 1 (p(s'|s), exits allowed); row {row} sums to {sums[row]:.12g}"
        )
    cost = np.array(cost, dtype=np.float64)
    if cost.shape != (n,):
        raise ValueError(f"cost must have shape ({n},) (one per state), got {cost.shape}")
    if not np.all(np.isfinite(cost)):
        raise ValueError("cost must be finite")
    if isinstance(lam, bool) or not isinstance(lam, int | float | np.integer | np.floating):
        raise TypeError(f"lam must be a number, got {type(lam).__name__}")
    if not (np.isfinite(lam) and lam > 0):
        raise ValueError(f"lam must be positive and finite, got {lam!r}")
    return P, cost, float(lam)


def log_matvec(P: sp.csr_matrix, x: np.ndarray) -> np.ndarray:
    """``log(P e^x)`` row by row, each row shifted by its largest term (exact for any scale of ``x``;
    ``-inf`` for a row with no finite term)."""
    n = P.shape[0]
    rows = np.repeat(np.arange(n), np.diff(P.indptr))
    v = np.log(P.data) + x[P.indices]
    top = np.full(n, -np.inf)
    nonempty = np.diff(P.indptr) > 0
    if P.nnz:
        top[nonempty] = np.maximum.reduceat(v, P.indptr[:-1][nonempty])
    ok = np.isfinite(top)
    with np.errstate(invalid="ignore"):
        terms = np.exp(v - np.where(ok, top, 0.0)[rows])
    sums = np.bincount(rows, weights=np.where(np.isfinite(terms), terms, 0.0), minlength=n)
    out = np.full(n, -np.inf)
    out[ok] = top[ok] + np.log(sums[ok])
    return out


def _underflowed(P: sp.csr_matrix, z: np.ndarray) -> bool:
    """Whether ``z`` is below the smallest normal float64 at a state with a successor of normal ``z``: in
    exact arithmetic such a state has ``z > 0`` (it reaches a state that does), so ``z`` lost it."""
    normal = z >= TINY
    support = P.copy()
    support.data[:] = 1.0
    return bool(np.any(~normal & (np.asarray(support @ normal.astype(np.float64)) > 0)))


def _power(
    G: sp.csr_matrix, z: np.ndarray, *, shift: float, tol: float, max_iter: int
) -> tuple[np.ndarray, int]:
    """Normalised power iteration on ``G + shift * eta_k I`` until the largest relative change
    ``|z_k - z_{k-1}| / max(z_k, z_{k-1})`` over the states with normal ``z`` is at most ``tol`` (or
    ``max_iter``; the caller warns)."""
    for it in range(1, max_iter + 1):
        y = G @ z
        top = y.max()
        if not top > 0:
            raise ValueError("diag(q) P z is 0 everywhere: every state exits, no average cost exists")
        y += shift * top * np.where(y > 0, z, 0.0)  # where G z = 0, z = 0 exactly (no path avoids exits)
        y /= y.max()
        scale = np.maximum(y, z)  # a state that falls to 0 has changed completely
        normal = scale >= TINY
        change = float(np.max(np.abs(y[normal] - z[normal]) / scale[normal]))
        z = y
        if change <= tol:
            return z, it
    return z, max_iter + 1


def _log_power(
    P: sp.csr_matrix, log_q: np.ndarray, x: np.ndarray, *, shift: float, tol: float, max_iter: int
):
    """The power iteration of :func:`_power` in log space, ``x`` finite or ``-inf`` (``z = 0``)."""
    log_shift = np.log(shift) if shift > 0 else -np.inf
    for it in range(1, max_iter + 1):
        y = log_q + log_matvec(P, x)
        top = float(np.max(y))
        if not np.isfinite(top):
            raise ValueError("diag(q) P z is 0 everywhere: every state exits, no average cost exists")
        y = np.where(np.isfinite(y), np.logaddexp(y, log_shift + top + x), -np.inf)
        y -= np.max(y)
        live = np.isfinite(y)
        change = float(np.max(np.abs(y[live] - x[live]))) if np.array_equal(live, np.isfinite(x)) else np.inf
        x = y
        if change <= tol:
            return x, it
    return x, max_iter + 1


def _eigenvalue(P: sp.csr_matrix, log_q: np.ndarray, x: np.ndarray) -> float:
    """``log eta`` of a converged ``x = log z``: ``log (diag(q) P z)_s - log z_s`` at the largest ``z``."""
    k = int(np.argmax(x))
    return float(log_q[k] + log_matvec(P[k : k + 1], x)[0] - x[k])


def average_cost(
    P: ArrayLike | sp.spmatrix,
    cost: ArrayLike,
    *,
    lam: float = 1.0,
    method: str = "power",
    tol: float = 1e-10,
    max_iter: int = 100_000,
    shift: float = 0.1,
) -> AverageCost:
    """Solve the average-cost LMDP ``diag(q) P z = eta z``, ``q = exp(-cost / lam)`` (Todorov 2009).

    Args:
        P: ``(n, n)`` passive dynamics ``p(s'|s)`` (rows summing to at most 1; the rest exits to ``z = 0``).
        cost: ``(n,)`` per-step state cost (finite; e.g. ``1 - r`` for a reward ``r`` in ``[0, 1]``).
        lam: weight of the KL control cost (``> 0``): small ``lam`` approaches the deterministic optimum and
            spreads ``log z`` over a wider range.
        method: one of :data:`AVERAGE_METHODS` (see the module).
        tol: largest relative change of ``z`` (absolute change of ``log z``) per step at convergence.
        max_iter: power steps (warns :class:`~hlmdp.solvers.ConvergenceWarning` when reached).
        shift: the spectral shift of the power iteration, a fraction of ``eta`` (``>= 0``; 0: none).

    Returns:
        :class:`AverageCost`.
    """
    P, cost, lam = _check(P, cost, lam)
    tol = _check_tol(tol)
    _check_iters(max_iter)
    _check_method_and_shift(method, shift)
    log_q = -cost / lam
    it_log = 0
    if method == "log_power":
        x, it = _log_power(P, log_q, np.zeros(P.shape[0]), shift=shift, tol=tol, max_iter=max_iter)
        z = None
    else:
        G = (sp.diags(np.exp(log_q)) @ P).tocsr()
        z = np.ones(P.shape[0]) if method == "power" else _arpack(G)
        z, it = _power(G, z, shift=shift, tol=tol, max_iter=max_iter)
        if _underflowed(P, z):  # continue in log space, where the small entries keep their precision
            with np.errstate(divide="ignore"):
                x, it_log = _log_power(P, log_q, np.log(z), shift=shift, tol=tol, max_iter=max_iter)
            z = None
        else:  # below float64's normal range with no successor above it: z = 0 (an exit's upstream)
            z = np.where(z >= TINY, z, 0.0)
            with np.errstate(divide="ignore"):
                x = np.log(z)
    if max(it, it_log) > max_iter:
        warnings.warn(
            f"average_cost ({method}) did not reach tol={tol:g} in {max_iter} steps",
            ConvergenceWarning,
            stacklevel=2,
        )
    it_total = min(it, max_iter) + min(it_log, max_iter)
    return AverageCost(x, z, _eigenvalue(P, log_q, x), lam, it_total, method)


def _check_method_and_shift(method: str, shift: float) -> None:
    """``method`` one of :data:`AVERAGE_METHODS`, ``shift`` a finite number ``>= 0``; ``ValueError`` otherwise."""
    if (
        isinstance(shift, bool)
        or not isinstance(shift, int | float | np.integer | np.floating)
        or not 0 <= shift < np.inf
    ):
        raise ValueError(f"shift must be a finite number >= 0, got {shift!r}")
    if method not in AVERAGE_METHODS:
        raise ValueError(f"method must be one of {AVERAGE_METHODS}, got {method!r}")


def _arpack(G: sp.csr_matrix) -> np.ndarray:
    """ARPACK's principal eigenvector of ``G`` (non-negative, max 1), or ones if it does not converge."""
    try:
        _, vecs = spla.eigs(G, k=1, which="LM", v0=np.ones(G.shape[0]), tol=1e-8)
    except (spla.ArpackNoConvergence, ValueError, TypeError):  # tiny or degenerate G: start from ones
        return np.ones(G.shape[0])
    z = np.abs(vecs[:, 0].real)
    return z / z.max() if z.max() > 0 else np.ones(G.shape[0])


def average_cost_residual(P: ArrayLike | sp.spmatrix, cost: ArrayLike, solution: AverageCost) -> float:
    """``max |log eta + log z - log q - log(P z)|`` over the states with ``z > 0``, computed in log space.

    The relative error of ``diag(q) P z = eta z`` to first order, meaningful however small ``z`` is; a
    state with ``z = 0`` whose ``P z`` is positive (or the reverse) gives ``inf``.
    """
    P, cost, lam = _check(P, cost, solution.lam)
    x = np.asarray(solution.log_z, dtype=np.float64)
    if x.shape != (P.shape[0],):
        raise ValueError(f"the solution has {x.shape} log z, P has {P.shape[0]} states")
    g = -cost / lam + log_matvec(P, x)
    live = np.isfinite(x)
    if np.any(np.isfinite(g) != live):
        return float("inf")
    return float(np.max(np.abs(solution.log_eta + x[live] - g[live]), initial=0.0))


def finite_horizon(
    P: ArrayLike | sp.spmatrix, cost: ArrayLike, *, lam: float = 1.0, steps: int
) -> AverageCost:
    """The finite-horizon desirability ``z = (diag(q) P)**steps 1`` of a per-state cost (no final cost).

    ``z`` is rescaled to ``max z = 1`` after every step (a scale leaves ``u* ∝ p z`` unchanged); where it
    falls below float64's normal range at a state whose successors keep it, the remaining steps run in log
    space (:func:`log_matvec`), so ``log z`` stays exact.

    Args:
        P: ``(n, n)`` passive dynamics (rows summing to at most 1), as for :func:`average_cost`.
        cost: ``(n,)`` per-step state cost.
        lam: the KL weight ``lambda`` (``> 0``).
        steps: the horizon, in steps of ``P`` (``>= 1``).

    Returns:
        :class:`AverageCost` with ``method="finite_horizon"`` and ``iterations=steps``.
    """
    P, cost, lam = _check(P, cost, lam)
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
        raise ValueError(f"steps must be a positive int (the horizon), got {steps!r}")
    log_q = -cost / lam
    G = (sp.diags(np.exp(log_q)) @ P).tocsr()
    z, log_top, k = np.ones(P.shape[0]), 0.0, 0
    while k < steps:
        y = G @ z
        top = float(y.max())
        if not top > 0:
            raise ValueError("diag(q) P z is 0 everywhere: every state exits")
        z, log_top, k = y / top, float(np.log(top)), k + 1
        if _underflowed(P, z):
            break
    if k == steps:  # below float64's normal range with no successor above it: z = 0 (an exit's upstream)
        z_out = np.where(z >= TINY, z, 0.0)
        with np.errstate(divide="ignore"):
            return AverageCost(np.log(z_out), z_out, log_top, lam, steps, "finite_horizon")
    with np.errstate(divide="ignore"):  # the remaining steps in log space, where small entries keep precision
        x = np.log(z)
    for _ in range(k, steps):
        y = log_q + log_matvec(P, x)
        log_top = float(np.max(y))
        x = y - log_top
    return AverageCost(x, None, log_top, lam, steps, "finite_horizon")
