"""``log z`` where ``z`` underflows float64: Newton's method on the log-space Bellman equation, one rescaled
sparse LU, or value iteration in log space, all started from the most-likely-path potential."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

from hlmdp.solvers._base import (
    ConvergenceWarning,
    LMDPLike,
    UnderflowError,
    _check_iters,
    _check_tol,
    _prepare,
)


def _row_logsumexp(indptr: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """Per-row logsumexp of CSR values (every row non-empty)."""
    starts = indptr[:-1]
    mx = np.maximum.reduceat(vals, starts)
    rows = np.repeat(np.arange(len(starts)), np.diff(indptr))
    s = np.add.reduceat(np.exp(vals - mx[rows]), starts)
    return mx + np.log(s)


def _most_likely_path_potential(
    M: sp.csr_matrix, b: np.ndarray, log_b: np.ndarray
) -> tuple[np.ndarray, float]:
    """Minus the log-probability (up to a shift) of the most likely path from each interior state to a goal.

    Dijkstra from a super-goal over the reversed graph with weights ``-log(M_ij / (1 - M_ii))`` (and
    ``shift - log(b_i / (1 - M_ii))`` into the super-goal): the likeliest path with its self-loops summed
    exactly, which keeps the potential a sub-solution (``x_i <= log(M_ii e^{x_i} + M_ij e^{x_j})``);
    ``inf`` where no goal is reachable. Returns the distances ``dist`` and the shift, so that
    ``shift - dist`` is the start potential of :func:`log_solve`.
    """
    nI = M.shape[0]
    tiny = np.finfo(float).tiny
    row_of = np.repeat(np.arange(nI), np.diff(M.indptr))
    stay = M.diagonal()
    with np.errstate(divide="ignore"):
        log_leave = np.log1p(-np.minimum(stay, 1.0))  # log(1 - M_ii); -inf only for a costless self-loop
    off = M.indices != row_of
    w = -np.log(M.data[off]) + log_leave[row_of[off]]
    w[w <= 0] = tiny  # csgraph drops explicit zeros; a tiny weight keeps x0 a sub-solution
    goal_rows = np.flatnonzero(b > 0)
    lg = log_b[goal_rows] - log_leave[goal_rows]
    shift = max(0.0, float(np.max(lg)))
    sw = shift - lg
    sw[sw <= 0] = tiny
    rows = np.concatenate([M.indices[off], np.full(goal_rows.size, nI)])  # reversed: j -> i
    cols = np.concatenate([row_of[off], goal_rows])
    graph = sp.csr_matrix((np.concatenate([w, sw]), (rows, cols)), shape=(nI + 1, nI + 1))
    return csgraph.dijkstra(graph, directed=True, indices=nI)[:nI], shift


def _factor(A: sp.spmatrix) -> spla.SuperLU:
    """Sparse LU for the log-space systems ``I - S``: similar to the diagonally dominant ``I - M``, so
    diagonal pivots are stable and keep the fill of a minimum-degree ordering of ``A + A^T``."""
    return spla.splu(
        sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
    )


def _newton_log(
    M: sp.csr_matrix, b: np.ndarray, R: np.ndarray, x: np.ndarray, tol: float, max_iter: int
) -> np.ndarray:
    """Newton's method for ``x = log(M e^x + b)`` on the reachable states ``R``, started from ``x``."""
    nR = R.size
    # Restrict to reachable states; the goal term becomes one extra column with x = 0.
    sub = M[R][:, R].tocsr()
    sub.eliminate_zeros()
    has_goal = b[R] > 0
    aug = sp.hstack(
        [
            sub,
            sp.csr_matrix((np.where(has_goal, b[R], 0.0), (np.arange(nR), np.zeros(nR, int))), shape=(nR, 1)),
        ]
    ).tocsr()
    aug.eliminate_zeros()
    aug.sort_indices()
    log_data = np.log(aug.data)
    cols_aug = aug.indices
    row_of = np.repeat(np.arange(nR), np.diff(aug.indptr))
    interior_entry = cols_aug < nR
    eye = sp.identity(nR, format="csc")
    polish = False
    for _ in range(max_iter):
        xe = np.append(x, 0.0)
        vals = log_data + xe[cols_aug]
        g = _row_logsumexp(aug.indptr, vals)
        gap = g - x
        wdata = np.exp(vals - g[row_of])[interior_entry]
        W = sp.csr_matrix((wdata, (row_of[interior_entry], cols_aug[interior_entry])), shape=(nR, nR))
        x = x + _factor(eye - W).solve(gap)
        if polish:
            break
        # Newton converges quadratically: once the gap is small, one more step reaches round-off.
        polish = np.max(np.abs(gap)) <= tol * max(1.0, float(np.max(np.abs(x))))
    else:
        warnings.warn(
            f"log_solve did not reach tol={tol:g} in {max_iter} Newton steps",
            ConvergenceWarning,
            stacklevel=3,
        )
    return x


