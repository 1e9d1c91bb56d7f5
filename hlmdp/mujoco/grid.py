"""The grid of cells over a scene's joint space and the discretisation settings that define it.

A scene's ``qpos`` (slide positions, hinge angles) is cut into a row-major grid of cells; unlimited hinges
wrap. :class:`GridSettings` holds the grid and the macro-step (all of it enters the graph's cache key) and
:class:`Grid` maps points to cells and back (the geometry only: which cells are free, and the interior
states of the free ones, are the :class:`hlmdp.mujoco.cells.CellSpace` of a model on the grid).
"""

from __future__ import annotations

import dataclasses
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

    def __post_init__(self) -> None:
        cells, lo, hi, wrap = self._grid_fields()
        width = (np.array(hi) - np.array(lo)) / np.array(cells)
        for name, least in (("hold", 1), ("brake", 0), ("samples", 1), ("chunk", 1)):
            self._set(name, check_count(name, getattr(self, name), least))
        if not self.alpha > 0:
            raise ValueError(f"alpha must be > 0 (shadow exits need positive probability), got {self.alpha}")
        if not self.cost >= 0:
            raise ValueError(f"cost must be >= 0 (r_I = -cost <= 0), got {self.cost}")
        if not 0 <= self.margin < width.min() / 2:
            raise ValueError(
                f"margin must be in [0, half the smallest cell = {width.min() / 2:.4g}), got {self.margin}"
            )
        for name, value in (("cells", cells), ("lo", lo), ("hi", hi), ("wrap", wrap)):
            self._set(name, value)
        self._set("margin", float(self.margin))
        self._set("alpha", float(self.alpha))
        self._set("cost", float(self.cost))
        self._set("walls", bool(self.walls))
        self._set("seed", int(self.seed))

    def _set(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)  # normalising the fields of a frozen dataclass

    def _grid_fields(self) -> tuple[tuple[int, ...], tuple[float, ...], tuple[float, ...], tuple[bool, ...]]:
        """``cells``, ``lo``, ``hi``, ``wrap`` as tuples of one entry per dimension, checked."""
        try:
            cells = tuple(int(c) for c in np.atleast_1d(self.cells))
            lo = tuple(float(x) for x in np.atleast_1d(self.lo))
            hi = tuple(float(x) for x in np.atleast_1d(self.hi))
        except (TypeError, ValueError) as err:
            raise TypeError(f"cells, lo and hi must be sequences of numbers: {err}") from None
        d = len(cells)
        wrap = (False,) * d if self.wrap is None else tuple(bool(w) for w in np.atleast_1d(self.wrap))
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
        return dataclasses.asdict(self)

    def replace(self, **changes: object) -> GridSettings:
        return dataclasses.replace(self, **changes)


class Grid:
    """Row-major grid of cells over ``qpos``: multi-index ``(d,)`` <-> flat index, wrapping where asked."""

    def __init__(self, settings: GridSettings) -> None:
        self.cells = np.array(settings.cells, dtype=np.int64)
        self.lo = np.array(settings.lo)
        self.hi = np.array(settings.hi)
        self.wrap = np.array(settings.wrap, dtype=bool)
        self.width = (self.hi - self.lo) / self.cells
        self.d = len(self.cells)
        self.n_all = int(np.prod(self.cells))

    def multi(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell multi-indices ``(E, d)`` of points ``(E, d)`` and a ``(E,)`` flag for clipped (outside) points."""
        y = (np.asarray(x, dtype=np.float64) - self.lo) / self.width
        y = np.where(self.wrap, np.mod(y, self.cells), y)
        idx = np.floor(y).astype(np.int64)
        outside = np.any((idx < 0) | (idx >= self.cells), axis=1)
        return np.clip(idx, 0, self.cells - 1), outside

    def flat(self, multi: np.ndarray) -> np.ndarray:
        return np.ravel_multi_index(tuple(np.asarray(multi).T), tuple(self.cells))

    def unflat(self, flat: np.ndarray) -> np.ndarray:
        return np.stack(np.unravel_index(np.asarray(flat), tuple(self.cells)), axis=-1)

    def cell_lo(self, multi: np.ndarray) -> np.ndarray:
        return self.lo + np.asarray(multi) * self.width

    def centre(self, multi: np.ndarray) -> np.ndarray:
        return self.lo + (np.asarray(multi) + 0.5) * self.width

    def corners(self, multi: np.ndarray) -> np.ndarray:
        """``(n, 2**d, d)`` corner points of the cells ``(n, d)``."""
        bits = np.array(np.meshgrid(*[[0, 1]] * self.d, indexing="ij")).reshape(self.d, -1).T
        return self.cell_lo(np.asarray(multi)[:, None, :] + bits[None])

    def delta(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a - b`` with wrapping dimensions taken to the shortest way round."""
        dx = np.asarray(a, dtype=np.float64) - b
        period = self.hi - self.lo
        return np.where(self.wrap, (dx + period / 2) % period - period / 2, dx)
