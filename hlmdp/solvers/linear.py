"""First-exit linear solves: ``z_I = (I - M)^{-1} N q_B`` by the LMDP's cached sparse LU, and the
Bellman residual of any ``z`` (Eqn 2.12, 3.4-3.5)."""

from __future__ import annotations

import numpy as np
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
