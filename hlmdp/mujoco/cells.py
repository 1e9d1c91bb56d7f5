"""The cell space: a compiled model on its grid, built once per graph.

A :class:`CellSpace` holds everything that follows from a scene's compiled model and its
:class:`~hlmdp.mujoco.grid.GridSettings` alone: the :class:`~hlmdp.mujoco.grid.Grid`, which cells are
blocked by walls, the interior state of every free cell (``index``, ``flat``, ``n``), the start boxes the
sampler draws from, and :meth:`CellSpace.locate`, the map from true positions to interior states. The
sampler, the graph, the cache and the executors all take the one space instead of rebuilding its parts.

The space's coordinates are the grid's dimensions, one per ``qpos`` entry today; every method works on
``(E, d)`` points of those coordinates (wrapping where the grid wraps, flagging points beyond a limited
dimension as ``outside``), so further dimensions beside ``qpos`` would enter as more grid dimensions.

:func:`cell_space` is the per-process cache a sampling worker goes through, so it compiles a scene once
however many chunks it samples.
"""

from __future__ import annotations

import functools
from functools import cached_property

import mujoco
import numpy as np

from hlmdp.mujoco.grid import Grid, GridSettings
from hlmdp.mujoco.mjcf import compile_xml

__all__ = ["CellSpace", "blocked_cells", "cell_space", "check_model", "wall_boxes"]


def check_model(model: mujoco.MjModel, settings: GridSettings) -> None:
    """``ValueError`` unless the model fits the grid: hinge/slide joints only, one grid dimension per
    ``qpos`` entry, and at least one actuator, each with a control range."""
    d = len(settings.cells)
    if model.nq != d or model.nv != model.nq:
        raise ValueError(
            f"the grid has {d} dimensions but the model has nq={model.nq}, nv={model.nv}; the discretiser "
            f"needs hinge/slide joints only (nq == nv) and one grid dimension per qpos entry"
        )
    allowed = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    bad = [j for j in range(model.njnt) if int(model.jnt_type[j]) not in allowed]
    if bad:
        raise ValueError(
            f"joint {bad[0]} is not a hinge or slide joint; free and ball joints are not supported"
        )
    if model.nu < 1:
        raise ValueError("the model has no actuators: a random-control macro-step needs at least one")
    lim = model.actuator_ctrlrange
    no = np.flatnonzero(~(lim[:, 0] < lim[:, 1]))
    if no.size:
        raise ValueError(
            f'actuator {int(no[0])} has no control range; set ctrlrange="lo hi" ctrllimited="true" in the XML'
        )


def wall_boxes(model: mujoco.MjModel) -> np.ndarray:
    """``(k, 4)`` xy footprints ``(cx, cy, hx, hy)`` of the box geoms named ``wall*`` (unrotated, in the
    worldbody: ``ValueError`` otherwise)."""
    out = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if not name.startswith("wall") or int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_BOX):
            continue
        if model.geom_bodyid[g] != 0 or not np.allclose(np.abs(model.geom_quat[g]), [1, 0, 0, 0]):
            raise ValueError(f"wall geom {name!r} must be an unrotated box in the worldbody")
        out.append([*model.geom_pos[g, :2], *model.geom_size[g, :2]])
    return np.array(out, dtype=np.float64).reshape(-1, 4)


def blocked_cells(model: mujoco.MjModel, grid: Grid) -> np.ndarray:
    """``(n_all,)`` bool: cell centres inside a wall's xy footprint (:func:`wall_boxes`)."""
    if grid.d != 2:
        raise ValueError(f"walls=True needs a 2-D (x, y) grid, got {grid.d} dimensions")
    centres = grid.centre(grid.unflat(np.arange(grid.n_all)))
    blocked = np.zeros(grid.n_all, dtype=bool)
    for cx, cy, hx, hy in wall_boxes(model):
        blocked |= np.all(np.abs(centres - (cx, cy)) < (hx, hy), axis=1)
    return blocked


