"""The grid of cells over a scene's joint space and the discretisation settings that define it.

A scene's ``qpos`` (slide positions, hinge angles) is cut into a row-major grid of cells; unlimited hinges
wrap. :class:`GridSettings` holds the grid and the macro-step (all of it enters the graph's cache key) and
:class:`Grid` maps points to cells and back (the geometry only: which cells are free, and the interior
states of the free ones, are the :class:`hlmdp.mujoco.cells.CellSpace` of a model on the grid).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from hlmdp.utils import check_count

__all__ = ["Grid", "GridSettings"]


@dataclass(frozen=True)
class GridSettings:
    """Discretisation settings (all of them enter the cache key).

    Attributes:
        cells: ``(d,)`` cells per ``qpos`` dimension (``d`` must equal the model's ``nq``).
        lo, hi: ``(d,)`` grid bounds.
        wrap: ``(d,)`` True for an unlimited hinge (``hi - lo`` is its period); default all False.
        hold: physics steps a sampled control is held (>= 1).
        brake: zero-control physics steps after the hold (>= 0).
        samples: sampled macro-steps per cell, ``M`` (>= 1).
        margin: start points keep this distance from blocked and outer (non-wrapping) cell faces.
        walls: True: cells whose centre lies inside a world box geom named ``wall*`` are blocked (2-D
            slide scenes only, walls axis-aligned).
        alpha: shadow-boundary weight (appendix A.1).
        cost: interior state cost, ``q_I = exp(-cost)``.
        seed: seed of the sampled starts and controls (see :data:`hlmdp.mujoco.sampling.RNG_SCHEME`).
        chunk: free cells per sampling chunk (the unit of parallel work; chunk ``k`` draws its starts
            and controls from ``SeedSequence(seed, spawn_key=(k,))``, so the graph depends on the
            chunk size but never on the backend or worker count).
        phase: False (a rest-state graph): the cells cut ``qpos`` and every macro-step brakes to rest.
            True (a phase-space graph): the cells cut ``(qpos, qvel)`` (``2 nq`` dimensions, the
            velocities last, never wrapping), a start is drawn in the whole cell (moving), and a
            macro-step holds its control without braking (``brake`` must be 0). A landing beyond a
            velocity bound is clipped to the edge cell, as a landing beyond a joint limit is (and counted
            in the report's ``landings_outside``): the graph stays closed, so every cell keeps a
            successor and the average-cost problem (:mod:`hlmdp.solvers.average_cost`) has no exits.
        warp: None (uniform cells) or ``(d,)`` exponents ``g >= 1``, one per dimension: cells denser about
            ``focus`` where the task needs resolution (the upright balance of a swing-up, a fixed target).
            The rule: cells are uniform in ``u`` in ``[-1, 1]`` and a point is ``x = focus + h * sign(u)
            |u|**g``, ``h = hi - focus`` above the focus and ``focus - lo`` below; so with ``c`` cells the
            cells at the focus are ``(2 / c)**(g - 1)`` times and those at the bounds about ``g`` times the
            uniform width (``g = 1``: uniform on either side of the focus). An odd ``c`` puts a cell centre
            on the focus. Not with ``walls``.
        focus: ``(d,)`` the point the warp is dense about (default the origin; inside ``(lo, hi)`` in every
            warped dimension).
    """

    cells: tuple[int, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    wrap: tuple[bool, ...] | None = None
    hold: int = 10
    brake: int = 15
    samples: int = 64
    margin: float = 0.0
    walls: bool = False
    alpha: float = 0.1
    cost: float = 0.1
    seed: int = 0
    chunk: int = 64
    phase: bool = False
    warp: tuple[float, ...] | None = None
    focus: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        cells, lo, hi, wrap = self._grid_fields()
        self._check_warp(cells, lo, hi)
        for name, least in (("hold", 1), ("brake", 0), ("samples", 1), ("chunk", 1)):
            self._set(name, check_count(name, getattr(self, name), least))
        for name in ("alpha", "cost", "margin"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float | np.number)
                or not np.isfinite(value)
            ):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if not self.alpha > 0:
            raise ValueError(f"alpha must be > 0 (shadow exits need positive probability), got {self.alpha}")
        if not self.cost >= 0:
            raise ValueError(f"cost must be >= 0 (r_I = -cost <= 0), got {self.cost}")
        for name, value in (("cells", cells), ("lo", lo), ("hi", hi), ("wrap", wrap)):
            self._set(name, value)
        # a uniform grid's narrowest cell by arithmetic: a policy build constructs one Grid, not two
        widths = (np.array(hi, dtype=np.float64) - np.array(lo, dtype=np.float64)) / np.array(cells)
        if self.warp is None:
            self._check_margin(cells, lo, hi, widths)
        else:
            smallest = Grid(self).smallest_width()
            if not 0 <= self.margin < smallest / 2:
                raise ValueError(
                    f"margin must be in [0, half the smallest cell = {smallest / 2:.4g}), got {self.margin}"
                )
        self._set("margin", float(self.margin))
        self._set("alpha", float(self.alpha))
        self._set("cost", float(self.cost))
        self._set("walls", bool(self.walls))
        self._set("seed", check_count("seed", self.seed, 0))
        if not isinstance(self.phase, bool | np.bool_):
            raise TypeError(f"phase must be a bool, got {self.phase!r}")
        self._set("phase", bool(self.phase))
        if self.phase and self.brake != 0:
            raise ValueError(
                f"a phase-space graph holds its control without braking: brake must be 0, got {self.brake}"
            )
        if self.phase and (len(cells) % 2 or any(wrap[len(cells) // 2 :])):
            raise ValueError(
                f"phase=True needs cells for qpos then qvel (an even count, got {len(cells)}) and no wrapping "
                f"velocity dimension (wrap {wrap})"
            )

    def _check_margin(
        self, cells: tuple[int, ...], lo: tuple[float, ...], hi: tuple[float, ...], width: np.ndarray
    ) -> None:
        """``margin`` in ``[0, half the smallest cell)``; a grid too fine for it names the most cells each
        dimension allows (a cell must be wider than ``2 * margin``, or no start box is left)."""
        if self.margin < 0:
            raise ValueError(f"margin must be >= 0, got {self.margin}")
        if self.margin < width.min() / 2:
            return
        most = [max(1, math.ceil((h - l_) / (2 * self.margin)) - 1) for l_, h in zip(lo, hi, strict=True)]
        too = [k for k in range(len(cells)) if cells[k] > most[k]]
        if not too:  # margin itself at least half of every cell (e.g. most = cells = 1)
            raise ValueError(
                f"margin must be in [0, half the smallest cell = {width.min() / 2:.4g}), got {self.margin}"
            )
        raise ValueError(
            f"cells={cells} is too fine for the start margin {self.margin:g}: at most {tuple(most)} cells per "
            f"dimension (margin must be in [0, half the smallest cell = {width.min() / 2:.4g})), or a smaller margin"
        )

    def _check_warp(self, cells: tuple[int, ...], lo: tuple[float, ...], hi: tuple[float, ...]) -> None:
        """``warp`` (``g >= 1`` per dimension) and ``focus`` (inside the warped dimensions) as tuples, or
        both None; ``ValueError`` otherwise."""
        d = len(cells)
        if self.warp is None:
            if self.focus is not None:
                raise ValueError("focus is the centre of a warp: give warp too (or neither)")
            return
        try:
            warp = tuple(float(g) for g in np.atleast_1d(self.warp))
            focus = (0.0,) * d if self.focus is None else tuple(float(f) for f in np.atleast_1d(self.focus))
        except (TypeError, ValueError) as err:
            raise TypeError(f"warp and focus must be sequences of numbers: {err}") from None
        if len(warp) != d or len(focus) != d:
            raise ValueError(
                f"warp and focus need one entry per dimension ({d}), got {len(warp)}, {len(focus)}"
            )
        if not all(np.isfinite(g) and g >= 1 for g in warp):
            raise ValueError(f"warp exponents must be finite and >= 1 (1: uniform), got {warp}")
        bad = [k for k in range(d) if warp[k] != 1 and not lo[k] < focus[k] < hi[k]]
        if bad:
            k = bad[0]
            raise ValueError(
                f"dimension {k}: the focus {focus[k]} must lie inside (lo, hi) = ({lo[k]}, {hi[k]})"
            )
        if self.walls:
            raise ValueError("warp is for grids without walls (the wall tests assume uniform cells)")
        self._set("warp", warp)
        self._set("focus", focus)

    def _set(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)  # normalising the fields of a frozen dataclass

    def _grid_fields(self) -> tuple[tuple[int, ...], tuple[float, ...], tuple[float, ...], tuple[bool, ...]]:
        """``cells``, ``lo``, ``hi``, ``wrap`` as tuples of one entry per dimension, checked."""
        raw = list(np.atleast_1d(np.asarray(self.cells, dtype=object)))
        bad = [c for c in raw if isinstance(c, bool | np.bool_) or not isinstance(c, int | np.integer)]
        if bad or not raw:
            raise TypeError(
                f"cells must be a non-empty sequence of integers such as (24, 24), got {self.cells!r}"
            )
        cells = tuple(int(c) for c in raw)
        try:
            lo = tuple(float(x) for x in np.atleast_1d(self.lo))
            hi = tuple(float(x) for x in np.atleast_1d(self.hi))
        except (TypeError, ValueError) as err:
            raise TypeError(f"lo and hi must be sequences of numbers: {err}") from None
        d = len(cells)
        wrap = (
            (False,) * d if self.wrap is None else tuple(np.atleast_1d(np.asarray(self.wrap, dtype=object)))
        )
        if not all(isinstance(w, bool | np.bool_) for w in wrap):
            raise TypeError(f"wrap must be a sequence of bools (True: an unlimited hinge), got {self.wrap!r}")
        wrap = tuple(bool(w) for w in wrap)
        if not (len(lo) == len(hi) == len(wrap) == d):
            raise ValueError(
                f"cells, lo, hi and wrap need one entry per dimension: got {d}, {len(lo)}, {len(hi)}, {len(wrap)}"
            )
        if any(c < 1 for c in cells):
            raise ValueError(f"cells must all be >= 1, got {cells}")
        bad = [k for k in range(d) if not (np.isfinite(lo[k]) and np.isfinite(hi[k]) and lo[k] < hi[k])]
        if bad:
            k = bad[0]
            raise ValueError(f"dimension {k}: need finite lo < hi, got lo={lo[k]}, hi={hi[k]}")
        return cells, lo, hi, wrap

    def as_dict(self) -> dict:
        """The settings as a dict (the cache key's); ``phase``, ``warp`` and ``focus`` only when set, so a
        uniform rest-state graph keeps the key it had before phase-space graphs and warps existed."""
        out = dataclasses.asdict(self)
        for name in ("phase", "warp", "focus"):  # defaults: not in the key
            if not out[name]:
                del out[name]
        return out

    @property
    def nq(self) -> int:
        """``qpos`` dimensions of the grid (half of them in a phase-space graph)."""
        return len(self.cells) // 2 if self.phase else len(self.cells)

    def replace(self, **changes: object) -> GridSettings:
        return dataclasses.replace(self, **changes)


class Grid:
    """Row-major grid of cells over the grid's coordinates: multi-index ``(d,)`` <-> flat index, wrapping
    where asked; uniform cells, or cells warped about a focus (:attr:`GridSettings.warp`).

    Points map to *cell coordinates* ``t`` (:meth:`coord`: cell ``i`` of a dimension is ``i <= t < i + 1``)
    and back (:meth:`point`); every other method goes through them, so a warped grid differs from a
    uniform one in those two maps only (a uniform grid keeps its original arithmetic, bit for bit).
    """

    def __init__(self, settings: GridSettings) -> None:
        self.cells = np.array(settings.cells, dtype=np.int64)
        self.lo = np.array(settings.lo)
        self.hi = np.array(settings.hi)
        self.wrap = np.array(settings.wrap, dtype=bool)
        self.width = (self.hi - self.lo) / self.cells  # the uniform width (nominal on a warped grid)
        self.d = len(self.cells)
        self.n_all = int(np.prod(self.cells))
        self.warp = None if settings.warp is None else np.array(settings.warp, dtype=np.float64)
        self.focus = None if settings.focus is None else np.array(settings.focus, dtype=np.float64)

    def coord(self, x: np.ndarray) -> np.ndarray:
        """``(E, d)`` cell coordinates of points ``(E, d)`` (a warped grid folds wrapping dimensions first)."""
        x = np.asarray(x, dtype=np.float64)
        if self.warp is None:
            return (x - self.lo) / self.width
        period = self.hi - self.lo
        x = np.where(self.wrap, self.lo + np.mod(x - self.lo, period), x)
        h = np.where(x >= self.focus, self.hi - self.focus, self.focus - self.lo)
        s = (x - self.focus) / h
        u = np.sign(s) * np.abs(s) ** (1.0 / self.warp)
        return (u + 1.0) / 2.0 * self.cells

    def point(self, t: np.ndarray) -> np.ndarray:
        """Points of cell coordinates ``t`` (the inverse of :meth:`coord`)."""
        t = np.asarray(t, dtype=np.float64)
        if self.warp is None:
            return self.lo + t * self.width
        u = 2.0 * t / self.cells - 1.0
        s = np.sign(u) * np.abs(u) ** self.warp
        return self.focus + np.where(s >= 0, self.hi - self.focus, self.focus - self.lo) * s

    def edges(self, k: int) -> np.ndarray:
        """``(cells[k] + 1,)`` the cell edges of dimension ``k``."""
        t = np.zeros((self.cells[k] + 1, self.d))
        t[:, k] = np.arange(self.cells[k] + 1)
        return self.point(t)[:, k]

    def smallest_width(self) -> float:
        """The narrowest cell of any dimension."""
        if self.warp is None:
            return float(self.width.min())
        return float(min(np.diff(self.edges(k)).min() for k in range(self.d)))

    def multi(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell multi-indices ``(E, d)`` of points ``(E, d)`` and a ``(E,)`` flag for clipped (outside) points."""
        y = self.coord(x)
        y = np.where(self.wrap, np.mod(y, self.cells), y)
        idx = np.floor(y).astype(np.int64)
        outside = np.any((idx < 0) | (idx >= self.cells), axis=1)
        return np.clip(idx, 0, self.cells - 1), outside

    def flat(self, multi: np.ndarray) -> np.ndarray:
        return np.ravel_multi_index(tuple(np.asarray(multi).T), tuple(self.cells))

    def unflat(self, flat: np.ndarray) -> np.ndarray:
        return np.stack(np.unravel_index(np.asarray(flat), tuple(self.cells)), axis=-1)

    def cell_lo(self, multi: np.ndarray) -> np.ndarray:
        return self.point(multi)

    def cell_width(self, multi: np.ndarray) -> np.ndarray:
        """``(..., d)`` widths of the cells ``multi`` (the uniform width, broadcast, on a uniform grid)."""
        if self.warp is None:
            return np.broadcast_to(self.width, np.shape(multi))
        m = np.asarray(multi)
        return self.point(m + 1) - self.point(m)

    def cell_hi(self, multi: np.ndarray) -> np.ndarray:
        return self.cell_lo(multi) + self.width if self.warp is None else self.point(np.asarray(multi) + 1)

    def centre(self, multi: np.ndarray) -> np.ndarray:
        """Cell centres: the points of cell coordinate ``multi + 0.5`` (on a warped grid not the midpoint
        of the cell's bounds, but the node :meth:`hlmdp.mujoco.graph.CellGraph.interpolated_log_z` uses)."""
        return self.point(np.asarray(multi) + 0.5)

    def corners(self, multi: np.ndarray) -> np.ndarray:
        """``(n, 2**d, d)`` corner points of the cells ``(n, d)``."""
        bits = np.array(np.meshgrid(*[[0, 1]] * self.d, indexing="ij")).reshape(self.d, -1).T
        return self.cell_lo(np.asarray(multi)[:, None, :] + bits[None])

    def delta(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a - b`` with wrapping dimensions taken to the shortest way round."""
        dx = np.asarray(a, dtype=np.float64) - b
        period = self.hi - self.lo
        return np.where(self.wrap, (dx + period / 2) % period - period / 2, dx)
