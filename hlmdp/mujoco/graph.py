"""The cell graph: sampled transition counts turned into an LMDP, plus what is needed to act on it.

``P_II[c, c'] = count(c -> c') / samples`` (row-stochastic by construction); shadow boundaries are added
as in appendix A.1 (:func:`hlmdp.lmdp.with_shadow_boundaries`), so the graph is an :class:`hlmdp.LMDP`
with interior state ``i`` = the ``i``-th free cell in row-major grid order (its
:class:`~hlmdp.mujoco.cells.CellSpace`). :func:`assemble` builds a :class:`CellGraph` from the sampled
chunks, with its build diagnostics.

Counts are accumulated sparsely, one chunk at a time: :func:`count_part` turns a chunk's landings into its
``(cell, next, count)`` triplets and its samples sorted by ``(cell, next)`` (memory bounded by the chunk,
never an ``n x n`` array), and since chunks hold consecutive cell ranges, :func:`assemble` stacks the
triplets into the CSR counts directly. :func:`sample_and_count` does both halves on the worker, so a
cluster returns compact, already-sorted chunks.

On the graph, :meth:`CellGraph.solve` gives a task's :class:`~hlmdp.desirability.Desirability`,
:meth:`CellGraph.interpolated_log_z` reads ``log z`` between cell centres and
:meth:`CellGraph.predicted_steps` the expected macro-steps to a goal.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import scipy.sparse as sp

from hlmdp.desirability import Desirability
from hlmdp.lmdp import LMDP, with_shadow_boundaries
from hlmdp.mujoco.cells import CellSpace, cell_space
from hlmdp.mujoco.grid import Grid, GridSettings
from hlmdp.mujoco.sampling import SampleChunk, check_drift, sample_chunk
from hlmdp.mujoco.scenes import Region
from hlmdp.solvers import hitting_times

__all__ = ["SAMPLE_FIELDS", "CellGraph", "assemble", "cell_lmdp", "count_part", "sample_and_count"]

SAMPLE_FIELDS = ("cell", "next", "start", "end", "ctrl")


class CellGraph:
    """A sampled cell graph: the LMDP plus what is needed to act on it in the simulator.

    Attributes:
        space: the :class:`~hlmdp.mujoco.cells.CellSpace` (the compiled model on its grid; ``model``,
            ``settings``, ``grid``, ``index``, ``flat``, ``free`` and ``centres`` read through to it).
        lmdp: the shadow-boundary :class:`hlmdp.LMDP`; interior state ``i`` is free cell ``flat[i]``.
        counts: ``(n, n)`` CSR sampled transition counts (each row sums to ``settings.samples``).
        samples: dict of arrays over all ``n * samples`` macro-steps, sorted by (cell, next): ``cell``,
            ``next`` ``(N,)`` interior indices, ``start``, ``end`` ``(N, d)`` qpos, ``ctrl`` ``(N, nu)``.
        report: build diagnostics (cells, unreached, landings in walls, successors, self-loop share, drift, ...).
        key: cache key (hex); xml: the sampling model's XML; name: scene name; from_cache: loaded from disk.
    """

    def __init__(
        self,
        *,
        space: CellSpace,
        lmdp: LMDP,
        counts: sp.csr_matrix,
        samples: dict[str, np.ndarray],
        report: dict[str, Any],
        key: str,
        xml: str,
        name: str,
        from_cache: bool = False,
    ) -> None:
        self.space = space
        self.lmdp = lmdp
        self.counts = counts.tocsr()
        self.samples = samples
        self.report = report
        self.key = key
        self.xml = xml
        self.name = name
        self.from_cache = from_cache
        # (cell, next) -> [start, stop) into samples; the samples are sorted by this pair.
        self._pair = samples["cell"].astype(np.int64) * self.n + samples["next"]
        self.cell_start = np.searchsorted(samples["cell"], np.arange(self.n + 1))

    def __repr__(self) -> str:
        return f"CellGraph({self.name!r}, cells={self.n}, key={self.key[:12]}, from_cache={self.from_cache})"

    @property
    def n(self) -> int:
        return self.space.n

    @property
    def model(self) -> mujoco.MjModel:
        return self.space.model

    @property
    def settings(self) -> GridSettings:
        return self.space.settings

    @property
    def grid(self) -> Grid:
        return self.space.grid

    @property
    def index(self) -> np.ndarray:
        return self.space.index

    @property
    def flat(self) -> np.ndarray:
        return self.space.flat

    @property
    def free(self) -> np.ndarray:
        """``cells``-shaped bool mask of free cells."""
        return self.space.free

    @property
    def centres(self) -> np.ndarray:
        """``(n, d)`` cell centres of the interior states."""
        return self.space.centres

    def group(self, cell: np.ndarray, nxt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``[start, stop)`` sample ranges of the pairs ``(cell, nxt)`` (``(E,)`` each)."""
        key = np.asarray(cell, dtype=np.int64) * self.n + np.asarray(nxt, dtype=np.int64)
        return np.searchsorted(self._pair, key, "left"), np.searchsorted(self._pair, key, "right")

    def locate(self, qpos: np.ndarray) -> np.ndarray:
        """``(E,)`` interior state of each true ``(E, nq)`` position (wall landings -> nearest free cell);
        ``ValueError`` naming the first row with a NaN or inf (no cell holds it)."""
        q = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
        bad = np.flatnonzero(~np.isfinite(q).all(axis=1))
        if bad.size:
            raise ValueError(f"qpos must be finite: row {bad[0]} is {q[bad[0]].tolist()}")
        return self.space.locate(q)[0]

    # ------------------------------------------------------------------------------------- tasks
    def region_cells(self, region: Region) -> np.ndarray:
        """Interior states of the cells a region can contain a point of (decided on the cell's corners)."""
        cells = np.flatnonzero(region.cell_mask(self.model, self.space.corners()))
        if cells.size == 0:
            raise ValueError(
                f"region {getattr(region, 'label', region)!r} covers no free cell of {self.name}"
            )
        return cells

    def region_goal(self, region: Region) -> np.ndarray:
        """Task ``q_B`` ``(n_boundary,)``: goals at the shadows of :meth:`region_cells`."""
        return self.lmdp.goal(self.region_cells(region))

    def solve(self, region_or_goal: Region | np.ndarray, *, method: str = "direct") -> Desirability:
        """The :class:`~hlmdp.desirability.Desirability` of a goal region (its :meth:`region_goal`) or of a
        task ``q_B`` ``(n_boundary,)``; in log space where ``z`` underflows (:meth:`Desirability.solve`)."""
        if isinstance(region_or_goal, np.ndarray | list | tuple):
            q_B = np.asarray(region_or_goal, dtype=np.float64)
        else:
            q_B = self.region_goal(region_or_goal)
        return Desirability.solve(self.lmdp, q_B, method=method)

    def interpolated_log_z(self, log_z: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        """``(E,)`` multilinear interpolation of ``log z`` over the cell centres at ``(E, d)`` points.

        ``log_z`` is ``(n,)`` or ``(n_states,)`` (the interior part is used). Wrapping dimensions wrap;
        beyond the outer centres the value is clamped to the edge cell; blocked cells and ``-inf``
        (unreachable) take the lowest finite ``log z``, so a landing next to a wall ranks low but stays
        comparable. (:meth:`log_z_field` and :meth:`interpolate`, for many calls on one ``log z``.)
        """
        return self.interpolate(self.log_z_field(log_z), qpos)

    def log_z_field(self, log_z: np.ndarray) -> np.ndarray:
        """``(n_all,)`` ``log z`` on every grid cell, what :meth:`interpolate` reads: blocked cells and
        ``-inf`` take the lowest finite value (0 if there is none)."""
        lz = np.asarray(log_z, dtype=np.float64)[: self.n]
        finite = np.isfinite(lz)
        floor = float(lz[finite].min()) if finite.any() else 0.0
        full = np.full(self.grid.n_all, floor)
        full[self.flat] = np.where(finite, lz, floor)
        return full

    def interpolate(self, field: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``(E,)`` multilinear interpolation of a ``(n_all,)`` per-cell ``field`` over the cell centres at
        ``(E, d)`` points (in cell coordinates, so a warped grid interpolates in its own coordinates)."""
        gr = self.grid
        q = np.atleast_2d(np.asarray(x, dtype=np.float64))[:, : gr.d]
        y = gr.coord(q) - 0.5  # cell centres are at cell coordinates i + 0.5
        i0 = np.floor(y).astype(np.int64)
        f = y - i0
        out = np.zeros(len(q))
        for corner in range(2**gr.d):
            bit = (corner >> np.arange(gr.d)) & 1
            idx = i0 + bit
            idx = np.where(gr.wrap, np.mod(idx, gr.cells), np.clip(idx, 0, gr.cells - 1))
            out += np.prod(np.where(bit, f, 1.0 - f), axis=1) * field[gr.flat(idx)]
        return out

    def predicted_steps(
        self, task: Desirability | None, goal_cells: np.ndarray, from_cells: np.ndarray
    ) -> np.ndarray:
        """The graph's expected macro-steps to first enter ``goal_cells`` from each of ``from_cells``.

        Under the controlled dynamics of ``task`` (interior part, renormalised:
        :attr:`Desirability.interior_controlled`), or under the passive ``P_II = counts / samples`` when
        ``task`` is None (the random baseline). Goal cells give 0.
        """
        n = self.n
        goal = np.zeros(n, dtype=bool)
        goal[np.asarray(goal_cells)] = True
        if task is None:
            D = (self.counts / self.settings.samples).tocsr()
        else:
            D = task.interior_controlled
        order = np.concatenate([np.flatnonzero(~goal), np.flatnonzero(goal)])
        Dp = D[order][:, order]
        t_ng = hitting_times(Dp, int((~goal).sum()))
        t = np.zeros(n)
        t[order[: len(t_ng)]] = t_ng
        return t[np.asarray(from_cells)]


def cell_lmdp(counts: sp.csr_matrix, space: CellSpace, name: str) -> LMDP:
    """The shadow-boundary LMDP (appendix A.1) of sampled counts: ``P_II = counts / samples``."""
    settings, grid = space.settings, space.grid
    P_II = sp.diags(1.0 / settings.samples * np.ones(counts.shape[0])) @ counts
    meta = {
        "scene": name,
        "grid_shape": tuple(int(c) for c in grid.cells),
        "free": space.free,
        "lo": grid.lo,
        "width": grid.width,
    }
    return with_shadow_boundaries(
        P_II, alpha=settings.alpha, cost=settings.cost, coords=space.multi, name=name, meta=meta
    )


def count_part(part: dict[str, Any], *, first: int, space: CellSpace) -> dict[str, Any]:
    """One sampled chunk (cells ``first, first + 1, ...``) as sparse counts and sorted samples.

    The landings are located (:meth:`~hlmdp.mujoco.cells.CellSpace.locate`), the chunk's samples sorted by
    ``(cell, next)`` and the counts of each distinct pair kept as triplets ``rows``, ``cols``, ``vals``
    (sorted, no duplicates); memory is linear in the chunk's samples. A part that is already counted is
    returned as it is.

    Returns:
        the samples (``cell``, ``next``, ``start``, ``end``, ``ctrl``, sorted), ``rows``, ``cols``
        ``(k,)`` int64 and ``vals`` ``(k,)`` float64 counts, ``in_wall`` and ``outside`` (landing counts),
        and the part's ``drift`` and ``steps``.
    """
    if "rows" in part:
        return part
    M, n = space.settings.samples, space.n
    m, rem = divmod(len(part["start"]), M)
    if rem or not 0 <= first <= first + m <= n:
        raise ValueError(f"part of {len(part['start'])} samples does not fit cells [{first}, {n}) x {M}")
    cell = np.repeat(np.arange(first, first + m), M)
    nxt, in_wall, outside = space.locate(part["end"])
    order = np.lexsort((nxt, cell))  # stable: ties keep the sampling order
    cell, nxt = cell[order], nxt[order]
    pairs, vals = np.unique(cell.astype(np.int64) * n + nxt, return_counts=True)
    return {
        "cell": cell.astype(np.int32),
        "next": nxt.astype(np.int32),
        "start": part["start"][order],
        "end": part["end"][order],
        "ctrl": part["ctrl"][order],
        "rows": pairs // n,
        "cols": pairs % n,
        "vals": vals.astype(np.float64),
        "in_wall": int(in_wall.sum()),
        "outside": int(outside.sum()),
        "drift": part["drift"],
        "steps": int(part["steps"]),
    }


def sample_and_count(chunk: SampleChunk, space: CellSpace | None = None) -> dict[str, Any]:
    """:func:`~hlmdp.mujoco.sampling.sample_chunk` then :func:`count_part`, in the worker (a pure work
    function for :func:`hlmdp.parallel.map`: the same result, bit for bit, on every backend). ``space``:
    the chunk's cell space when the caller holds it, else the worker's own."""
    space = cell_space(chunk.xml, chunk.settings) if space is None else space
    return count_part(sample_chunk(chunk, space), first=chunk.start, space=space)


def assemble(parts: list[dict[str, Any]], *, space: CellSpace, xml: str, name: str, key: str) -> CellGraph:
    """The :class:`CellGraph` of sampled chunks in chunk order (raw
    :func:`hlmdp.mujoco.sampling.sample_chunk` results or :func:`count_part` ones); ``report`` holds the
    graph's diagnostics (the caller adds timings and where it ran).

    The chunks cover consecutive cell ranges, so the sparse sum of their counts is the concatenation of
    their sorted triplets, and the concatenation of their sorted samples is the global sort by
    ``(cell, next)``: no ``n x n`` array and no global sort.
    """
    settings = space.settings
    n, M = space.n, settings.samples
    counted, first = [], 0
    for p in parts:
        c = count_part(p, first=first, space=space)
        first += len(c["cell"]) // M
        counted.append(c)
    if first != n:
        raise ValueError(f"the parts cover {first} cells, the grid has {n} free cells")
    rows, cols, vals = (np.concatenate([c[k] for c in counted]) for k in ("rows", "cols", "vals"))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    counts = sp.csr_matrix((vals, cols, indptr), shape=(n, n))
    counts.has_sorted_indices = True  # triplets are sorted by (row, col) without duplicates
    counts.has_canonical_format = True
    samples = {k: np.concatenate([c[k] for c in counted]) for k in SAMPLE_FIELDS}
    drift = np.concatenate([c["drift"] for c in counted])
    report = {
        **_graph_report(counts, space),
        "landings_in_walls": int(sum(c["in_wall"] for c in counted)),
        "landings_outside": int(sum(c["outside"] for c in counted)),
        "drift_max_cells": check_drift(drift, name, settings),
        "drift_p99_cells": float(np.percentile(drift, 99)),
        "drift_samples": len(drift),
        "physics_steps": int(sum(c["steps"] for c in counted)),
        "chunks": len(parts),
        "mujoco": mujoco.__version__,
    }
    lm = cell_lmdp(counts, space, name)
    return CellGraph(
        space=space, lmdp=lm, counts=counts, samples=samples, report=report, key=key, xml=xml, name=name
    )


def _graph_report(counts: sp.csr_matrix, space: CellSpace) -> dict[str, Any]:
    """Cells, blocked cells, unreached cells (no incoming edge), successors and self-loop share."""
    M = space.settings.samples
    P_diag = counts.diagonal() / M
    offdiag = counts - sp.diags(counts.diagonal())
    offdiag.eliminate_zeros()
    incoming = np.asarray((offdiag > 0).sum(axis=0)).ravel()
    succ = np.diff(counts.indptr)
    return {
        "cells": counts.shape[0],
        "grid_cells": space.grid.n_all,
        "blocked_cells": space.grid.n_all - space.n,
        "samples_per_cell": M,
        "unreached": int((incoming == 0).sum()),
        "unreached_cells": np.flatnonzero(incoming == 0)[:50].tolist(),
        "successors_mean": float(succ.mean()),
        "successors_max": int(succ.max()),
        "self_loop_share": float(P_diag.mean()),
    }
