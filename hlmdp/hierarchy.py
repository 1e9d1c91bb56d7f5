"""Hierarchies of LMDPs: the augmented LMDP, the higher layer, and their recursion (chapters 4-6).

Conventions (thesis Sec. 2.2 and 4.2): ``P[s, s']`` row-stochastic, interior states first. A layer is an
:class:`~hlmdp.lmdp.LMDP`; its **subtask library** is an NMF ``Z ~ D W`` of its task basis ``Z`` (all
singleton-goal tasks over its boundary states, Sec. 6.3), ``D`` of shape ``(n_interior, k)``.

* :func:`augment` appends ``k`` subtask states after the base boundary states (Eqn 4.2 / 5.3):
  ``S = [I | B | T]``, ``P_IT = alpha * D`` and every interior row of ``[P_II, P_IB, P_IT]`` renormalised.
* :func:`higher_layer` builds the abstracted LMDP over the subtask states (Eqn 4.3-4.5, written in a
  dimensionally consistent form) ``P_TT = P_IT^T (I - P_II)^{-1} P_IT`` and
  ``P_TB = P_IT^T (I - P_II)^{-1} P_IB``, rows normalised.

  **Decision (the thesis is silent): the higher layer's boundary states are the base layer's boundary
  states, in the same order.** Its states are ``[T | B]``: ``k`` interior states (one per subtask) then the
  ``n_boundary`` base boundary states, absorbing. A task ``q_B`` of the base layer is therefore a task of
  every layer, and the construction recurses: the higher layer of a higher layer again has boundary ``B``.
* :class:`Hierarchy` stacks layers (``Hierarchy.build(lm, [66, 22, 7])``) and projects any layer's
  subtasks back onto base states.

Every inverse of ``I - P_II`` is a sparse LU solve (:func:`scipy.sparse.linalg.splu`), never a dense inverse.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

from hlmdp.lmdp import LMDP
from hlmdp.solvers import ConvergenceWarning, UnderflowWarning
from hlmdp.subtasks import SubtaskNMF, gavish_donoho_rank
from hlmdp.tasks import implied_boundary_reward, log_columns, region_partition, signed_log_compose, task_basis

__all__ = [
    "Hierarchy",
    "Library",
    "augment",
    "heuristic_sizes",
    "higher_layer",
    "implied_boundary",
    "spectrum_rank",
]


# ------------------------------------------------------------------------------------ helpers
def _nmf(Z: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """NMF ``Z ~ D W`` by :class:`hlmdp.subtasks.SubtaskNMF` with the thesis' settings (appendix A.3: KL loss,
    ``init="nndsvdar"``, ``random_state=0``, ``max_iter=100``, ``solver="mu"``)."""
    with warnings.catch_warnings():
        # max_iter=100 is the thesis' setting (A.3); not converging there is expected, not an error.
        warnings.simplefilter("ignore", ConvergenceWarning)
        nmf = SubtaskNMF(k).fit(Z)
    return nmf.D_, nmf.W_


def implied_boundary(lm: LMDP, z_I: np.ndarray) -> np.ndarray:
    """Boundary reward implied by interior desirabilities, ``q_B = N^{-1} (I - M) z_I`` (Sec. 3.3), as a task.

    Args:
        lm: the layer.
        z_I: ``(n_interior, k)`` desirabilities (e.g. the NMF factor ``D``).

    Returns:
        ``(n_boundary, k)`` non-negative rewards: :func:`hlmdp.tasks.implied_boundary_reward` (the exact
        inverse when ``N`` is square and diagonal, i.e. shadow boundaries; otherwise the minimum-norm
        least-squares solution) with negative entries (an NMF factor need not be an exact desirability)
        clipped to 0, because ``q = exp(r) >= 0``.
    """
    return np.maximum(implied_boundary_reward(lm, z_I), 0.0)


def heuristic_sizes(n: int) -> list[int]:
    """Layer sizes from the factor-ratio heuristic ``k^k = N`` (Sec. 6.2): ``k = floor`` of the real root.

    The depth is ``k`` and layer ``l`` has ``floor(N / k^l)`` interior states; e.g. ``N = 200 -> k = 3 ->
    [66, 22, 7]`` (Fig 6.4) and ``N = 256 -> k = 4 -> [64, 16, 4]``. Layers that would be empty are dropped.
    """
    if n < 4:
        raise ValueError(f"the k^k = N heuristic needs N >= 4 interior states (k >= 2), got N = {n}")
    lo, hi = 1.0, 10.0
    for _ in range(100):  # bisection for k log k = log N
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if mid * np.log(mid) < np.log(n) else (lo, mid)
    k = max(2, int(np.floor(lo + 1e-9)))
    sizes = [n // k**layer for layer in range(1, k + 1)]
    return [s for s in sizes if s >= 2]


def spectrum_rank(Z: np.ndarray) -> int:
    """Rank by the Gavish-Donoho hard threshold with unknown noise (:func:`hlmdp.subtasks.gavish_donoho_rank`:
    ``omega(beta) * median`` singular value, 2.858 for a square matrix); at least 1."""
    return int(max(1, gavish_donoho_rank(Z)))


# -------------------------------------------------------------------------------- constructions
def _check_D(lm: LMDP, D: ArrayLike, what: str = "D") -> np.ndarray:
    D = np.array(D, dtype=np.float64)
    if D.ndim != 2 or D.shape[0] != lm.n_interior:
        raise ValueError(
            f"{what} must have shape (n_interior={lm.n_interior}, k), one row per interior state, got {D.shape}"
        )
    if D.shape[1] < 1:
        raise ValueError(f"{what} has no columns: at least one subtask is needed")
    if not np.all(np.isfinite(D)) or np.any(D < 0):
        raise ValueError(f"{what} must be finite and non-negative (transition weights into subtask states)")
    dead = np.flatnonzero(D.sum(axis=0) <= 0)
    if dead.size:
        raise ValueError(
            f"{what} column {int(dead[0])} is all zero: subtask {int(dead[0])} can never be entered"
        )
    return D


def _check_links(top: sp.csr_matrix, base: sp.csr_matrix, D: np.ndarray, alpha: float) -> None:
    """No base transition of ``P`` and no normal-sized subtask link ``D`` may vanish in ``augment``'s row
    normalisation (an NMF factor's own subnormal entries may: they are round-off, not links)."""
    n = base.shape[1]
    T = top[:, n:].toarray()
    lost_T = int(np.count_nonzero((D >= np.finfo(np.float64).tiny) & (T == 0)))
    lost_P = int(np.count_nonzero(base.data > 0) - np.count_nonzero(top[:, :n].data > 0))
    if lost_T > 0:
        raise ValueError(
            f"alpha = {alpha:g} is too small: {lost_T} subtask link(s) D > 0 underflow to 0 in P_IT after "
            f"row normalisation; use a larger alpha (the thesis uses alpha of order 1) or rescale D"
        )
    if lost_P > 0:
        raise ValueError(
            f"alpha = {alpha:g} is too large: {lost_P} base transition(s) of P underflow to 0 after row "
            f"normalisation; use a smaller alpha or rescale D"
        )


def augment(lm: LMDP, D: ArrayLike, alpha: float = 1.0) -> LMDP:
    """The augmented LMDP of Eqn 4.2 / 5.3: subtask states appended after the boundary states.

    Args:
        lm: the base LMDP, states ``[I | B]``.
        D: ``(n_interior, k)`` non-negative subtask transition weights (the NMF factor of the task basis).
        alpha: weight of the subtask transitions, ``P_IT = alpha * D`` before row normalisation: a positive
            finite number small and large enough that no link of ``D`` nor of ``P`` underflows to 0 when the
            rows are normalised (``ValueError`` otherwise, naming the value).

    Returns:
        LMDP over ``[I | B | T]`` (``n_boundary + k`` absorbing states) whose interior rows of
        ``[P_II, P_IB, P_IT]`` are renormalised to sum to 1. ``q`` is ``[q_I, q_B, 0]`` (the subtask
        rewards ``q_T`` are set by the higher layer at run time). ``meta["n_subtasks"] = k``,
        ``meta["base_boundary"] = n_boundary``.
    """
    if isinstance(alpha, bool) or not isinstance(alpha, int | float | np.integer | np.floating):
        raise TypeError(f"alpha must be a number, got {type(alpha).__name__}")
    if not np.isfinite(alpha) or alpha <= 0:
        raise ValueError(f"alpha must be a positive finite number, got {alpha}")
    if alpha < np.finfo(np.float64).tiny:
        raise ValueError(
            f"alpha = {alpha:g} is too small: below the smallest normal float (2.2e-308), alpha * D has lost "
            f"its precision; use a larger alpha (the thesis uses alpha of order 1)"
        )
    D = _check_D(lm, D)
    n_i, n_b, k = lm.n_interior, lm.n_boundary, D.shape[1]
    base = lm.P[:n_i].tocsr()
    with np.errstate(over="ignore", under="ignore"):
        top = sp.hstack([base, sp.csr_matrix(alpha * D)]).tocsr()
        sums = np.asarray(top.sum(axis=1)).ravel()
        if not np.all(np.isfinite(sums)):
            raise ValueError(
                f"alpha = {alpha:g} overflows the rows of [P, alpha * D]; use a smaller alpha (e.g. 1)"
            )
        top = (sp.diags(1.0 / sums) @ top).tocsr()
    _check_links(top, base, D, alpha)
    bottom = sp.hstack([sp.csr_matrix((n_b + k, n_i)), sp.identity(n_b + k)])
    P = sp.vstack([top, bottom]).tocsr()
    q = np.concatenate([lm.q, np.zeros(k)])
    meta = {**lm.meta, "n_subtasks": k, "base_boundary": n_b}
    return LMDP(P, q, n_i, coords=lm.coords, name=f"{lm.name}+T{k}", meta=meta)


def higher_layer(lm: LMDP, P_IT: ArrayLike | sp.spmatrix, *, cost: str | float = "constant") -> LMDP:
    """The abstracted LMDP over the subtask states (Eqn 4.3-4.5).

    Args:
        lm: the base layer, states ``[I | B]`` (not augmented).
        P_IT: ``(n_interior, k)`` subtask transitions. The rows of ``[P_II, P_IB, P_IT]`` are renormalised
            first (as :func:`augment` does), so ``alpha * D`` may be passed directly.
        cost: interior ``q_T`` of the higher layer. ``"constant"`` (default, the thesis' practice): the
            base layer's mean ``q_I``. ``"eqn4.5"``: ``r_T = P_IT^T (I - P_II)^{-1} r_I / (P_IT^T 1)``,
            the expected cumulative base reward of the passive walk started from column ``t`` of ``P_IT``
            until absorption (Eqn 4.5 made dimensionally consistent), ``q_T = exp(r_T)``. A float sets
            ``q_T`` to that value.

    Returns:
        LMDP over ``[T | B]``: ``k`` interior states, then the base boundary states (absorbing), with
        ``P_TT = P_IT^T (I - P_II)^{-1} P_IT`` and ``P_TB = P_IT^T (I - P_II)^{-1} P_IB``, rows normalised.
        ``P_II``, ``P_IB``, ``P_IT`` are the augmented (renormalised) blocks.
    """
    P_IT = _check_D(lm, P_IT, "P_IT")
    aug = augment(lm, P_IT, alpha=1.0)
    n_i, n_b, k = lm.n_interior, lm.n_boundary, P_IT.shape[1]
    P_II = aug.P_II
    exits = aug.P_IB.tocsr()  # (n_i, n_b + k): base boundary, then subtask states
    PIT = exits[:, n_b:].toarray()
    lu = spla.splu((sp.identity(n_i, format="csc") - P_II).tocsc())
    # P_IT^T (I - P_II)^{-1} needs only k right-hand sides of the transposed system, not n_b + k.
    Y = lu.solve(PIT, trans="T")  # (n_i, k): Y^T = P_IT^T (I - P_II)^{-1}
    A = np.asarray((exits.T @ Y).T)  # (k, n_b + k)
    P_TB, P_TT = A[:, :n_b], A[:, n_b:]
    top = np.hstack([P_TT, P_TB])
    top[top < 1e-15 * top.max()] = 0.0
    sums = top.sum(axis=1)
    if np.any(sums <= 0):
        t = int(np.flatnonzero(sums <= 0)[0])
        raise ValueError(f"subtask state {t} has no outgoing transitions in the higher layer")
    top /= sums[:, None]
    if isinstance(cost, str) and cost == "constant":
        q_T = np.full(k, float(np.mean(lm.q_I)))
    elif isinstance(cost, str) and cost == "eqn4.5":
        with np.errstate(divide="ignore"):
            r_I = np.log(lm.q_I)
        if not np.all(np.isfinite(r_I)):
            raise ValueError("cost='eqn4.5' needs q_I > 0 at every interior state")
        # Y^T r_I = P_IT^T (I - P_II)^{-1} r_I: expected cumulative reward until absorption
        q_T = np.exp(Y.T @ r_I / PIT.sum(axis=0))
    elif isinstance(cost, int | float) and not isinstance(cost, bool):
        if not 0 <= cost <= 1:
            raise ValueError(f"a constant higher-layer q_T must lie in [0, 1], got {cost}")
        q_T = np.full(k, float(cost))
    else:
        raise ValueError(f"cost must be 'constant', 'eqn4.5' or a number in [0, 1], got {cost!r}")
    P = sp.vstack([sp.csr_matrix(top), sp.hstack([sp.csr_matrix((n_b, k)), sp.identity(n_b)])]).tocsr()
    q = np.concatenate([q_T, lm.q_B])
    meta = {"parent": lm.name, "boundary": "base"}
    return LMDP(P, q, k, name=f"{lm.name}^T{k}", meta=meta)


# ------------------------------------------------------------------------------- layer sizes
SizeRule = Callable[[int, LMDP, np.ndarray], int | None]


def _size_rule(lm: LMDP, sizes: Sequence[int] | str) -> SizeRule:
    """``rule(layer, cur, Z) -> k``: the subtask count of layer ``layer`` (LMDP ``cur``, task basis ``Z``),
    or ``None`` to stop recursing. ``sizes`` as in :meth:`Hierarchy.build`."""
    if isinstance(sizes, str):
        if sizes == "spectrum":
            return _spectrum_size
        if sizes != "heuristic":
            raise ValueError(f"sizes must be a list of ints, 'heuristic' or 'spectrum', got {sizes!r}")
        sizes = heuristic_sizes(lm.n_interior)
    sizes = list(sizes)
    if not sizes:
        raise ValueError("sizes is empty: give at least one layer size, e.g. [66, 22, 7]")
    for i, k in enumerate(sizes):
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise TypeError(f"sizes[{i}] must be an int, got {type(k).__name__}")
    return lambda layer, cur, Z: _listed_size(sizes, layer, cur)


def _listed_size(sizes: list, layer: int, cur: LMDP) -> int | None:
    if layer >= len(sizes):
        return None
    k = int(sizes[layer])
    if k < 1:
        raise ValueError(f"sizes[{layer}] = {k}: a layer needs at least 1 subtask state")
    if k > cur.n_interior:
        raise ValueError(
            f"sizes[{layer}] = {k} exceeds the {cur.n_interior} interior states of layer {layer}; "
            f"layer sizes must not grow (k <= N)"
        )
    return k


def _spectrum_size(layer: int, cur: LMDP, Z: np.ndarray) -> int | None:
    """The rank of the layer's task basis (:func:`spectrum_rank`), while it compresses the layer and is >= 2."""
    k = spectrum_rank(Z)
    return k if 2 <= k < cur.n_interior else None


def _region_tasks(base: LMDP, k: int, seed: int) -> np.ndarray:
    """``(n_boundary, k)`` 0/1 tasks: the shadow boundaries of ``k`` connected regions of the base."""
    if not base.has_shadow_boundaries:
        raise ValueError(f"library='regions' needs shadow boundaries (appendix A.1); {base.name} has none")
    labels = region_partition(base, k, seed=seed).labels
    Q = np.zeros((base.n_boundary, k))
    Q[np.arange(base.n_interior), labels] = 1.0
    return Q


# ----------------------------------------------------------------------------------- hierarchy
@dataclass(frozen=True)
class Library:
    """The subtask library of one layer.

    Attributes:
        D: ``(n_interior, k)`` NMF factor of the layer's task basis, columns scaled to maximum 1
            (the "normalised low-rank approximation" of A.5/A.6 — decision: per-column max).
        W: ``(k, n_boundary)`` the other NMF factor (``Z ~ D W`` before the column scaling).
        Q: ``(n_boundary, k)`` boundary rewards implied by ``D`` (:func:`implied_boundary`).
        Z: ``(n_interior, k)`` exact desirabilities of the tasks ``Q`` (so ``Z w`` is the exact
            desirability of the task ``Q w``: compositionality, Eqn 3.2).
        P_IT: ``(n_interior, k)`` ``alpha * D``, the subtask transitions of :func:`augment`.
        log_Z: ``(n_interior, k)`` ``log Z`` from the log-space solve where ``Z`` underflows to 0 at a state
            that reaches the task's goal (``-inf`` only where none is reachable), else None (:meth:`log_compose`).
    """

    D: np.ndarray
    W: np.ndarray
    Q: np.ndarray
    Z: np.ndarray
    P_IT: np.ndarray
    log_Z: np.ndarray | None = None

    @property
    def k(self) -> int:
        return self.D.shape[1]

    def log_compose(self, w: ArrayLike) -> np.ndarray:
        """``log max(Z w, 0)`` ``(m, n_interior)`` for weights ``w`` ``(m, k)`` of any sign, from :attr:`log_Z`
        when set (else ``log Z``), without underflow (:func:`hlmdp.tasks.signed_log_compose`)."""
        with np.errstate(divide="ignore"):
            return signed_log_compose(np.log(self.Z) if self.log_Z is None else self.log_Z, w)

    @classmethod
    def from_factor(
        cls, lm: LMDP, D: ArrayLike, W: ArrayLike | None = None, *, alpha: float = 1.0
    ) -> Library:
        """Library of a layer from a non-negative factor ``D`` ``(n_interior, k)``."""
        D = _check_D(lm, D)
        scale = D.max(axis=0)
        D = D / scale
        W = (
            np.zeros((D.shape[1], lm.n_boundary))
            if W is None
            else np.asarray(W, dtype=np.float64) * scale[:, None]
        )
        Q = implied_boundary(lm, D)
        nz = Q.sum(axis=0) > 0
        Z = np.zeros_like(D)
        if nz.any():
            # An implied boundary may exceed 1 (r_B > 0: no task, a basis element), which solve rejects. The
            # linear Bellman equation is linear in q_B (Eqn 3.2), and a power-of-two scale is exact in
            # floating point, so solving Q / 2^e and multiplying back gives the same bits.
            scale_Q = np.exp2(np.ceil(np.log2(np.maximum(Q[:, nz].max(axis=0), 1.0))))
            Z[:, nz] = lm.solve(Q[:, nz] / scale_Q)[: lm.n_interior] * scale_Q
        for a in (D, W, Q, Z):
            a.setflags(write=False)
        P_IT = alpha * D
        P_IT.setflags(write=False)
        return cls(D=D, W=W, Q=Q, Z=Z, P_IT=P_IT)

    @classmethod
    def from_regions(cls, lm: LMDP, Q: ArrayLike, *, alpha: float = 1.0) -> Library:
        """Library of region tasks: subtask ``j`` is "exit anywhere in region ``j``", no factorisation.

        Args:
            lm: the layer.
            Q: ``(n_boundary, k)`` non-negative boundary rewards, one task per column (e.g. the 0/1
                membership of ``k`` regions of the base boundary, :meth:`Hierarchy.build`).
            alpha: ``P_IT = alpha * D``.

        The tasks' exact desirabilities ``Z = (I - M)^{-1} N Q`` (one solve with ``k`` right-hand sides)
        are the factor itself: ``D = Z`` with columns scaled to maximum 1 (``Q`` scaled alike, so ``Z w``
        stays the desirability of ``Q w``, Eqn 3.2). The NMF of Sec. 5.4 applied to the region-task basis
        ``Z R`` (:meth:`hlmdp.tasks.TaskBasis.from_regions`) at rank ``k`` = the number of regions has this
        ``Z R`` as an exact factorisation. Entries below the smallest float (far from a region on a large
        graph, :class:`~hlmdp.solvers.UnderflowWarning`) are 0: no subtask link there.
        """
        Q = np.array(Q, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[0] != lm.n_boundary or Q.shape[1] < 1:
            raise ValueError(f"Q must have shape (n_boundary={lm.n_boundary}, k >= 1), got {Q.shape}")
        if not np.all(np.isfinite(Q)) or np.any(Q < 0):
            raise ValueError("Q must be finite and non-negative (boundary rewards q = exp(r))")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnderflowWarning)
            Z = lm.solve(np.minimum(Q, 1.0), on_underflow="warn")[: lm.n_interior]
        scale = Z.max(axis=0)
        if np.any(scale <= 0):
            raise ValueError(f"region task {int(np.argmin(scale))} has no reachable goal in {lm.name}")
        log_Z = log_columns(lm, np.minimum(Q, 1.0), Z) - np.log(scale) if np.any(Z == 0) else None
        D = Z / scale
        Q = np.minimum(Q, 1.0) / scale
        W = np.zeros((D.shape[1], lm.n_boundary))
        for a in (D, W, Q) if log_Z is None else (D, W, Q, log_Z):
            a.setflags(write=False)
        P_IT = alpha * D
        P_IT.setflags(write=False)
        return cls(D=D, W=W, Q=Q, Z=D, P_IT=P_IT, log_Z=log_Z)

    @classmethod
    def from_task_basis(cls, lm: LMDP, *, alpha: float = 1.0) -> Library:
        """The full library: one subtask per boundary state (``Q = I``, ``Z`` the task basis)."""
        Z = task_basis(lm)
        return cls(D=Z, W=np.eye(lm.n_boundary), Q=np.eye(lm.n_boundary), Z=Z, P_IT=alpha * Z)


class Hierarchy:
    """A stack of LMDP layers, base first, each layer the :func:`higher_layer` of the one below.

    Attributes:
        layers: list of LMDPs; ``layers[0]`` is the base, ``layers[l + 1]`` has ``sizes[l]`` interior states.
        libraries: ``libraries[l]`` is the subtask :class:`Library` of ``layers[l]`` (its ``k`` subtasks are
            the interior states of ``layers[l + 1]``).
        sizes: the subtask counts per layer.
        boundary_rewards: ``boundary_rewards[l] = libraries[l].Q``, the implied boundary rewards ``(n_b, k)``.
    """

    def __init__(self, layers: list[LMDP], libraries: list[Library]) -> None:
        if len(layers) != len(libraries) + 1:
            raise ValueError(
                f"need one library per layer but the top: {len(layers)} layers, {len(libraries)} libraries"
            )
        self.layers = list(layers)
        self.libraries = list(libraries)
        self.sizes = [lib.k for lib in libraries]
        self.boundary_rewards = [lib.Q for lib in libraries]

    @property
    def depth(self) -> int:
        """Number of layers above the base."""
        return len(self.libraries)

    def __repr__(self) -> str:
        return f"Hierarchy({self.layers[0].name!r}, interior sizes {[lm.n_interior for lm in self.layers]})"

    @classmethod
    def build(
        cls,
        lm: LMDP,
        sizes: Sequence[int] | str,
        *,
        alpha: float = 1.0,
        cost: str | float = "constant",
        library: str = "nmf",
        seed: int = 0,
    ) -> Hierarchy:
        """Recursive construction of Sec. 6.3 / Fig 6.1.

        Args:
            lm: the base LMDP.
            sizes: subtask counts per layer (``[66, 22, 7]``), ``"heuristic"`` (:func:`heuristic_sizes`,
                ``k^k = N``) or ``"spectrum"`` (each layer's rank by :func:`spectrum_rank` of its task
                basis, recursing while the rank compresses the layer and is at least 2).
            alpha: ``P_IT = alpha * D`` at every layer (A.5/A.6: 1).
            cost: higher-layer interior cost, see :func:`higher_layer`.
            library: ``"nmf"`` (default, Sec. 6.3: the NMF of each layer's task basis, appendix A.3's
                settings) or ``"regions"``: layer ``l``'s ``k`` subtasks are the region tasks of ``k``
                connected regions of the base (:func:`hlmdp.tasks.region_partition` with ``seed``; every
                layer's boundary is the base boundary), :meth:`Library.from_regions`. No task basis and no
                NMF: one solve with ``k`` right-hand sides per layer, for graphs where the ``n x n`` basis
                and its NMF are out of reach (the NMF of a ring of 1800 at rank 600 takes about ten
                minutes). ``sizes`` must then be a list or ``"heuristic"``.
            seed: the regions' first landmark (``library="regions"``).

        Raises:
            ValueError: empty ``sizes``, a size < 1, or a size larger than the layer below it.
        """
        if library not in ("nmf", "regions"):
            raise ValueError(f"library must be 'nmf' or 'regions', got {library!r}")
        if library == "regions" and isinstance(sizes, str) and sizes == "spectrum":
            raise ValueError(
                "sizes='spectrum' needs each layer's task basis: give sizes with library='regions'"
            )
        layer_size = _size_rule(lm, sizes)
        layers, libraries = [lm], []
        while True:
            cur = layers[-1]
            Z = task_basis(cur) if library == "nmf" else None
            k = layer_size(len(libraries), cur, Z)
            if k is None:
                break
            if library == "nmf":
                D, W = _nmf(Z, k)
                lib = Library.from_factor(cur, D, W, alpha=alpha)
            else:
                lib = Library.from_regions(cur, _region_tasks(lm, k, seed), alpha=alpha)
            libraries.append(lib)
            layers.append(higher_layer(cur, lib.P_IT, cost=cost))
        if not libraries:
            raise ValueError(f"the spectrum of {lm.name}'s task basis gives no compressing layer")
        return cls(layers, libraries)

    def project(self, layer: int, j: int) -> np.ndarray:
        """Subtask ``j`` of ``layers[layer]`` projected onto the base interior states.

        ``D_0 D_1 ... D_layer[:, j]``: each state of layer ``l + 1`` is a subtask of layer ``l``, whose base
        image is its (recursively projected) column. Returns ``(n_interior of the base,)``, maximum 1.
        """
        if not 0 <= layer < self.depth:
            raise ValueError(
                f"layer must be in [0, {self.depth - 1}] (layers with a subtask library), got {layer}"
            )
        k = self.libraries[layer].k
        if not 0 <= j < k:
            raise ValueError(f"subtask j must be in [0, {k - 1}] for layer {layer}, got {j}")
        v = self.libraries[layer].D[:, j]
        for lib in reversed(self.libraries[:layer]):
            v = lib.D @ v
        return v / v.max()
