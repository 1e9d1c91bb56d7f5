"""Solvers for the linear Bellman equation ``z = G P z`` (pure functions).

All take an :class:`~hlmdp.lmdp.LMDP` and a task ``q_B`` and return desirabilities over *all* states
(interior first, ``z[n_interior:] == q_B``). Shapes: ``q_B`` is ``(n_boundary,)`` or ``(n_boundary, k)``
for ``k`` tasks solved at once; ``z`` is then ``(n_states,)`` or ``(n_states, k)``.

* :func:`direct`: ``z_I = (I - M)^{-1} N q_B`` with the sparse LU of ``I - M`` the LMDP caches
  (:attr:`~hlmdp.lmdp.LMDP.factorisation`, by :func:`sparse_lu`: diagonal pivots in a symmetric
  minimum-degree ordering where that is stable), reused for every further right-hand side.
* :func:`power_iteration`: the thesis' method, ``z_I <- M z_I + N q_B`` (the boundary block of ``G P`` is
  the identity, so ``z_B`` stays ``q_B``).
* :func:`inverse_power_iteration`: power iteration on ``(delta I - G P)^{-1}`` (Eqn 4.11-4.12), rescaled
  each step so that the boundary block stays ``q_B``; converges in about one step for ``delta -> 1``.
* :func:`log_solve`: ``log z`` for graphs where ``z`` underflows float64, by Newton's method on the
  log-space Bellman equation (equivalently, policy iteration), started from the most-likely-path
  potential, which is a sub-solution; every linear system it solves is a well-scaled probability matrix.

The functions take any object with the LMDP's attributes (:class:`LMDPLike`) and import nothing from the
rest of the package; :class:`~hlmdp.lmdp.LMDP`'s solving methods call them. Modules by concern:
:mod:`~hlmdp.solvers.linear` (first-exit linear solves), :mod:`~hlmdp.solvers.iterative` (fixed-point
iterations), :mod:`~hlmdp.solvers.log_space` (``log z``), :mod:`~hlmdp.solvers.dynamics` (controlled
dynamics, hitting times), :mod:`~hlmdp.solvers.average_cost` (the *average-cost* LMDP of a per-state cost
with no goal, Todorov 2009: ``z`` the principal eigenvector of ``diag(q) P``; not the thesis' first-exit
formulation, and it takes ``P`` and a cost rather than an LMDP).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hlmdp.solvers._base import ConvergenceWarning, LMDPLike, UnderflowError, UnderflowWarning
from hlmdp.solvers.average_cost import (
    AVERAGE_METHODS,
    AverageCost,
    average_cost,
    average_cost_residual,
    finite_horizon,
    log_matvec,
)
from hlmdp.solvers.dynamics import controlled, hitting_times
from hlmdp.solvers.iterative import (
    inverse_power_iteration,
    power_iteration,
    stationary_inverse_power,
    stationary_power,
)
from hlmdp.solvers.linear import bellman_residual, direct, factorise, sparse_lu
from hlmdp.solvers.log_space import log_bellman_residual, log_solve

__all__ = [
    "AVERAGE_METHODS",
    "AverageCost",
    "ConvergenceWarning",
    "LMDPLike",
    "UnderflowError",
    "UnderflowWarning",
    "average_cost",
    "average_cost_residual",
    "bellman_residual",
    "controlled",
    "direct",
    "factorise",
    "finite_horizon",
    "hitting_times",
    "inverse_power_iteration",
    "log_bellman_residual",
    "log_matvec",
    "log_solve",
    "power_iteration",
    "solve",
    "sparse_lu",
    "stationary_inverse_power",
    "stationary_power",
]

METHODS = ("direct", "power", "inverse_power")
_SOLVERS = {"direct": direct, "power": power_iteration, "inverse_power": inverse_power_iteration}


def solve(lm: LMDPLike, q_B: ArrayLike, method: str = "direct", **options: object) -> np.ndarray:
    """Dispatch to :func:`direct`, :func:`power_iteration` or :func:`inverse_power_iteration`."""
    try:
        fn = _SOLVERS[method]
    except KeyError:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}") from None
    return fn(lm, q_B, **options)
