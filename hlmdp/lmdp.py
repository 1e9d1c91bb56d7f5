"""The linearly-solvable MDP (LMDP) object and its validation.

Array conventions (thesis Sec. 2.2-2.3 and chapter 3, used across the package):

* ``n_states = n_interior + n_boundary`` states, indexed interior first: ``S = [I | B]``.
* ``P[s, s']`` (``(n_states, n_states)``, scipy CSR) is **row-stochastic**: the passive probability of
  ``s -> s'``. Boundary rows are absorbing (``P[b, b] = 1``).
* ``q[s] = exp(r[s])`` with ``r <= 0``, so ``q`` lies in ``[0, 1]``. The interior part ``q_I`` is the
  per-step state cost; the boundary part ``q_B`` is a task. ``LMDP.q_B`` is the task stored with the
  LMDP (all zeros when none was given); every solver also takes a task ``q_B`` explicitly.
* Desirability ``z = exp(-v)``: ``z_B = q_B`` and ``z_I = (I - M)^{-1} N q_B`` with
  ``M = diag(q_I) P_II`` and ``N = diag(q_I) P_IB`` (Eqn 2.12/3.4/3.5).
* Shadow boundaries (appendix A.1): interior state ``i`` has its own boundary state ``i`` (global index
  ``n_interior + i``), reached only from ``i``. :meth:`LMDP.goal` builds tasks on them.

The LMDP holds what every solver reuses: the blocks ``M`` and ``N``, the sparse LU of ``I - M``
(:attr:`LMDP.factorisation`) and the check that ``I - M`` is invertible (:meth:`LMDP.check_leaky`). The
algorithms themselves are the pure functions of :mod:`hlmdp.solvers`, which the solving methods call.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

from hlmdp import solvers

ROW_SUM_TOL = 1e-9

__all__ = ["ALPHA", "COST", "LMDP", "check_lmdp", "with_shadow_boundaries"]


def _as_csr(P: ArrayLike | sp.spmatrix) -> sp.csr_matrix:
    if np.iscomplexobj(P.data if sp.issparse(P) else np.asarray(P)):
        raise TypeError("P must be real: transition probabilities have no imaginary part")
    if sp.issparse(P):
        P = sp.csr_matrix(P, dtype=np.float64, copy=True)
    else:
        try:
            arr = np.array(P, dtype=np.float64)  # a copy: the caller's array is never touched
        except (TypeError, ValueError) as err:
            raise TypeError(f"P must be a 2-D array or scipy sparse matrix, got {type(P).__name__}") from err
        if arr.ndim != 2:
            raise ValueError(f"P must be 2-D (n_states, n_states), got an array of shape {arr.shape}")
        P = sp.csr_matrix(arr)
    P.sum_duplicates()
    P.sort_indices()
    return P


def check_lmdp(P: sp.csr_matrix, q: np.ndarray, n_interior: int) -> None:
    """Validate the parts of an LMDP; raise ``ValueError`` naming the first offending row or state.

    Args:
        P: ``(n_states, n_states)`` passive dynamics (CSR, other sparse, or dense), interior states first.
        q: ``(n_states,)`` exponentiated rewards.
        n_interior: number of interior states.
    """
    if not sp.isspmatrix_csr(P):
        P = _as_csr(P)
    q = np.asarray(q, dtype=np.float64)
    n_rows, n_cols = P.shape
    if n_rows != n_cols:
        raise ValueError(f"P must be square (n_states, n_states), got shape {P.shape}")
    n = n_rows
    if isinstance(n_interior, bool) or not isinstance(n_interior, int | np.integer):
        raise TypeError(f"n_interior must be an int, got {type(n_interior).__name__}")
    if not 1 <= n_interior < n:
        raise ValueError(
            f"n_interior must be in [1, n_states - 1] = [1, {n - 1}] so that at least one boundary "
            f"state exists, got {n_interior}"
        )
    if q.shape != (n,):
        raise ValueError(f"q must have shape ({n},) (one entry per state), got {q.shape}")
    if not np.all(np.isfinite(P.data)):
        row = int(np.repeat(np.arange(n), np.diff(P.indptr))[~np.isfinite(P.data)][0])
        raise ValueError(f"P has a non-finite entry in row {row}")
    if np.any(P.data < 0):
        bad = np.flatnonzero(P.data < 0)[0]
        row = int(np.searchsorted(P.indptr, bad, side="right") - 1)
        col = int(P.indices[bad])
        raise ValueError(
            f"P has a negative entry P[{row}, {col}] = {P.data[bad]:.3g}; probabilities are >= 0"
        )
    sums = np.asarray(P.sum(axis=1)).ravel()
    off = np.abs(sums - 1.0) > ROW_SUM_TOL
    if off.any():
        row = int(np.flatnonzero(off)[0])
        raise ValueError(
            f"row {row} of P sums to {sums[row]:.12g}, not 1 (tolerance {ROW_SUM_TOL:g}); "
            f"P is row-stochastic: P[s, s'] = p(s' | s). Normalise each row, or transpose a "
            f"column-stochastic matrix"
        )
    boundary = P[n_interior:]
    diag = boundary.diagonal(k=n_interior)
    if np.any(np.abs(diag - 1.0) > ROW_SUM_TOL):
        b = int(np.flatnonzero(np.abs(diag - 1.0) > ROW_SUM_TOL)[0])
        raise ValueError(
            f"boundary state {n_interior + b} (boundary index {b}) is not absorbing: P[{n_interior + b}, "
            f"{n_interior + b}] = {diag[b]:.6g}, expected 1. States must be ordered interior first"
        )
    if not np.all(np.isfinite(q)):
        s = int(np.flatnonzero(~np.isfinite(q))[0])
        raise ValueError(f"q[{s}] = {q[s]} is not finite; q = exp(r) lies in [0, 1]")
    bad_q = (q < 0) | (q > 1)
    if bad_q.any():
        s = int(np.flatnonzero(bad_q)[0])
        raise ValueError(f"q[{s}] = {q[s]:.6g} is outside [0, 1]; q = exp(r) needs rewards r <= 0")


class LMDP:
    """A first-exit linearly-solvable MDP on an explicit state graph.

    Args:
        P: ``(n_states, n_states)`` passive dynamics, dense or scipy sparse, row-stochastic, interior
            states first, boundary rows absorbing. Copied; the caller's array is never modified.
        q: ``(n_states,)`` exponentiated rewards (interior costs, then a default task ``q_B``), or
            ``(n_interior,)`` interior costs only (the stored task is then all zeros).
        n_interior: number of interior states.
        coords: optional ``(n_interior, d)`` integer coordinates of the interior states (grid cells).
        name: optional human-readable name.
        meta: optional dict of domain metadata (layout, labels, ...).

    Raises:
        ValueError: on a bad shape, a negative or non-finite entry, a row not summing to 1, a
            non-absorbing boundary row or a ``q`` outside ``[0, 1]``; the message names the row/state.
    """

    def __init__(
        self,
        P: ArrayLike | sp.spmatrix,
        q: ArrayLike,
        n_interior: int,
        *,
        coords: ArrayLike | None = None,
        name: str | None = None,
        meta: dict | None = None,
    ) -> None:
        P = _as_csr(P)
        P.eliminate_zeros()
        q = np.array(q, dtype=np.float64).ravel()
        n = P.shape[0]
        if isinstance(n_interior, int | np.integer) and not isinstance(n_interior, bool):
            if q.shape == (int(n_interior),) and n > n_interior:
                q = np.concatenate([q, np.zeros(n - int(n_interior))])
        check_lmdp(P, q, n_interior)
        self.P: sp.csr_matrix = P
        self.q: np.ndarray = q
        self.n_interior: int = int(n_interior)
        self.n_states: int = n
        self.n_boundary: int = n - self.n_interior
        self.name = name or "LMDP"
        self.meta: dict = dict(meta or {})
        self.coords: np.ndarray | None = None
        if coords is not None:
            coords = np.array(coords)
            if coords.ndim != 2 or coords.shape[0] != self.n_interior:
                raise ValueError(
                    f"coords must have shape (n_interior={self.n_interior}, d), got {coords.shape}"
                )
            coords.setflags(write=False)
            self.coords = coords
        self.P.data.setflags(write=False)
        self.q.setflags(write=False)

    def __repr__(self) -> str:
        return f"LMDP({self.name!r}, n_interior={self.n_interior}, n_boundary={self.n_boundary}, nnz={self.P.nnz})"

    # ----------------------------------------------------------------------------------- blocks
    @property
    def q_I(self) -> np.ndarray:
        """``(n_interior,)`` interior exponentiated rewards."""
        return self.q[: self.n_interior]

    @property
    def q_B(self) -> np.ndarray:
        """``(n_boundary,)`` the task stored with the LMDP (zeros when none)."""
        return self.q[self.n_interior :]

    @cached_property
    def P_II(self) -> sp.csr_matrix:
        """``(n_interior, n_interior)`` interior-to-interior passive dynamics."""
        return self.P[: self.n_interior, : self.n_interior].tocsr()

    @cached_property
    def P_IB(self) -> sp.csr_matrix:
        """``(n_interior, n_boundary)`` interior-to-boundary passive dynamics."""
        return self.P[: self.n_interior, self.n_interior :].tocsr()

    @cached_property
    def M(self) -> sp.csr_matrix:
        """``diag(q_I) P_II``."""
        return (sp.diags(self.q_I) @ self.P_II).tocsr()

    @cached_property
    def N(self) -> sp.csr_matrix:
        """``diag(q_I) P_IB``."""
        return (sp.diags(self.q_I) @ self.P_IB).tocsr()

    @cached_property
    def factorisation(self) -> spla.SuperLU:
        """Sparse LU of ``I - M``, computed once and reused for every right-hand side (Eqn 3.4-3.5).

        ``I - M`` is diagonally dominant by rows (``M`` is substochastic), so it is factorised with a
        minimum-degree ordering of ``A + A^T`` and diagonal pivots, checked, with partial pivoting as the
        fallback (:func:`hlmdp.solvers.sparse_lu`).

        Raises:
            ValueError: when ``I - M`` is exactly singular (a closed class of costless interior states).
        """
        A = (sp.identity(self.n_interior, format="csc") - self.M).tocsc()
        try:
            return solvers.sparse_lu(A)
        except RuntimeError as err:  # exactly singular
            raise ValueError(
                f"I - M is singular for {self.name}: some interior states never leave the interior at no cost "
                f"(q_I = 1 on a closed class). Give them a cost (q_I < 1) or a boundary exit"
            ) from err

    @cached_property
    def trapped_states(self) -> np.ndarray:
        """Interior states from which no state that leaks (a cost ``q_I < 1`` or an exit) is reachable.

        Such a closed class has ``rho(M) = 1`` and makes ``I - M`` singular; empty for a well-posed LMDP.
        Found by one breadth-first search on the reversed support of ``M``.
        """
        M, nI = self.M, self.n_interior
        leak = np.asarray(M.sum(axis=1)).ravel() < 1.0 - 1e-12
        if leak.all():
            return np.zeros(0, dtype=np.int64)
        coo = M.tocoo()
        src = np.flatnonzero(leak)
        rows = np.concatenate([coo.col, np.full(src.size, nI)])  # reversed edges j -> i, super-node -> leaks
        cols = np.concatenate([coo.row, src])
        G = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(nI + 1, nI + 1))
        reached = np.zeros(nI + 1, dtype=bool)
        reached[csgraph.breadth_first_order(G, nI, directed=True, return_predecessors=False)] = True
        return np.flatnonzero(~reached[:nI])

    def check_leaky(self) -> None:
        """Raise ``ValueError`` unless every interior state reaches a leak, i.e. ``I - M`` is invertible."""
        if self.trapped_states.size:
            s = int(self.trapped_states[0])
            raise ValueError(
                f"I - M is singular for {self.name}: interior state {s} lies in a closed class with q_I = 1 and no "
                f"exit, so it never leaves the interior at no cost. Give those states a cost (q_I < 1) or an exit"
            )

    @cached_property
    def has_shadow_boundaries(self) -> bool:
        """True when boundary state ``i`` is the shadow of interior state ``i`` (appendix A.1)."""
        if self.n_boundary < self.n_interior:
            return False
        shadow = self.P_IB[:, : self.n_interior]
        d = shadow.diagonal()
        return bool(np.all(d > 0) and shadow.nnz == np.count_nonzero(d))

    # ------------------------------------------------------------------------------------ tasks
    def _interior_indices(self, states: Iterable[int] | int, what: str = "interior state") -> np.ndarray:
        idx = np.atleast_1d(np.asarray(states))
        if idx.ndim != 1:
            raise ValueError(
                f"{what} indices must be an int or a flat list of ints, got an array of shape {idx.shape}; "
                f"flatten it (e.g. np.ravel) or give (row, col) cells to cell_index first"
            )
        if idx.size == 0:
            raise ValueError(f"at least one {what} is needed, got none")
        if not np.issubdtype(idx.dtype, np.integer):
            raise TypeError(f"{what} indices must be integers, got dtype {idx.dtype}")
        bad = (idx < 0) | (idx >= self.n_interior)
        if bad.any():
            raise ValueError(
                f"{what} {int(idx[bad][0])} is out of range: interior states are 0..{self.n_interior - 1}"
            )
        uniq, counts = np.unique(idx, return_counts=True)
        if np.any(counts > 1):
            raise ValueError(
                f"{what} {int(uniq[counts > 1][0])} is given more than once; list each goal once "
                f"(q_B is 1 at a goal, a repeat cannot weight it)"
            )
        return idx

    def goal(self, interior_indices: Iterable[int] | int) -> np.ndarray:
        """Task with goals at the shadows of the given interior states.

        Returns:
            ``q_B`` of shape ``(n_boundary,)``: 1 at the shadow boundary of each given interior state
            (boundary index ``i`` for interior state ``i``), 0 elsewhere.
        """
        if not self.has_shadow_boundaries:
            raise ValueError(
                f"{self.name} has no shadow boundaries (boundary state i reached only from interior state i); "
                f"build q_B by hand for its {self.n_boundary} boundary states"
            )
        idx = self._interior_indices(interior_indices)
        q_B = np.zeros(self.n_boundary)
        q_B[idx] = 1.0
        return q_B

    def cell_index(self, cells: ArrayLike) -> np.ndarray:
        """Interior indices of grid cells given as ``(row, col)`` pairs (needs ``coords``)."""
        if self.coords is None:
            raise ValueError(f"{self.name} has no coords; cell lookup needs a grid domain")
        cells = np.atleast_2d(np.asarray(cells))
        if cells.shape[1] != self.coords.shape[1]:
            raise ValueError(
                f"cells must have {self.coords.shape[1]} coordinates each, got shape {cells.shape}"
            )
        lookup = {tuple(c): i for i, c in enumerate(self.coords.tolist())}
        out = []
        for c in cells.tolist():
            if tuple(c) not in lookup:
                raise ValueError(
                    f"cell {tuple(c)} is not a free interior cell of {self.name} (a wall or off the grid)"
                )
            out.append(lookup[tuple(c)])
        return np.array(out, dtype=np.int64)

    def check_task(self, q_B: ArrayLike) -> np.ndarray:
        """Validate a task (or ``(n_boundary, k)`` stack of tasks) and return it as a float array copy.

        ``q_B = exp(r_B)`` with ``r_B <= 0`` (Sec. 2.3), so every entry must be finite and in ``[0, 1]``, as
        the ``q`` of the LMDP itself.
        """
        q_B = np.array(q_B, dtype=np.float64)
        if q_B.ndim not in (1, 2) or q_B.shape[0] != self.n_boundary:
            raise ValueError(
                f"q_B must have shape ({self.n_boundary},) or ({self.n_boundary}, k) (one row per boundary "
                f"state), got {q_B.shape}"
            )
        if not np.all(np.isfinite(q_B)):
            raise ValueError("q_B has a non-finite entry; use 0 for a non-goal boundary (r_B = -inf)")
        if np.any(q_B < 0):
            where = tuple(int(i) for i in np.argwhere(q_B < 0)[0])
            raise ValueError(
                f"q_B{list(where)} = {q_B[where]:.3g} is negative; q_B = exp(r_B) lies in [0, 1]"
            )
        if np.any(q_B > 1):
            where = tuple(int(i) for i in np.argwhere(q_B > 1)[0])
            raise ValueError(
                f"q_B{list(where)} = {q_B[where]:.6g} exceeds 1; q_B = exp(r_B) lies in [0, 1] (boundary rewards "
                f"r_B <= 0). Rescale the task: z is linear in q_B, so q_B / q_B.max() has the same policy"
            )
        return q_B

    # ---------------------------------------------------------------------------------- solving
    def solve(self, q_B: ArrayLike | None = None, method: str = "direct", **options: object) -> np.ndarray:
        """Optimal desirability over all states.

        Args:
            q_B: ``(n_boundary,)`` task, or ``(n_boundary, k)`` for k tasks at once; default the stored task.
            method: ``"direct"`` (sparse LU of ``I - M``, factorised once and cached), ``"power"``
                (power iteration on ``z = G P z``) or ``"inverse_power"`` (shifted inverse power
                iteration, Eqn 4.11-4.12).
            **options: passed to the solver (``tol`` -- a relative tolerance on ``z`` --, ``max_iter``,
                ``delta``, ``z0``, ``on_underflow``).

        Returns:
            ``z`` of shape ``(n_states,)`` (or ``(n_states, k)``) with ``z[n_interior:] == q_B``.

        Raises:
            ValueError: if no goal is reachable (``q_B`` all zero, or no interior state leads to a goal).
            hlmdp.solvers.UnderflowError: if ``z`` underflows float64 where a goal is reachable (its
                policy would be wrong there); ``on_underflow="warn"`` warns instead. Use :meth:`log_solve`.
        """
        return solvers.solve(self, self.q_B if q_B is None else q_B, method=method, **options)

    def log_solve(self, q_B: ArrayLike | None = None, **options: object) -> np.ndarray:
        """``log z`` over all states, finite wherever a goal is reachable even if ``z`` underflows float64.

        Options: ``method`` (``"auto"``, ``"scaled"``, ``"newton"``, ``"power"``), ``tol`` (on ``log z``),
        ``max_iter``; see :func:`hlmdp.solvers.log_solve`.
        """
        return solvers.log_solve(self, self.q_B if q_B is None else q_B, **options)

    def controlled(self, z: ArrayLike, *, log: bool = False) -> sp.csr_matrix:
        """Optimal controlled dynamics ``u(s'|s) = p(s'|s) z(s') / sum_k p(k|s) z(k)`` (Eqn 2.13).

        ``z`` is ``(n_states,)``; with ``log=True`` it is ``log z`` (from :meth:`log_solve`), which is exact
        where ``z`` itself underflows. Returns a row-stochastic CSR matrix whose support lies within
        ``P``'s. Rows where no successor has positive desirability (boundary non-goals, states that cannot
        reach a goal) keep the passive dynamics.
        """
        return solvers.controlled(self.P, z, log=log)

    def residual(
        self, z: ArrayLike, q_B: ArrayLike | None = None, *, relative: bool = True, log: bool = False
    ) -> float:
        """Largest Bellman residual of ``z`` (``|z - G P z|``) over interior states, and of ``z_B = q_B``.

        Relative by default (``|z - g| / max(z, g)``, 1 where ``z`` underflowed next to a reachable goal);
        ``relative=False`` gives the absolute ``max |z - G P z|``. With ``log=True``, ``z`` is ``log z`` and
        the residual is ``max |log z - log(G P z)|`` (:func:`hlmdp.solvers.log_bellman_residual`).
        """
        q_B = self.q_B if q_B is None else q_B
        if log:
            return solvers.log_bellman_residual(self, z, q_B)
        return solvers.bellman_residual(self, z, q_B, relative=relative)


ALPHA = 0.1  # shadow-boundary weight, appendix A.1 (Eqn A.2)
COST = 0.1  # interior state cost: r_I = -0.1


def with_shadow_boundaries(
    P_II: ArrayLike | sp.spmatrix,
    *,
    alpha: float = ALPHA,
    cost: float = COST,
    coords: ArrayLike | None = None,
    name: str | None = None,
    meta: dict | None = None,
) -> LMDP:
    """LMDP with one shadow boundary per interior state (appendix A.1).

    ``P_IB = alpha * I`` is appended to the row-stochastic interior dynamics ``P_II`` and each interior row
    of ``[P_II, P_IB]`` is normalised to sum to 1 (appendix A.1), so interior state ``i`` leaves to its
    shadow (boundary state ``n + i``) with probability ``alpha / (1 + alpha)``. Interior ``q_I = exp(-cost)``.
    """
    if alpha <= 0:
        raise ValueError(f"alpha must be > 0 (shadow exits need positive probability), got {alpha}")
    if cost < 0:
        raise ValueError(f"cost must be >= 0 (r_I = -cost <= 0), got {cost}")
    P_II = sp.csr_matrix(P_II, dtype=np.float64)
    n = P_II.shape[0]
    if P_II.shape != (n, n):
        raise ValueError(f"P_II must be square, got shape {P_II.shape}")
    sums = np.asarray(P_II.sum(axis=1)).ravel()
    if np.any(np.abs(sums - 1) > 1e-9) or np.any(P_II.data < 0):
        row = int(
            np.flatnonzero((np.abs(sums - 1) > 1e-9) | (np.asarray((P_II < 0).sum(axis=1)).ravel() > 0))[0]
        )
        raise ValueError(
            f"row {row} of P_II sums to {sums[row]:.12g} or has a negative entry; P_II must be row-stochastic "
            f"(P[s, s'] = p(s' | s)) before the shadow exits are added"
        )
    top = sp.hstack([P_II, alpha * sp.identity(n)])
    top = sp.diags(1.0 / np.asarray(top.sum(axis=1)).ravel()) @ top
    P = sp.vstack([top, sp.hstack([sp.csr_matrix((n, n)), sp.identity(n)])]).tocsr()
    q = np.concatenate([np.full(n, np.exp(-cost)), np.zeros(n)])
    return LMDP(P, q, n, coords=coords, name=name, meta=meta)