class CellSpace:
    """A compiled model on its grid: the free cells, their interior states and the map from positions.

    Args:
        model: the compiled ``mujoco.MjModel`` (checked to fit the grid, :func:`check_model`).
        settings: the :class:`~hlmdp.mujoco.grid.GridSettings`.

    Attributes:
        model, settings: as given.
        grid: the :class:`~hlmdp.mujoco.grid.Grid`.
        blocked: ``(n_all,)`` bool, cells blocked by walls (``settings.walls``).
        index: ``(n_all,)`` interior state of every grid cell (-1 for a blocked cell).
        flat: ``(n,)`` flat grid index of each interior state (row-major order of the free cells).
        n: number of free cells (interior states).
    """

    def __init__(self, model: mujoco.MjModel, settings: GridSettings) -> None:
        if not isinstance(settings, GridSettings):
            raise TypeError(
                f"settings must be a hlmdp.mujoco.grid.GridSettings, got {type(settings).__name__}"
            )
        check_model(model, settings)
        self.model = model
        self.settings = settings
        self.grid = Grid(settings)
        g = self.grid
        self.blocked = blocked_cells(model, g) if settings.walls else np.zeros(g.n_all, dtype=bool)
        self.flat = np.flatnonzero(~self.blocked)
        self.n = len(self.flat)
        self.index = -np.ones(g.n_all, dtype=np.int64)
        self.index[self.flat] = np.arange(self.n)

    def __repr__(self) -> str:
        return f"CellSpace(cells={tuple(self.settings.cells)}, free={self.n})"

    @property
    def d(self) -> int:
        """Grid dimensions."""
        return self.grid.d

    @cached_property
    def free(self) -> np.ndarray:
        """``cells``-shaped bool mask of free cells."""
        return (self.index >= 0).reshape(tuple(self.grid.cells))

    @cached_property
    def multi(self) -> np.ndarray:
        """``(n, d)`` grid multi-indices of the interior states."""
        return self.grid.unflat(self.flat)

    @cached_property
    def centres(self) -> np.ndarray:
        """``(n, d)`` cell centres of the interior states."""
        return self.grid.centre(self.multi)

    def corners(self) -> np.ndarray:
        """``(n, 2**d, d)`` corner points of the free cells (what a region's ``cell_mask`` decides on)."""
        return self.grid.corners(self.multi)

    @cached_property
    def _start_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        g, margin = self.grid, self.settings.margin
        multi, n = self.multi, self.n
        shrink_lo, shrink_hi = np.zeros((n, g.d)), np.zeros((n, g.d))
        for k in range(g.d):
            for sgn, shrink in ((-1, shrink_lo), (1, shrink_hi)):
                nb = multi.copy()
                nb[:, k] += sgn
                if g.wrap[k]:
                    nb[:, k] %= g.cells[k]
                    off = np.zeros(n, dtype=bool)
                else:
                    off = (nb[:, k] < 0) | (nb[:, k] >= g.cells[k])
                nb = np.clip(nb, 0, g.cells - 1)
                shrink[:, k] = off | self.blocked[g.flat(nb)]
        lo_c = g.cell_lo(multi)
        return lo_c + margin * shrink_lo, lo_c + g.width - margin * shrink_hi

    @property
    def box_lo(self) -> np.ndarray:
        """``(n, d)`` lower corner of each free cell's start box (``margin`` in from faces next to blocked
        or outer cells)."""
        return self._start_boxes[0]

    @property
    def box_hi(self) -> np.ndarray:
        """``(n, d)`` upper corner of each free cell's start box."""
        return self._start_boxes[1]

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interior states of points ``x`` ``(E, d)``: ``(cell, in_wall, outside)``, each ``(E,)``.

        A point in a blocked cell (soft contacts let the mass sink into a wall band) goes to the nearest
        free cell and is flagged ``in_wall``; a point beyond a limited dimension's bounds is clipped to the
        edge cell and flagged ``outside``.
        """
        x = np.atleast_2d(x)
        multi, outside = self.grid.multi(x)
        cell = self.index[self.grid.flat(multi)]
        in_wall = cell < 0
        if in_wall.any():
            k = np.flatnonzero(in_wall)
            cell[k] = self._nearest_free(multi[k], x[k])
        return cell, in_wall, outside

    def _nearest_free(self, multi: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Interior states nearest the points ``x`` ``(k, d)`` that lie in blocked cells ``multi`` ``(k, d)``.

        First among the ``3**d`` neighbouring cells (distance from the point to the cell's box, in cell
        widths); a point deep inside a thick wall, with no free neighbour, goes to the nearest free centre.
        """
        grid, index = self.grid, self.index
        offs = np.array(np.meshgrid(*[[-1, 0, 1]] * grid.d, indexing="ij")).reshape(grid.d, -1).T
        cand = multi[:, None, :] + offs[None]  # (k, 3**d, d), unwrapped
        wrapped = np.where(grid.wrap, np.mod(cand, grid.cells), cand)
        ok = np.all((wrapped >= 0) & (wrapped < grid.cells), axis=2)
        flat = np.where(
            ok, grid.flat(np.clip(wrapped, 0, grid.cells - 1).reshape(-1, grid.d)).reshape(ok.shape), 0
        )
        ok &= index[flat] >= 0
        lo = grid.cell_lo(cand)
        p = grid.lo + np.where(grid.wrap, np.mod(x - grid.lo, grid.hi - grid.lo), x - grid.lo)
        gap = np.maximum(np.maximum(lo - p[:, None, :], p[:, None, :] - (lo + grid.width)), 0)
        dist = np.where(ok, np.linalg.norm(gap / grid.width, axis=2), np.inf)
        best = np.argmin(dist, axis=1)
        rows = np.arange(len(x))
        found = np.isfinite(dist[rows, best])
        cell = np.where(found, index[flat[rows, best]], -1)
        if not found.all():
            centres = grid.centre(grid.unflat(self.flat))
            dd = np.linalg.norm(grid.delta(x[~found, None, :], centres[None]) / grid.width, axis=2)
            cell[~found] = self.index[self.flat[np.argmin(dd, axis=1)]]
        return cell


@functools.lru_cache(maxsize=4)
def cell_space(xml: str, settings: GridSettings) -> CellSpace:
    """The :class:`CellSpace` of an XML on the settings' grid, cached per process: a sampling worker
    compiles a scene once however many chunks it samples (a build in this process passes its own space)."""
    return CellSpace(compile_xml(xml), settings)
