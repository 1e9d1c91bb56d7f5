"""Connected regions of the interior (graph-Voronoi cells around farthest-point landmarks): the tasks of
:meth:`hlmdp.tasks.TaskBasis.from_regions`, an ``O(n L)`` basis for subtask discovery on graphs where the
``n x n`` singleton basis does not fit."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from numpy.typing import ArrayLike

from hlmdp.lmdp import LMDP
from hlmdp.utils import as_generator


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


def _regions_from_labels(lm: LMDP, labels: ArrayLike) -> Regions:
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


def as_regions(
    lm: LMDP, regions: int | Regions | ArrayLike, *, seed: int | np.random.Generator | None = None
) -> Regions:
    """``regions`` as :class:`Regions`: a count (:func:`region_partition` with ``seed``), a :class:`Regions`
    (as it is), or ``(n_interior,)`` integer labels ``0..L-1``."""
    if isinstance(regions, Regions):
        return regions
    if isinstance(regions, int | np.integer) and not isinstance(regions, bool):
        return region_partition(lm, int(regions), seed=seed)
    return _regions_from_labels(lm, regions)
