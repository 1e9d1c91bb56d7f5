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

An *average-cost* task (a per-state cost and no goal: Todorov 2009, :mod:`hlmdp.solvers.average_cost`) has the same
two arrays, ``z`` the principal eigenvector of ``diag(q) P_II`` over the interior states and ``z = 0`` on
the boundary (an exit the controlled dynamics never take); :meth:`Desirability.from_average_cost` builds
it, and its :attr:`Desirability.average_cost` is the optimal cost per step.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from hlmdp.lmdp import LMDP
from hlmdp.solvers import UnderflowError, average_cost, controlled, finite_horizon

__all__ = ["UNDERFLOW", "Desirability"]

# z below this anywhere in the interior: plan on log z from the log-space solve (z underflows float64)
UNDERFLOW = 1e-250


def _refuse(bad: np.ndarray, values: np.ndarray, what: str) -> None:
    """``ValueError`` naming the first entry of ``values`` flagged ``bad``."""
    idx = np.flatnonzero(bad)
    if idx.size:
        raise ValueError(f"{what}, got {values[idx[0]]} at state {int(idx[0])} ({idx.size} such entries)")


class Desirability:
    """The desirability of one task on an LMDP: ``log z`` always, ``z`` where it does not underflow.

    Build it with :meth:`solve` (a task ``q_B``), :meth:`from_z` or :meth:`from_log_z`.

    Args:
        lmdp: the :class:`~hlmdp.lmdp.LMDP` the task lives on.
        log_z: ``(n_states,)`` ``log z``: finite, or ``-inf`` where ``z = 0`` (no goal reachable from that
            state); never NaN or ``+inf``, and finite somewhere.
        z: ``(n_states,)`` ``z``, finite and non-negative, or None where it underflows (then every plan
            uses ``log_z``).

    Raises:
        ValueError: a wrong shape, NaN or infinite ``z``, NaN or ``+inf`` ``log_z``, or a task no state
            reaches (``z = 0`` everywhere).

    Attributes:
        lmdp, z, log_z: as given (read-only arrays, copied from the caller's).
        average_cost: the optimal average cost per step of an average-cost task
            (:meth:`from_average_cost`), None for a first-exit task.
    """

    average_cost: float | None = None

    def __init__(self, lmdp: LMDP, log_z: np.ndarray, z: np.ndarray | None = None) -> None:
        if not isinstance(lmdp, LMDP):
            raise TypeError(f"lmdp must be an hlmdp.LMDP, got {type(lmdp).__name__}")
        self.lmdp = lmdp
        self.z = None if z is None else self._checked(z, "z")
        if self.z is not None:
            _refuse(~(np.isfinite(self.z) & (self.z >= 0)), self.z, "z must be finite and >= 0")
        self.log_z = self._checked(log_z, "log_z")
        # -inf is z = 0 (no goal reachable from that state); +inf and NaN are no desirability at all
        _refuse(np.isnan(self.log_z), self.log_z, "log_z has NaN entries")
        _refuse(self.log_z == np.inf, self.log_z, "log_z must be a number or -inf (z = 0)")
        if not np.isfinite(self.log_z).any():
            raise ValueError(
                "the task's z is 0 (log_z = -inf) at every state: no state reaches the goal; "
                "check the task's q_B (at least one boundary state needs q_B > 0)"
            )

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

    @classmethod
    def from_average_cost(
        cls,
        lmdp: LMDP,
        cost: np.ndarray,
        *,
        lam: float = 1.0,
        passive: sp.spmatrix | None = None,
        method: str = "power",
        tol: float = 1e-10,
        horizon: int | None = None,
    ) -> Desirability:
        """The average-cost task of a per-state ``cost`` ``(n_interior,)`` on the interior states
        (Todorov 2009; :func:`hlmdp.solvers.average_cost`): ``z`` the principal eigenvector of
        ``diag(exp(-cost / lam)) P_II``, ``z = 0`` on the boundary; :attr:`average_cost` is set.

        ``passive`` is the interior passive dynamics (rows summing to at most 1; default the LMDP's
        ``P_II`` with each row rescaled to sum to 1, i.e. without its exits, so a shadow-boundary LMDP
        (appendix A.1) solves the problem of its sampled dynamics: its shadow exits are the same share of
        every row and would only scale ``eta``).

        ``horizon``: None solves the stationary problem (``method``, ``tol``); a number of steps gives the
        finite-horizon desirability of the same cost instead (:func:`hlmdp.solvers.finite_horizon`, a
        fixed number of sparse products; :attr:`average_cost` is then its last step's cost rate).
        """
        n = lmdp.n_interior
        if passive is None:
            P = lmdp.P_II.tocsr()
            sums = np.asarray(P.sum(axis=1)).ravel()
            passive = sp.diags(np.where(sums > 0, 1.0 / np.where(sums > 0, sums, 1.0), 0.0)) @ P
        elif passive.shape != (n, n):
            raise ValueError(f"passive must be (n_interior, n_interior) = ({n}, {n}), got {passive.shape}")
        if horizon is None:
            sol = average_cost(passive, cost, lam=lam, method=method, tol=tol)
        else:
            sol = finite_horizon(passive, cost, lam=lam, steps=horizon)
        exits = np.full(lmdp.n_boundary, -np.inf)
        log_z = np.concatenate([sol.log_z, exits])
        z = None if sol.z is None else np.concatenate([sol.z, np.zeros(lmdp.n_boundary)])
        out = cls(lmdp, log_z, z)
        out.average_cost = sol.average_cost
        return out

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
