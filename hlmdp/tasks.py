"""Task bases and composition of the offline multitask LMDP (thesis chapter 3).

A *task* is its exponentiated boundary reward ``q_B`` (``(n_boundary,)``). A *task library* (or basis) holds
tasks as the columns of ``Q_B`` (``(n_boundary, n_tasks)``) next to their desirabilities ``Z``
(``(n_interior, n_tasks)``, interior states only). Because the linear Bellman equation is linear in the
boundary, ``q_B = Q_B w  =>  z_I = Z w`` (Eqn 3.2); for a task outside ``span(Q_B)`` the weights are found by
least squares (Eqn 3.3) or by the ``Lambda``-weighted least squares of Eqn 3.6/3.7.

Contents:

* :class:`TaskBasis` -- the library (full singleton-goal basis, any subset of it, or distilled tasks) and
  :meth:`TaskBasis.compose`, returning a :class:`Composition` (``z`` over all states, ``w``, ``error``).
* :func:`implied_boundary_reward` -- ``z_B = N^{-1} (I - M) z_I`` for any interior desirability.
* :func:`task_basis` -- ``Z = (I - M)^{-1} N``, the desirabilities of every singleton-goal task at once.
* :func:`region_partition` -- connected regions of the interior (graph-Voronoi cells around farthest-point
  landmarks), the tasks of :meth:`TaskBasis.from_regions` (an ``O(n L)`` basis for subtask discovery on
  graphs where the ``n x n`` basis does not fit).
* :func:`and_chain` -- greedy AND-chaining of goals (Sec. 3.4), batched over runs.

The offline multitask agent of Alg. 1 that learns on top of these is :func:`hlmdp.agents.offline_mlmdp`.

Conventions (Eqn 3.4-3.5): ``S = [I | B]``, ``P`` row-stochastic, ``M = diag(q_I) P_II``,
``N = diag(q_I) P_IB``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize as spo
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from hlmdp.lmdp import LMDP
from hlmdp.solvers import UnderflowWarning
from hlmdp.utils import as_generator

__all__ = [
    "ChainResult",
    "Composition",
    "Regions",
    "TaskBasis",
    "and_chain",
    "implied_boundary_reward",
    "log_compose",
    "region_partition",
    "task_basis",
]

COMPOSE_METHODS = ("lstsq", "lambda", "nnls")


# ------------------------------------------------------------------------------------ task basis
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


# ------------------------------------------------------------------------------------- regions
@dataclass(frozen=True)
class Regions:
    """Result of :func:`region_partition`.

    Attributes:
        labels: ``(n_interior,)`` region of every interior state, ``0..n_regions - 1``.
        landmarks: ``(n_regions,)`` interior state at the centre of each region (region ``l`` holds
            ``landmarks[l]``), in the order farthest-point sampling chose them.
    """

    labels: np.ndarray
    landmarks: np.ndarray

    @property
    def n_regions(self) -> int:
        """Number of regions."""
        return int(self.landmarks.size)

    def membership(self) -> sp.csr_matrix:
        """``R``, the ``(n_interior, n_regions)`` 0/1 membership matrix (``R[i, l] = 1`` iff ``labels[i] == l``)."""
        n = self.labels.size
        return sp.csr_matrix((np.ones(n), (np.arange(n), self.labels)), shape=(n, self.n_regions))


def _interior_graph(lm: LMDP) -> sp.csr_matrix:
    """Undirected 0/1 adjacency of the interior states: ``i ~ j`` when ``P_II[i, j] > 0`` or ``P_II[j, i] > 0``."""
    A = lm.P_II.tocsr().copy()
    A.setdiag(0)
    A.eliminate_zeros()
    A.data = np.ones_like(A.data)
    return (A + A.T).tocsr()


def region_partition(lm: LMDP, n_regions: int, *, seed: int | np.random.Generator | None = None) -> Regions:
    """Partition the interior states into ``n_regions`` connected regions (graph-Voronoi cells).

    Landmarks are chosen by farthest-point sampling on the interior transition graph (the support of
    ``P_II``, read as undirected, unit edge lengths): the first uniformly at random from ``seed``, each next
    one the state farthest (in BFS hops) from all landmarks so far (lowest index on ties). Every state then
    joins its nearest landmark (one multi-source shortest-path search); a state's shortest path to its
    landmark runs through states of the same cell, so each region is connected. Costs ``n_regions``
    breadth-first searches, ``O(n_regions * nnz(P_II))`` time and ``O(n_interior)`` memory.

    Args:
        lm: the LMDP.
        n_regions: number of regions, ``1 <= n_regions <= n_interior``; at least the number of connected
            components of the interior graph (each component needs a landmark).
        seed: int, Generator or None (the first landmark).

    Returns:
        :class:`Regions`.

    Raises:
        ValueError: ``n_regions`` out of range, or fewer regions than connected components.
    """
    if isinstance(n_regions, bool) or not isinstance(n_regions, int | np.integer):
        raise TypeError(f"n_regions must be an int, got {type(n_regions).__name__}")
    n = lm.n_interior
    if not 1 <= n_regions <= n:
        raise ValueError(f"n_regions must be in 1..n_interior={n}, got {n_regions}")
    rng = as_generator(seed)
    G = _interior_graph(lm)
    landmarks = np.empty(int(n_regions), dtype=np.int64)
    landmarks[0] = rng.integers(n)
    nearest = np.full(n, np.inf)
    for j in range(1, int(n_regions)):
        d = csgraph.shortest_path(G, method="D", unweighted=True, indices=int(landmarks[j - 1]))
        np.minimum(nearest, d, out=nearest)
        landmarks[j] = int(np.argmax(nearest))  # an unreached component (inf) is taken first
    _, _, sources = csgraph.dijkstra(
        G, unweighted=True, indices=landmarks, min_only=True, return_predecessors=True
    )
    if np.any(sources < 0):
        n_comp = csgraph.connected_components(G, directed=False)[0]
        raise ValueError(
            f"n_regions={n_regions} is fewer than the {n_comp} connected components of {lm.name}'s interior "
            f"graph: every component needs a region, use n_regions >= {n_comp}"
        )
    label_of = np.full(n, -1, dtype=np.int64)
    label_of[landmarks] = np.arange(landmarks.size)
    labels = label_of[sources]
    labels.setflags(write=False)
    landmarks.setflags(write=False)
    return Regions(labels=labels, landmarks=landmarks)


# ------------------------------------------------------------------------------ implied boundary reward
def implied_boundary_reward(lm: LMDP, z_I: Any, *, method: str = "auto") -> np.ndarray:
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


def _regions_from_labels(lm: LMDP, labels: Any) -> Regions:
    """:class:`Regions` from given ``(n_interior,)`` labels ``0..L-1`` (every label used; no landmarks)."""
    arr = np.asarray(labels)
    if arr.shape != (lm.n_interior,) or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(
            f"regions must be a count, a Regions or (n_interior={lm.n_interior},) integer labels, got "
            f"shape {arr.shape} dtype {arr.dtype}"
        )
    L = int(arr.max()) + 1 if arr.size else 0
    if arr.min() < 0 or np.unique(arr).size != L:
        raise ValueError(
            f"region labels must be 0..L-1 with every label used, got labels in {arr.min()}..{arr.max()}"
        )
    labels = arr.astype(np.int64)
    labels.setflags(write=False)
    return Regions(labels=labels, landmarks=np.full(L, -1, dtype=np.int64))


def _task_matrix(lm: LMDP, tasks: Any) -> np.ndarray:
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


# ------------------------------------------------------------------------------------- composition
def log_compose(log_Z: Any, w: Any) -> np.ndarray:
    """``log(Z w)`` from ``log Z`` for non-negative weights (Eqn 3.2 in log space).

    ``log z_I = logsumexp_j(log Z[:, j] + log w_j)`` over the tasks with ``w_j > 0``: exact where the
    columns of ``Z`` underflow float64. Args: ``log_Z`` ``(n_interior, n_tasks)`` (``-inf`` allowed),
    ``w`` ``(n_tasks,)`` finite and ``>= 0``. Returns ``(n_interior,)`` (``-inf`` where every term is 0).
    """
    log_Z = np.asarray(log_Z, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    if log_Z.ndim != 2 or w.shape != (log_Z.shape[1],):
        raise ValueError(f"log_Z must be (n_interior, k) and w (k,), got {log_Z.shape} and {w.shape}")
    if np.any(np.isnan(log_Z)) or np.any(log_Z == np.inf):
        raise ValueError("log_Z has NaN or +inf entries")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(
            "w must be finite and non-negative for a log-space composition (a negative weight would "
            "subtract desirabilities); compose with method='nnls'"
        )
    pos = w > 0
    if not pos.any():
        return np.full(log_Z.shape[0], -np.inf)
    terms = log_Z[:, pos] + np.log(w[pos])
    mx = np.max(terms, axis=1)
    safe = np.where(np.isfinite(mx), mx, 0.0)
    with np.errstate(divide="ignore"):
        return safe + np.log(np.sum(np.exp(terms - safe[:, None]), axis=1))


@dataclass(frozen=True)
class Composition:
    """Result of :meth:`TaskBasis.compose`.

    Attributes:
        z: ``(n_states,)`` composed desirability: interior ``Z w``, boundary the given ``q_B`` (in the
            offline setting the task is known, Alg. 1 line 2); ``log z`` when composed with ``log=True``.
        w: ``(n_tasks,)`` library weights.
        error: task-similarity error ``||Q_B w - q_B||_2`` (Sec. 3.3); 0 for an exact composition.
        method: the method used.
    """

    z: np.ndarray
    w: np.ndarray
    error: float
    method: str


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
        self, lm: LMDP, Z: Any, Q_B: Any, *, names: Sequence[str] | None = None, log_Z: Any = None
    ) -> None:
        Z = np.array(Z, dtype=np.float64)
        Q_B = np.array(Q_B, dtype=np.float64)
        if Z.ndim != 2 or Z.shape[0] != lm.n_interior:
            raise ValueError(f"Z must have shape (n_interior={lm.n_interior}, n_tasks), got {Z.shape}")
        if Q_B.ndim != 2 or Q_B.shape[0] != lm.n_boundary:
            raise ValueError(f"Q_B must have shape (n_boundary={lm.n_boundary}, n_tasks), got {Q_B.shape}")
        if Z.shape[1] != Q_B.shape[1]:
            raise ValueError(
                f"Z has {Z.shape[1]} tasks (columns) but Q_B has {Q_B.shape[1]}: they must match"
            )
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
        self._lambda_Q: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"TaskBasis({self.lm.name!r}, n_tasks={self.n_tasks})"

    @property
    def n_tasks(self) -> int:
        """Number of library tasks (columns)."""
        return self.Z.shape[1]

    # ----------------------------------------------------------------------------- constructors
    @classmethod
    def from_lmdp(cls, lm: LMDP, tasks: Any = None, *, log: bool = False) -> TaskBasis:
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
        cls, lm: LMDP, regions: Any, *, seed: int | np.random.Generator | None = None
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
            regions: the number of regions ``L`` (:func:`region_partition` with ``seed``), a
                :class:`Regions`, or ``(n_interior,)`` integer labels ``0..L-1`` (each label used).
            seed: int, Generator or None, for :func:`region_partition` when ``regions`` is a number.

        Returns:
            A :class:`TaskBasis` with ``L`` tasks named ``"region<l>"``; ``meta["regions"]`` holds the
            :class:`Regions` (``labels``, and ``landmarks``: -1 for given labels).

        Raises:
            ValueError: no shadow boundaries, a bad region count or bad labels.
        """
        if not lm.has_shadow_boundaries:
            raise ValueError(
                f"from_regions needs shadow boundaries (boundary i shadows interior state i, appendix A.1); "
                f"{lm.name} has none: build it with hlmdp.lmdp.with_shadow_boundaries"
            )
        if isinstance(regions, Regions):
            parts = regions
        elif isinstance(regions, int | np.integer) and not isinstance(regions, bool):
            parts = region_partition(lm, int(regions), seed=seed)
        else:
            parts = _regions_from_labels(lm, regions)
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
    def from_distilled(cls, lm: LMDP, D: Any, *, method: str = "auto") -> TaskBasis:
        """Library of distilled tasks: ``Z = D`` with ``Q_B`` the implied boundary rewards (Sec. 3.3).

        Args:
            lm: the LMDP.
            D: ``(n_interior, k)`` distilled desirabilities (e.g. :attr:`hlmdp.subtasks.SubtaskNMF.D_`).
            method: how ``N^{-1}`` is taken, see :func:`implied_boundary_reward`.
        """
        D = np.asarray(D, dtype=np.float64)
        if D.ndim != 2:
            raise ValueError(f"D must be (n_interior={lm.n_interior}, k), got shape {D.shape}")
        return cls(lm, D, implied_boundary_reward(lm, D, method=method))

    def subset(self, columns: Any) -> TaskBasis:
        """The library restricted to some tasks (column indices or a boolean mask)."""
        cols = np.arange(self.n_tasks)[np.asarray(columns)]
        names = [self.names[i] for i in cols] if self.names is not None else None
        log_Z = self.log_Z[:, cols] if self.log_Z is not None else None
        return TaskBasis(self.lm, self.Z[:, cols], self.Q_B[:, cols], names=names, log_Z=log_Z)

    def reweighted(self, weights: Any) -> TaskBasis:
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
        return TaskBasis(self.lm, self.Z * w, self.Q_B * w, names=self.names, log_Z=log_Z)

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

    def compose(self, q_B: Any, method: str = "lstsq", *, log: bool = False) -> Composition:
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

            log: return ``log z`` (:func:`log_compose` over ``log_Z``, or ``log Z`` when the basis has none),
                which stays exact where ``z`` underflows; needs ``w >= 0`` (use ``method="nnls"``).

        Returns:
            :class:`Composition` with ``z`` (interior ``Z w``, boundary ``q_B``; their logs with ``log``),
            ``w`` and ``error = ||Q_B w - q_B||``.

        Raises:
            ValueError: on a bad task, or one with no goal an interior state can reach (as :meth:`LMDP.solve`).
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
            return Composition(z=log_z, w=w, error=error, method=method)
        z = np.concatenate([self.Z @ w, q_B])
        return Composition(z=z, w=w, error=error, method=method)


