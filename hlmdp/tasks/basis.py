"""The task library: boundary rewards ``Q_B`` and interior desirabilities ``Z`` of the same tasks (Sec. 3.2-3.3)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.optimize as spo
from numpy.typing import ArrayLike

from hlmdp.lmdp import LMDP
from hlmdp.solvers import UnderflowWarning
from hlmdp.tasks.boundary import implied_boundary_reward
from hlmdp.tasks.compose import COMPOSE_METHODS, Composition, _check_goal, log_compose
from hlmdp.tasks.regions import Regions, as_regions


def _check_columns(lm: LMDP, Z: ArrayLike, Q_B: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``Z`` and ``Q_B`` as float copies with matching columns, finite, ``Z >= 0`` (``ValueError`` if not)."""
    Z = np.array(Z, dtype=np.float64)
    Q_B = np.array(Q_B, dtype=np.float64)
    if Z.ndim != 2 or Z.shape[0] != lm.n_interior:
        raise ValueError(f"Z must have shape (n_interior={lm.n_interior}, n_tasks), got {Z.shape}")
    if Q_B.ndim != 2 or Q_B.shape[0] != lm.n_boundary:
        raise ValueError(f"Q_B must have shape (n_boundary={lm.n_boundary}, n_tasks), got {Q_B.shape}")
    if Z.shape[1] != Q_B.shape[1]:
        raise ValueError(f"Z has {Z.shape[1]} tasks (columns) but Q_B has {Q_B.shape[1]}: they must match")
    if Z.shape[1] == 0:
        raise ValueError("a task basis needs at least one task (column)")
    if not (np.all(np.isfinite(Z)) and np.all(np.isfinite(Q_B))):
        raise ValueError("Z and Q_B must be finite")
    if np.any(Z < 0):
        i, j = (int(v) for v in np.argwhere(Z < 0)[0])
        raise ValueError(
            f"Z[{i}, {j}] = {Z[i, j]:.3g} is negative; a desirability z = exp(-v) is >= 0 (Eqn 2.11). "
            f"Clip round-off with np.maximum(Z, 0), or use a non-negative factorisation"
        )
    return Z, Q_B


def task_basis(lm: LMDP) -> np.ndarray:
    """Interior desirabilities of every singleton-goal task: ``Z = (I - M)^{-1} N``, ``(n_interior, n_boundary)``.

    Column ``b`` is the ``z_I`` of the task with its only goal at boundary state ``b`` (Eqn 3.4-3.5 with
    ``q_B = e_b``); by linearity ``Z q_B`` solves any task (Eqn 3.2). One sparse LU of ``I - M``
    (:attr:`~hlmdp.lmdp.LMDP.factorisation`) serves all ``n_boundary`` right-hand sides. A boundary state
    that no interior state reaches gives a zero column. The result is Fortran-ordered (SuperLU's output).
    """
    lm.check_leaky()
    Z = lm.factorisation.solve(lm.N.toarray())
    np.maximum(Z, 0.0, out=Z)  # round-off can leave -1e-300 where z underflows
    return Z


def _task_matrix(lm: LMDP, tasks: ArrayLike) -> np.ndarray:
    """``(n_boundary, k)`` tasks from boundary goal indices (one singleton task each) or a task array."""
    arr = np.asarray(tasks)
    if arr.ndim == 1 and np.issubdtype(arr.dtype, np.integer):
        bad = (arr < 0) | (arr >= lm.n_boundary)
        if bad.any():
            raise ValueError(
                f"task goal {int(arr[bad][0])} is out of range: boundary states are 0..{lm.n_boundary - 1}"
            )
        Q_B = np.zeros((lm.n_boundary, arr.size))
        Q_B[arr, np.arange(arr.size)] = 1.0
        return Q_B
    if arr.ndim == 2:
        return lm.check_task(arr)
    raise ValueError(
        f"tasks must be None, a 1-D sequence of boundary indices or an (n_boundary={lm.n_boundary}, k) "
        f"array, got shape {arr.shape} dtype {arr.dtype}"
    )


