"""The desirability of one task, and the controlled dynamics it gives (Eqn 2.12-2.13).

A first-exit task ``q_B`` of an :class:`hlmdp.lmdp.LMDP` has the desirability ``z = exp(-v)`` over all
states (``z_B = q_B``, ``z_I = (I - M)^{-1} N q_B``, Eqn 2.12) and the optimal controlled dynamics
``u(s'|s) ∝ p(s'|s) z(s')`` (Eqn 2.13). On large graphs ``z`` underflows float64 far from the goal, and a
zero ``z`` would silently turn ``u`` into the passive dynamics there; the log-space solve
(:func:`hlmdp.solvers.log_solve`) keeps ``log z`` finite wherever a goal is reachable.

A :class:`Desirability` holds both: ``log z`` always, and ``z`` where the linear solve is exact (None
where it underflows, i.e. when the task was solved or given in log space). Whatever plans on it plans
on ``z`` when it is there and on ``log z`` otherwise, so a task solved in linear space is planned on with
exactly the solver's ``z``. :meth:`Desirability.solve` owns the fallback from the linear to the
log-space solve. The controlled dynamics are computed once per task and cached.

Another kind of task with the same two arrays (e.g. a desirability that is the principal eigenvector of
``diag(q) P``, with an average cost beside it) is built with the same constructor.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from hlmdp.lmdp import LMDP
from hlmdp.solvers import UnderflowError, controlled

__all__ = ["UNDERFLOW", "Desirability"]

# z below this anywhere in the interior: plan on log z from the log-space solve (z underflows float64)
UNDERFLOW = 1e-250


class Desirability:
    """The desirability of one task on an LMDP: ``log z`` always, ``z`` where it does not underflow.

    Build it with :meth:`solve` (a task ``q_B``), :meth:`from_z` or :meth:`from_log_z`.

    Args:
        lmdp: the :class:`~hlmdp.lmdp.LMDP` the task lives on.
        log_z: ``(n_states,)`` ``log z`` (``-inf`` where ``z = 0``); no NaN.
        z: ``(n_states,)`` ``z``, finite and non-negative, or None where it underflows (then every plan
            uses ``log_z``).

    Attributes:
        lmdp, z, log_z: as given (read-only arrays, copied from the caller's).
    """

    def __init__(self, lmdp: LMDP, log_z: np.ndarray, z: np.ndarray | None = None) -> None:
        if not isinstance(lmdp, LMDP):
            raise TypeError(f"lmdp must be an hlmdp.LMDP, got {type(lmdp).__name__}")
        self.lmdp = lmdp
        self.log_z = self._checked(log_z, "log_z")
        if np.isnan(self.log_z).any():
            raise ValueError("log_z has NaN entries")
        self.z = None if z is None else self._checked(z, "z")
        if self.z is not None and (not np.isfinite(self.z).all() or (self.z < 0).any()):
            raise ValueError("z must be finite and non-negative")

    def _checked(self, values: np.ndarray, name: str) -> np.ndarray:
        a = np.array(values, dtype=np.float64)  # a copy: the caller's array is never written or aliased
        N = self.lmdp.n_states
        if a.shape != (N,):
            raise ValueError(f"{name} must have shape (n_states={N},), got {a.shape}")
        a.setflags(write=False)
        return a

    def __repr__(self) -> str:
        space = "log z" if self.z is None else "z"
        return f"Desirability({self.lmdp.name!r}, n_states={self.lmdp.n_states}, plans on {space})"

    # ------------------------------------------------------------------------------------- builds
    @classmethod
    def solve(cls, lmdp: LMDP, q_B: np.ndarray, *, method: str = "direct") -> Desirability:
        """The desirability of task ``q_B`` ``(n_boundary,)``: the linear solve, or the log-space solve where
        ``z`` underflows.

        ``z`` comes from :meth:`hlmdp.lmdp.LMDP.solve`; where it raises
        :class:`~hlmdp.solvers.UnderflowError` or falls below :data:`UNDERFLOW` at an interior state, ``log
        z`` comes from :meth:`hlmdp.lmdp.LMDP.log_solve` and ``z`` is dropped (plans use ``log z``).
        """
        try:
            z = lmdp.solve(q_B, method=method)
        except UnderflowError:  # z leaves float64 far from the goal: plan on log z there
            return cls(lmdp, lmdp.log_solve(q_B))
        if np.any(z[: lmdp.n_interior] < UNDERFLOW):
            return cls(lmdp, lmdp.log_solve(q_B))
        return cls.from_z(lmdp, z)

    @classmethod
    def from_z(cls, lmdp: LMDP, z: np.ndarray) -> Desirability:
        """A desirability given in linear space (plans use exactly this ``z``; ``log z`` is ``-inf`` at 0)."""
        z = np.asarray(z, dtype=np.float64)
        with np.errstate(divide="ignore"):
            log_z = np.log(z)
        return cls(lmdp, log_z, z)

    @classmethod
    def from_log_z(cls, lmdp: LMDP, log_z: np.ndarray) -> Desirability:
        """A desirability given in log space (plans use ``log z``, which may lie far below float64's range)."""
        return cls(lmdp, log_z)

    # ----------------------------------------------------------------------------------- planning
    @property
    def in_log_space(self) -> bool:
        """Whether plans use ``log z`` (no ``z``: it underflows)."""
        return self.z is None

    @property
    def interior_log_z(self) -> np.ndarray:
        """``(n_interior,)`` ``log z`` of the interior states."""
        return self.log_z[: self.lmdp.n_interior]

    @cached_property
    def controlled(self) -> sp.csr_matrix:
        """``(n_states, n_states)`` CSR ``u(s'|s) ∝ p(s'|s) z(s')`` (Eqn 2.13), from ``z`` or ``log z``."""
        if self.z is None:
            return controlled(self.lmdp.P, self.log_z, log=True)
        return controlled(self.lmdp.P, self.z)

    @cached_property
    def interior_controlled(self) -> sp.csr_matrix:
        """``(n, n)`` CSR ``u(.|s)`` restricted to interior successors and renormalised.

        Rows where ``u`` puts no mass on an interior state (e.g. a goal state whose only desirable
        successor is its own shadow) fall back to the passive row ``P_II``. This is the chain an agent
        that moves between interior states draws its next state from.
        """
        n = self.lmdp.n_interior
        U = self.controlled[:n, :n].tocsr()
        s = np.asarray(U.sum(axis=1)).ravel()
        empty = s <= 0
        if empty.any():
            U = (U + sp.diags(empty.astype(np.float64)) @ self.lmdp.P_II).tocsr()
            s = np.asarray(U.sum(axis=1)).ravel()
        return (sp.diags(1.0 / s) @ U).tocsr()
