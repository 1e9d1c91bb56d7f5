"""The controlled dynamics of a desirability (Eqn 2.13) and the expected steps to absorption under them."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike


def controlled(P: sp.csr_matrix, z: ArrayLike, *, log: bool = False) -> sp.csr_matrix:
    """Controlled dynamics ``u(s'|s) = p(s'|s) z(s') / sum_k p(k|s) z(k)`` (Eqn 2.13, row convention).

    Args:
        P: ``(n, n)`` row-stochastic passive dynamics.
        z: ``(n,)`` desirabilities (or ``log z`` with ``log=True``, for graphs where ``z`` underflows).

    Returns:
        Row-stochastic CSR ``U`` with support within ``P``'s. Rows with no desirable successor keep ``P``.
    """
    P = sp.csr_matrix(P)
    z = np.asarray(z, dtype=np.float64)
    if z.shape != (P.shape[0],):
        raise ValueError(f"z must have shape ({P.shape[0]},) (one value per state), got {z.shape}")
    if log:
        if np.any(np.isnan(z)) or np.any(z == np.inf):
            raise ValueError(
                "log z has NaN or +inf entries (-inf, z = 0, is the only non-finite value allowed)"
            )
        vals = z[P.indices]
    else:
        if np.any(~np.isfinite(z)) or np.any(z < 0):
            raise ValueError("z must be finite and non-negative")
        with np.errstate(divide="ignore"):
            vals = np.log(z[P.indices])
    n = P.shape[0]
    rows = np.repeat(np.arange(n), np.diff(P.indptr))
    nonempty = np.diff(P.indptr) > 0
    mx = np.full(n, -np.inf)
    if P.nnz:
        mx[nonempty] = np.maximum.reduceat(vals, P.indptr[:-1][nonempty])
    ok = np.isfinite(mx)
    with np.errstate(invalid="ignore"):
        wts = P.data * np.exp(vals - np.where(ok, mx, 0.0)[rows])
    wts[~ok[rows]] = P.data[~ok[rows]]
    U = sp.csr_matrix((wts, P.indices.copy(), P.indptr.copy()), shape=P.shape)
    sums = np.asarray(U.sum(axis=1)).ravel()
    sums[sums == 0] = 1.0
    U = sp.diags(1.0 / sums) @ U
    return U.tocsr()


HITTING_DIRECT_MAX = 20_000  # interior states up to which hitting times use a sparse LU


def hitting_times(
    U: sp.spmatrix, n_interior: int, *, method: str = "auto", tol: float = 1e-12, max_iter: int = 20_000
) -> np.ndarray:
    """Expected steps to absorption from each interior state under row-stochastic dynamics ``U``.

    Solves ``(I - U_II) t = 1``: by a sparse LU (``method="direct"``), or by LGMRES on the same system
    (``method="iterative"``, relative residual ``tol``, checked on the true residual), whose memory is O(nnz) where the LU of a 3-D or
    4-D cell graph fills in (minutes and gigabytes past ~2e4 cells). ``"auto"`` takes the LU up to
    :data:`HITTING_DIRECT_MAX` interior states. Raises ``ValueError`` when some interior states are never
    absorbed, or when the iteration does not reach ``tol``.
    """
    if method not in ("auto", "direct", "iterative"):
        raise ValueError(f"method must be 'auto', 'direct' or 'iterative', got {method!r}")
    U = sp.csr_matrix(U)
    if U.nnz and (not np.all(np.isfinite(U.data)) or np.any(U.data < 0)):
        raise ValueError("U must be finite and non-negative (row-stochastic dynamics)")
    U_II = U[:n_interior, :n_interior]
    A = (sp.identity(n_interior, format="csc") - U_II).tocsc()
    b = np.ones(n_interior)
    if method == "direct" or (method == "auto" and n_interior <= HITTING_DIRECT_MAX):
        try:
            return spla.splu(A).solve(b)
        except RuntimeError as err:
            raise ValueError("some interior states are never absorbed under these dynamics") from err
    A = A.tocsr()
    t, info = spla.lgmres(A, b, rtol=tol, atol=0.0, maxiter=max_iter)
    if info != 0 or not np.all(np.isfinite(t)) or np.linalg.norm(A @ t - b) > 10 * tol * np.linalg.norm(b):
        raise ValueError(
            f"the hitting-time iteration did not reach a relative residual of {tol:g} in {max_iter} "
            "iterations: some interior states are (almost) never absorbed; try method='direct'"
        )
    return t
