"""First-exit linear solves: ``z_I = (I - M)^{-1} N q_B`` by the LMDP's cached sparse LU, the sparse LU
itself (:func:`sparse_lu`: diagonal pivots in a symmetric ordering where that is stable), and the Bellman
residual of any ``z`` (Eqn 2.12, 3.4-3.5)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

from hlmdp.solvers._base import (
    POLICY_RTOL,
    LMDPLike,
    _check_on_underflow,
    _check_underflow,
    _full,
    _prepare,
    _relative_gap,
)

PIVOT_BACKWARD_TOL = 1e-11  # backward error above which a diagonal-pivot LU is refused (round-off is ~1e-16)
DIAGONAL_PIVOT_MIN_N = 10_000  # below this many rows the LU takes milliseconds either way: SuperLU's defaults


def _backward_error(A: sp.csc_matrix, lu: spla.SuperLU) -> float:
    """Normwise backward error ``||A x - b|| / (||A|| ||x|| + ||b||)`` (inf-norms) of ``lu`` on one probe.

    ``b = A x_0`` for a fixed ``x_0`` with entries in ``[1, 2)``: a stable LU gives round-off (~1e-16 times a
    small factor); element growth from a tiny pivot taken without interchange shows up as a large error.
    One triangular solve and two products, cheap next to the factorisation."""
    n = A.shape[0]
    x0 = 1.0 + (np.arange(n) % 97) / 97.0
    b = A @ x0
    with np.errstate(all="ignore"):
        x = lu.solve(b)
        r = float(np.max(np.abs(A @ x - b), initial=0.0))
        norm_A = float(np.max(np.asarray(abs(A).sum(axis=1)), initial=0.0))
        scale = norm_A * float(np.max(np.abs(x), initial=0.0)) + float(np.max(np.abs(b), initial=0.0))
    return r / scale if scale > 0 else (0.0 if r == 0 else np.inf)


def _diagonally_dominant(A: sp.csc_matrix) -> bool:
    """``|a_ii| >= sum_{j != i} |a_ij|`` in every row (to round-off), by one pass over the entries."""
    d = np.abs(A.diagonal())
    off = np.asarray(abs(A).sum(axis=1)).ravel() - d
    return bool(np.all(d - off >= -1e-12 * (d + off)))


def sparse_lu(A: sp.spmatrix) -> spla.SuperLU:
    """Sparse LU of a square matrix, with diagonal pivots in a symmetric ordering wherever that is stable.

    First a minimum-degree ordering of ``A + A^T`` with diagonal pivots (SuperLU's ``MMD_AT_PLUS_A``,
    ``diag_pivot_thresh=0``, ``SymmetricMode``): on the grid-like graphs of the LMDP it fills in about half
    as much as the default column ordering with partial pivoting, so it is faster and smaller. Gaussian
    elimination without interchanges is stable (element growth at most 2) on a matrix diagonally dominant
    by rows, which ``I - M`` always is (``M = diag(q_I) P_II`` is substochastic, Eqn 3.4-3.5); such a matrix
    is used as factorised. Any other matrix is checked: if the diagonal-pivot factorisation fails or its
    backward error on a probe exceeds :data:`PIVOT_BACKWARD_TOL` (a tiny pivot taken without
    interchange), SuperLU's default ``COLAMD`` ordering with threshold partial pivoting is used instead.
    Matrices with fewer than :data:`DIAGONAL_PIVOT_MIN_N` rows (every thesis domain; their LU takes
    milliseconds either way) get SuperLU's defaults directly, so their solutions keep the floats they had.

    Raises:
        RuntimeError: from SuperLU when ``A`` is exactly singular under partial pivoting too.
    """
    A = sp.csc_matrix(A)
    if A.shape[0] < DIAGONAL_PIVOT_MIN_N:
        return spla.splu(A)
    try:
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    except RuntimeError:  # a zero column: partial pivoting says whether A is singular
        lu = None
    if lu is not None and (_diagonally_dominant(A) or _backward_error(A, lu) <= PIVOT_BACKWARD_TOL):
        return lu
    return spla.splu(A)


def factorise(lm: LMDPLike) -> spla.SuperLU:
    """Sparse LU of ``I - M``: the LMDP's cached :attr:`~hlmdp.lmdp.LMDP.factorisation`."""
    return lm.factorisation


def direct(lm: LMDPLike, q_B: ArrayLike, *, on_underflow: str = "raise") -> np.ndarray:
    """``z`` by a sparse direct solve of ``(I - M) z_I = N q_B``.

    Raises :class:`~hlmdp.solvers.UnderflowError` (or warns, ``on_underflow="warn"``) when ``z`` underflows float64 at a
    state that reaches a goal, or its relative Bellman residual exceeds ``1e-6`` anywhere: the policy
    there would be wrong; :func:`~hlmdp.solvers.log_solve` is exact at any size.
    """
    _check_on_underflow(on_underflow)
    q_B = _prepare(lm, q_B)
    rhs = np.asarray(lm.N @ q_B, dtype=np.float64)
    z_I = factorise(lm).solve(rhs)
    np.maximum(z_I, 0.0, out=z_I)  # round-off can leave -1e-300 where z underflows
    _check_underflow(lm, z_I, rhs, what="direct solve", on_underflow=on_underflow, rtol=POLICY_RTOL)
    return _full(lm, z_I, q_B)


def bellman_residual(lm: LMDPLike, z: ArrayLike, q_B: ArrayLike, *, relative: bool = True) -> float:
    """Largest Bellman residual of ``z`` over interior states, together with that of ``z_B = q_B``.

    With ``relative`` (the default) each state's residual is ``|z - g| / max(z, g)`` for ``g = M z_I + N q_B``
    (0 where both are 0): what the policy ``u ~ p z`` needs, and 1 where ``z`` underflowed to 0 next to a
    reachable goal, which an absolute residual (``relative=False``, ``max |z - g|``) hides under ``z``'s
    own smallness.
    """
    q_B = lm.check_task(q_B)
    z = np.asarray(z, dtype=np.float64)
    if z.shape[0] != lm.n_states:
        raise ValueError(f"z must have {lm.n_states} rows (all states), got shape {z.shape}")
    z_I = z[: lm.n_interior]
    g = lm.M @ z_I + lm.N @ q_B
    z_B = z[lm.n_interior :]
    if relative:
        r_I, r_B = _relative_gap(z_I, g), _relative_gap(z_B, q_B)
    else:
        r_I, r_B = np.abs(z_I - g), np.abs(z_B - q_B)
    return float(max(np.max(r_I), np.max(r_B)))
