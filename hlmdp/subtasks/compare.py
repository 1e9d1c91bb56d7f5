"""Comparing subtasks with graph structure (Sec. 5.3) and with each other (Fig 4.4).

:func:`state_weights` (Eqn 5.1) and :func:`instability` (Eqn 5.2) measure how a library represents each
state; :func:`betweenness` is the graph-theoretic baseline; :func:`orthogonality` the diagonal dominance
of ``D^T D``.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from hlmdp.lmdp import LMDP
from hlmdp.subtasks.nmf import check_nonneg_matrix
from hlmdp.tasks import TaskBasis

__all__ = ["betweenness", "instability", "orthogonality", "state_weights"]


def state_weights(D: ArrayLike, Z: ArrayLike) -> np.ndarray:
    """Representation of each singleton task in the library ``D`` (Eqn 5.1): ``w_s = argmin ||D w - z_s||^2``.

    Args:
        D: ``(n_interior, k)`` library desirabilities.
        Z: ``(n_interior, n_tasks)`` full basis; column ``s`` is the task with its goal at ``s``.

    Returns:
        ``(n_tasks, k)``: row ``s`` is ``w_s`` (unconstrained least squares, as Eqn 5.1 writes it).
    """
    D = np.asarray(D, dtype=np.float64)
    Z = np.asarray(Z, dtype=np.float64)
    if D.ndim != 2 or Z.ndim != 2 or D.shape[0] != Z.shape[0]:
        raise ValueError(
            f"D (n_interior, k) and Z (n_interior, n_tasks) must share rows, got {D.shape}, {Z.shape}"
        )
    return np.linalg.lstsq(D, Z, rcond=None)[0].T


def instability(lm: LMDP, D: ArrayLike, *, Z: ArrayLike | None = None) -> np.ndarray:
    """Instability of each state's representation in the library ``D`` (Eqn 5.2).

    ``g_s = sum_i p_is ||w_i - w_s||^2`` with ``w_s`` from :func:`state_weights` and, in the row
    convention, ``p_is = P_II[i, s]`` (the probability of moving from ``i`` into ``s``: ``s``'s
    predecessors; for the grid domains ``P_II`` is symmetric so this equals the successor form).

    Args:
        lm: the LMDP (interior dynamics ``P_II``).
        D: ``(n_interior, k)`` library.
        Z: ``(n_interior, n_interior)`` basis of singleton tasks indexed by interior state; default the
            full basis of a shadow-boundary ``lm`` (goal at the shadow of each interior state).

    Returns:
        ``g`` of shape ``(n_interior,)``.
    """
    D = np.asarray(D, dtype=np.float64)
    if D.ndim != 2 or D.shape[0] != lm.n_interior:
        raise ValueError(f"D must have shape (n_interior={lm.n_interior}, k), got {D.shape}")
    if Z is None:
        if not lm.has_shadow_boundaries:
            raise ValueError(
                f"{lm.name} has no shadow boundaries, so singleton tasks are not indexed by interior state: "
                "pass Z (n_interior, n_interior) explicitly"
            )
        Z = TaskBasis.from_lmdp(lm, np.arange(lm.n_interior)).Z
    Z = np.asarray(Z, dtype=np.float64)
    if Z.shape != (lm.n_interior, lm.n_interior):
        raise ValueError(f"Z must have shape ({lm.n_interior}, {lm.n_interior}), got {Z.shape}")
    W = state_weights(D, Z)  # (n_interior, k)
    P = sp.coo_matrix(lm.P_II)
    d2 = np.sum((W[P.row] - W[P.col]) ** 2, axis=1)
    return np.bincount(P.col, weights=P.data * d2, minlength=lm.n_interior)


def betweenness(lm: LMDP, *, normalized: bool = True) -> np.ndarray:
    """Betweenness centrality of the interior transition graph (Sec. 5.3, after Simsek & Barto).

    The directed graph has an edge ``i -> j`` for every ``P_II[i, j] > 0`` with ``i != j``; the score of
    ``s`` counts the shortest (fewest-transitions) paths between all state pairs that pass through ``s``
    (``networkx.betweenness_centrality``).

    Returns:
        ``b`` of shape ``(n_interior,)``.
    """
    P = sp.coo_matrix(lm.P_II)
    keep = (P.row != P.col) & (P.data > 0)
    G = nx.DiGraph()
    G.add_nodes_from(range(lm.n_interior))
    G.add_edges_from(zip(P.row[keep].tolist(), P.col[keep].tolist(), strict=True))
    b = nx.betweenness_centrality(G, normalized=normalized)
    return np.array([b[i] for i in range(lm.n_interior)])


def orthogonality(D: ArrayLike, *, normalise: bool = True) -> np.ndarray:
    """Diagonal dominance of ``D^T D`` (Fig 4.4): ``d_i = G_ii / sum_j G_ji`` with ``G = D^T D``.

    Args:
        D: ``(n, k)`` low-rank factor (the thesis' ``W in R^{N x N_t}``, i.e. the NMF data matrix).
        normalise: scale columns to unit L2 norm first (default), so ``G`` is the cosine-similarity
            matrix and ``d`` does not depend on NMF's arbitrary split of scale between ``D`` and ``W``.

    Returns:
        ``d`` of shape ``(k,)``, each in ``(0, 1]`` (1 for mutually orthogonal columns); Fig 4.4 reports its
        mean and median.
    """
    D = check_nonneg_matrix(D, "D")
    if normalise:
        norms = np.linalg.norm(D, axis=0)
        if np.any(norms == 0):
            raise ValueError(f"D column {int(np.flatnonzero(norms == 0)[0])} is all zero")
        D = D / norms
    G = D.T @ D
    return np.diag(G) / G.sum(axis=0)