def _log_gap(M: sp.csr_matrix, b: np.ndarray, R: np.ndarray, x: np.ndarray) -> float:
    """``max |log(M e^x + b) - x|`` on the reachable states ``R``."""
    sub = M[R][:, R].tocsr()
    aug = sp.hstack([sub, sp.csr_matrix(b[R][:, None])]).tocsr()
    aug.eliminate_zeros()
    aug.sort_indices()
    g = _row_logsumexp(aug.indptr, np.log(aug.data) + np.append(x, 0.0)[aug.indices])
    return float(np.max(np.abs(g - x)))


def _log_goal_mass(
    sub: sp.csr_matrix,
    log_data: np.ndarray,
    log_b: np.ndarray,
    known: np.ndarray,
    log_z: np.ndarray,
    U: np.ndarray,
) -> np.ndarray:
    """``log(b_i + sum_{j known} M_ij z_j)`` for the rows ``U``: the one-step mass into goals and solved states."""
    rows = np.repeat(np.arange(sub.shape[0]), np.diff(sub.indptr))
    into = known[sub.indices] & ~known[rows]
    pos = np.full(sub.shape[0], -1)
    pos[U] = np.arange(U.size)
    r = np.concatenate([pos[rows[into]], np.arange(U.size)])
    v = np.concatenate([log_data[into] + log_z[sub.indices[into]], log_b[U]])
    order = np.argsort(r, kind="stable")
    r, v = r[order], v[order]
    starts = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])
    mx = np.maximum.reduceat(v, starts)
    safe = np.where(np.isfinite(mx), mx, 0.0)
    with np.errstate(divide="ignore"):
        return safe + np.log(
            np.add.reduceat(np.exp(v - np.repeat(safe, np.diff(np.r_[starts, v.size]))), starts)
        )


BAND = 900.0  # nats of potential per band: y grows ~e^0.6 per nat, so it stays below e^709 within a band


