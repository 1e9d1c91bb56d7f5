"""What every solver shares: its errors and warnings, the checks of its inputs, and the underflow check.

The solvers take any object with the LMDP's attributes (:class:`LMDPLike`; :class:`~hlmdp.lmdp.LMDP` is
one) and import nothing from the rest of the package.
"""

from __future__ import annotations

import warnings
from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

UNDERFLOW_MODES = ("raise", "warn")
TINY = np.finfo(np.float64).tiny  # smallest normal float64, 2.2e-308: below it z loses its relative precision
POLICY_RTOL = 1e-6  # relative Bellman residual above which a direct solve's policy is not trusted


class LMDPLike(Protocol):
    """What the solvers read of an LMDP (:class:`~hlmdp.lmdp.LMDP` has it all)."""

    name: str
    n_interior: int
    n_boundary: int
    n_states: int
    P: sp.csr_matrix

    @property
    def M(self) -> sp.csr_matrix: ...

    @property
    def N(self) -> sp.csr_matrix: ...

    @property
    def factorisation(self) -> spla.SuperLU: ...

    def check_task(self, q_B: ArrayLike) -> np.ndarray: ...

    def check_leaky(self) -> None: ...


class ConvergenceWarning(UserWarning):
    """An iterative solver reached ``max_iter`` before its tolerance."""


class UnderflowError(ArithmeticError):
    """``z`` underflows float64 at states that reach a goal, so its controlled policy would be wrong.

    Raised by the linear-space solvers instead of returning such a ``z``; :func:`~hlmdp.solvers.log_solve` gives ``log z``,
    which ``controlled(log_z, log=True)`` turns into the right policy.
    """


class UnderflowWarning(RuntimeWarning):
    """Issued instead of :class:`~hlmdp.solvers.UnderflowError` with ``on_underflow="warn"``."""


def _check_tol(tol: object) -> float:
    if isinstance(tol, bool) or not isinstance(tol, int | float | np.integer | np.floating):
        raise TypeError(f"tol must be a float, got {type(tol).__name__}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be positive and finite (a relative error of z), got {tol!r}")
    return float(tol)


def _check_on_underflow(on_underflow: str) -> None:
    if on_underflow not in UNDERFLOW_MODES:
        raise ValueError(f"on_underflow must be one of {UNDERFLOW_MODES}, got {on_underflow!r}")


def _relative_gap(z: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``|z - g| / max(|z|, |g|)`` entrywise, 0 where both are 0: 1 means ``z`` carries no information."""
    scale = np.maximum(np.abs(z), np.abs(g))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(scale > 0, np.abs(z - g) / np.where(scale > 0, scale, 1.0), 0.0)


def _check_underflow(
    lm: LMDPLike, z_I: np.ndarray, b: np.ndarray, *, what: str, on_underflow: str, rtol: float | None
) -> None:
    """Refuse a ``z_I`` that underflowed where a goal is reachable (its policy would be wrong).

    A state is flagged when its ``z`` is below the smallest normal float64 while a successor or its own goal
    exit carries normal desirability: in exact arithmetic a state that reaches a goal has ``z > 0``, and
    along any path to a goal the first such state sits next to a state with normal ``z``. With ``rtol``
    also flags states whose relative Bellman residual exceeds it (precision lost inside the solve).
    """
    normal = z_I >= TINY
    support = lm.M.copy()
    support.data = np.ones_like(support.data)
    feeds = np.asarray(support @ normal.astype(np.float64)) > 0
    feeds |= (b > 0) if b.ndim == z_I.ndim else (b > 0)[:, None]
    bad = ~normal & feeds
    n_bad = int(np.count_nonzero(np.any(bad, axis=1) if bad.ndim == 2 else bad))
    n_small = int(np.count_nonzero(np.any(~normal, axis=1) if normal.ndim == 2 else ~normal))
    detail = (
        f"z is below {TINY:.1e} at {n_small} interior state(s), {n_bad} of them next to a state with normal z "
        f"(so a goal is reachable from them)"
    )
    if not n_bad and rtol is not None:
        rel = _relative_gap(z_I, np.asarray(lm.M @ z_I) + b)
        worst = float(np.max(rel)) if rel.size else 0.0
        if worst > rtol:
            n_bad = int(np.count_nonzero(np.any(rel > rtol, axis=1) if rel.ndim == 2 else rel > rtol))
            detail = (
                f"{n_bad} interior state(s) have a relative Bellman residual above {rtol:g} (worst {worst:.1e}): "
                f"z lost its precision"
            )
    if not n_bad:
        return
    msg = (
        f"{what} on {lm.name}: {detail}, so the controlled policy there would be wrong (z underflows "
        f"float64). Use lm.log_solve(q_B) for log z and lm.controlled(log_z, log=True) for the policy"
    )
    if on_underflow == "raise":
        raise UnderflowError(msg)
    warnings.warn(msg, UnderflowWarning, stacklevel=4)


def _start(lm: LMDPLike, z0: ArrayLike | None, b: np.ndarray) -> np.ndarray:
    if z0 is None:
        return np.ones_like(b)
    z0 = np.array(z0, dtype=np.float64)
    if z0.shape[0] not in (lm.n_interior, lm.n_states) or z0.shape[1:] != b.shape[1:]:
        raise ValueError(
            f"z0 must have {lm.n_interior} (interior) or {lm.n_states} (all) rows matching q_B's columns, got {z0.shape}"
        )
    z0 = z0[: lm.n_interior].copy()
    if not np.all(np.isfinite(z0)) or np.any(z0 < 0):
        raise ValueError("z0 must be finite and non-negative (a desirability z = exp(-v), Eqn 2.11)")
    return z0


def _check_iters(max_iter: int) -> None:
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
        raise ValueError(f"max_iter must be a positive int, got {max_iter!r}")


def _prepare(lm: LMDPLike, q_B: ArrayLike) -> np.ndarray:
    q_B = lm.check_task(q_B)
    lm.check_leaky()
    reach = lm.N @ q_B
    if reach.ndim == 1:
        reach = reach[:, None]
    dead = ~np.any(reach > 0, axis=0)
    if dead.any():
        col = int(np.flatnonzero(dead)[0])
        which = "" if q_B.ndim == 1 else f" (task column {col})"
        if not np.any(q_B.reshape(lm.n_boundary, -1)[:, col] > 0):
            raise ValueError(f"task{which} has no goal: q_B is all zero, so z would be 0 everywhere")
        raise ValueError(
            f"task{which} has no reachable goal: no interior state of {lm.name} transitions into a boundary "
            f"state with q_B > 0"
        )
    return q_B


def _full(lm: LMDPLike, z_I: np.ndarray, q_B: np.ndarray) -> np.ndarray:
    return np.concatenate([z_I, q_B], axis=0)