def _check_goal(lm: LMDP, q_B: np.ndarray) -> None:
    """Raise, as :meth:`~hlmdp.lmdp.LMDP.solve` does, for a task without a goal an interior state can enter."""
    if not np.any(q_B > 0):
        raise ValueError("task has no goal: q_B is all zero, so z would be 0 everywhere")
    if not np.any(lm.N @ q_B > 0):
        raise ValueError(
            f"task has no reachable goal: no interior state of {lm.name} transitions into a boundary "
            f"state with q_B > 0"
        )


# -------------------------------------------------------------------------------- AND-chaining
@dataclass(frozen=True)
class ChainResult:
    """Result of :func:`and_chain`.

    Attributes:
        order: ``(runs, n_goals)`` goal indices in the order they were reached (-1 after the run stopped).
        times: ``(runs, n_goals)`` step at which each of those goals was reached (-1 likewise).
        steps: ``(runs,)`` total steps taken.
        completed: ``(runs,)`` bool, every goal reached within ``max_steps``.
        paths: ``(runs, max_steps + 1)`` interior state visited at each step (-1 after the run stopped).
    """

    order: np.ndarray
    times: np.ndarray
    steps: np.ndarray
    completed: np.ndarray
    paths: np.ndarray


def _chain_goals(basis: TaskBasis, goals: Any) -> np.ndarray:
    """Validated goals of :func:`and_chain`: distinct library column indices, a non-empty 1-D array."""
    goals = np.atleast_1d(np.asarray(goals))
    if goals.ndim != 1 or goals.size == 0 or not np.issubdtype(goals.dtype, np.integer):
        raise ValueError(f"goals must be a non-empty 1-D sequence of library column indices, got {goals!r}")
    if np.any((goals < 0) | (goals >= basis.n_tasks)) or len(set(goals.tolist())) != goals.size:
        raise ValueError(
            f"goals must be distinct library columns in 0..{basis.n_tasks - 1}, got {goals.tolist()}"
        )
    return goals