class TaskBasis:
    """A task library: boundary rewards ``Q_B`` and interior desirabilities ``Z`` of the same tasks.

    Args:
        lm: the LMDP the tasks live on.
        Z: ``(n_interior, n_tasks)`` interior desirabilities (column ``j`` solves task ``j``).
        Q_B: ``(n_boundary, n_tasks)`` boundary rewards of the tasks.
        names: optional task names.

    ``log_Z`` (optional, same shape as ``Z``) holds ``log Z`` exactly where ``Z`` underflows (built by
    ``from_lmdp(..., log=True)``); :meth:`compose` with ``log=True`` uses it.

    Build one with :meth:`from_lmdp` (exact solutions of given tasks; all singleton goals by default),
    :meth:`from_distilled` (NMF columns with their implied boundary rewards), :meth:`subset` or
    :meth:`reweighted`. Arrays are copied and read-only.
    """

    def __init__(
        self,
        lm: LMDP,
        Z: ArrayLike,
        Q_B: ArrayLike,
        *,
        names: Sequence[str] | None = None,
        log_Z: ArrayLike | None = None,
    ) -> None:
        self._setup(lm, Z, Q_B, names, log_Z, tasks=True)

    @classmethod
    def _derived(
        cls, lm: LMDP, Z: ArrayLike, Q_B: ArrayLike, names: Sequence[str] | None, log_Z: ArrayLike | None
    ) -> TaskBasis:
        """A basis whose columns need not be tasks themselves: distilled columns (their implied boundary
        rewards may be negative, Sec. 3.3) and reweighted tasks (``w q_B`` may exceed 1)."""
        basis = cls.__new__(cls)
        basis._setup(lm, Z, Q_B, names, log_Z, tasks=False)
        return basis

    def _setup(
        self,
        lm: LMDP,
        Z: ArrayLike,
        Q_B: ArrayLike,
        names: Sequence[str] | None,
        log_Z: ArrayLike | None,
        *,
        tasks: bool,
    ) -> None:
        Z, Q_B = _check_columns(lm, Z, Q_B)
        if tasks:
            lm.check_task(Q_B)  # each column a task, as solve takes it: q_B = exp(r_B) in [0, 1]
        if names is not None and len(names) != Z.shape[1]:
            raise ValueError(f"names has {len(names)} entries for {Z.shape[1]} tasks")
        if log_Z is not None:
            log_Z = np.array(log_Z, dtype=np.float64)
            if log_Z.shape != Z.shape or np.any(np.isnan(log_Z)) or np.any(log_Z == np.inf):
                raise ValueError(
                    f"log_Z must have Z's shape {Z.shape} with no NaN or +inf, got {log_Z.shape}"
                )
            log_Z.setflags(write=False)
        Z.setflags(write=False)
        Q_B.setflags(write=False)
        self.log_Z = log_Z
        self.lm = lm
        self.Z = Z
        self.Q_B = Q_B
        self.names = list(names) if names is not None else None
        self.meta: dict[str, Any] = {}
        self._tasks = tasks
        self._lambda_Q: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"TaskBasis({self.lm.name!r}, n_tasks={self.n_tasks})"

    @property
    def n_tasks(self) -> int:
        """Number of library tasks (columns)."""
        return self.Z.shape[1]

    # ----------------------------------------------------------------------------- constructors
    @classmethod
    def from_lmdp(cls, lm: LMDP, tasks: ArrayLike | None = None, *, log: bool = False) -> TaskBasis:
        """Exact basis of an LMDP from one sparse factorisation of ``I - M``.

        Args:
            lm: the LMDP.
            tasks: ``None`` -> every singleton-goal task (``Q_B = I``, one task per boundary state; for a
                shadow-boundary domain task ``i`` is "reach interior state ``i``"; :func:`task_basis`, a
                boundary state no interior state reaches gives a zero column); a 1-D sequence of ints
                -> singleton goals at those *boundary* indices (= interior indices for shadow domains);
                an ``(n_boundary, k)`` array -> those tasks as columns.

            log: solve each task with :meth:`~hlmdp.lmdp.LMDP.log_solve` and keep ``log_Z`` (for graphs
                where ``z`` underflows; ``tasks`` must then be given, one log-space solve per task).

        Raises:
            ValueError: on a bad shape, a negative entry or a task without a reachable goal.
        """
        if log:
            if tasks is None:
                raise ValueError("from_lmdp(log=True) needs explicit tasks (one log-space solve per task)")
            Q_B = _task_matrix(lm, tasks)
            log_Z = np.column_stack([lm.log_solve(Q_B[:, j])[: lm.n_interior] for j in range(Q_B.shape[1])])
            return cls(lm, np.exp(log_Z), Q_B, log_Z=log_Z)
        if tasks is None:
            # C order, like every solve's output: NMF's floating-point results depend on the memory layout
            return cls(lm, np.ascontiguousarray(task_basis(lm)), np.eye(lm.n_boundary))
        Q_B = _task_matrix(lm, tasks)
        return cls(lm, lm.solve(Q_B)[: lm.n_interior], Q_B)

    @classmethod
    def from_regions(
        cls, lm: LMDP, regions: int | Regions | ArrayLike, *, seed: int | np.random.Generator | None = None
    ) -> TaskBasis:
        """Basis of region tasks: one task per region, ``q_B = 1`` on the shadow boundaries of its states.

        For subtask discovery on graphs where the singleton basis ``Z`` (``n x n``, Eqn 3.4-3.5) does not fit.
        With ``R`` the ``(n_interior, L)`` 0/1 membership matrix of the regions, the region tasks are
        ``Q_B = R`` (shadow boundary ``i`` shadows interior state ``i``, appendix A.1), so by linearity
        (Eqn 3.2) their desirabilities are ``Z_R = Z R``: each column sums the singleton columns of one
        region. If the dense NMF gives ``Z ~ D W`` (Eqn 3.9-3.11), then ``Z_R = Z R ~ D (W R)`` with
        ``W R >= 0``: the same subtasks ``D`` factorise the aggregated basis, with a generalised KL
        divergence (Eqn 3.11) no larger than the dense one (log-sum inequality over each region), so NMF of ``Z_R`` can recover them. Aggregating over *connected* regions keeps every part of
        the graph represented in proportion to its size, where a sample of singleton goals leaves parts
        of it with few or no columns. The cost is one sparse LU of ``I - M`` and ``L`` right-hand sides:
        ``O(n L)`` memory instead of ``O(n^2)``.

        Far from a region its ``z`` can underflow float64 (large graphs). Those entries are set to 0, which
        is harmless here: they are below ``2.2e-308`` in a column whose peak is of order ``q_B = 1``, so they
        change neither the NMF's loss nor its argmax labels; this basis is for factorisation, not for the
        policy of a region task (solve that with :meth:`~hlmdp.lmdp.LMDP.log_solve`).

        Choosing ``L``: a few regions per subtask (``L ~ 4k``) recovered the four rooms exactly from
        104 to 1e5 states. Many small regions keep the rooms as the better optimum of the NMF loss, but
        the multiplicative updates from the SVD start stall in a worse one; start them from the ``D_`` of a
        coarse region basis (:meth:`hlmdp.subtasks.SubtaskNMF.fit` with ``D_init``). ``L`` changes only the
        task side: ``D`` keeps one row per state at any ``L``.

        Args:
            lm: an LMDP with shadow boundaries.
            regions: the number of regions ``L`` (:func:`~hlmdp.tasks.region_partition` with ``seed``), a
                :class:`~hlmdp.tasks.Regions`, or ``(n_interior,)`` integer labels ``0..L-1`` (each label used).
            seed: int, Generator or None, for :func:`~hlmdp.tasks.region_partition` when ``regions`` is a number.

        Returns:
            A :class:`TaskBasis` with ``L`` tasks named ``"region<l>"``; ``meta["regions"]`` holds the
            :class:`~hlmdp.tasks.Regions` (``labels``, and ``landmarks``: -1 for given labels).

        Raises:
            ValueError: no shadow boundaries, a bad region count or bad labels.
        """
        if not lm.has_shadow_boundaries:
            raise ValueError(
                f"from_regions needs shadow boundaries (boundary i shadows interior state i, appendix A.1); "
                f"{lm.name} has none: build it with hlmdp.lmdp.with_shadow_boundaries"
            )
        parts = as_regions(lm, regions, seed=seed)
        R = parts.membership()
        Q_B = np.zeros((lm.n_boundary, parts.n_regions))
        Q_B[: lm.n_interior] = R.toarray()
        with warnings.catch_warnings():
            # z underflows to 0 far from a region on large graphs; see the docstring: harmless for NMF.
            warnings.simplefilter("ignore", UnderflowWarning)
            Z = lm.solve(Q_B, on_underflow="warn")[: lm.n_interior]
        basis = cls(lm, Z, Q_B, names=[f"region{j}" for j in range(parts.n_regions)])
        basis.meta["regions"] = parts
        return basis

    @classmethod
    def from_distilled(cls, lm: LMDP, D: ArrayLike, *, method: str = "auto") -> TaskBasis:
        """Library of distilled tasks: ``Z = D`` with ``Q_B`` the implied boundary rewards (Sec. 3.3).

        Args:
            lm: the LMDP.
            D: ``(n_interior, k)`` distilled desirabilities (e.g. :attr:`hlmdp.subtasks.SubtaskNMF.D_`).
            method: how ``N^{-1}`` is taken, see :func:`~hlmdp.tasks.implied_boundary_reward`.
        """
        D = np.asarray(D, dtype=np.float64)
        if D.ndim != 2:
            raise ValueError(f"D must be (n_interior={lm.n_interior}, k), got shape {D.shape}")
        return cls._derived(lm, D, implied_boundary_reward(lm, D, method=method), None, None)

    def subset(self, columns: ArrayLike) -> TaskBasis:
        """The library restricted to some tasks: column indices (in order, each once) or a boolean mask of
        ``n_tasks`` entries; at least one task."""
        cols = _columns(columns, self.n_tasks)
        names = [self.names[i] for i in cols] if self.names is not None else None
        log_Z = self.log_Z[:, cols] if self.log_Z is not None else None
        if self._tasks:
            return TaskBasis(self.lm, self.Z[:, cols], self.Q_B[:, cols], names=names, log_Z=log_Z)
        return TaskBasis._derived(self.lm, self.Z[:, cols], self.Q_B[:, cols], names, log_Z)

    def reweighted(self, weights: ArrayLike) -> TaskBasis:
        """``Z diag(w)``, ``Q_B diag(w)``: the basis for a task distribution (Sec. 3.3, tilde Z).

        A column weighted by how often its task is drawn; composition is unchanged (weights rescale), but a
        factorisation of the reweighted ``Z`` spends its capacity on the frequent tasks.
        """
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.n_tasks,):
            raise ValueError(f"weights must have shape ({self.n_tasks},) (one per task), got {w.shape}")
        if np.any(w < 0) or not np.all(np.isfinite(w)):
            raise ValueError("weights must be finite and non-negative")
        with np.errstate(divide="ignore"):
            log_Z = self.log_Z + np.log(w) if self.log_Z is not None else None
        return TaskBasis._derived(self.lm, self.Z * w, self.Q_B * w, self.names, log_Z)

    # ---------------------------------------------------------------------------------- compose
    @property
    def lambda_Q(self) -> np.ndarray:
        """``Lambda Q_B = (I - M)^{-1} N Q_B`` (``(n_interior, n_tasks)``), cached.

        Equal to ``Z`` when the library columns are exact solutions (and for distilled columns whose
        ``Q_B`` came from the exact ``N^{-1}``).
        """
        if self._lambda_Q is None:
            lu = self.lm.factorisation
            self._lambda_Q = lu.solve(np.asarray(self.lm.N @ self.Q_B, dtype=np.float64))
        return self._lambda_Q

    def compose(self, q_B: ArrayLike, method: str = "lstsq", *, log: bool = False) -> Composition:
        """Compose a desirability for a task from the library (Eqn 3.2, 3.3, 3.6/3.7).

        Args:
            q_B: ``(n_boundary,)`` the new task.
            method:
                ``"lstsq"``: ``w = argmin ||Q_B w - q_B||_2`` (Eqn 3.3, Alg. 1 line 3; minimum-norm solution);
                exact (``z = z*``) whenever ``q_B`` lies in ``span(Q_B)``.
                ``"lambda"``: ``w = argmin ||Lambda q_B - Lambda Q_B w||_2`` (Eqn 3.6) with
                ``Lambda = (I - M)^{-1} N``: the least-squares fit of the *interior* desirabilities. Eqn 3.7
                writes the normal-equations solution as ``((Lambda Q)^T Lambda Q)^{-1} Lambda Q Lambda q``; its
                second factor is missing a transpose (the dimensions do not match otherwise), so we solve the
                same least-squares problem with ``lstsq`` (the pseudo-inverse, also valid when
                ``Lambda Q_B`` is rank deficient). ``Lambda q_B = z*_I`` needs one solve with the cached LU.
                ``"nnls"``: ``argmin ||Q_B w - q_B||`` over ``w >= 0`` (keeps ``z`` non-negative when the
                library is non-negative).

            log: compose in log space, giving ``log_z`` instead of ``z``
                (:func:`~hlmdp.tasks.log_compose` over ``log_Z``, or ``log Z`` when the basis has none), exact
                where ``z`` underflows; needs ``w >= 0`` (use ``method="nnls"``).

        Returns:
            :class:`~hlmdp.tasks.Composition` with ``z`` (interior ``Z w``, boundary ``q_B``), or ``log_z``
            (their logs) with ``log``, ``w`` and ``error = ||Q_B w - q_B||``.

        Raises:
            ValueError: on a bad task, or one with no goal an interior state can reach (as
                :meth:`~hlmdp.lmdp.LMDP.solve`).
        """
        q_B = self.lm.check_task(q_B)
        if q_B.ndim != 1:
            raise ValueError(f"compose takes one task of shape ({self.lm.n_boundary},), got {q_B.shape}")
        _check_goal(self.lm, q_B)
        if method == "lstsq":
            w = np.linalg.lstsq(self.Q_B, q_B, rcond=None)[0]
        elif method == "lambda":
            lu = self.lm.factorisation
            target = lu.solve(np.asarray(self.lm.N @ q_B, dtype=np.float64))
            w = np.linalg.lstsq(self.lambda_Q, target, rcond=None)[0]
        elif method == "nnls":
            w = spo.nnls(self.Q_B, q_B)[0]
        else:
            raise ValueError(f"method must be one of {COMPOSE_METHODS}, got {method!r}")
        error = float(np.linalg.norm(self.Q_B @ w - q_B))
        if log:
            with np.errstate(divide="ignore"):
                log_Z = self.log_Z if self.log_Z is not None else np.log(self.Z)
                log_z = np.concatenate([log_compose(log_Z, w), np.log(q_B)])
            return Composition(z=None, w=w, error=error, method=method, log_z=log_z)
        z = np.concatenate([self.Z @ w, q_B])
        return Composition(z=z, w=w, error=error, method=method)


def _columns(columns: ArrayLike, n_tasks: int) -> np.ndarray:
    """Validated column indices of :meth:`TaskBasis.subset`."""
    arr = np.asarray(columns)
    if arr.dtype == bool:
        if arr.shape != (n_tasks,):
            raise ValueError(
                f"a column mask must have {n_tasks} entries (one per task), got shape {arr.shape}"
            )
        arr = np.flatnonzero(arr)
    elif arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"columns must be a 1-D list of task indices or a boolean mask, got {columns!r}")
    if arr.size == 0:
        raise ValueError("columns selects no task: a task basis needs at least one")
    if np.any((arr < 0) | (arr >= n_tasks)) or np.unique(arr).size != arr.size:
        raise ValueError(f"columns must be distinct task indices in 0..{n_tasks - 1}, got {arr.tolist()}")
    return arr.astype(np.int64)