def _rescaled_solve(A: sp.csr_matrix, log_a: np.ndarray, log_g: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``log z`` of ``(I - A) z = e^{log_g}`` through ``z = e^x y``: one LU of ``I - diag(e^-x) A diag(e^x)``.

    ``nan`` where ``y`` left float64 (the potential ``x`` was too far below ``log z``)."""
    rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    with np.errstate(over="ignore", under="ignore"):
        S = sp.csr_matrix((np.exp(log_a + x[A.indices] - x[rows]), A.indices, A.indptr), shape=A.shape)
        rhs = np.exp(log_g - x)
    with np.errstate(all="ignore"):
        y = _factor(sp.identity(A.shape[0], format="csr") - S).solve(rhs)
        return np.where(np.isfinite(y) & (y > 0), x + np.log(y), np.nan)


def _scaled_direct_log(
    M: sp.csr_matrix, log_b: np.ndarray, R: np.ndarray, max_rounds: int, x: np.ndarray | None = None
) -> tuple[np.ndarray, int]:
    """``log z`` on the reachable states ``R`` by sparse direct solves of a diagonally rescaled system.

    With a potential ``x`` (``z = e^x y``), ``(I - M) z = b`` becomes ``(I - S) y = b e^{-x}`` with
    ``S = diag(e^{-x}) M diag(e^x)``, a similarity transform: exact, one sparse LU. ``x`` is the
    most-likely-path potential (Dijkstra on ``-log M``; given by the caller, or computed on ``R``), so
    ``S_ij = M_ij e^{x_j - x_i} <= 1`` and the right-hand side is at most 1: nothing underflows, and
    ``y >= 1`` is the factor by which all paths outweigh the likeliest one. That factor grows with the
    distance to the goal (about ``e^0.5`` per nat of potential on open grids) and leaves float64 past
    ``e^709``, so one rescaled solve is used only when the potential spans at most ``BAND`` nats. Beyond
    that the states are first solved in bands of ``BAND`` nats outward from the goal, each with the
    bands before it as boundary and the states beyond it left out (a sub-solution within a few nats of
    ``log z``), and that sub-solution is the potential of one final rescaled solve of the whole system.
    A potential spanning more than one band gets no single rescaled solve: on open grids ``y`` overflows
    from about 1,350 nats, and the fallback to Newton's method is several times slower than the bands
    (a band rule that left the last band's LU out measured slower at 10^6 states). Returns ``log z`` on ``R`` (``nan`` where a solve overflowed) and the
    number of LUs.
    """
    sub = M[R][:, R].tocsr()
    sub.eliminate_zeros()
    sub.sort_indices()
    log_data = np.log(sub.data)
    log_bR = log_b[R]
    if x is None:
        dist, shift = _most_likely_path_potential(sub, np.isfinite(log_bR).astype(float), log_bR)
        x = shift - dist
    if float(np.max(x) - np.min(x)) <= BAND or max_rounds < 2:
        return _rescaled_solve(sub, log_data, log_bR, x), 1
    known = np.zeros(R.size, dtype=bool)
    pot = np.full(R.size, -np.inf)
    rounds = 0
    while not known.all() and rounds < max_rounds - 1:
        U = np.flatnonzero(~known)
        gl = _log_goal_mass(sub, log_data, log_bR, known, pot, U) if known.any() else log_bR[U]
        A = sub[U][:, U].tocsr()
        d, sh = _most_likely_path_potential(A, np.isfinite(gl).astype(float), gl)
        xu = sh - d
        rounds += 1
        band = np.flatnonzero(xu >= np.max(xu) - BAND)
        Ab = A[band][:, band].tocsr()
        yb = _rescaled_solve(Ab, np.log(Ab.data), gl[band], xu[band])
        yb = np.where(np.isfinite(yb), yb, xu[band])  # still a sub-solution where the band overflowed
        pot[U[band]] = yb
        known[U[band]] = True
    if not known.all():
        return np.full(R.size, np.nan), rounds
    return _rescaled_solve(sub, log_data, log_bR, pot), rounds + 1


def _log_power(M: sp.csr_matrix, b: np.ndarray, R: np.ndarray, x: np.ndarray, tol: float, max_iter: int):
    """Value iteration in log space, ``x <- log(M e^x + b)`` on ``R``: no factorisation, ``O(nnz)`` memory.

    From the sub-solution ``x`` the iterates rise monotonically; stops when the largest change of ``log z``
    (the relative change of ``z``) is at most ``tol``. Information moves one transition per step, so this
    needs about as many steps as the longest likely path to a goal, and the remaining error is about the
    last change times the expected number of steps to the goal: give a ``tol`` that much smaller.
    """
    sub = M[R][:, R].tocsr()
    aug = sp.hstack([sub, sp.csr_matrix(b[R][:, None])]).tocsr()
    aug.eliminate_zeros()
    aug.sort_indices()
    log_data, cols = np.log(aug.data), aug.indices
    for _ in range(max_iter):
        g = _row_logsumexp(aug.indptr, log_data + np.append(x, 0.0)[cols])
        change = float(np.max(np.abs(g - x)))
        x = g
        if change <= tol:
            return x
    warnings.warn(
        f"log_solve(method='power') did not reach tol={tol:g} in {max_iter} steps",
        ConvergenceWarning,
        stacklevel=3,
    )
    return x


LOG_METHODS = ("auto", "scaled", "newton", "power")


def log_solve(
    lm: LMDPLike, q_B: ArrayLike, *, method: str = "auto", tol: float = 1e-8, max_iter: int | None = None
) -> np.ndarray:
    """``log z`` over all states, finite wherever a goal is reachable, for one task ``q_B``.

    Newton's method on ``x = log(M e^x + N q_B)`` (``x = log z_I``). The start ``x0`` is the log-probability
    of the most likely path to a goal (Dijkstra on ``-log M``), a sub-solution (``x0 <= G(x0)``); since
    ``G`` is convex the Newton iterates then rise monotonically to the solution. Each step solves
    ``(I - W) dx = G(x) - x`` with ``W`` the current controlled interior dynamics (entries in [0, 1]),
    so nothing underflows however small ``z`` is. States that cannot reach a goal get ``-inf``.

    Methods (all exact to ``tol`` in ``log z``, i.e. in the relative error of ``z``):

    * ``"scaled"``: one sparse LU of the rescaled system ``z = e^{x0} y`` (:func:`_scaled_direct_log`), with
      further rounds where ``y`` itself would overflow; the fastest when the LU fits in memory.
    * ``"newton"``: Newton's method as above, one LU per step (``max_iter`` steps, default 200).
    * ``"power"``: value iteration in log space, ``O(nnz)`` memory, for graphs whose LU does not fit
      (``max_iter`` default 100,000).
    * ``"auto"`` (default): ``"scaled"``, then Newton steps from its result until the log-space
      residual is at most ``tol`` (none are needed when the scaled solve succeeded).
    """
    if method not in LOG_METHODS:
        raise ValueError(f"unknown log_solve method {method!r}; choose one of {', '.join(LOG_METHODS)}")
    tol = _check_tol(tol)
    if max_iter is None:
        max_iter = 100_000 if method == "power" else 200
    _check_iters(max_iter)
    q_B = _prepare(lm, q_B)
    if q_B.ndim != 1:
        raise ValueError("log_solve takes one task q_B of shape (n_boundary,)")
    nI = lm.n_interior
    b = lm.N @ q_B  # one-step goal mass, (nI,)
    with np.errstate(divide="ignore"):
        log_b = np.log(b)
    M = lm.M.tocsr()
    M.eliminate_zeros()
    dist, shift = _most_likely_path_potential(M, b, log_b)
    reach = np.isfinite(dist)
    R = np.flatnonzero(reach)
    x = shift - dist[reach]
    if method in ("auto", "scaled"):
        x_scaled, _ = _scaled_direct_log(M, log_b, R, max_rounds=max_iter, x=x)
        if np.all(np.isfinite(x_scaled)):
            x = x_scaled
        elif method == "scaled":
            raise UnderflowError(
                f"log_solve(method='scaled') on {lm.name}: the rescaled solution overflowed float64 at "
                f"{int(np.sum(~np.isfinite(x_scaled)))} states; use method='auto' or 'newton'"
            )
        else:
            x = np.maximum(x, np.where(np.isfinite(x_scaled), x_scaled, -np.inf))
    if method == "power":
        x = _log_power(M, b, R, x, tol, max_iter)
    elif method == "newton" or _log_gap(M, b, R, x) > tol:
        x = _newton_log(M, b, R, x, tol, max_iter)
    out = np.full(lm.n_states, -np.inf)
    out[R] = x
    with np.errstate(divide="ignore"):
        out[nI:] = np.log(q_B)
    return out


def log_bellman_residual(lm: LMDPLike, log_z: ArrayLike, q_B: ArrayLike) -> float:
    """``max |x - log(M e^x + N q_B)|`` over interior states that reach a goal (``x = log z_I``).

    The log-space Bellman residual: the relative error of ``z`` to first order, computed without forming
    ``z``, so it is meaningful however small ``z`` is. ``-inf`` entries (no goal reachable) must stay
    ``-inf`` and count as 0.
    """
    q_B = lm.check_task(q_B)
    if q_B.ndim != 1:
        raise ValueError("log_bellman_residual takes one task q_B of shape (n_boundary,)")
    x = np.asarray(log_z, dtype=np.float64)
    if x.shape != (lm.n_states,):
        raise ValueError(f"log_z must have shape ({lm.n_states},) (all states), got {x.shape}")
    if np.any(np.isnan(x)) or np.any(x == np.inf):
        raise ValueError("log z has NaN or +inf entries")
    nI = lm.n_interior
    with np.errstate(divide="ignore"):
        log_q = np.log(q_B)
    P_I = sp.hstack([lm.M, lm.N]).tocsr()
    P_I.eliminate_zeros()
    xx = np.concatenate([x[:nI], log_q])
    g = np.full(nI, -np.inf)
    vals = np.log(P_I.data) + xx[P_I.indices]
    rows = np.diff(P_I.indptr) > 0
    if P_I.nnz:
        finite_vals = np.where(np.isfinite(vals), vals, -np.inf)
        mx = np.full(nI, -np.inf)
        mx[rows] = np.maximum.reduceat(finite_vals, P_I.indptr[:-1][rows])
        ok = np.isfinite(mx)
        row_of = np.repeat(np.arange(nI), np.diff(P_I.indptr))
        with np.errstate(invalid="ignore"):
            terms = np.exp(finite_vals - np.where(ok, mx, 0.0)[row_of])
        sums = np.zeros(nI)
        np.add.at(sums, row_of, np.where(np.isfinite(terms), terms, 0.0))
        g[ok] = mx[ok] + np.log(sums[ok])
    both = np.isfinite(g) & np.isfinite(x[:nI])
    if np.any(np.isfinite(g) != np.isfinite(x[:nI])):
        return float("inf")  # log z = -inf where a goal is reachable, or finite where none is
    r_B = np.abs(np.exp(x[nI:]) - q_B)
    return float(max(np.max(np.abs(x[:nI][both] - g[both]), initial=0.0), np.max(r_B, initial=0.0)))