def and_chain(
    basis: TaskBasis,
    goals: Any,
    start: Any,
    *,
    runs: int = 1,
    max_steps: int = 1000,
    seed: int | np.random.Generator | None = None,
) -> ChainResult:
    """Greedy AND-chaining of goals (Sec. 3.4): pursue the OR-composition of the remaining goals, drop a
    goal once reached, and continue under the composition of the rest, until all are reached.

    Each goal is a library task (a column of ``basis``); the composed desirability of the remaining set
    ``R`` is ``sum_{j in R} Z[:, j]`` over the interior with boundary ``sum_{j in R} Q_B[:, j]``, sampled
    through the controlled dynamics of Eqn 2.13. Entering a boundary state ends the current *leg*: goals
    with ``Q_B[b, j] > 0`` at that boundary state ``b`` are dropped and the episode continues from the
    interior state the agent was in when it entered ``b`` (for a shadow boundary, the state it shadows),
    as Sec. 3.4's "continue the episode from the terminal state". Sampling uses the dense ``P`` (fine for
    the thesis grids, ``O(n_states^2)`` memory). Entering a boundary state that is no
    remaining goal ends the run (incomplete). Runs are advanced together (vectorised over runs).

    Args:
        basis: the library.
        goals: column indices of the goals to chain.
        start: interior start state (int) or ``(runs,)`` start states.
        runs: number of independent runs.
        max_steps: step limit over the whole chain.
        seed: int, Generator or None.

    Returns:
        :class:`ChainResult`.
    """
    lm = basis.lm
    rng = as_generator(seed)
    goals = _chain_goals(basis, goals)
    if runs < 1 or max_steps < 1:
        raise ValueError(f"runs and max_steps must be >= 1, got runs={runs}, max_steps={max_steps}")
    s = np.broadcast_to(np.asarray(start), (runs,)).astype(np.int64).copy()
    if np.any((s < 0) | (s >= lm.n_interior)):
        raise ValueError(f"start states must be interior states 0..{lm.n_interior - 1}")
    G = goals.size
    Zg = np.vstack([basis.Z[:, goals], basis.Q_B[:, goals]])  # (n_states, G)
    if np.any(Zg < 0):
        raise ValueError("AND-chaining needs non-negative library desirabilities (controlled dynamics)")
    P = lm.P.toarray()
    nI = lm.n_interior
    remaining = np.ones((runs, G), dtype=bool)
    alive = np.ones(runs, dtype=bool)
    order = -np.ones((runs, G), dtype=np.int64)
    times = -np.ones((runs, G), dtype=np.int64)
    n_done = np.zeros(runs, dtype=np.int64)
    steps = np.zeros(runs, dtype=np.int64)
    paths = -np.ones((runs, max_steps + 1), dtype=np.int64)
    paths[:, 0] = s
    for t in range(1, max_steps + 1):
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        z = remaining[idx].astype(np.float64) @ Zg.T  # (r, n_states) composed desirability per run
        u = P[s[idx]] * z
        tot = u.sum(axis=1)
        # no remaining goal reachable in one step with positive desirability: fall back to passive
        u[tot <= 0] = P[s[idx[tot <= 0]]]
        u /= u.sum(axis=1, keepdims=True)
        nxt = (u.cumsum(axis=1) < rng.random((idx.size, 1))).sum(axis=1)
        nxt = np.minimum(nxt, lm.n_states - 1)
        steps[idx] = t
        into_b = nxt >= nI
        stay = ~into_b
        s[idx[stay]] = nxt[stay]
        for r_local in np.flatnonzero(into_b):  # boundary entries are rare events (at most G per run)
            r = idx[r_local]
            hit = remaining[r] & (Zg[nxt[r_local], :] > 0)
            if not hit.any():
                alive[r] = False
                continue
            for j in np.flatnonzero(hit):
                order[r, n_done[r]] = goals[j]
                times[r, n_done[r]] = t
                n_done[r] += 1
            remaining[r] &= ~hit
            if not remaining[r].any():
                alive[r] = False
        paths[idx[alive[idx]], t] = s[idx[alive[idx]]]
    return ChainResult(order=order, times=times, steps=steps, completed=n_done == G, paths=paths)
