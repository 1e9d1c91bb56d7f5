"""The boundary reward implied by an interior desirability, ``z_B = N^{-1} (I - M) z_I`` (Sec. 3.3)."""

from __future__ import annotations

import numpy as np
import scipy.optimize as spo
import scipy.sparse as sp
from numpy.typing import ArrayLike

from hlmdp.lmdp import LMDP


def implied_boundary_reward(lm: LMDP, z_I: ArrayLike, *, method: str = "auto") -> np.ndarray:
    """Boundary reward implied by an interior desirability: ``z_B = N^{-1} (I - M) z_I`` (Sec. 3.3).

    ``N = diag(q_I) P_IB`` is ``(n_interior, n_boundary)`` and in general neither square nor invertible, so
    the thesis' ``N^{-1}`` is read as follows:

    * ``"exact"``: ``N`` must be square and diagonal -- true for shadow-boundary domains (appendix A.1),
      where ``P_IB = alpha I`` up to row normalisation -- and ``z_B = (I - M) z_I / diag(N)`` exactly.
      Then ``(I - M)^{-1} N z_B = z_I`` holds to round-off, even when ``z_I`` is not the desirability of any
      non-negative task (a distilled NMF column): ``z_B`` may then have negative entries, which are kept
      (they are what makes ``Lambda z_B = z_I``; clip them yourself if you need a valid task).
    * ``"lstsq"``: minimum-norm least squares ``min ||N z_B - (I - M) z_I||``.
    * ``"nnls"``: non-negative least squares (a valid task, at the price of ``Lambda z_B != z_I``).
    * ``"auto"`` (default): ``"exact"`` when ``N`` is square diagonal with a non-zero diagonal, else ``"lstsq"``.

    Args:
        lm: the LMDP.
        z_I: ``(n_interior,)`` or ``(n_interior, k)`` interior desirabilities.
        method: ``"auto"``, ``"exact"``, ``"lstsq"`` or ``"nnls"``.

    Returns:
        ``z_B`` of shape ``(n_boundary,)`` or ``(n_boundary, k)``.
    """
    z = np.array(z_I, dtype=np.float64)
    if z.ndim not in (1, 2) or z.shape[0] != lm.n_interior:
        raise ValueError(
            f"z_I must have shape ({lm.n_interior},) or ({lm.n_interior}, k) (interior states only), got {z.shape}"
        )
    if not np.all(np.isfinite(z)):
        raise ValueError("z_I has a non-finite entry")
    if method not in ("auto", *_N_INVERSES):
        raise ValueError(f"method must be 'auto', 'exact', 'lstsq' or 'nnls', got {method!r}")
    if method == "auto":
        d = _diagonal_N(lm)
        method = "exact" if d is not None and np.all(d != 0) else "lstsq"
    return _N_INVERSES[method](lm, z - lm.M @ z)


def _diagonal_N(lm: LMDP) -> np.ndarray | None:
    """The diagonal of ``N`` when ``N`` is square and diagonal (shadow boundaries), else ``None``."""
    N = lm.N
    if N.shape[0] == N.shape[1] and sp.triu(N, 1).nnz == 0 and sp.tril(N, -1).nnz == 0:
        return N.diagonal()
    return None


def _exact_inverse(lm: LMDP, rhs: np.ndarray) -> np.ndarray:
    d = _diagonal_N(lm)
    if d is None:
        raise ValueError(
            f"method='exact' needs a square diagonal N (shadow boundaries); {lm.name} has N of shape "
            f"{lm.N.shape} with off-diagonal entries: use method='lstsq' or 'nnls'"
        )
    if np.any(d == 0):
        s = int(np.flatnonzero(d == 0)[0])
        raise ValueError(f"N[{s}, {s}] = 0: interior state {s} has no boundary exit, N is singular")
    return rhs / (d[:, None] if rhs.ndim == 2 else d)


def _lstsq_inverse(lm: LMDP, rhs: np.ndarray) -> np.ndarray:
    return np.linalg.lstsq(lm.N.toarray(), rhs, rcond=None)[0]


def _nnls_inverse(lm: LMDP, rhs: np.ndarray) -> np.ndarray:
    Nd = lm.N.toarray()
    out = np.column_stack([spo.nnls(Nd, c)[0] for c in rhs.reshape(lm.n_interior, -1).T])
    return out[:, 0] if rhs.ndim == 1 else out


# How N^{-1} is read in z_B = N^{-1} (I - M) z_I, see implied_boundary_reward.
_N_INVERSES = {"exact": _exact_inverse, "lstsq": _lstsq_inverse, "nnls": _nnls_inverse}
